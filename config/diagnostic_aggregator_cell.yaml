# diagnostic_aggregator analyzers for a cell with two spindles, each watched by
# its own chatter_monitor started in the spindle's namespace:
#   ros2 run chatter_monitor monitor --ros-args -r __ns:=/cell_a/spindle_1 \
#       --params-file <share>/config/monitor.yaml
#   ros2 run chatter_monitor monitor --ros-args -r __ns:=/cell_a/spindle_2 ...
#   ros2 run diagnostic_aggregator aggregator_node --ros-args \
#       --params-file <share>/config/diagnostic_aggregator_cell.yaml
# The monitors name their statuses as diagnostic_updater does,
# "<fully qualified node name without '/'>: <task>", e.g.
# "cell_a/spindle_1/chatter_monitor: cutting stability" and
# "cell_a/spindle_1/chatter_monitor: recording", so each spindle's statuses
# land under its own branch (/Cell A/Spindle 1/...).  A monitor that stops
# publishing goes STALE on the aggregator after `timeout` seconds (the
# monitors publish at least every diagnostics_period_s, 1 s by default).
analyzers:
  ros__parameters:
    path: Cell A
    spindle_1:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Spindle 1
      startswith: ["cell_a/spindle_1/chatter_monitor"]
      remove_prefix: ["cell_a/spindle_1/chatter_monitor: "]
      timeout: 5.0
    spindle_2:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Spindle 2
      startswith: ["cell_a/spindle_2/chatter_monitor"]
      remove_prefix: ["cell_a/spindle_2/chatter_monitor: "]
      timeout: 5.0
