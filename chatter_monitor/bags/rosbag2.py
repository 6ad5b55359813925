"""rosbag2 bag directories with MCAP storage, without ROS.

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata, version 9)
and ``.mcap`` files in the ``ros2`` MCAP profile (``ros2msg`` schemas, ``cdr``
messages, per-channel ``offered_qos_profiles``).  Messages are kept as
serialised CDR bytes: replay publishes them as they are and the offline tools
decode the few types they need.

Writing is :class:`rosbags.rosbag2.Writer` (MCAP storage, zstd chunks).
Reading stays partly hand-written, for one measured reason: a file cut short
(recorder killed by SIGKILL, copy interrupted, disk full) has no summary and
no footer, and both libraries refuse it -- on ``bags/speed_sweep`` cut to 60 %,
``rosbags.rosbag2.Reader`` raises "File end magic is invalid" (0 of 2037
messages) and ``mcap.reader.make_reader(...).iter_messages()`` raises
RecordLengthLimitExceeded, while mcap's ``StreamReader`` (used through
:func:`chatter_monitor.recording.mcap_read.read_messages`) yields the 1313
messages of the complete chunks.  So :class:`BagReader` reads the MCAP files
with that stream reader, and :func:`open_bag` reads ``metadata.yaml`` itself
(rosbags reads it only when it can open every storage file, and its errors
are multi-line), with one-line :class:`BagError` messages naming the file.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator


from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import BagError
from chatter_monitor.core.qos import Qos, parse_qos_list  # noqa: F401 (parse_qos_list re-exported)
from chatter_monitor.recording.schemas import FAST_ENCODERS, FLOAT64, STRING

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9          # rosbag2 in ROS 2 Jazzy


# --------------------------------------------------------------------------- QoS
QosProfile = Qos            # (the one QoS model, core/qos.py; the old name kept)


def _rosbags_qos(q: Qos):
    """``q`` as a :class:`rosbags.interfaces.Qos` (for the writer)."""
    from rosbags.interfaces import (Qos as RQos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    return RQos(QosHistory[q.history.upper()], q.depth, QosReliability[q.reliability.upper()],
                QosDurability[q.durability.upper()], QosTime(*q.deadline), QosTime(*q.lifespan),
                QosLiveliness[q.liveliness.upper()], QosTime(*q.liveliness_lease_duration),
                q.avoid_ros_namespace_conventions)


# --------------------------------------------------------------------------- bag model
@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""
    message_count: int = 0


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: serialised CDR bytes with integer-nanosecond times."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class BagInfo:
    """What ``metadata.yaml`` says about a bag directory."""

    path: Path
    version: int
    storage_identifier: str
    files: list[Path]
    starting_time_ns: int
    duration_ns: int
    message_count: int
    topics: dict[str, TopicInfo]
    ros_distro: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns

    def require_topics(self, expected: dict[str, str]) -> None:
        """Every ``topic -> type`` of ``expected`` must be in the bag with that type."""
        missing = [t for t in expected if t not in self.topics]
        if missing:
            have = ", ".join(sorted(self.topics)) or "none"
            raise BagError(f"{self.path}: bag has no topic {', '.join(missing)} (topics: {have})")
        for topic, type_name in expected.items():
            if self.topics[topic].type != type_name:
                raise BagError(f"{self.path}: topic {topic} has type {self.topics[topic].type}, "
                               f"expected {type_name}")


@dataclass(frozen=True)
class Stop:
    """Where a sequential read ended early (truncated or corrupt MCAP data)."""

    file: Path
    offset: int
    file_size: int
    reason: str
    messages_read: int
    last_log_time_ns: int | None

    def describe(self, bag: BagInfo | None = None) -> str:
        total = f" of {bag.message_count}" if bag is not None and bag.message_count else ""
        when = ""
        if self.last_log_time_ns is not None and bag is not None:
            when = f", up to t={(self.last_log_time_ns - bag.starting_time_ns) / 1e9:.3f} s"
        return (f"{self.file}: truncated or damaged at byte {self.offset} of {self.file_size} "
                f"({self.reason}); read {self.messages_read}{total} messages{when}")


# --------------------------------------------------------------------------- metadata.yaml
#: type each metadata field must have when present (name -> (types, description))
_FIELD_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "version": ((int,), "an integer"),
    "storage_identifier": ((str,), "a string"),
    "relative_file_paths": ((list,), "a list of file names"),
    "files": ((list,), "a list"),
    "starting_time": ((dict,), "a mapping"),
    "duration": ((dict,), "a mapping"),
    "message_count": ((int,), "an integer"),
    "topics_with_message_count": ((list,), "a list"),
    "compression_format": ((str,), "a string"),
    "compression_mode": ((str,), "a string"),
    "custom_data": ((dict,), "a mapping of strings"),
    "ros_distro": ((str,), "a string"),
}


def _check_types(info: dict, meta_path: Path) -> None:
    """Every known field of ``rosbag2_bagfile_information`` has its type (named error)."""
    for name, (types, what) in _FIELD_TYPES.items():
        value = info.get(name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, types):
            raise BagError(f"{meta_path}: corrupt metadata, {name} must be {what}, "
                           f"got a value of type {type(value).__name__}")
    if not all(isinstance(f, str) for f in info.get("relative_file_paths") or []):
        raise BagError(f"{meta_path}: corrupt metadata, relative_file_paths must be a list of file names")
    custom = info.get("custom_data") or {}
    if not all(isinstance(k, str) and isinstance(v, (str, int, float)) for k, v in custom.items()):
        raise BagError(f"{meta_path}: corrupt metadata, custom_data must be a mapping of strings")


def open_bag(path: str | Path) -> BagInfo:
    """Read and check a bag directory's ``metadata.yaml`` (BagError if anything is wrong)."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag directory")
    if not p.is_dir():
        if p.suffix == ".mcap":
            raise BagError(f"{p}: is an MCAP file; give the bag directory that holds it "
                           f"and its {METADATA_FILE}")
        raise BagError(f"{p}: not a bag directory")
    meta_path = p / METADATA_FILE
    if not meta_path.is_file():
        raise BagError(f"{p}: not a rosbag2 bag (no {METADATA_FILE})")
    # bounded reading (core/yamlio): a regular file of at most 1 MiB, aliases, depth,
    # integer length limited, duplicate keys refused; messages never echo a value
    text = yamlio.read_text(meta_path, what="a rosbag2 metadata.yaml", error=BagError)
    try:
        doc = yamlio.loads(text, source=str(meta_path), error=BagError)
    except BagError as exc:
        detail = str(exc)[len(str(meta_path)) + 1:].strip()
        raise BagError(f"{meta_path}: corrupt metadata, {detail}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{meta_path}: corrupt metadata, no rosbag2_bagfile_information")
    src = str(meta_path)
    _check_types(info, meta_path)
    try:
        version = int(info["version"])
        storage = str(info["storage_identifier"])
        rel_files = info.get("relative_file_paths") or [f["path"] for f in info.get("files") or []]
        start = int(info["starting_time"]["nanoseconds_since_epoch"])
        duration = int(info["duration"]["nanoseconds"])
        count = int(info["message_count"])
        topics: dict[str, TopicInfo] = {}
        for entry in info.get("topics_with_message_count") or []:
            tm = entry["topic_metadata"]
            topics[str(tm["name"])] = TopicInfo(
                name=str(tm["name"]), type=str(tm["type"]),
                serialization_format=str(tm.get("serialization_format", "cdr")),
                offered_qos_profiles=tuple(parse_qos_list(tm.get("offered_qos_profiles"), src)),
                type_description_hash=str(tm.get("type_description_hash") or ""),
                message_count=int(entry.get("message_count", 0)))
    except KeyError as exc:
        raise BagError(f"{meta_path}: corrupt metadata, missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise BagError(f"{meta_path}: corrupt metadata ({type(exc).__name__} in a field)") from None
    if storage != "mcap":
        raise BagError(f"{meta_path}: storage {storage!r} is not supported (only mcap)")
    if str(info.get("compression_mode") or "").lower() not in ("", "none"):
        raise BagError(f"{meta_path}: file-compressed bags are not supported "
                       f"(compression_mode {info.get('compression_mode')!r})")
    bad_format = [t.name for t in topics.values() if t.serialization_format != "cdr"]
    if bad_format:
        raise BagError(f"{meta_path}: topic {bad_format[0]} is not CDR-serialised")
    files = [p / Path(str(f)).name for f in rel_files]
    if not files:
        raise BagError(f"{meta_path}: lists no storage files")
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise BagError(f"{p}: storage file {missing[0].name} listed in {METADATA_FILE} is missing")
    return BagInfo(path=p, version=version, storage_identifier=storage, files=files,
                   starting_time_ns=start, duration_ns=duration, message_count=count,
                   topics=topics, ros_distro=str(info.get("ros_distro") or ""),
                   custom_data={k: str(v) for k, v in (info.get("custom_data") or {}).items()})


# --------------------------------------------------------------------------- reading
class BagReader:
    """Sequential, truncation-tolerant reader of a bag's messages.

    >>> reader = BagReader("bags/speed_sweep")
    >>> for msg in reader.messages(topics={"/spindle_speed"}):
    ...     ...
    >>> reader.stopped   # None, or a Stop saying where a damaged file ended

    Messages come in file order (rosbag2 writes them in receipt order, which is
    log-time order).  The MCAP schemas and channels are checked against
    ``metadata.yaml``: a topic whose MCAP schema names another type is an error.
    """

    def __init__(self, path: str | Path | BagInfo):
        self.info = path if isinstance(path, BagInfo) else open_bag(path)
        self.stopped: Stop | None = None

    def messages(self, topics: Iterable[str] | None = None,
                 start_time_ns: int | None = None) -> Iterator[BagMessage]:
        wanted = None if topics is None else set(topics)
        self.stopped = None
        for file in self.info.files:
            yield from self._file_messages(file, wanted, start_time_ns)
            if self.stopped is not None:
                return

    def _file_messages(self, file: Path, wanted, start_time_ns) -> Iterator[BagMessage]:
        from chatter_monitor.recording.mcap_read import read_messages

        stream = read_messages(file, decode=False)   # BagError: unreadable, not MCAP
        checked: set[str] = set()
        last_time: int | None = None
        for topic, type_name, log_time, data in stream:
            last_time = log_time
            if topic not in checked:
                checked.add(topic)
                declared = self.info.topics.get(topic)
                if declared is not None and type_name and type_name != declared.type:
                    raise BagError(f"{file}: topic {topic} carries {type_name} messages "
                                   f"but {METADATA_FILE} declares {declared.type}")
            if (wanted is None or topic in wanted) and (
                    start_time_ns is None or log_time >= start_time_ns):
                yield BagMessage(topic=topic, type=type_name, log_time_ns=log_time,
                                 publish_time_ns=log_time, data=bytes(data))
        if stream.truncated:
            self.stopped = Stop(file=file, offset=stream.stopped_at, file_size=stream.file_size,
                                reason=stream.reason or "truncated",
                                messages_read=stream.message_count, last_log_time_ns=last_time)


# --------------------------------------------------------------------------- writing
class BagWriter:
    """Write a rosbag2 (version 9) MCAP bag directory with :class:`rosbags.rosbag2.Writer`.

    >>> with BagWriter("bags/x", overwrite=True) as bag:
    ...     bag.add_topic("/spindle_speed", "std_msgs/msg/Float64")
    ...     bag.write("/spindle_speed", float64_cdr(1000.0), 1_700_000_000_000_000_000)

    The directory must not exist unless ``overwrite`` (then it may hold only a
    bag: ``metadata.yaml`` and ``.mcap`` files).  Definitions and type hashes
    come from rosbags' Jazzy typestore unless given.  Chunks are zstd-compressed
    (rosbags' fixed 1 MiB chunks: for a file that must survive SIGKILL with
    small chunks, use :class:`~chatter_monitor.recording.mcap_log.McapRecorder`).
    """

    def __init__(self, directory: str | Path, *, overwrite: bool = False,
                 compression: str = "zstd", custom_data: dict[str, str] | None = None):
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self.path = Path(directory)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"{self.path}: already exists")
            if not self.path.is_dir():
                raise BagError(f"{self.path}: exists and is not a directory")
            for old in list(self.path.glob("*.mcap")) + [self.path / METADATA_FILE]:
                old.unlink(missing_ok=True)
            try:
                self.path.rmdir()
            except OSError:
                raise BagError(f"{self.path}: holds files that are not part of a bag") from None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        elif compression != "none":
            raise BagError(f"compression {compression!r}: not one of zstd, none")
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, str(value))
        self._writer.open()
        self.file = self.path / f"{self.path.name}.mcap"
        self._connections: dict[str, Any] = {}
        self._closed = False

    def add_topic(self, name: str, type_name: str, qos: Iterable[QosProfile] = (QosProfile(),),
                  msgdef: str | None = None) -> None:
        """A topic of a Jazzy type, or of any type whose ros2msg text ``msgdef`` is given."""
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        if name in self._connections:
            raise BagError(f"{self.path}: topic {name} added twice")
        typestore = get_typestore(Stores.ROS2_JAZZY)
        if msgdef is not None:
            typestore.register(get_types_from_msg(msgdef, type_name))
        elif type_name not in typestore.types:
            raise BagError(f"{type_name}: unknown message type, give its msgdef")
        self._connections[name] = self._writer.add_connection(
            name, type_name, typestore=typestore,
            offered_qos_profiles=[_rosbags_qos(q) for q in qos])

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            raise BagError(f"{self.path}: topic {topic} was not added")
        self._writer.write(conn, int(log_time_ns), data)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- CDR helpers
def float64_cdr(value: float) -> bytes:
    """std_msgs/msg/Float64 as little-endian CDR."""
    return FAST_ENCODERS[FLOAT64]({"data": float(value)})


def decode_float64(data: bytes, topic: str = "") -> float:
    """Inverse of :func:`float64_cdr`; big-endian CDR is accepted too.  A Float64 is
    exactly 12 bytes (4-byte encapsulation header, 8-byte double): anything else
    (a String on a channel that claims Float64, a torn payload) is a BagError."""
    if len(data) != 12 or data[0] != 0 or data[1] not in (0, 1):
        raise BagError(f"{topic or 'message'}: {len(data)}-byte payload is not a "
                       f"std_msgs/msg/Float64 (12 bytes of CDR)")
    fmt = "<d" if data[1] == 1 else ">d"
    return struct.unpack(fmt, data[4:12])[0]


def string_cdr(text: str) -> bytes:
    """std_msgs/msg/String as little-endian CDR."""
    return FAST_ENCODERS[STRING]({"data": str(text)})


__all__ = ["BagError", "BagInfo", "BagMessage", "BagReader", "BagWriter", "QosProfile", "Stop",
           "TopicInfo", "decode_float64", "float64_cdr", "open_bag", "parse_qos_list",
           "string_cdr"]
