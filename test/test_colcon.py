"""The package builds in a real colcon workspace and its ``monitor`` entry point runs.

colcon comes from the venv (PyPI: colcon-core, colcon-ros,
colcon-python-setup-py).  The package is copied to ``<tmp>/src/chatter_monitor``
and built with ``colcon build``; the installed ``lib/chatter_monitor/monitor``
script (where ``ros2 run chatter_monitor monitor`` looks) is started with a
tiny stability map, must publish its stability status on ``/diagnostics`` and
must exit 0 on SIGINT.  The rosdep keys of ``package.xml`` are checked against
what the code imports.
"""

from __future__ import annotations

import ast
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import isolated_domain_id

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FILES = ("setup.py", "setup.cfg", "package.xml", "LICENSE", "resource", "chatter_monitor",
                 "config", "launch", "bags")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "chatter_monitor"
    src.mkdir(parents=True)
    for name in PACKAGE_FILES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        elif p.exists():
            shutil.copy2(p, src / name)
    env = dict(os.environ, COLCON_HOME=str(ws / ".colcon"))   # no user colcon defaults
    proc = subprocess.run([sys.executable, "-m", "colcon", "build"], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws


def _install_env(ws: Path, domain: int) -> dict:
    """What ``source install/setup.bash`` sets, for this one package (no ROS underlay)."""
    prefix = ws / "install" / "chatter_monitor"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
               AMENT_PREFIX_PATH=os.pathsep.join([str(prefix), os.environ.get("AMENT_PREFIX_PATH", "")])
               .rstrip(os.pathsep), PYTHONUNBUFFERED="1")
    return env


@pytest.mark.slow
def test_colcon_install_layout(workspace):
    prefix = workspace / "install" / "chatter_monitor"
    for rel in ("lib/chatter_monitor/monitor", "lib/chatter_monitor/chatter-monitor",
                "lib/chatter_monitor/monitor_managed", "share/chatter_monitor/LICENSE",
                "share/chatter_monitor/config/tools.yaml",
                "share/chatter_monitor/config/diagnostic_aggregator_cell.yaml",
                "share/chatter_monitor/bags/stability_map.json.gz",
                "share/chatter_monitor/package.xml",
                "share/ament_index/resource_index/packages/chatter_monitor",
                "share/chatter_monitor/config/monitor.yaml",
                "share/chatter_monitor/config/example2_sigma05.yaml",
                "share/chatter_monitor/launch/monitor.launch.py"):
        assert (prefix / rel).exists(), rel
    assert os.access(prefix / "lib/chatter_monitor/monitor", os.X_OK)
    env = _install_env(workspace, isolated_domain_id(70))
    where = subprocess.run([sys.executable, "-c", "import chatter_monitor; print(chatter_monitor.__file__)"],
                           cwd=workspace, env=env, capture_output=True, text=True, check=True)
    assert str(prefix) in where.stdout, where.stdout   # the installed copy, not the checkout


@pytest.mark.slow
@pytest.mark.ros
def test_installed_monitor_entry_point_runs(workspace, tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    domain = isolated_domain_id(71)
    env = _install_env(workspace, domain)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    share = workspace / "install" / "chatter_monitor" / "share" / "chatter_monitor"
    monitor = workspace / "install" / "chatter_monitor" / "lib" / "chatter_monitor" / "monitor"

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("colcon_smoke", context=context)
    statuses = []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: statuses.extend(m.status), 50)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    running = True

    def spin():
        while running:
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    # ros2 run chatter_monitor monitor --ros-args --params-file <share>/config/monitor.yaml,
    # from a directory that is not the source tree: the bundled cutter configuration and map
    # are found in the share directory (and the map is current for the configuration)
    proc = subprocess.Popen([str(monitor), "--ros-args", "--params-file",
                             str(share / "config" / "monitor.yaml"),
                             "-p", "hardware_id:=colcon_smoke"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            if any(s.name == "chatter_monitor: cutting stability" and s.hardware_id == "colcon_smoke"
                   for s in statuses):
                break
            time.sleep(0.1)
        alive = proc.poll() is None
        proc.send_signal(signal.SIGINT)
        log, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        running = False
        thread.join(2)
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert alive, log
    assert str(share / "bags" / "stability_map.json.gz") in log, log
    assert str(share / "config" / "example2_sigma05.yaml") in log, log
    assert "stability map is current" in log, log     # bundled map belongs to bundled config
    stability = [s for s in statuses if s.name == "chatter_monitor: cutting stability"]
    assert stability, f"no stability status on /diagnostics\n{log}"
    assert {kv.key for kv in stability[0].values} >= {"verdict", "limit_depth_m"}
    assert stability[0].level == b"\x03"          # stale: no input yet
    assert proc.returncode == 0, log


# --------------------------------------------------------------------------- package.xml
#: import name -> rosdep key that provides it (None: PyPI only, no key in rosdistro)
ROSDEP_KEYS = {
    "rclpy": "rclpy", "std_msgs": "std_msgs", "std_srvs": "std_srvs", "sensor_msgs": "sensor_msgs",
    "geometry_msgs": "geometry_msgs", "diagnostic_msgs": "diagnostic_msgs",
    "lifecycle_msgs": "lifecycle_msgs", "rosgraph_msgs": "rosgraph_msgs",
    "rcl_interfaces": "rcl_interfaces", "builtin_interfaces": "builtin_interfaces",
    "ament_index_python": "ament_index_python",
    "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mcap": None, "mcap_ros2": None, "rosbags": None, "rerun": None, "zstandard": None,
    "lz4": None,
}
#: the PyPI distribution of every PyPI-only import (must be pinned in requirements.txt)
PYPI_ONLY = {"mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "rosbags": "rosbags",
             "rerun": "rerun-sdk",
             "zstandard": "zstandard", "lz4": "lz4"}
#: rosdep keys looked up in ros/rosdistro rosdep/python.yaml (system Python packages); the
#: ROS package keys are package names of the Jazzy distribution.  Anything else in
#: package.xml would make `rosdep install` fail.
ROSDISTRO_PYTHON_KEYS = {"python3-numpy", "python3-scipy", "python3-yaml", "python3-pytest",
                         "python3-matplotlib"}
ROS_PACKAGE_KEYS = {"rclpy", "std_msgs", "std_srvs", "sensor_msgs", "geometry_msgs",
                    "diagnostic_msgs", "lifecycle_msgs", "rosgraph_msgs", "rcl_interfaces",
                    "builtin_interfaces", "ament_index_python", "launch", "launch_ros"}
#: imported only inside try/except fallbacks, or provided by another dependency
OPTIONAL = {"builtin_interfaces", "zstandard", "lz4"}


def _third_party_imports() -> set[str]:
    names = set()
    for path in (ROOT / "chatter_monitor").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n in ROSDEP_KEYS}


def test_launch_file_is_valid_python():
    """launch / launch_ros are not on PyPI here: check that the file parses, defines the entry,
    declares the namespace / use_sim_time / params_file arguments and starts only
    executables that setup.py installs."""
    text = (ROOT / "launch" / "monitor.launch.py").read_text()
    tree = ast.parse(text)
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
               for n in tree.body)
    declared = {n.args[0].value for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "DeclareLaunchArgument"}
    assert {"namespace", "use_sim_time", "params_file", "node_name", "managed"} <= declared
    executables = {kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                   for kw in n.keywords if kw.arg == "executable"}
    setup_py = (ROOT / "setup.py").read_text()
    assert executables == {"monitor", "monitor_managed"}
    assert all(f'"{e} = chatter_monitor.ros.node:' in setup_py for e in executables)
    used = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "LaunchConfiguration":
            used.add(n.args[0].value)
    assert used <= declared, used - declared


def test_package_xml_declares_runtime_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    declared = {e.text.strip() for e in root if e.tag in ("depend", "exec_depend")}
    imports = _third_party_imports()
    needed = {ROSDEP_KEYS[n] for n in imports if n not in OPTIONAL and ROSDEP_KEYS[n]}
    missing = sorted(needed - declared)
    assert not missing, "package.xml lacks exec_depend for " + ", ".join(missing)
    assert root.find("export/build_type").text == "ament_python"
    every_key = {e.text.strip() for e in root if e.tag.endswith("depend")}
    unknown = sorted(every_key - ROSDISTRO_PYTHON_KEYS - ROS_PACKAGE_KEYS)
    assert not unknown, f"package.xml declares rosdep keys not in rosdistro: {unknown}"


def test_pypi_only_dependencies_are_pinned_and_documented():
    requirements = (ROOT / "requirements.txt").read_text()
    readme = (ROOT / "README.md").read_text()
    for module in _third_party_imports() | {"zstandard", "lz4"}:
        dist = PYPI_ONLY.get(module)
        if dist is None:
            continue
        assert f"\n{dist}==" in "\n" + requirements, f"{dist} not pinned in requirements.txt"
        assert dist in readme, f"README does not say how {dist} is installed"


def test_license_file_matches_declared_licence():
    root = ET.parse(ROOT / "package.xml").getroot()
    lic = root.find("license")
    assert lic.text.strip() == "Apache-2.0"
    text = (ROOT / lic.get("file", "LICENSE")).read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION" in text
    assert root.find("url") is not None and root.find("url").text.startswith("https://")
    setup_py = (ROOT / "setup.py").read_text()
    assert 'license="Apache-2.0"' in setup_py
