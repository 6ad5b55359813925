"""The one settings definition (monitor/settings.py) and the documents made from it."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor import settings as S
from chatter_monitor.monitor.evaluator import Evaluator
from synthetic_maps import make_map

ROOT = Path(__file__).resolve().parents[1]


def test_monitor_yaml_comments_come_from_the_settings():
    text = (ROOT / "config" / "monitor.yaml").read_text()
    values = yaml.safe_load(text)["/**"]["ros__parameters"]
    assert set(values) == set(S.BY_NAME), "monitor.yaml must list every setting, and only those"
    assert text == S.params_yaml(values), (
        "config/monitor.yaml drifted from chatter_monitor/monitor/settings.py; regenerate with "
        "settings.params_yaml(values)")


def test_readme_parameter_table_comes_from_the_settings():
    assert S.markdown_table() in (ROOT / "README.md").read_text()


def test_params_yaml_reads_back_as_the_values():
    # strings YAML 1.1 would misread (off, yes, 1e3, "") are quoted
    values = {"hardware_id": "yes", "rerun_path": "1e3", "rerun_mode": "off", "mcap_dir": ""}
    back = yaml.safe_load(S.params_yaml(values))["/**"]["ros__parameters"]
    assert back == {**S.DEFAULTS, **values}


@pytest.mark.parametrize("name,value,fragment", [
    ("warn_margin", 0.95, "warn_margin: must be in [0, 0.9], got 0.95"),
    ("hysteresis", 0.1, "hysteresis: must be in [0, 0.09], got 0.1"),
    ("threshold_warn_fraction", math.nan, "threshold_warn_fraction: must be in [0.1, 1], got nan"),
    ("stale_timeout_s", "2", "stale_timeout_s: expected a number, got '2'"),
    ("speed_unit", "rps", "speed_unit: 'rps' is not one of rad_s, rpm"),
    ("rerun_mode", True, "rerun_mode: got the boolean true"),
    ("nonsense", 1, "nonsense: unknown parameter"),
])
def test_bad_values_name_the_setting_and_the_value(name, value, fragment):
    with pytest.raises(ConfigError) as info:
        S.validate_value(name, value)
    assert fragment in str(info.value)


def test_normalisation():
    assert S.validate_value("stale_timeout_s", 2) == 2.0 and isinstance(
        S.validate_value("stale_timeout_s", 2), float)
    assert S.validate_value("rerun_mode", False) == "off"


def test_the_evaluator_and_the_node_judge_alike():
    """The evaluator accepts exactly the settings' ranges (it used to allow 0.95 / 0.5)."""
    for name in S.EVALUATOR_SETTINGS:
        spec = S.BY_NAME[name]
        for edge in (spec.lo, spec.hi):
            Evaluator(make_map(), **{name: edge})
        with pytest.raises(ConfigError, match=name):
            Evaluator(make_map(), **{name: spec.hi + 1e-9})
        with pytest.raises(ConfigError, match=name):
            Evaluator(make_map(), **{name: spec.lo - 1e-9})


def test_every_in_range_combination_is_valid():
    """The ranges make the cross rules hold (see the module docstring): the corners construct."""
    lo = {n: S.BY_NAME[n].lo for n in S.EVALUATOR_SETTINGS}
    hi = {n: S.BY_NAME[n].hi for n in S.EVALUATOR_SETTINGS}
    assert hi["warn_margin"] + hi["hysteresis"] < 1.0
    assert lo["threshold_warn_fraction"] - hi["hysteresis"] > 0.0
    ev = Evaluator(make_map(), warn_margin=hi["warn_margin"], hysteresis=hi["hysteresis"],
                   threshold_warn_fraction=lo["threshold_warn_fraction"])
    assert ev._safe_fraction > 0


def test_required_combinations():
    with pytest.raises(ConfigError, match="stability_map: no stability map given"):
        S.validate_all({})
    with pytest.raises(ConfigError, match="rerun_path: required"):
        S.validate_all({"stability_map": "m.json", "rerun_mode": "save"})
    assert S.validate_all({"stability_map": "m.json"}) == {**S.DEFAULTS, "stability_map": "m.json"}
