# Tool library of the chatter_monitor node (parameter tools_file) and of
# `chatter-monitor lobes --tools config/tools.yaml` (computes every map, one
# process per core).  Tool numbers as the cell publishes them on tool_number
# (std_msgs/Int32, MTConnect ToolNumber).  Relative paths are relative to
# this file's directory; ~ is expanded.  A map that is missing or was
# computed for another configuration is computed at start-up and cached at
# stability_map, so caches point at a writable directory outside the package
# (never at the bundled bags/stability_map.json.gz, which the bags belong to).
default_tool: 1            # active before the first tool_number message
tools:
  1:
    name: "composite bar [0]_8, sigma 0.5 (Example 2, default)"
    cutter_config: example2_sigma05.yaml
    stability_map: ~/.cache/chatter_monitor/maps/example2_sigma05.json.gz
  2:
    name: "solid composite bar, sigma 0.75 (Example 2)"
    cutter_config: example2_solid.yaml
    stability_map: ~/.cache/chatter_monitor/maps/example2_solid.json.gz
