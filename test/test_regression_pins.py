"""Regression pins: numbers this code computed once, checked so that drift shows.

These are NOT validation.  Each expected value below was produced by the code
itself (no paper, analytic or independent value behind it); a failure says
"the result moved", not "the result is wrong".  When a change moves one on
purpose, re-pin it here and say why in the commit.  The physics tests
(test_rotor, test_lobes, test_timedomain, ...) compare with independent
references only.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from chatter_monitor.model import config
from chatter_monitor.model.rotor import RotorModel

CONFIG = Path(__file__).resolve().parents[1] / "config"
HZ = 1.0 / (2.0 * math.pi)


def test_pin_table6_first_whirl_split_paper_reading():
    """FW1 - BW1 at 5000 rad/s with the paper's rotary-inertia reading (README's
    validation table): -1.178 Hz (the Im > 0 branch below the Im < 0 one)."""
    cb = RotorModel(config.load(CONFIG / "example2_sigma05_paper.yaml")).run_campbell([5000.0])
    split = (cb.forward_frequency[0, 0] - cb.backward_frequency[0, 0]) * HZ
    assert split == pytest.approx(-1.178, abs=0.005)


@pytest.mark.slow
def test_pin_table16_critical_depth():
    """Table 16 case (non-rotating uniform bar, theta = 45 deg, N = 4): b_lim,crit =
    0.003916 mm (the paper's 0.01453 mm is 3.7x larger; README, validation table)."""
    from chatter_monitor.stability.lobes import compute_map
    cfg = config.load(CONFIG / "example2_solid.yaml",
                      ["modes=4", "bar.taper_ratio=1", "bar.tip_outer_radius=0.03",
                       "bar.layup=[±45]_8", "map.rotating_structure=false",
                       "map.speed_min_rad_s=20", "map.speed_max_rad_s=400",
                       "map.speed_points=4000", "map.method=zoa"])   # the paper's zero-order method
    assert compute_map(cfg, verify_every=0).critical_depth * 1e3 == pytest.approx(0.003916, rel=0.005)
