"""Configuration loading, ``--set`` overrides and validation messages."""

import math
import re
from pathlib import Path

import pytest
import yaml

from chatter_monitor.model import config
from chatter_monitor.core import yamlio
from chatter_monitor.model.config import MaterialConfig
from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.rotor import RotorModel

ROOT = Path(__file__).resolve().parents[1]
BASE = {"bar": {"length": 0.6, "tip_outer_radius": 0.0225, "taper_ratio": 0.75,
                "layup": "[±0]_8"}}

ISSUE_EXAMPLE = """\
material: {density: 1446.2, E11: 172.7e9, E22: 7.2e9, G12: 3.76e9, nu12: 0.3,
           sdc: {psi1: 0.0045, psi2: 0.0422, psi4: 0.0705, psi5: 0.0705, psi6: 0.0705}}
bar: {length: 0.6, tip_outer_radius: 0.0225, taper_ratio: 0.75, layup: "[±0]_8"}  # solid
damping: {total_ratio: 0.01, internal: true, external: true}
galerkin: {rotary_inertia: energy}   # or paper
modes: 3
"""


# --------------------------------------------------------------------------- YAML numbers
@pytest.mark.parametrize("text, value", [
    ("172.7e9", 172.7e9), ("1e-3", 1e-3), ("1.5E+9", 1.5e9), ("-2e3", -2000.0),
    ("7.2e9", 7.2e9), ("3e8", 3e8), (".5", 0.5), ("0.6", 0.6),
])
def test_engineering_floats_load_as_float(text, value):
    got = yamlio.loads(f"x: {text}")["x"]
    assert isinstance(got, float) and got == value


def test_yaml11_pitfall_is_real_for_plain_pyyaml():
    # the reason for yamlio: PyYAML's SafeLoader (YAML 1.1) returns a string here
    assert yaml.safe_load("x: 172.7e9")["x"] == "172.7e9"


def test_other_scalars_unchanged():
    d = yamlio.loads("a: 10\nb: true\nc: energy\nd: '1e3'\ne: [1, 2.5]")
    assert d == {"a": 10, "b": True, "c": "energy", "d": "1e3", "e": [1, 2.5]}
    assert isinstance(d["a"], int)


def test_issue_example_config_loads_as_numbers(tmp_path):
    p = tmp_path / "cutter.yaml"
    p.write_text(ISSUE_EXAMPLE, encoding="utf-8")
    cfg = config.load(p)
    assert isinstance(cfg.material.E11, float) and cfg.material.E11 == 172.7e9
    assert cfg.material.E22 == 7.2e9 and cfg.material.G12 == 3.76e9
    assert cfg.material == MaterialConfig()           # the Table 2 values
    assert cfg.bar.root_outer_radius == pytest.approx(0.03)
    assert cfg.bar.wall_thickness is None             # solid section
    assert cfg.modes == 3 and cfg.galerkin.rotary_inertia == "energy"
    assert cfg.source == str(p)


def test_material_may_be_omitted():
    cfg = config.from_dict(BASE)
    m = cfg.material
    assert (m.density, m.E11, m.E22, m.G12, m.nu12) == (1446.2, 172.7e9, 7.2e9, 3.76e9, 0.3)
    assert (m.sdc.psi1, m.sdc.psi2, m.sdc.psi4, m.sdc.psi5, m.sdc.psi6) == \
        (0.0045, 0.0422, 0.0705, 0.0705, 0.0705)
    assert cfg.damping.total_ratio == 0.01 and cfg.damping.internal and cfg.damping.external


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "config").glob("example*.yaml")))
def test_shipped_presets_validate(name):
    cfg = config.load(ROOT / "config" / name)
    assert cfg.structure_kind in ("bar", "lumped", "frf")


def test_example2_preset_is_the_model_notes_reading():
    cfg = config.load(ROOT / "config" / "example2_solid.yaml")
    b = cfg.bar
    # solid, d = 0.06 m at the clamped end, L/d = 10, sigma = 0.75 (model-notes 4)
    assert b.wall_thickness is None
    assert 2 * b.root_outer_radius == pytest.approx(0.06)
    assert b.length / (2 * b.root_outer_radius) == pytest.approx(10.0)
    assert b.taper_ratio == 0.75
    cfg5 = config.load(ROOT / "config" / "example2_sigma05.yaml")
    assert 2 * cfg5.bar.root_outer_radius == pytest.approx(0.06) and cfg5.bar.taper_ratio == 0.5
    assert config.load(ROOT / "config" / "example2_sigma05_paper.yaml").galerkin.rotary_inertia == "paper"


# --------------------------------------------------------------------------- overrides
def test_set_overrides_are_yaml_parsed(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(ISSUE_EXAMPLE, encoding="utf-8")
    cfg = config.load(p, ['bar.layup="[90]_16"', "damping.internal=false", "modes=4",
                          "material.E11=1.5e11", "analysis.speed_max_rad_s=2e4",
                          "galerkin.rotary_inertia=paper"])
    assert cfg.bar.layup == "[90]_16"
    assert cfg.damping.internal is False and cfg.damping.external is True
    assert cfg.modes == 4 and isinstance(cfg.modes, int)
    assert cfg.material.E11 == 1.5e11 and isinstance(cfg.material.E11, float)
    assert cfg.analysis.speed_max_rad_s == 2e4
    assert cfg.galerkin.rotary_inertia == "paper"
    # the file itself is untouched by the overrides
    assert config.load(p).bar.layup == "[±0]_8"


def test_set_layup_without_quotes_and_later_wins():
    cfg = config.from_dict(BASE, ["bar.layup=[±45]_8", "bar.layup=[0/90]_s", "modes=2", "modes=5"])
    assert cfg.bar.layup == "[0/90]_s" and cfg.modes == 5


def test_set_does_not_mutate_input():
    raw = {"bar": dict(BASE["bar"])}
    config.from_dict(raw, ["bar.length=1.0"])
    assert raw["bar"]["length"] == 0.6


@pytest.mark.parametrize("item, fragment", [
    ("modes", "expected dotted.key=value"),
    ("bar..length=1", "empty key component"),
    ("bar.length.x=1", "bar.length is not a mapping"),
])
def test_bad_set_syntax(item, fragment):
    with pytest.raises(ConfigError, match="--set") as info:
        config.from_dict(BASE, [item])
    assert fragment in str(info.value)


def test_reconstruct_round_trip():
    cfg = config.from_dict(BASE, ["bar.wall_thickness=0.005", "bar.layup=[0/90]",
                                  "bar.ply_fractions=[1, 3]"])
    assert config.reconstruct(cfg.to_dict()) == cfg
    assert config.reconstruct(cfg.to_dict()).hash() == cfg.hash()


# --------------------------------------------------------------------------- bad configs
@pytest.mark.parametrize("override, expected, value", [
    # negative length
    ("bar.length=-0.6", "bar.length: must be > 0", "-0.6"),
    ("bar.length=0", "bar.length: must be > 0", "0"),
    # wall >= outer radius (the tip radius 0.0225 m is the smallest)
    ("bar.wall_thickness=0.04", "bar.wall_thickness: must be < the smallest outer radius (0.0225 m)", "0.04"),
    ("bar.wall_thickness=0.0225", "bar.wall_thickness: must be < the smallest outer radius (0.0225 m)",
     "0.0225"),
    ("bar.wall_thickness=-0.001", "bar.wall_thickness: must be > 0", "-0.001"),
    # sigma <= 0
    ("bar.taper_ratio=0", "bar.taper_ratio: must be > 0", "0"),
    ("bar.taper_ratio=-0.5", "bar.taper_ratio: must be > 0", "-0.5"),
    # zeta outside (0, 1)
    ("damping.total_ratio=0", "damping.total_ratio: must be > 0", "0"),
    ("damping.total_ratio=-0.01", "damping.total_ratio: must be > 0", "-0.01"),
    ("damping.total_ratio=1", "damping.total_ratio: must be < 1", "1"),
    ("damping.total_ratio=1.5", "damping.total_ratio: must be < 1", "1.5"),
    # N < 1
    ("modes=0", "modes: must be >= 1", "0"),
    ("modes=-2", "modes: must be >= 1", "-2"),
    ("modes=2.5", "modes: must be an integer", "2.5"),
    # misspelt keys, with a suggestion (the key is the offending value)
    ("damping.totl_ratio=0.01", "damping.totl_ratio: unknown key (did you mean 'total_ratio'?)", None),
    ("bar.lenght=0.6", "bar.lenght: unknown key (did you mean 'length'?)", None),
    ("mdoes=3", "mdoes: unknown key (did you mean 'modes'?)", None),
    ("galerkin.rotary_inertai=paper", "galerkin.rotary_inertai: unknown key (did you mean 'rotary_inertia'?)",
     None),
    ("material.sdc.psi7=0.1", "material.sdc.psi7: unknown key (did you mean 'psi6'?)", None),
    # wrong types and choices
    ("bar.length=abc", "bar.length: must be a number", "'abc'"),
    ("damping.internal=maybe", "damping.internal: must be true or false", "'maybe'"),
    ("galerkin.rotary_inertia=exact", "galerkin.rotary_inertia: must be one of energy, paper", "'exact'"),
    ("material.E11=-1.0e9", "material.E11: must be > 0", "-1000000000"),
    ("material.sdc.psi2=1.2", "material.sdc.psi2: must be < 1", "1.2"),
    ("bar.length=.inf", "bar.length: must be finite", "inf"),
    # malformed layup: string and position
    ("bar.layup=[0/45", "bar.layup: expected '/' or ']' at position 6 in '[0/45'", None),
    ("bar.layup=[±45]_8x", "bar.layup: unexpected text after the layup at position 8 in '[±45]_8x'", None),
])
def test_bad_value_names_dotted_path_and_value(override, expected, value):
    with pytest.raises(ConfigError) as info:
        config.from_dict(BASE, [override])
    msg = str(info.value)
    assert msg.startswith(expected), msg
    if value is not None:   # "got <value>", a float may print with a trailing .0
        assert re.search(rf"got {re.escape(value)}(\.0)?(;|$)", msg), msg
    assert "\n" not in msg


@pytest.mark.parametrize("key", ["length", "tip_outer_radius", "taper_ratio", "layup"])
def test_missing_bar_key(key):
    raw = {"bar": {k: v for k, v in BASE["bar"].items() if k != key}}
    with pytest.raises(ConfigError, match=rf"^bar\.{key}: missing required key$"):
        config.from_dict(raw)


def test_structure_section_required():
    with pytest.raises(ConfigError, match="exactly one of bar, lumped, frf_csv"):
        config.from_dict({"modes": 3})


def test_file_errors_are_prefixed_with_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(ISSUE_EXAMPLE.replace("length: 0.6", "length: -0.6"), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        config.load(p)
    assert str(info.value) == f"{p}: bar.length: must be > 0, got -0.6"


def test_invalid_yaml_and_missing_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("bar: {length: 0.6\nmodes: 3\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"invalid YAML") as info:
        config.load(p)
    assert str(p) in str(info.value) and "line" in str(info.value)
    with pytest.raises(ConfigError, match="no such file"):
        config.load(tmp_path / "nope.yaml")


def test_errors_name_the_file_and_what_the_user_wrote(tmp_path):
    """A list for a config, a ``._`` (a YAML 1.2 float pattern that took "." for a number:
    "invalid YAML: ValueError"), a map minimum above the spindle's maximum (blamed on
    map.speed_max_rad_s, a key the file did not have)."""
    p = tmp_path / "list.yaml"
    p.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match=r"list\.yaml: config: must be a mapping"):
        config.load(p)
    assert yamlio.loads("a: ._\nb: .5\n") == {"a": "._", "b": 0.5}
    root = Path(__file__).resolve().parents[1]
    with pytest.raises(ConfigError, match=r"map\.speed_min_rad_s: must be below the map's highest "
                                          r"speed, the spindle's maximum \(spindle\.max_rpm 24000 = "
                                          r"2513\.27 rad/s\), got 3000"):
        config.load(root / "config" / "cfrp_milling_bar_32mm.yaml", ["map.speed_min_rad_s=3000"])


def test_total_ratio_below_laminate_damping_is_rejected_by_the_model():
    # [±90]_8: zeta_I = 4.22 % / (4 pi) = 0.00336 > 0.001
    cfg = config.from_dict(BASE, ["bar.layup=[±90]_8", "damping.total_ratio=0.001"])
    with pytest.raises(ConfigError, match=r"damping\.total_ratio: 0\.001 is below the internal") as info:
        RotorModel(cfg)
    assert f"{0.0422 / (4 * math.pi):.4g}" in str(info.value)
