"""MCAP recording of the monitor's inputs and outputs, rosbag2-compatible.

Files are MCAP with profile ``ros2``, ``ros2msg`` schemas (:mod:`.schemas`),
``cdr`` message encoding and per-channel ``offered_qos_profiles`` metadata
(the YAML rosbag2 Jazzy writes, metadata version 9) and ``topic_type_hash``, so ``ros2 bag``,
Foxglove and the ``rosbags`` library read them (a rosbag2 *directory* also
needs ``metadata.yaml``: :func:`mcap_read.write_rosbag2_metadata`).

Crash safety: every complete chunk goes straight to the kernel (no user-space
buffer), and the open chunk is closed when it reaches ``chunk_size`` bytes or
``chunk_interval_s`` seconds, whichever first.  After SIGKILL a file has no
footer and may end inside a record; :func:`.mcap_read.read_messages` reads it up to the
last complete record and says where it stopped.

Failure handling: an OSError (unwritable directory, ENOSPC, I/O error) turns
recording off (``healthy`` False, ``error`` the reason) and is never raised
from :meth:`McapRecorder.write`; the caller reports it on ``/diagnostics``.

Encoding: ``mcap.writer.Writer`` with ``profile="ros2"`` and
:func:`.schemas.generic_encoder` (mcap_ros2's, whose own Writer cannot set the
channel metadata rosbag2 needs for QoS).  Dict messages of the known types take
the hand-written encoders (:data:`.schemas.FAST_ENCODERS`, byte-identical,
1.6x per input update: test/benchmarks/bench_cdr.py); message objects (e.g.
rclpy messages) take the generic one.

Pure Python: no rclpy.
"""

from __future__ import annotations

import json
import os
import struct
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.qos import Qos
from chatter_monitor.recording.mcap_read import os_error_reason as _reason
from chatter_monitor.recording.schemas import FAST_ENCODERS, SCHEMAS, TYPE_HASHES, generic_encoder

PROFILE = "ros2"
MAP_ATTACHMENT = "stability_map.json"
CONFIG_ATTACHMENT = "config.yaml"
METADATA_NAME = "chatter_monitor"

#: rosbag2's MCAP storage plugin writes a metadata record "rosbag2" holding ROS_DISTRO
ROSBAG2_METADATA_NAME = "rosbag2"


def ros_distro() -> str:
    """The ROS distribution recorded in files and bags: $ROS_DISTRO, else jazzy (the wheels')."""
    return os.environ.get("ROS_DISTRO", "").strip() or "jazzy"


def qos_profile_yaml(**policies) -> str:
    """``offered_qos_profiles`` for one publisher, as rosbag2 Jazzy (metadata v9) writes it
    (:meth:`chatter_monitor.core.qos.Qos.yaml`; defaults: rclpy's default publisher QoS)."""
    return Qos(**policies).yaml()


DEFAULT_QOS = qos_profile_yaml()
#: /diagnostics publishers in ROS 2 use the default profile; kept explicit for replay.
DEFAULT_QOS_PROFILES: dict[str, str] = {"/diagnostics": DEFAULT_QOS}


def _compression(name: str) -> CompressionType:
    """Requested compression, falling back zstd -> lz4 -> none when a codec is missing."""
    order = {"zstd": ["zstd", "lz4", "none"], "lz4": ["lz4", "none"], "none": ["none"], "": ["none"]}
    if name not in order:
        raise ConfigError(f"mcap compression: {name!r} is not one of zstd, lz4, none")
    for candidate in order[name]:
        if candidate == "zstd":
            try:
                import zstandard  # noqa: F401
            except ImportError:
                continue
            return CompressionType.ZSTD
        if candidate == "lz4":
            try:
                import lz4.frame  # noqa: F401
            except ImportError:
                continue
            return CompressionType.LZ4
        return CompressionType.NONE
    return CompressionType.NONE


def _with_fallback(fast: Callable[[dict], bytes], generic: Callable[[Any], bytes]) -> Callable[[Any], bytes]:
    """The hand-written encoder for dicts, mcap_ros2's for anything else (or anything it rejects)."""
    def encode(message: Any) -> bytes:
        if type(message) is dict:
            try:
                return fast(message)
            except (KeyError, TypeError, ValueError, AttributeError, struct.error):
                pass
        return generic(message)
    return encode




class _RawFile:
    """Unbuffered append-only file for mcap.Writer: each write reaches the kernel at once.

    mcap.Writer hands over whole records (a finished chunk with its message
    indexes, a metadata record, ...), so unbuffered writes cost nothing and a
    killed process never leaves a complete chunk in a user-space buffer.
    """

    def __init__(self, path: Path):
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                           0o644)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self._pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:  # nothing buffered here
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)


class _OpenFile:
    """One MCAP file being written: the writer, its stream and its registrations."""

    def __init__(self, path: Path, chunk_size: int, compression: CompressionType):
        self.stream = _RawFile(path)
        try:
            self.writer = Writer(self.stream, chunk_size=chunk_size, compression=compression)
            self.writer.start(profile=PROFILE, library=f"{LIBRARY_IDENTIFIER} chatter_monitor")
        except BaseException:
            self.stream.close()
            raise
        self.path = path
        self.schema_ids: dict[str, int] = {}
        self.channel_ids: dict[str, int] = {}
        self.pending_bytes = 0          # uncompressed bytes in the open chunk (estimate)
        self.ratio = 1.0                # bytes on disk per pending byte, from the last chunk
        self.message_count = 0

    def chunk_written(self, on_disk: int) -> None:
        if self.pending_bytes > 0 and on_disk > 0:
            self.ratio = min(max(on_disk / self.pending_bytes, 0.01), 2.0)
        self.pending_bytes = 0


class McapRecorder:
    """Record ROS 2 messages (dicts or message objects) to rosbag2-compatible MCAP files.

    One run writes ``<prefix>_<UTC yyyymmddTHHMMSSZ>_<n>.mcap`` in ``directory``,
    n = 0, 1, ... when ``max_bytes`` rotates to a new file.  Every file holds
    the stability map (attachment ``stability_map.json``), the config text
    (attachment ``config.yaml``), a ``chatter_monitor`` metadata record and
    the ``rosbag2`` metadata record (``ROS_DISTRO``) that rosbag2's MCAP
    storage plugin writes, so each one stands on its own.
    """

    def __init__(self, directory: str | os.PathLike, *, prefix: str = "chatter_monitor",
                 stability_map=None, config_text: str | None = None,
                 chunk_size: int = 256 * 1024, compression: str = "zstd",
                 max_bytes: int | None = None, qos_profiles: dict[str, str] | None = None,
                 chunk_interval_s: float | None = 1.0,
                 clock_ns: Callable[[], int] = time.time_ns):
        if chunk_size <= 0:
            raise ConfigError(f"mcap chunk_size: {chunk_size} must be positive")
        if max_bytes is not None and max_bytes <= 0:
            raise ConfigError(f"mcap max_bytes: {max_bytes} must be positive (or None for no rotation)")
        if chunk_interval_s is not None and chunk_interval_s <= 0:
            raise ConfigError(f"mcap chunk_interval_s: {chunk_interval_s} must be positive or None")
        self.directory = Path(directory)
        self.prefix = prefix
        self.chunk_size = int(chunk_size)
        self.compression = _compression(compression)
        self.max_bytes = max_bytes
        self.chunk_interval_s = chunk_interval_s
        self.qos_profiles = {**DEFAULT_QOS_PROFILES, **(qos_profiles or {})}
        self._clock_ns = clock_ns
        self._schemas: dict[str, str] = {}          # register_schema: types rosbags lacks
        self._encoders: dict[str, Callable[[Any], bytes]] = {}
        self._start_ns = clock_ns()
        self._stamp = datetime.fromtimestamp(self._start_ns / 1e9, tz=timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        self._attachments: list[tuple[str, str, bytes]] = []
        self._metadata = {"prefix": prefix, "run_start_utc": self._stamp,
                          "run_start_ns": str(self._start_ns)}
        if stability_map is not None:
            self._attachments.append((MAP_ATTACHMENT, "application/json",
                                      json.dumps(stability_map.to_json_dict(), allow_nan=False).encode()))
            self._metadata["stability_map_config_hash"] = str(stability_map.config_hash)
            self._metadata["stability_map_solver_version"] = str(stability_map.solver_version)
            self._metadata["instability_threshold_rad_s"] = repr(stability_map.system_threshold)
        if config_text is not None:
            self._attachments.append((CONFIG_ATTACHMENT, "application/yaml", config_text.encode()))
        self._paths: list[Path] = []
        self._lock = threading.RLock()   # write() from callbacks, flush() from a timer
        self._file: _OpenFile | None = None
        self._healthy = True
        self._error: str | None = None
        self._closed = False
        self._last_chunk_time = time.monotonic()
        self.message_count = 0
        self.dropped_count = 0
        self.last_warning: str | None = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self._fail(f"cannot create MCAP directory {self.directory}: {_reason(exc)}")
            return
        self._open_next()

    # ---------------------------------------------------------------- status
    @property
    def healthy(self) -> bool:
        """False once recording is disabled by a file-system error."""
        return self._healthy

    @property
    def error(self) -> str | None:
        """Why recording is disabled (one line, naming the file), else None."""
        return self._error

    @property
    def paths(self) -> list[Path]:
        """Every file this recorder created, in order (including a failed last one)."""
        return list(self._paths)

    @property
    def current_path(self) -> Path | None:
        return self._file.path if self._file is not None else None

    # ---------------------------------------------------------------- writing
    def register_schema(self, type_name: str, definition: str) -> None:
        """Add a ros2msg definition for a type that is not in :data:`SCHEMAS`."""
        self._schemas[type_name] = definition

    def write(self, topic: str, type_name: str, message: Any, log_time_ns: int,
              publish_time_ns: int | None = None) -> bool:
        """Record one message; True if it was recorded.

        Never raises for file-system errors (recording is disabled instead, see
        ``healthy``/``error``) nor for a message that does not encode (it is
        dropped and ``last_warning`` says why).  An unknown ``type_name`` is a
        programming error and raises :class:`ConfigError`.
        """
        if type_name not in self._schemas and type_name not in SCHEMAS:
            raise ConfigError(f"mcap: no schema for message type {type_name!r} "
                              f"(not in rosbags' Jazzy type store; register_schema it)")
        if not self._healthy or self._closed or self._file is None:
            self.dropped_count += 1
            return False
        try:
            # bytes: already serialized (CDR with its encapsulation header, as published)
            data = message if type(message) is bytes else self._encoder(type_name)(message)
        except Exception as exc:  # a field of the wrong type or range: the message is dropped
            self.dropped_count += 1
            self.last_warning = f"mcap: {topic}: cannot encode {type_name}: {type(exc).__name__}: {exc}"
            return False
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            return self._write_locked(topic, type_name, data, log_time_ns, publish_time_ns)

    def _write_locked(self, topic: str, type_name: str, data: bytes, log_time_ns: int,
                      publish_time_ns: int) -> bool:
        f = self._file
        if f is None:
            self.dropped_count += 1
            return False
        try:
            channel_id = f.channel_ids.get(topic)
            if channel_id is None:
                channel_id = self._register_channel(f, topic, type_name)
            written_before = f.stream.tell()
            f.writer.add_message(channel_id=channel_id, log_time=log_time_ns,
                                 publish_time=publish_time_ns, data=data)
            f.message_count += 1
            self.message_count += 1
            f.pending_bytes += len(data) + 31 + 16  # message record + index entry
            if f.stream.tell() != written_before:   # the writer closed a full chunk
                f.chunk_written(f.stream.tell() - written_before)
                self._last_chunk_time = time.monotonic()
            elif self.chunk_interval_s is not None and \
                    time.monotonic() - self._last_chunk_time >= self.chunk_interval_s:
                self._flush_chunk(f)
            if (self.max_bytes is not None and f.message_count > 0
                    and f.stream.tell() + f.pending_bytes * f.ratio >= self.max_bytes):
                self._rotate()
        except OSError as exc:
            self._fail(f"MCAP recording disabled: cannot write {f.path}: {_reason(exc)}")
            return False
        return True

    def flush(self) -> None:
        """Close the open chunk now so that it survives a crash (cheap to call from a timer)."""
        with self._lock:
            f = self._file
            if self._healthy and f is not None and not self._closed:
                try:
                    self._flush_chunk(f)
                except OSError as exc:
                    self._fail(f"MCAP recording disabled: cannot write {f.path}: {_reason(exc)}")

    def close(self) -> None:
        """Finalise the file (summary, indexes, footer); idempotent, never raises OSError."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            f, self._file = self._file, None
            if f is not None:
                self._finish(f)

    def _finish(self, f: _OpenFile) -> None:
        try:
            f.writer.finish()
            f.stream.fsync()
        except OSError as exc:
            self._fail(f"MCAP recording: cannot finalise {f.path}: {_reason(exc)}")
        finally:
            try:
                f.stream.close()
            except OSError:
                pass

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- internals
    def _encoder(self, type_name: str) -> Callable[[Any], bytes]:
        enc = self._encoders.get(type_name)
        if enc is None:
            registered = self._schemas.get(type_name)
            generic = generic_encoder(type_name, registered or SCHEMAS[type_name])
            fast = FAST_ENCODERS.get(type_name) if registered is None else None
            enc = generic if fast is None else _with_fallback(fast, generic)
            self._encoders[type_name] = enc
        return enc

    def _register_channel(self, f: _OpenFile, topic: str, type_name: str) -> int:
        schema_id = f.schema_ids.get(type_name)
        if schema_id is None:
            schema_id = f.writer.register_schema(type_name, SchemaEncoding.ROS2,
                                                 (self._schemas.get(type_name)
                                                  or SCHEMAS[type_name]).encode())
            f.schema_ids[type_name] = schema_id
        metadata = {"offered_qos_profiles": self.qos_profiles.get(topic, DEFAULT_QOS)}
        if type_name in TYPE_HASHES:
            metadata["topic_type_hash"] = TYPE_HASHES[type_name]
        channel_id = f.writer.register_channel(topic=topic, message_encoding=MessageEncoding.CDR,
                                               schema_id=schema_id, metadata=metadata)
        f.channel_ids[topic] = channel_id
        return channel_id

    def _flush_chunk(self, f: _OpenFile) -> None:
        before = f.stream.tell()
        f.writer.flush()
        f.chunk_written(f.stream.tell() - before)
        self._last_chunk_time = time.monotonic()

    def _next_path(self) -> Path:
        index = len(self._paths)
        path = self.directory / f"{self.prefix}_{self._stamp}_{index}.mcap"
        extra = 1
        while path.exists():  # two runs within one second: never overwrite
            extra += 1
            path = self.directory / f"{self.prefix}_{self._stamp}-{extra}_{index}.mcap"
        return path

    def _open_next(self) -> None:
        path = self._next_path()
        try:
            f = _OpenFile(path, self.chunk_size, self.compression)
        except OSError as exc:
            self._fail(f"MCAP recording disabled: cannot create {path}: {_reason(exc)}")
            return
        self._paths.append(path)
        self._file = f
        try:
            now = self._clock_ns()
            for name, media_type, data in self._attachments:
                f.writer.add_attachment(create_time=self._start_ns, log_time=now, name=name,
                                        media_type=media_type, data=data)
            f.writer.add_metadata(ROSBAG2_METADATA_NAME, {"ROS_DISTRO": ros_distro()})
            f.writer.add_metadata(METADATA_NAME, {**self._metadata, "file_index": str(len(self._paths) - 1)})
        except OSError as exc:
            self._fail(f"MCAP recording disabled: cannot write {path}: {_reason(exc)}")
        self._last_chunk_time = time.monotonic()

    def _rotate(self) -> None:
        f, self._file = self._file, None
        try:
            f.writer.finish()
        finally:
            f.stream.close()
        self._open_next()

    def _fail(self, reason: str) -> None:
        if self._healthy:
            self._healthy = False
            self._error = reason
        f, self._file = self._file, None
        if f is not None:
            try:
                f.stream.close()
            except OSError:
                pass
