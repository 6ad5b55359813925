"""The layout's rule, checked by reading every module's imports (AST, function-level too).

Layers, lowest first: core < model < stability < detection < monitor < recording < bags
< ros < cli.  A module may import its own layer and the
layers below; only ros/ and cli/ may import rclpy (and the ROS message
packages); the physics (core, model, stability) imports none of monitor,
recording, bags, ros, cli.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "chatter_monitor"
ORDER = ["core", "model", "stability", "detection", "monitor", "recording", "bags", "ros", "cli"]
RANK = {name: i for i, name in enumerate(ORDER)}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "std_msgs", "diagnostic_msgs", "sensor_msgs",
                "builtin_interfaces", "lifecycle_msgs", "std_srvs", "launch", "launch_ros",
                "ament_index_python", "rosidl_runtime_py", "rpyutils"}
PHYSICS = {"core", "model", "stability"}


def _imports(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text() if source is None else source, str(path))
    found = []
    for node in ast.walk(tree):                        # every level: module, function, class
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:                             # relative: resolve against the package
                base = path.relative_to(PKG.parent).with_suffix("").parts[:-node.level]
                name = ".".join(base + ((node.module,) if node.module else ()))
                found.append((node.lineno, name))
                if not node.module:
                    found += [(node.lineno, f"{name}.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, node.module))
                if node.module == "chatter_monitor":
                    found += [(node.lineno, f"chatter_monitor.{a.name}") for a in node.names]
    return found


def _layer(path: Path) -> str | None:
    parts = path.relative_to(PKG).parts
    return parts[0] if len(parts) > 1 else None


MODULES = sorted(p for p in PKG.rglob("*.py"))


def _rank(layer: str) -> float:
    # a package the table does not name (a colleague's new one) sits with monitor
    return RANK.get(layer, RANK["monitor"])


def _problems(path: Path, source: str | None = None) -> list[str]:
    layer = _layer(path)
    problems = []
    for line, name in _imports(path, source):
        top = name.split(".")[0]
        if layer not in ("ros", "cli", None) and top in ROS_PACKAGES:
            problems.append(f"line {line}: {name} (only ros/ and cli/ import ROS)")
        if top != "chatter_monitor" or layer is None:
            continue
        parts = name.split(".")
        if len(parts) < 2:
            continue
        target = parts[1]
        if target not in RANK and not (PKG / target).is_dir():
            continue                                    # chatter_monitor.__version__ etc.
        if layer in PHYSICS and target not in PHYSICS:
            problems.append(f"line {line}: {name} (physics imports no runtime module)")
        elif _rank(target) > _rank(layer):
            problems.append(f"line {line}: {name} ({layer}/ is below {target}/)")
    return problems


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_point_down(path):
    problems = _problems(path)
    assert not problems, f"{path.relative_to(PKG)}: " + "; ".join(problems)


def test_the_check_sees_function_level_and_relative_imports():
    """The checker itself: imports inside functions and relative imports are found."""
    src = "def f():\n    import rclpy\n    from ..ros import node\n    from . import errors\n"
    names = [n for _, n in _imports(PKG / "core" / "probe.py", src)]
    assert names == ["rclpy", "chatter_monitor.ros", "chatter_monitor.core",
                     "chatter_monitor.core.errors"]


@pytest.mark.parametrize("where,source", [
    ("stability/x.py", "def f():\n    from chatter_monitor.recording import mcap_log\n"),
    ("model/x.py", "from chatter_monitor.monitor.evaluator import Evaluator\n"),
    ("monitor/x.py", "def f():\n    import rclpy.node\n"),
    ("recording/x.py", "from std_msgs.msg import Float64\n"),
    ("bags/x.py", "from chatter_monitor.ros.params import BY_NAME\n"),
    ("core/x.py", "from .. import cli\n"),
])
def test_the_check_fails_on_a_violation(where, source):
    assert _problems(PKG / where, source)
