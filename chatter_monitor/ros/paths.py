"""Where the node finds its files: the package share directory and the base of relative paths.

``ros2 run chatter_monitor monitor --ros-args --params-file <share>/config/monitor.yaml``
must work from any working directory, so relative ``stability_map``,
``cutter_config`` and ``tools_file`` values are resolved against one
documented base (:func:`base_directory`):

1. the ``base_dir`` parameter, when set (itself absolute, or relative to the
   working directory);
2. else the package share directory, found through ament_index
   (``share/chatter_monitor`` of a colcon or ROS install);
3. else the source checkout (the directory holding ``package.xml`` next to the
   ``chatter_monitor`` package), which is where ``pip install -e .`` leaves it.

Output locations (``mcap_dir``, ``rerun_path``) stay relative to the working
directory, like every other ROS tool's output.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "chatter_monitor"


def package_share_directory() -> Path:
    """The installed share directory of the package, else the source checkout."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE))
        if share.is_dir():
            return share
    except Exception:          # not installed through ament (pip -e, plain venv)
        pass
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "package.xml").is_file():
        return checkout
    return Path(os.sys.prefix) / "share" / PACKAGE


def base_directory(base_dir: str = "") -> Path:
    """The directory relative input paths are resolved against (see the module docstring)."""
    if base_dir:
        return Path(os.path.expanduser(base_dir)).resolve()
    return package_share_directory()


def resolve(path: str, base: Path) -> str:
    """``path`` made absolute against ``base`` ('' stays '', ``~`` is expanded)."""
    if not path:
        return ""
    p = Path(os.path.expanduser(path))
    return str(p if p.is_absolute() else base / p)


__all__ = ["PACKAGE", "package_share_directory", "base_directory", "resolve"]
