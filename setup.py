"""ament_python package; also installs with plain pip (pip install -e .)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "chatter_monitor"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "LICENSE"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
        ("share/" + package_name + "/bags", glob("bags/*.md") + glob("bags/*.json.gz")),
    ] + [
        ("share/" + package_name + "/" + d.rstrip("/"), glob(d.rstrip("/") + "/*"))
        for d in sorted(glob("bags/*/"))
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "PyYAML>=6.0",
        "mcap>=1.2",
        "mcap-ros2-support>=0.5",
        "rosbags>=0.10",            # bags/rosbag2.py writes bags with rosbags.rosbag2.Writer
        "rerun-sdk>=0.20",
        "matplotlib>=3.7",
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels; on a full ROS install these come from rosdep.
        "ros": ["ros-jazzy-rclpy[fastrtps]>=7.1", "ros-jazzy-common-interfaces>=5.3"],
        "test": ["pytest>=8", "hypothesis>=6.100", "colcon-core>=0.17", "colcon-ros>=0.5",
                 "colcon-python-setup-py>=0.2"],
    },
    zip_safe=True,
    maintainer="chatter_monitor developers",
    maintainer_email="dev@chatter-monitor.invalid",
    description="Chatter and internal-damping instability monitor for composite cutter bars",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "chatter-monitor = chatter_monitor.cli.main:main",
            "monitor = chatter_monitor.ros.node:main",
            "monitor_managed = chatter_monitor.ros.node:main_managed",
        ],
    },
)
