"""The two private APIs of other packages this project uses, each behind one wrapper.

Neither library offers a public way (see the wrappers' docstrings); these tests fail
loudly when a library update changes what the wrapper relies on.
"""

from __future__ import annotations

import pytest

from chatter_monitor.recording import schemas


def test_mcap_ros2_encoder():
    """schemas.generic_encoder wraps mcap_ros2._dynamic.serialize_dynamic, which is also
    what mcap_ros2's own Writer encodes with; byte-identical to the fast encoders."""
    import mcap_ros2._dynamic
    import mcap_ros2.writer
    assert mcap_ros2.writer.serialize_dynamic is mcap_ros2._dynamic.serialize_dynamic
    for type_name, message in ((schemas.FLOAT64, {"data": 1.5}),
                               (schemas.STRING, {"data": "chatter"})):
        encode = schemas.generic_encoder(type_name, schemas.SCHEMAS[type_name])
        assert encode(message) == schemas.FAST_ENCODERS[type_name](message)


@pytest.mark.ros
def test_rclpy_parameter_overrides(tmp_path):
    """ros/params.parameter_overrides reads rclpy's Node._parameter_overrides."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter

    from chatter_monitor.ros.params import parameter_overrides

    context = rclpy.context.Context()
    rclpy.init(context=context, args=["test", "--ros-args", "-p", "from_args:=2"])
    try:
        node = rclpy.create_node("probe", context=context,
                                 parameter_overrides=[Parameter("given", value=1.5)])
        try:
            overrides = parameter_overrides(node)
            values = {k: v.value for k, v in overrides.items()}
            assert values["given"] == 1.5 and values["from_args"] == 2
            assert all(isinstance(v, Parameter) for v in overrides.values())
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
