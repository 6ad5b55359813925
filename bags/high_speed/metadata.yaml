rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    chatter_monitor.description: high-speed run approaching and crossing the 
      system instability threshold
    chatter_monitor.expected_verdicts: stable near_threshold above_threshold 
      near_threshold stable
    chatter_monitor.map_config_hash: 
      dd0241e8f1b30d57d3d8769acfb89a3ee1f775c8c7d71e31bb0aba3a1ae9f68b
    chatter_monitor.map_name: example2-solid-sigma0.5
    chatter_monitor.plan: depth 0.2285 mm; speed 16509 -> 20911 -> 23113 -> 
      16509 rad/s (threshold 22012 rad/s)
    chatter_monitor.scenario: high_speed
    chatter_monitor.seed: '20240607'
  duration:
    nanoseconds: 19405317403
  files:
  - duration:
      nanoseconds: 19405317403
    message_count: 2136
    path: high_speed.mcap
    starting_time:
      nanoseconds_since_epoch: 1736150400000000000
  message_count: 2136
  relative_file_paths:
  - high_speed.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1736150400000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1941
    topic_metadata:
      name: /spindle_speed
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 195
    topic_metadata:
      name: /depth_of_cut
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  version: 9
