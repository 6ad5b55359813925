"""Reading MCAP files back, tolerant of truncation, and rosbag2 ``metadata.yaml``.

:func:`read_messages` reads records in file order without the summary, so a
file cut by SIGKILL or a full disk is read up to its last complete record and
says where it stopped.  :func:`write_rosbag2_metadata` turns a directory of
MCAP files into a rosbag2 (Jazzy, metadata version 9) bag.  Pure Python: no rclpy.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any, Callable, Iterator, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from chatter_monitor.core.errors import BagError


#: Largest chunk (uncompressed) and largest record read, bytes.  The node writes 64 KiB
#: chunks and rosbags 1 MiB ones; a chunk that claims (or whose zstd/lz4 frame claims)
#: more is refused before anything is decompressed (an 80 KB file claiming 1 GiB stops
#: at once with a named reason).
MAX_CHUNK_BYTES = 64 << 20
MAX_RECORD_BYTES = 64 << 20


class ChunkTooLarge(McapError):
    """A chunk whose decompressed size is over :data:`MAX_CHUNK_BYTES` (or not declared)."""


def chunk_records(chunk: Chunk) -> list:
    """The records of a chunk, decompressed only when every declared size is within
    :data:`MAX_CHUNK_BYTES` (``mcap.stream_reader.breakup_chunk`` trusts the frame's own
    content size, which may say 1 GiB whatever the chunk claims)."""
    cap = MAX_CHUNK_BYTES
    sizes = [chunk.uncompressed_size]
    if chunk.compression == "zstd":
        import zstandard
        try:
            frame = zstandard.frame_content_size(chunk.data)
        except zstandard.ZstdError:
            frame = -1
        sizes.append(frame if frame >= 0 else 0)
    elif chunk.compression == "lz4":
        import lz4.frame
        try:
            frame = int(lz4.frame.get_frame_info(chunk.data).get("content_size") or 0)
        except (RuntimeError, ValueError):
            frame = 0
        if frame == 0:
            raise ChunkTooLarge("lz4 chunk without a declared content size")
        sizes.append(frame)
    if max(sizes) > cap:
        raise ChunkTooLarge(f"chunk declares {max(sizes)} bytes uncompressed, more than the "
                            f"{cap >> 20} MiB allowed")
    return breakup_chunk(chunk, validate_crc=True)


def os_error_reason(exc: OSError) -> str:
    """An OSError as one line with its errno name, e.g. 'No space left on device (ENOSPC)'."""
    code = errno.errorcode.get(exc.errno or 0, "")
    text = exc.strerror or str(exc)
    return f"{text} ({code})" if code else text


class RecordedMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    message: Any          # decoded message (attribute access), or raw CDR bytes if decode=False


class ChannelInfo(NamedTuple):
    topic: str
    type_name: str
    metadata: dict[str, str]


def record_batches(fh, on_stop: Callable[[BaseException], None] | None = None) -> Iterator[list]:
    """The records of an MCAP stream in file order, one list per top-level record (a chunk's
    records unpacked), up to the first torn or corrupt record; ``on_stop(exc)`` is told why
    reading stopped early (EndOfFile, short reads, CRC mismatch, codec errors, a torn
    record's struct.error or UnicodeDecodeError).  Never uses the summary."""
    records = StreamReader(fh, emit_chunks=True, validate_crcs=False,
                           record_size_limit=MAX_RECORD_BYTES).records
    while True:
        try:
            record = next(records)
            batch = chunk_records(record) if isinstance(record, Chunk) else [record]
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - any decoding failure is the torn end
            if on_stop is not None:
                on_stop(exc)
            return
        yield batch


class MessageStream:
    """Iterator over the messages of one MCAP file, tolerant of truncation.

    Reads records in file order without using the summary, so a file cut by
    SIGKILL or a full disk yields every message up to the last complete
    record.  After iteration: ``complete`` (footer reached), ``truncated``,
    ``stopped_at`` (byte offset after the last complete record), ``reason``
    (why reading stopped early, one line), ``channels``, ``attachments``,
    ``metadata`` and ``message_count``.
    """

    def __init__(self, path: str | os.PathLike, *, topics: set[str] | list[str] | None = None,
                 decode: bool = True):
        self.path = Path(path)
        self.topics = set(topics) if topics is not None else None
        self.decode = decode
        self.complete = False
        self.truncated = False
        self.stopped_at = 0
        self.reason: str | None = None
        self.message_count = 0
        self.channels: dict[int, ChannelInfo] = {}
        self.attachments: dict[str, bytes] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        try:
            self.file_size = self.path.stat().st_size
            self._fh = open(self.path, "rb")
        except FileNotFoundError:
            raise BagError(f"{self.path}: no such MCAP file") from None
        except IsADirectoryError:
            raise BagError(f"{self.path}: is a directory, expected an MCAP file") from None
        except OSError as exc:
            raise BagError(f"{self.path}: cannot read: {os_error_reason(exc)}") from None
        try:
            if self._fh.read(8) != b"\x89MCAP0\r\n":
                raise BagError(f"{self.path}: not an MCAP file (bad magic)")
        except BaseException:
            self._fh.close()
            raise
        self._fh.seek(0)
        self._iter = self._messages()

    def __iter__(self) -> "MessageStream":
        return self

    def __next__(self) -> RecordedMessage:
        return next(self._iter)

    def close(self) -> None:
        self._fh.close()

    def describe(self) -> str:
        """One line: how much was read and, if truncated, where and why it stopped."""
        if self.complete:
            return f"{self.path}: {self.message_count} messages, complete"
        return (f"{self.path}: truncated: read {self.message_count} messages up to byte "
                f"{self.stopped_at} of {self.file_size} ({self.reason})")

    def _messages(self) -> Iterator[RecordedMessage]:
        schemas: dict[int, Schema] = {}
        channel_schema: dict[int, tuple[int, str]] = {}
        decoders: dict[int, Callable[[bytes], Any]] = {}
        factory = DecoderFactory()
        stopped: list[BaseException] = []
        try:
            for inner in record_batches(self._fh, stopped.append):
                for rec in inner:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        schema = schemas.get(rec.schema_id)
                        channel_schema[rec.id] = (rec.schema_id, rec.message_encoding)
                        self.channels[rec.id] = ChannelInfo(rec.topic, schema.name if schema else "",
                                                            dict(rec.metadata))
                    elif isinstance(rec, Message):
                        channel = self.channels.get(rec.channel_id)
                        if channel is None:
                            continue
                        if self.topics is not None and channel.topic not in self.topics:
                            continue
                        if self.decode:
                            dec = decoders.get(rec.channel_id)
                            if dec is None:
                                schema_id, encoding = channel_schema[rec.channel_id]
                                dec = factory.decoder_for(encoding, schemas.get(schema_id))
                                if dec is None:
                                    raise BagError(f"{self.path}: cannot decode topic {channel.topic} "
                                                   f"({channel.type_name})")
                                decoders[rec.channel_id] = dec
                            payload = dec(rec.data)
                        else:
                            payload = rec.data
                        self.message_count += 1
                        yield RecordedMessage(channel.topic, channel.type_name, rec.log_time, payload)
                    elif isinstance(rec, Attachment):
                        self.attachments[rec.name] = rec.data
                    elif isinstance(rec, Metadata):
                        self.metadata[rec.name] = dict(rec.metadata)
                    elif isinstance(rec, Footer):
                        self.complete = True
                    elif isinstance(rec, DataEnd):
                        pass
                self.stopped_at = self._fh.tell()
            if stopped:
                self._stop(stopped[0])
                return
            if not self.complete:  # clean end of file on a record boundary but no footer
                self.truncated = True
                self.reason = "no footer: the writer did not finish the file"
        finally:
            self._fh.close()

    def _stop(self, exc: BaseException) -> None:
        self.truncated = True
        at_end = self.stopped_at >= self.file_size
        text = str(exc)[:200]
        detail = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
        self.reason = ("no footer: the writer did not finish the file" if at_end else
                       f"incomplete or corrupt record after byte {self.stopped_at} ({detail})")


def read_messages(path: str | os.PathLike, *, topics=None, decode: bool = True) -> MessageStream:
    """Messages of an MCAP file as ``(topic, type_name, log_time_ns, message)``, in file order.

    Tolerates truncated files (SIGKILL, full disk): iteration stops at the last
    complete record; the returned :class:`MessageStream` then has
    ``truncated=True`` and ``describe()``/``stopped_at``/``reason`` say where and
    why.  Missing files, directories and non-MCAP files raise :class:`BagError`.
    """
    return MessageStream(path, topics=topics, decode=decode)


def read_summary(path: str | os.PathLike):
    """The summary section of a finished file (None if the file has no footer/summary)."""
    with open(path, "rb") as fh:
        try:
            return make_reader(fh).get_summary()
        except (McapError, EOFError, ValueError, OSError):
            return None


def _qos_list(text: str, path) -> list:
    """A channel's offered_qos_profiles (YAML text in the MCAP) as a list, read with the
    bounded loader (an alias bomb in a hostile file's channel metadata is an error)."""
    from chatter_monitor.core import yamlio
    value = yamlio.loads(text or "", source=f"{path}: offered_qos_profiles", error=BagError)
    return value if isinstance(value, list) else []


def write_rosbag2_metadata(bag_dir: str | os.PathLike, paths=None, *, ros_distro: str = "jazzy") -> Path:
    """Write ``metadata.yaml`` (rosbag2 version 9) so ``bag_dir`` is a rosbag2 bag of its MCAP files.

    ``paths`` default to every ``*.mcap`` in ``bag_dir`` (sorted); they must be
    inside ``bag_dir``.  Counts come from reading the files (truncated files
    count what is readable), so the metadata matches what a reader will see.
    """
    import yaml

    bag_dir = Path(bag_dir)
    files = sorted(bag_dir.glob("*.mcap")) if paths is None else [Path(p) for p in paths]
    if not files:
        raise BagError(f"{bag_dir}: no .mcap files to describe")
    topics: dict[str, dict] = {}
    file_entries = []
    t_start, t_end, total = None, None, 0
    for path in files:
        if path.resolve().parent != bag_dir.resolve():
            raise BagError(f"{path}: not inside the bag directory {bag_dir}")
        stream = read_messages(path, decode=False)
        f_start = f_end = None
        count = 0
        for topic, type_name, stamp, _ in stream:
            count += 1
            f_start = stamp if f_start is None else min(f_start, stamp)
            f_end = stamp if f_end is None else max(f_end, stamp)
            entry = topics.get(topic)
            if entry is None:
                meta = next(c.metadata for c in stream.channels.values() if c.topic == topic)
                entry = topics[topic] = {
                    "topic_metadata": {
                        "name": topic, "type": type_name, "serialization_format": "cdr",
                        "offered_qos_profiles": _qos_list(meta.get("offered_qos_profiles", ""), path),
                        "type_description_hash": meta.get("topic_type_hash", ""),
                    },
                    "message_count": 0,
                }
            entry["message_count"] += 1
        total += count
        if f_start is not None:
            t_start = f_start if t_start is None else min(t_start, f_start)
            t_end = f_end if t_end is None else max(t_end, f_end)
        file_entries.append({"path": path.name,
                             "starting_time": {"nanoseconds_since_epoch": f_start or 0},
                             "duration": {"nanoseconds": (f_end - f_start) if f_start is not None else 0},
                             "message_count": count})
    info = {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": (t_end - t_start) if t_start is not None else 0},
        "starting_time": {"nanoseconds_since_epoch": t_start or 0},
        "message_count": total,
        "topics_with_message_count": list(topics.values()),
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [p.name for p in files],
        "files": file_entries,
        "custom_data": {}, "ros_distro": ros_distro,
    }}
    out = bag_dir / "metadata.yaml"
    out.write_text(yaml.safe_dump(info, sort_keys=False))
    return out
