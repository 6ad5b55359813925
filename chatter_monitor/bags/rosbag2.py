"""rosbag2 bag directories with MCAP storage: write and read, without ROS.

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata, version 9 as
written by ROS 2 Jazzy) and one or more ``.mcap`` files in the ``ros2`` MCAP
profile: ``ros2msg`` schemas, ``cdr`` message encoding, and per channel the
``offered_qos_profiles`` and ``topic_type_hash`` metadata that ``ros2 bag
play`` uses.  Messages are kept as serialised CDR bytes: replay publishes them
as they are and the offline tools decode the few types they need.

Reading is sequential and tolerant: a truncated file (recorder killed, copy cut
short) yields every message of its complete chunks, and the reader reports
where it stopped in :attr:`BagReader.stopped`.  Everything else that is wrong
(no directory, no ``metadata.yaml``, unreadable YAML, missing keys, a storage
other than MCAP, a file that is not MCAP) raises :class:`BagError` with a
message naming the file.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml

from chatter_monitor.core.errors import BagError

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9          # rosbag2 in ROS 2 Jazzy
ROS_DISTRO = "jazzy"
MCAP_MAGIC = b"\x89MCAP0\r\n"

#: Types this package writes: ros2msg definition and Jazzy type hash (RIHS01).
KNOWN_TYPES: dict[str, tuple[str, str]] = {
    "std_msgs/msg/Float64": (
        "float64 data\n",
        "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a"),
    "std_msgs/msg/String": (
        "string data\n",
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
}

_INFINITE_SEC, _INFINITE_NSEC = 9223372036, 854775807   # RMW_DURATION_INFINITE as rosbag2 writes it


# --------------------------------------------------------------------------- QoS
@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 stores it (policy names lower-case).

    Durations are (sec, nsec); (0, 0) means the RMW default and
    (9223372036, 854775807) infinite, as in rosbag2's own files.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    lifespan: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = (_INFINITE_SEC, _INFINITE_NSEC)
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict[str, Any]:
        def dur(d):
            return {"sec": int(d[0]), "nsec": int(d[1])}
        return {"history": self.history, "depth": int(self.depth),
                "reliability": self.reliability, "durability": self.durability,
                "deadline": dur(self.deadline), "lifespan": dur(self.lifespan),
                "liveliness": self.liveliness,
                "liveliness_lease_duration": dur(self.liveliness_lease_duration),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_dict(cls, d: Any, source: str) -> "QosProfile":
        if not isinstance(d, dict):
            raise BagError(f"{source}: offered_qos_profiles entry is not a mapping")

        def name(key, names):
            v = d.get(key, getattr(cls, key))
            if isinstance(v, int) and not isinstance(v, bool):  # metadata version <= 8 used enum values
                return names.get(v, "unknown")
            return str(v).lower()

        def dur(key):
            v = d.get(key)
            if v is None:
                return getattr(cls, key)
            try:
                return int(v["sec"]), int(v["nsec"])
            except (KeyError, TypeError, ValueError):
                raise BagError(f"{source}: offered_qos_profiles {key} must have sec and nsec") from None

        try:
            depth = int(d.get("depth", 0))
        except (TypeError, ValueError):
            raise BagError(f"{source}: offered_qos_profiles depth {d.get('depth')!r} "
                           f"is not an integer") from None
        return cls(
            history=name("history", {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}),
            depth=depth,
            reliability=name("reliability", {0: "system_default", 1: "reliable", 2: "best_effort",
                                             3: "unknown", 4: "best_available"}),
            durability=name("durability", {0: "system_default", 1: "transient_local", 2: "volatile",
                                           3: "unknown", 4: "best_available"}),
            deadline=dur("deadline"), lifespan=dur("lifespan"),
            liveliness=name("liveliness", {0: "system_default", 1: "automatic", 3: "manual_by_topic",
                                           4: "unknown", 5: "best_available"}),
            liveliness_lease_duration=dur("liveliness_lease_duration"),
            avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)),
        )


def parse_qos_list(value: Any, source: str) -> list[QosProfile]:
    """offered_qos_profiles as a YAML list (version 9) or a YAML string (versions 4-8)."""
    if value in (None, "", []):
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            raise BagError(f"{source}: offered_qos_profiles is not valid YAML") from None
        if value is None:
            return []
    if not isinstance(value, list):
        raise BagError(f"{source}: offered_qos_profiles must be a list")
    return [QosProfile.from_dict(d, source) for d in value]


def _qos_yaml(profiles: Iterable[QosProfile]) -> str:
    return yaml.safe_dump([p.to_dict() for p in profiles], sort_keys=False,
                          default_flow_style=False).strip()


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
        return (f"{self.file}: {self.reason} at byte {self.offset} of {self.file_size}; "
                f"read {self.messages_read}{total} messages{when}")


# --------------------------------------------------------------------------- metadata.yaml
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
    try:
        doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise BagError(f"{meta_path}: cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark else ""
        raise BagError(f"{meta_path}: corrupt metadata, invalid YAML{where}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{meta_path}: corrupt metadata, no rosbag2_bagfile_information")
    src = str(meta_path)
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
    except (TypeError, ValueError, AttributeError) as exc:
        raise BagError(f"{meta_path}: corrupt metadata ({exc})") from None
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
                   custom_data=dict(info.get("custom_data") or {}))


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
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Chunk, Message, Schema
        from mcap.stream_reader import breakup_chunk

        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}   # id -> (topic, type)
        size = file.stat().st_size
        count = 0
        last_time: int | None = None

        def stop(offset: int, reason: str) -> None:
            self.stopped = Stop(file=file, offset=offset, file_size=size, reason=reason,
                                messages_read=count, last_log_time_ns=last_time)

        def handle(record) -> Iterator[BagMessage]:
            nonlocal count, last_time
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                type_name = schemas.get(record.schema_id, "")
                declared = self.info.topics.get(record.topic)
                if declared is not None and type_name and type_name != declared.type:
                    raise BagError(f"{file}: topic {record.topic} carries {type_name} messages "
                                   f"but {METADATA_FILE} declares {declared.type}")
                if record.message_encoding != "cdr":
                    raise BagError(f"{file}: topic {record.topic} uses message encoding "
                                   f"{record.message_encoding!r}, expected cdr")
                channels[record.id] = (record.topic, type_name or
                                       (declared.type if declared else ""))
            elif isinstance(record, Message):
                topic, type_name = channels.get(record.channel_id, (None, None))
                if topic is None:
                    raise BagError(f"{file}: message on unknown channel {record.channel_id}")
                count += 1
                last_time = record.log_time
                if (wanted is None or topic in wanted) and (
                        start_time_ns is None or record.log_time >= start_time_ns):
                    yield BagMessage(topic=topic, type=type_name, log_time_ns=record.log_time,
                                     publish_time_ns=record.publish_time, data=bytes(record.data))

        try:
            fh = file.open("rb")
        except OSError as exc:
            raise BagError(f"{file}: cannot read: {exc.strerror}") from None
        with fh:
            magic = fh.read(8)
            if magic != MCAP_MAGIC:
                if not magic:
                    raise BagError(f"{file}: empty file, no MCAP data")
                raise BagError(f"{file}: not an MCAP file (bad magic)")
            offset = 8
            while True:
                head = fh.read(9)
                if len(head) < 9:
                    stop(offset, "file ends without MCAP footer (truncated)")
                    return
                opcode, length = struct.unpack("<BQ", head)
                if opcode == 0x00:          # reserved: not a record, the data is damaged
                    stop(offset, "corrupt record (opcode 0)")
                    return
                if offset + 9 + length > size:
                    stop(offset, "truncated record")
                    return
                body = fh.read(length)
                try:
                    if opcode == 0x01:      # header
                        from mcap.records import Header
                        header = Header.read(ReadDataStream(io.BytesIO(body)))
                        if header.profile not in ("ros2", ""):
                            raise BagError(f"{file}: MCAP profile {header.profile!r}, expected ros2")
                    elif opcode in (0x03, 0x04, 0x05):
                        cls = {0x03: Schema, 0x04: Channel, 0x05: Message}[opcode]
                        yield from handle(cls.read(ReadDataStream(io.BytesIO(body))))
                    elif opcode == 0x06:
                        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
                        records = breakup_chunk(chunk, validate_crc=True)
                        for record in records:
                            yield from handle(record)
                    elif opcode in (0x0F, 0x02):  # data end, footer: no messages after
                        return
                except BagError:
                    raise
                except Exception as exc:  # noqa: BLE001 - any decoding failure is corruption
                    stop(offset, f"corrupt record ({type(exc).__name__})")
                    return
                offset += 9 + length


# --------------------------------------------------------------------------- writing
class BagWriter:
    """Write a rosbag2 (Jazzy, version 9) MCAP bag directory.

    >>> with BagWriter("bags/x", overwrite=True) as bag:
    ...     bag.add_topic("/spindle_speed", "std_msgs/msg/Float64")
    ...     bag.write("/spindle_speed", float64_cdr(1000.0), 1_700_000_000_000_000_000)

    The directory is created (it must not exist unless ``overwrite``); the MCAP
    file is ``<name>_0.mcap``; ``metadata.yaml`` is written on :meth:`close`.
    """

    def __init__(self, directory: str | Path, *, overwrite: bool = False,
                 chunk_size: int = 8 * 1024, compression: str = "zstd",
                 custom_data: dict[str, str] | None = None):
        from mcap.writer import CompressionType, Writer

        self.path = Path(directory)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"{self.path}: already exists")
            if not self.path.is_dir():
                raise BagError(f"{self.path}: exists and is not a directory")
            for old in list(self.path.glob("*.mcap")) + [self.path / METADATA_FILE]:
                old.unlink(missing_ok=True)
        self.path.mkdir(parents=True, exist_ok=True)
        self.file = self.path / f"{self.path.name}_0.mcap"
        self._fh = self.file.open("wb")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="chatter_monitor.bagtools.rosbag2")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._first: int | None = None
        self._last: int | None = None
        self.custom_data = dict(custom_data or {})
        self._closed = False

    def add_topic(self, name: str, type_name: str, qos: Iterable[QosProfile] = (QosProfile(),),
                  msgdef: str | None = None, type_hash: str | None = None) -> None:
        if name in self._topics:
            raise BagError(f"{self.path}: topic {name} added twice")
        if msgdef is None:
            if type_name not in KNOWN_TYPES:
                raise BagError(f"{type_name}: unknown message type, give its msgdef")
            msgdef, known_hash = KNOWN_TYPES[type_name]
            type_hash = known_hash if type_hash is None else type_hash
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=msgdef.encode())
        profiles = tuple(qos)
        metadata = {"offered_qos_profiles": _qos_yaml(profiles),
                    "topic_type_hash": type_hash or ""}
        self._channels[name] = self._writer.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata=metadata)
        self._topics[name] = TopicInfo(name=name, type=type_name, offered_qos_profiles=profiles,
                                       type_description_hash=type_hash or "")
        self._counts[name] = 0
        self._sequence[name] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        if topic not in self._channels:
            raise BagError(f"{self.path}: topic {topic} was not added")
        t = int(log_time_ns)
        self._writer.add_message(channel_id=self._channels[topic], log_time=t, data=data,
                                 publish_time=t if publish_time_ns is None else int(publish_time_ns),
                                 sequence=self._sequence[topic])
        self._sequence[topic] += 1
        self._counts[topic] += 1
        self._first = t if self._first is None else min(self._first, t)
        self._last = t if self._last is None else max(self._last, t)

    def metadata(self) -> dict[str, Any]:
        start = self._first or 0
        duration = (self._last - self._first) if self._first is not None else 0
        total = sum(self._counts.values())
        return {"rosbag2_bagfile_information": {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name, "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": [q.to_dict() for q in t.offered_qos_profiles],
                    "type_description_hash": t.type_description_hash},
                 "message_count": self._counts[t.name]}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file.name],
            "files": [{"path": self.file.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": total}],
            "custom_data": self.custom_data or None,
            "ros_distro": ROS_DISTRO,
        }}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        meta = self.metadata()
        text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=False)
        inner = yaml.safe_dump(meta["rosbag2_bagfile_information"], sort_keys=False,
                               default_flow_style=False)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": inner})
        self._writer.finish()
        self._fh.close()
        tmp = self.path / (METADATA_FILE + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(self.path / METADATA_FILE)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- CDR helpers
_CDR_LE = b"\x00\x01\x00\x00"


def float64_cdr(value: float) -> bytes:
    """std_msgs/msg/Float64 as little-endian CDR (encapsulation header + float64)."""
    return _CDR_LE + struct.pack("<d", float(value))


def decode_float64(data: bytes, topic: str = "") -> float:
    """Inverse of :func:`float64_cdr`; big-endian CDR is accepted too."""
    if len(data) < 12:
        raise BagError(f"{topic or 'message'}: {len(data)}-byte payload is not a "
                       f"std_msgs/msg/Float64")
    fmt = "<d" if data[1] == 1 else ">d"
    return struct.unpack(fmt, data[4:12])[0]


def string_cdr(text: str) -> bytes:
    """std_msgs/msg/String as little-endian CDR."""
    raw = text.encode() + b"\x00"
    return _CDR_LE + struct.pack("<I", len(raw)) + raw


__all__ = ["BagError", "BagInfo", "BagMessage", "BagReader", "BagWriter", "QosProfile", "Stop",
           "TopicInfo", "decode_float64", "float64_cdr", "open_bag", "parse_qos_list",
           "string_cdr"]
