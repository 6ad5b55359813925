rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    chatter_monitor.description: depth step into chatter at fixed speed
    chatter_monitor.expected_verdicts: stable near_limit chatter stable
    chatter_monitor.map_config_hash: 
      dd0241e8f1b30d57d3d8769acfb89a3ee1f775c8c7d71e31bb0aba3a1ae9f68b
    chatter_monitor.map_name: example2-solid-sigma0.5
    chatter_monitor.plan: speed 1423 rad/s (chatter limit 0.0564 mm); depth 
      0.0282 -> 0.0508 -> 0.0734 -> 0.0282 mm
    chatter_monitor.scenario: depth_step
    chatter_monitor.seed: '20240607'
  duration:
    nanoseconds: 12005106571
  files:
  - duration:
      nanoseconds: 12005106571
    message_count: 1322
    path: depth_step.mcap
    starting_time:
      nanoseconds_since_epoch: 1736150400000000000
  message_count: 1322
  relative_file_paths:
  - depth_step.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1736150400000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1201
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
  - message_count: 121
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
