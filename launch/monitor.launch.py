"""Start the chatter monitor in a ROS 2 workspace.

    ros2 launch chatter_monitor monitor.launch.py namespace:=/cell_a/spindle_1 \\
        spindle_speed_topic:=/cell_a/spindle_1/speed depth_of_cut_topic:=/cell_a/cam/depth \\
        params_file:=/path/to/monitor.yaml use_sim_time:=false managed:=false

Arguments:

- ``namespace``: the monitor's namespace (one per spindle); its statuses are then
  ``<namespace>/chatter_monitor: cutting stability`` and its relative topics live there.
- ``node_name``: the node's name (default ``chatter_monitor``).
- ``params_file``: node parameters; default the installed ``config/monitor.yaml``,
  keyed ``/**`` so it applies whatever the namespace and name; its relative paths
  resolve against ``base_dir`` (default: the package share directory).
- ``use_sim_time``: follow ``/clock`` (``replay --clock``, a simulator).
- ``spindle_speed_topic``, ``depth_of_cut_topic``, ``tool_number_topic``: remaps
  of the inputs (relative names resolve in the namespace).
- ``managed``: ``true`` starts the lifecycle variant (``monitor_managed``), to be
  configured and activated by a lifecycle manager.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    share = FindPackageShare("chatter_monitor")
    args = [
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the monitor (e.g. /cell_a/spindle_1)"),
        DeclareLaunchArgument("node_name", default_value="chatter_monitor",
                              description="node name"),
        DeclareLaunchArgument("params_file",
                              default_value=PathJoinSubstitution([share, "config", "monitor.yaml"]),
                              description="node parameters (YAML keyed /**)"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="use /clock (simulation or replay --clock)"),
        DeclareLaunchArgument("managed", default_value="false",
                              description="start the lifecycle (managed) variant"),
        DeclareLaunchArgument("spindle_speed_topic", default_value="spindle_speed",
                              description="spindle speed (type: speed_message_type)"),
        DeclareLaunchArgument("depth_of_cut_topic", default_value="depth_of_cut",
                              description="std_msgs/Float64 depth of cut (unit: depth_unit)"),
        DeclareLaunchArgument("tool_number_topic", default_value="tool_number",
                              description="std_msgs/Int32 active tool (with tools_file)"),
    ]
    common = dict(
        package="chatter_monitor", name=LaunchConfiguration("node_name"),
        namespace=LaunchConfiguration("namespace"), output="screen",
        parameters=[LaunchConfiguration("params_file"),
                    {"use_sim_time": LaunchConfiguration("use_sim_time")}],
        remappings=[("spindle_speed", LaunchConfiguration("spindle_speed_topic")),
                    ("depth_of_cut", LaunchConfiguration("depth_of_cut_topic")),
                    ("tool_number", LaunchConfiguration("tool_number_topic"))],
    )
    plain = Node(executable="monitor", condition=UnlessCondition(LaunchConfiguration("managed")),
                 **common)
    managed = LifecycleNode(executable="monitor_managed",
                            condition=IfCondition(LaunchConfiguration("managed")), **common)
    return LaunchDescription([*args, plain, managed])
