"""``chatter-monitor reindex DIR``: write the rosbag2 ``metadata.yaml`` of a recording directory.

For a node's ``mcap_dir`` after a crash (the node writes it itself on a clean
stop and on its next start): afterwards ``replay DIR``, ``ros2 bag play DIR``
and ``rosbags`` open the directory.  See :mod:`chatter_monitor.recording.bag_index`.
"""

from __future__ import annotations

import argparse

from chatter_monitor.recording import bag_index


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", metavar="DIR", help="directory holding the node's .mcap files")
    parser.add_argument("--all", action="store_true",
                        help="list every .mcap file (default: the latest run only)")


def run(args: argparse.Namespace) -> int:
    path = bag_index.reindex(args.directory, all_runs=args.all)
    listed = bag_index.indexed_files(args.directory) or []
    print(f"{path}: {len(listed)} file(s): {', '.join(listed)}")
    return 0
