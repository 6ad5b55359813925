<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>chatter_monitor</name>
  <version>0.1.0</version>
  <description>Real-time chatter and internal-damping-instability monitor for rotating, tapered, internally damped composite cutter bars (Altintas-Budak zero-order stability extended to a speed-dependent rotor), with MCAP and Rerun logging.</description>
  <maintainer email="dev@chatter-monitor.invalid">chatter_monitor developers</maintainer>
  <license file="LICENSE">Apache-2.0</license>

  <!-- Placeholder (reserved .invalid domain, like the maintainer address): replace with the
       project's public repository when it has one. -->
  <url type="website">https://chatter-monitor.invalid/</url>
  <url type="repository">https://chatter-monitor.invalid/chatter_monitor.git</url>

  <!-- ROS packages (names in rosdistro's jazzy/distribution.yaml) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- system Python packages: keys that exist in rosdistro's rosdep/python.yaml -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- chatter-monitor plot (pictures); python3-matplotlib is a rosdep key of python.yaml -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- mcap, mcap-ros2-support, rosbags, rerun-sdk, zstandard and lz4 have no rosdep key in rosdistro
       (looked up in rosdep/python.yaml: no python3-mcap*, python3-rerun*, python3-zstandard):
       they are installed from PyPI with requirements.txt, see README "Installing in a ROS
       workspace".  Declaring invented keys would make `rosdep install` fail. -->
  <!-- only for launch/monitor.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
