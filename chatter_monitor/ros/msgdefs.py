"""ros2msg schema texts and type hashes of installed message types, for the MCAP recorder.

The recorder knows a few definitions by heart (:mod:`chatter_monitor.recording.schemas`);
the node's other inputs (``std_msgs/Float32``, ``Int32``, ``sensor_msgs/JointState``,
``geometry_msgs/Vector3Stamped``) are recorded with the definition of the
installed package: the ``.msg`` text from ``share/<pkg>/msg/`` followed by
every dependency (depth first, once each) in rosbag2's concatenated format,
and the RIHS01 hash from the ``.json`` type description next to it.
"""

from __future__ import annotations

import json
import re
import sys
from functools import lru_cache
from pathlib import Path

from chatter_monitor.recording.schemas import SEPARATOR

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _share(package: str) -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except Exception:
        return Path(sys.prefix) / "share" / package


def _msg_file(type_name: str, suffix: str) -> Path:
    pkg, _, name = type_name.split("/")
    return _share(pkg) / "msg" / f"{name}{suffix}"


def _dependencies(text: str, package: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = line.split(None, 1)
        field_type = tokens[0]
        if len(tokens) > 1 and "=" in tokens[1].replace("<=", ""):   # a constant: NAME=value
            continue
        base = re.sub(r"\[[^\]]*\]$", "", field_type)
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES or base.startswith(("string<", "wstring<")):
            continue
        if base == "Header":
            deps.append("std_msgs/msg/Header")
        elif "/" in base:
            pkg, name = base.split("/")[0], base.split("/")[-1]
            deps.append(f"{pkg}/msg/{name}")
        else:
            deps.append(f"{package}/msg/{base}")
    return deps


@lru_cache(maxsize=None)
def definition(type_name: str) -> str:
    """The ros2msg definition of ``pkg/msg/Name`` with its dependencies, as rosbag2 stores it."""
    own = _msg_file(type_name, ".msg").read_text()
    parts = [own.rstrip("\n")]
    seen = {type_name}

    def visit(tn: str, text: str) -> None:
        for dep in _dependencies(text, tn.split("/")[0]):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = _msg_file(dep, ".msg").read_text()
            pkg, _, name = dep.split("/")
            parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{dep_text.rstrip(chr(10))}")
            visit(dep, dep_text)

    visit(type_name, own)
    return "\n".join(parts) + "\n"


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` ('' if the package ships no type description)."""
    try:
        data = json.loads(_msg_file(type_name, ".json").read_text())
        return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == type_name)
    except (OSError, KeyError, StopIteration, ValueError):
        return ""


def register(recorder, type_name: str) -> None:
    """Make ``recorder`` (a McapRecorder, or None) able to record ``type_name``."""
    from chatter_monitor.recording.schemas import SCHEMAS, TYPE_HASHES
    if recorder is None or type_name in SCHEMAS:
        return
    recorder.register_schema(type_name, definition(type_name))
    digest = type_hash(type_name)
    if digest:
        TYPE_HASHES.setdefault(type_name, digest)


__all__ = ["definition", "type_hash", "register"]
