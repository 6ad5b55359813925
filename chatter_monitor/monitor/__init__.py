"""The monitor's logic without ROS: inputs and staleness, the evaluator and its verdicts, the map cache."""
