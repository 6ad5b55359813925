"""Layup notation (innermost ply first) and ply-by-ply section properties.

Expected ply lists are written out by hand from the laminate notation; section
properties are checked against eqs. (2), (4) and (27) evaluated by hand for
the ply radii.
"""

import math

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.core.errors import ConfigError, LayupError
from chatter_monitor.model.laminate import parse_layup
from chatter_monitor.model.materials import damping_stiffness_11, qbar11
from chatter_monitor.model.section import TaperedLaminatedBar


@pytest.mark.parametrize("text, expected", [
    ("[±45]_8", [45.0, -45.0] * 8),
    ("[+-45]_8", [45.0, -45.0] * 8),
    ("[90/90/0]_s", [90.0, 90.0, 0.0, 0.0, 90.0, 90.0]),
    ("[0_6/90/45/-45/90]", [0.0] * 6 + [90.0, 45.0, -45.0, 90.0]),
    ("[0]_16", [0.0] * 16),
    ("[±0]_8", [0.0, -0.0] * 8),
    ("[0_2/90_2/45_2/-45_2]_s",  # Table 1's quasi-isotropic tube
     [0, 0, 90, 90, 45, 45, -45, -45, -45, -45, 45, 45, 90, 90, 0, 0]),
    ("[45/-45]_8", [45.0, -45.0] * 8),
    ("[0/90]_2s", [0.0, 90.0, 0.0, 90.0, 90.0, 0.0, 90.0, 0.0]),   # repeat, then mirror
    ("[ 30° / -30° ]s", [30.0, -30.0, -30.0, 30.0]),               # spaces and degree signs
    ("[+15]", [15.0]),
    ("[22.5/-67.5]", [22.5, -67.5]),
])
def test_parse_layup(text, expected):
    assert parse_layup(text) == pytest.approx(expected)
    assert len(parse_layup(text)) == len(expected)


@pytest.mark.parametrize("text, position, fragment", [
    ("[0/45", 6, "expected '/' or ']'"),
    ("0/45]", 1, "expected '['"),
    ("[0/]", 4, "ply angle"),
    ("[±]_8", 3, "ply angle"),
    ("[45_0]", 6, "ply count"),
    ("[0]_0", 6, "ply count"),
    ("[0]_1.5", 8, "ply count"),
    ("[0]x", 4, "unexpected text"),
    ("[0]_s2", 6, "unexpected text"),
    ("[0]_", 5, "repeat count or 's'"),   # was silently accepted as [0]
    ("[200]", 5, "outside [-180, 180]"),
    ("[1e3]", 3, "expected '/' or ']'"),
])
def test_malformed_layup_names_string_and_position(text, position, fragment):
    with pytest.raises(LayupError) as info:
        parse_layup(text, where="bar.layup")
    msg = str(info.value)
    assert msg.startswith("bar.layup: ")
    assert repr(text) in msg
    assert f"at position {position} " in msg
    assert fragment in msg
    assert "\n" not in msg


def test_empty_layup():
    with pytest.raises(LayupError, match="empty layup"):
        parse_layup("   ")


def test_layup_error_is_a_config_error_through_validation():
    raw = {"bar": {"length": 0.6, "tip_outer_radius": 0.0225, "taper_ratio": 0.75,
                   "layup": "[0/45"}}
    with pytest.raises(ConfigError) as info:
        config.from_dict(raw)
    assert "bar.layup" in str(info.value) and "'[0/45'" in str(info.value)


def _bar(layup, fractions=None, wall=None, sigma=1.0, r_tip=0.02, length=0.5):
    b = {"length": length, "tip_outer_radius": r_tip, "taper_ratio": sigma, "layup": layup}
    if fractions is not None:
        b["ply_fractions"] = fractions
    if wall is not None:
        b["wall_thickness"] = wall
    cfg = config.from_dict({"bar": b})
    return TaperedLaminatedBar(cfg.bar, cfg.material), cfg


def test_equal_ply_shares_by_default():
    bar, _ = _bar("[0_6/90/45/-45/90]")
    assert bar.ply_fractions == pytest.approx(np.full(10, 0.1))


def test_ply_fractions_are_normalised_and_set_radii_solid():
    bar, cfg = _bar("[0/90]", fractions=[3, 1])
    assert bar.ply_fractions == pytest.approx([0.75, 0.25])
    R = 0.02
    r = bar.ply_radii(np.array([0.0]))[0]
    assert r == pytest.approx([0.0, 0.75 * R, R])
    p = bar.properties(np.array([0.0]))
    q0, q90 = qbar11(cfg.material, 0.0), qbar11(cfg.material, 90.0)
    inner4, outer4 = (0.75 * R) ** 4, R ** 4
    assert p.bending_stiffness[0] == pytest.approx(math.pi / 4 * (q0 * inner4 + q90 * (outer4 - inner4)),
                                                   rel=1e-12)
    e0, e90 = damping_stiffness_11(cfg.material, 0.0), damping_stiffness_11(cfg.material, 90.0)
    assert p.damping_stiffness[0] == pytest.approx(math.pi / 4 * (e0 * inner4 + e90 * (outer4 - inner4)),
                                                   rel=1e-12)
    rho = cfg.material.density
    assert p.mass_per_length[0] == pytest.approx(math.pi * rho * R ** 2, rel=1e-12)
    assert p.rotary_inertia[0] == pytest.approx(math.pi / 4 * rho * R ** 4, rel=1e-12)
    assert p.area_moment[0] == pytest.approx(math.pi / 4 * R ** 4, rel=1e-12)


def test_ply_fractions_share_the_wall_of_a_tube():
    R, h = 0.02, 0.004
    bar, cfg = _bar("[90/0/0]", fractions=[1, 2, 1], wall=h)
    r = bar.ply_radii(np.array([0.25]))[0]
    ri = R - h
    assert r == pytest.approx([ri, ri + 0.25 * h, ri + 0.75 * h, R])
    p = bar.properties(np.array([0.25]))
    assert p.mass_per_length[0] == pytest.approx(math.pi * cfg.material.density * (R ** 2 - ri ** 2))
    q0, q90 = qbar11(cfg.material, 0.0), qbar11(cfg.material, 90.0)
    d = math.pi / 4 * (q90 * (r[1] ** 4 - r[0] ** 4) + q0 * (r[3] ** 4 - r[1] ** 4))
    assert p.bending_stiffness[0] == pytest.approx(d, rel=1e-12)


def test_stacking_order_matters_outer_plies_dominate_bending():
    # innermost first: [90/0] has the stiff ply outside, [0/90] inside
    out, _ = _bar("[90/0]")
    inn, _ = _bar("[0/90]")
    x = np.array([0.0])
    # equal radial shares of a solid section: the outer half carries 15/16 of the r^4
    q90, q0 = out.ply_qbar11
    d_out = math.pi / 4 * 0.02 ** 4 * (q90 / 16 + q0 * 15 / 16)
    d_in = math.pi / 4 * 0.02 ** 4 * (q0 / 16 + q90 * 15 / 16)
    assert out.properties(x).bending_stiffness[0] == pytest.approx(d_out, rel=1e-12)
    assert inn.properties(x).bending_stiffness[0] == pytest.approx(d_in, rel=1e-12)
    assert d_out > 5 * d_in


def test_taper_law():
    bar, cfg = _bar("[0]_4", sigma=0.5, r_tip=0.015, length=0.6)
    x = np.array([0.0, 0.3, 0.6])
    # R(x) = [1 - (1 - sigma) x / l] R_root with R_root = R_tip / sigma = 0.03
    assert bar.outer_radius(x) == pytest.approx([0.03, 0.0225, 0.015])
    assert cfg.bar.root_outer_radius == pytest.approx(0.03)


@pytest.mark.parametrize("fractions", [[1, 1], [1, 0, 1], [1, -1, 1], "thick"])
def test_bad_ply_fractions(fractions):
    with pytest.raises(ConfigError, match=r"bar\.ply_fractions: must be a list of 3 positive"):
        _bar("[0/90/0]", fractions=fractions)
