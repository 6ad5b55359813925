rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    chatter_monitor.description: speed sweep through stable pockets and lobes at
      constant depth
    chatter_monitor.expected_verdicts: stable near_limit chatter near_limit 
      stable near_limit chatter near_limit stable
    chatter_monitor.map_config_hash: 
      dd0241e8f1b30d57d3d8769acfb89a3ee1f775c8c7d71e31bb0aba3a1ae9f68b
    chatter_monitor.map_name: example2-solid-sigma0.5
    chatter_monitor.plan: depth 0.0356 mm; speeds visited 1423 -> 2018 -> 3566 
      -> 2018 -> 1423 rad/s
    chatter_monitor.scenario: speed_sweep
    chatter_monitor.seed: '20240607'
  duration:
    nanoseconds: 18600305920
  files:
  - duration:
      nanoseconds: 18600305920
    message_count: 2047
    path: speed_sweep.mcap
    starting_time:
      nanoseconds_since_epoch: 1736150400000000000
  message_count: 2047
  relative_file_paths:
  - speed_sweep.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1736150400000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1861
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
  - message_count: 186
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
