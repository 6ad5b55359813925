rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    chatter_monitor.description: 'depth ramped into a lobe at fixed speed: chatter
      starts'
    chatter_monitor.expected_chatter_frequency_hz: '1413.2105063678014'
    chatter_monitor.expected_detection_onset_s: '3.478847677'
    chatter_monitor.expected_verdicts: stable chatter chatter_detected stable
    chatter_monitor.ground_truth_onset_s: '3.2510898983452465'
    chatter_monitor.map_config_hash: 
      dd0241e8f1b30d57d3d8769acfb89a3ee1f775c8c7d71e31bb0aba3a1ae9f68b
    chatter_monitor.plan: speed 2427 rad/s, tooth passing 3090 Hz; depth 0.0188 
      mm -> 0.1128 mm (3.0-4.0 s) -> 0.0188 mm at 6.6 s; map limit 0.0376 mm; 
      SNR 20 dB
    chatter_monitor.scenario: vibration_chatter
    chatter_monitor.seed: '20240609'
    chatter_monitor.vibration_chunk_samples: '1024'
    chatter_monitor.vibration_sample_rate_hz: '20000'
  duration:
    nanoseconds: 9000000000
  files:
  - duration:
      nanoseconds: 9000000000
    message_count: 1166
    path: vibration_chatter.mcap
    starting_time:
      nanoseconds_since_epoch: 1736150400002000000
  message_count: 1166
  relative_file_paths:
  - vibration_chatter.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1736150400002000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 901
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
  - message_count: 90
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
  - message_count: 175
    topic_metadata:
      name: /vibration
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: best_effort
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  version: 9
