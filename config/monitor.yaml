# Parameters of the chatter_monitor node (comments generated from
# chatter_monitor/monitor/settings.py; test/test_settings.py checks them):
#   chatter-monitor node --ros-args --params-file config/monitor.yaml
#   ros2 run chatter_monitor monitor --ros-args --params-file config/monitor.yaml
# "Start-up only" parameters need a restart; the others can be changed while
# running (ros2 param set /chatter_monitor warn_margin 0.25).
# Keyed "/**" (every node), so the file works for a renamed or namespaced
# monitor (-r __ns:=/cell_a/spindle_1, -r __node:=monitor_1) -- a file keyed
# by the node name is silently ignored by a node of another name.  To give two
# monitors in one process tree different values, key them by their full
# names instead ("/cell_a/spindle_1/chatter_monitor:").  Relative
# stability_map, cutter_config and tools_file paths resolve against base_dir
# (default: the package share directory), so this file works as installed.
"/**":
  ros__parameters:
    # Directory that relative stability_map, cutter_config and tools_file
    # paths are resolved against; empty: the package share directory
    # (ament_index; the source checkout when the package is not installed).
    # mcap_dir and rerun_path are relative to the working directory. Default:
    # "". Start-up only.
    base_dir: ""
    # Stability map file (JSON, .json.gz); computed from cutter_config and
    # cached here when missing or stale. Relative to base_dir. A change takes
    # effect at the ~/reload_map service (which only loads: a map that needs
    # computing is refused). Default: "".
    stability_map: bags/stability_map.json.gz
    # Cutter configuration (YAML) the map must belong to; empty: use the map
    # file as it is. Relative to base_dir. A change takes effect at
    # ~/reload_map. Default: "".
    cutter_config: config/example2_sigma05.yaml
    # Tool library (YAML: tool number -> cutter_config and stability_map, see
    # config/tools.yaml); empty: one map, no tool changes. Every map is loaded
    # or computed at start-up (configure); the tool_number topic switches
    # between them. Relative to base_dir. A change takes effect at
    # ~/reload_map. Default: "".
    tools_file: ""
    # Message type of the spindle_speed topic: float64, float32, int32
    # (std_msgs) or joint_state (sensor_msgs/JointState: velocity of
    # speed_joint_name, rad/s). One of: float64, float32, int32, joint_state.
    # Default: float64. Start-up only.
    speed_message_type: float64
    # Joint whose velocity is the spindle speed when speed_message_type is
    # joint_state. Default: spindle. Start-up only.
    speed_joint_name: spindle
    # For the two plain topics: an evaluation is 'paired' when the other input
    # was received at most this long before (s); the age is reported with
    # every evaluation either way. Range: [0, 60]. Default: 0.05.
    pairing_window_s: 0.05
    # Period of /diagnostics (s; diagnostic_updater's 1 Hz by default); a
    # change of level or verdict is published at once. Range: [0.05, 60].
    # Default: 1.0.
    diagnostics_period_s: 1.0
    # Unit of the spindle_speed topic (converted to rad/s on receipt). One of:
    # rad_s, rpm. Default: rad_s. Start-up only.
    speed_unit: rad_s
    # Unit of the depth_of_cut topic (converted to m on receipt). One of: m,
    # mm. Default: m. Start-up only.
    depth_unit: m
    # QoS reliability of the spindle_speed and depth_of_cut subscriptions:
    # reliable (matches default-QoS publishers, ros2 bag play and replay;
    # nothing lost) or best_effort (also matches SensorDataQoS publishers).
    # One of: reliable, best_effort. Default: reliable. Start-up only.
    input_reliability: reliable
    # WARN (near_limit) when the depth margin (limit - depth) / limit falls
    # below this fraction. Range: [0, 0.9]. Default: 0.2.
    warn_margin: 0.2
    # WARN (near_threshold) when the spindle speed exceeds this fraction of
    # the system instability threshold. Range: [0.1, 1]. Default: 0.9.
    threshold_warn_fraction: 0.9
    # Band (fraction) a margin must clear before a WARN returns to OK; never
    # delays an ERROR. Range: [0, 0.09]. Default: 0.02.
    hysteresis: 0.02
    # STALE when spindle_speed or depth_of_cut has not been received for this
    # long, s. Range: [0.01, 3600]. Default: 1.0.
    stale_timeout_s: 1.0
    # hardware_id of the published diagnostic statuses; empty: the node's
    # namespace and name (e.g. cell_a/spindle_1/chatter_monitor), which
    # identify the spindle in a cell. Default: "".
    hardware_id: ""
    # Directory for the MCAP recording of inputs and outputs (one
    # rosbag2-compatible file per run); empty: no MCAP recording. Default: "".
    # Start-up only.
    mcap_dir: ""
    # Rerun logging: off, spawn (start a viewer), connect (stream to
    # rerun_url) or save (write rerun_path). The YAML boolean false (unquoted
    # off) also means off. One of: off, spawn, connect, save. Default: "off".
    # Start-up only.
    rerun_mode: "off"
    # Viewer URL for rerun_mode connect (empty: the Rerun default,
    # rerun+http://127.0.0.1:9876/proxy). Default: "". Start-up only.
    rerun_url: ""
    # Output .rrd file for rerun_mode save. Default: "". Start-up only.
    rerun_path: ""
    # Unit of the spindle speeds a person reads: warnings, /diagnostics
    # messages and the extra keys named with it (spindle_speed_rpm, ...), the
    # Rerun view. Inputs, ~/recommended_spindle_speed and the SI keys stay as
    # documented. One of: rpm, rad_s. Default: rpm. Start-up only.
    display_speed_unit: rpm
    # Unit of the depths of cut a person reads (see display_speed_unit). One
    # of: mm, m. Default: mm. Start-up only.
    display_depth_unit: mm
    # Lowest spindle speed a recommendation may use, rpm; -1: the spindle
    # range the map records (spindle: {min_rpm, max_rpm} of its
    # configuration), or none. Range: [-1, 1e+06]. Default: -1.0. Start-up
    # only.
    spindle_min_rpm: -1.0
    # Highest spindle speed a recommendation may use, rpm; -1: the map's (see
    # spindle_min_rpm). Range: [-1, 1e+06]. Default: -1.0. Start-up only.
    spindle_max_rpm: -1.0
    # Sample rate of the vibration topic (accelerometer or microphone chunks,
    # std_msgs/Float32MultiArray), Hz, typically 5000-50000 (100 to 1e6); 0:
    # no vibration input (the model alone). Range: [0, 1e+06]. Default: 0.0.
    # Start-up only.
    vibration_sample_rate_hz: 0.0
    # Message type of the vibration topic: float32
    # (std_msgs/Float32MultiArray) or float64 (Float64MultiArray). One of:
    # float32, float64. Default: float32. Start-up only.
    vibration_message_type: float32
    # Chatter when the strongest non-synchronous line in the listening bands
    # stands this far over the noise in 25 Hz (dB) for the minimum duration.
    # Range: [3, 60]. Default: 15.0. Start-up only.
    vibration_threshold_db: 15.0
    # Chatter clears when the indicator stays below this (dB; hysteresis, at
    # most vibration_threshold_db). Range: [0, 60]. Default: 10.0. Start-up
    # only.
    vibration_release_db: 10.0
    # Minimum duration of a decision (s); the longer of this and 3 spindle
    # revolutions. Range: [0, 10]. Default: 0.01. Start-up only.
    vibration_min_duration_s: 0.01
    # A chunk later than its samples allow by more than this (s) is held until
    # the next shows whether samples were lost: if so, a gap, reported, and
    # the analysis restarts; if not, a late chunk, analysed in order. Range:
    # [0.0001, 10]. Default: 0.02. Start-up only.
    vibration_gap_tolerance_s: 0.02
    # The longest a chunk waits for the analysis (s): when the analysis cannot
    # keep up (a slow machine, a high speed), chunks older than this are
    # skipped -- a gap, reported -- so that decisions come at most about this
    # late instead of later and later. Range: [0.05, 60]. Default: 0.5. Start-
    # up only.
    vibration_max_backlog_s: 0.5
    # model_mismatch when the signal stays clean this long (s) while the map
    # predicts chatter with the depth 10 % past the limit. Range: [0, 3600].
    # Default: 2.0. Start-up only.
    vibration_mismatch_time_s: 2.0
    # CSV file the measured chatter onsets (speed, depth, frequency) are
    # appended to; empty: <map name>.observed.csv next to the stability map;
    # none: no file. Default: "". Start-up only.
    observed_points_file: ""
    # Correct the map by the measured chatter onsets (observed_points_file's,
    # and every new one): where the cut chattered at a depth the map called
    # stable, the map's first unstable depth is lowered to it within this
    # fraction of the speed around it (tapering to none at twice the
    # fraction). Only ever more conservative. 0: off, the map as computed.
    # Range: [0, 0.5]. Default: 0.0. Start-up only.
    observed_correction_width: 0.0
