"""The node in display units (issue 10): rpm/mm messages, unit-named diagnostic keys,
spindle limits bounding the recommendation.  Real rclpy and Fast DDS."""

from __future__ import annotations

import os

import pytest

rclpy = pytest.importorskip("rclpy")

from conftest import isolated_domain_id  # noqa: E402

from chatter_monitor.core.units import rad_s_to_rpm, rpm_to_rad_s  # noqa: E402
from ros_harness import MM, Harness  # noqa: E402
from synthetic_maps import make_map  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def context():
    os.environ["ROS_DOMAIN_ID"] = str(isolated_domain_id(44))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_rpm_and_mm_in_messages_and_keys_and_the_spindle_limit(context, tmp_path):
    map_file = make_map().save(tmp_path / "map.json")
    # the hand-made map's pocket (3 mm deep at 1000-1200 rad/s) lies above 9000 rpm: a
    # spindle limited to 9000 rpm has no stable speed for 0.9 mm
    h = Harness(context, map_file, display_speed_unit="rpm", display_depth_unit="mm")
    limited = None
    try:
        s = h.send(speed=500.0, depth=0.9 * MM)
        assert s.verdict == "near_limit"
        assert f"at {rad_s_to_rpm(500.0):.0f} rpm" in s.message and "0.900 mm" in s.message
        assert "rad/s" not in s.message
        assert s.number("spindle_speed_rpm") == pytest.approx(rad_s_to_rpm(500.0))
        assert s.number("depth_of_cut_mm") == pytest.approx(0.9)
        assert s.number("spindle_speed_rad_s") == 500.0          # the SI keys stay
        rec = s.number("recommended_spindle_speed_rad_s")
        assert rec is not None and s.number("recommended_spindle_speed_rpm") == pytest.approx(rad_s_to_rpm(rec))
        assert rec > rpm_to_rad_s(9000)
    finally:
        h.close()
    limited = Harness(context, map_file, spindle_max_rpm=9000.0, tester_name="limited_tester")
    try:
        s = limited.send(speed=500.0, depth=0.9 * MM)
        assert s.verdict == "near_limit" and s.number("recommended_spindle_speed_rad_s") is None
        assert "move to" not in s.message
    finally:
        limited.close()
