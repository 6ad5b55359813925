"""Keep a recording directory a rosbag2 bag: its ``metadata.yaml`` describes the latest run.

The node writes one run (``<prefix>_<UTC>_<n>.mcap``, n = 0, 1, ... on rotation)
per start into ``mcap_dir``.  rosbag2 (``ros2 bag play``, ``replay``,
``rosbags``) opens a directory through ``metadata.yaml``, so:

* on a clean stop the node writes ``metadata.yaml`` for the run it recorded
  (:func:`index_run`);
* after a crash (SIGKILL, power loss) there is none, or an older one: the next
  start notices (:func:`needs_index`) and writes it for the crashed run before
  it records its own, and ``chatter-monitor reindex DIR`` does the same by hand.
  A file the crash left without footer is first finalised (:func:`repair`:
  its readable records copied into a complete file; the original kept as
  ``<name>.mcap.truncated``), because rosbag2 readers such as ``rosbags``
  refuse a file without footer.

``metadata.yaml`` lists the files of ONE run -- the latest, by modification
time -- so replaying the directory replays that run, not hours of gaps
between runs; ``--all`` (:func:`reindex` with ``all_runs=True``) lists every
file.  Older runs stay valid stand-alone MCAP files (Foxglove, ``mcap``).

Pure Python (no rclpy).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from chatter_monitor.core.errors import BagError
from chatter_monitor.recording.mcap_read import write_rosbag2_metadata

METADATA = "metadata.yaml"
_RUN = re.compile(r"^(?P<run>.+)_(?P<index>\d+)\.mcap$")


def run_key(path: Path) -> str:
    """The run a file belongs to: its name without the ``_<n>.mcap`` file index."""
    m = _RUN.match(path.name)
    return m.group("run") if m else path.stem


def _file_index(path: Path) -> int:
    m = _RUN.match(path.name)
    return int(m.group("index")) if m else 0


def latest_run(directory: str | os.PathLike) -> list[Path]:
    """The files of the most recently written run in ``directory`` (in file-index order)."""
    files = [p for p in Path(directory).glob("*.mcap") if p.is_file()]
    if not files:
        return []
    newest = max(files, key=lambda p: p.stat().st_mtime_ns)
    key = run_key(newest)
    return sorted((p for p in files if run_key(p) == key), key=_file_index)


def indexed_files(directory: str | os.PathLike) -> list[str] | None:
    """The file names ``metadata.yaml`` lists (None when there is none or it is unreadable)."""
    from chatter_monitor.core import yamlio
    from chatter_monitor.core.errors import ChatterMonitorError
    path = Path(directory) / METADATA
    try:       # bounded reading: an alias bomb or a FIFO is "unreadable", not a hang
        info = yamlio.load_file(path)["rosbag2_bagfile_information"]
        return [str(p) for p in info.get("relative_file_paths", [])]
    except (ChatterMonitorError, KeyError, TypeError, AttributeError):
        return None


def needs_index(directory: str | os.PathLike) -> bool:
    """True when the latest run is not what ``metadata.yaml`` describes, or changed after it."""
    run = latest_run(directory)
    if not run:
        return False
    listed = indexed_files(directory)
    if listed is None or listed != [p.name for p in run]:
        return True
    written = (Path(directory) / METADATA).stat().st_mtime_ns
    return any(p.stat().st_mtime_ns > written for p in run)


def repair(path: Path) -> bool:
    """Finalise a file a crash left without footer: its readable records (schemas, channels
    with their QoS metadata, messages, attachments, metadata records) are copied, in order,
    into a complete MCAP that replaces it; the original is kept as ``<name>.truncated``.
    False when the file was complete already."""
    from chatter_monitor.recording.mcap_read import read_summary
    if read_summary(path) is not None:
        return False
    tmp = path.with_name(path.name + ".repair")
    try:
        _copy_readable(path, tmp)
    except OSError as exc:            # (a full disk: no half-written copy left behind)
        tmp.unlink(missing_ok=True)
        raise BagError(f"{path}: cannot write its repaired copy {tmp.name}: "
                       f"{exc.strerror or type(exc).__name__}; the file is unchanged") from None
    os.replace(path, path.with_name(path.name + ".truncated"))
    os.replace(tmp, path)
    return True


def _copy_readable(path: Path, tmp: Path) -> None:
    """The readable records of ``path``, in order, into a complete MCAP ``tmp``."""
    from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    from chatter_monitor.recording.mcap_read import record_batches
    with open(path, "rb") as src, open(tmp, "wb") as dst:
        writer = Writer(dst, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="chatter_monitor reindex")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for inner in record_batches(src):   # up to the torn end: keep what came before
            for rec in inner:
                if isinstance(rec, Schema):
                    schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    channel_ids[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schema_ids.get(rec.schema_id, 0),
                        dict(rec.metadata))
                elif isinstance(rec, Message) and rec.channel_id in channel_ids:
                    writer.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data,
                                       rec.publish_time, rec.sequence)
                elif isinstance(rec, Attachment):
                    writer.add_attachment(rec.create_time, rec.log_time, rec.name,
                                          rec.media_type, rec.data)
                elif isinstance(rec, Metadata):
                    writer.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Footer):
                    break
        writer.finish()


def index_run(directory: str | os.PathLike, paths: list[Path], *, repair_files: bool = False) -> Path:
    """Write ``metadata.yaml`` for these files of ``directory`` (counts read from the files);
    with ``repair_files``, first finalise files a crash left without footer (:func:`repair`)."""
    from chatter_monitor.recording.mcap_log import ros_distro
    if repair_files:
        for path in paths:
            repair(Path(path))
    return write_rosbag2_metadata(directory, paths, ros_distro=ros_distro())


def reindex(directory: str | os.PathLike, *, all_runs: bool = False) -> Path:
    """Write ``metadata.yaml`` for the latest run (or every file); BagError if there is none."""
    directory = Path(directory)
    if not directory.is_dir():
        raise BagError(f"{directory}: no such directory")
    files = sorted(directory.glob("*.mcap")) if all_runs else latest_run(directory)
    if not files:
        raise BagError(f"{directory}: no .mcap files to index")
    for path in files:          # before anything is renamed or written
        try:
            with open(path, "rb") as fh:
                head = fh.read(8)
        except OSError as exc:
            raise BagError(f"{path}: cannot read: {exc.strerror}") from None
        if head != b"\x89MCAP0\r\n":
            raise BagError(f"{path}: not an MCAP file ({'empty' if not head else 'bad magic'}); "
                           f"nothing was changed")
    return index_run(directory, files, repair_files=True)


__all__ = ["METADATA", "run_key", "latest_run", "indexed_files", "needs_index", "index_run",
           "reindex"]
