"""``chatter-monitor analyze`` end to end (subprocess, as a user runs it)."""

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EX2 = ROOT / "config" / "example2_solid.yaml"

JSON_KEYS = {
    "natural_frequencies_hz", "specific_damping_capacity", "loss_factor",
    "internal_damping_ratio", "external_damping_ratio", "critical_speed_rad_s",
    "mode_instability_thresholds_rad_s", "instability_threshold_rad_s",
}


def run_cli(*args, cwd=ROOT):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "chatter_monitor.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


@pytest.fixture(scope="module")
def ex2_json():
    r = run_cli("analyze", EX2, "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_json_has_exactly_the_issue_keys(ex2_json):
    assert set(ex2_json) == JSON_KEYS


def test_json_values_are_physical(ex2_json):
    d = ex2_json
    f = d["natural_frequencies_hz"]
    assert len(f) == 3 and f == sorted(f)
    assert f[0] == pytest.approx(283.35, rel=0.02)                     # Table 3, theta = 0
    assert d["specific_damping_capacity"] == pytest.approx(0.0045, abs=5e-7)   # Table 7, 0.4500 %
    assert d["loss_factor"] == pytest.approx(d["specific_damping_capacity"] / (2 * math.pi), rel=1e-12)
    assert d["internal_damping_ratio"] == pytest.approx(d["loss_factor"] / 2, rel=1e-12)
    assert d["internal_damping_ratio"] + d["external_damping_ratio"] == pytest.approx(0.01, rel=1e-12)
    # critical speed: backward whirl meets Omega just below the first frequency
    wc = d["critical_speed_rad_s"]
    assert 0.98 * 2 * math.pi * f[0] < wc < 2 * math.pi * f[0]
    thr = d["mode_instability_thresholds_rad_s"]
    assert len(thr) == 3 and all(isinstance(t, float) for t in thr)
    assert d["instability_threshold_rad_s"] == min(thr) == thr[1]     # mode 2 governs
    assert thr[1] < thr[2] < thr[0]
    assert d["instability_threshold_rad_s"] > wc


def test_json_matches_the_library(ex2_json):
    from chatter_monitor.model import config
    from chatter_monitor.model.rotor import RotorModel
    m = RotorModel(config.load(EX2))
    assert ex2_json["natural_frequencies_hz"] == pytest.approx(
        list(m.natural_frequencies() / (2 * math.pi)), rel=1e-12)
    assert ex2_json["mode_instability_thresholds_rad_s"] == pytest.approx(
        m.run_thresholds().mode_thresholds, rel=1e-9)


def test_set_overrides_and_null_thresholds():
    r = run_cli("analyze", EX2, "--json", "--set", "bar.layup=[±90]_8",
                "--set", "damping.internal=false", "--set", "modes=4")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) == JSON_KEYS
    assert len(d["natural_frequencies_hz"]) == 4
    assert d["specific_damping_capacity"] == pytest.approx(0.0422, abs=5e-7)   # Table 7, 4.2200 %
    # internal damping off: no threshold below the search limit, reported as null
    assert d["internal_damping_ratio"] == 0.0
    assert d["mode_instability_thresholds_rad_s"] == [None] * 4
    assert d["instability_threshold_rad_s"] is None
    assert '"instability_threshold_rad_s": null' in r.stdout


def test_quoted_layup_override_as_in_the_issue():
    r = run_cli("analyze", EX2, "--json", "--set", 'bar.layup="[90]_16"')
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["specific_damping_capacity"] == pytest.approx(0.0422, abs=5e-7)


@pytest.mark.parametrize("args, fragment", [
    (["--set", "bar.length=-0.6"], "bar.length: must be > 0, got -0.6"),
    (["--set", "damping.totl_ratio=0.02"], "damping.totl_ratio: unknown key (did you mean 'total_ratio'?)"),
    (["--set", "bar.layup=[0/45"], "bar.layup: expected '/' or ']' at position 6 in '[0/45'"),
    (["--set", "modes=0"], "modes: must be >= 1, got 0"),
    (["--set", "bar.wall_thickness=0.04"], "bar.wall_thickness: must be < the smallest outer radius"),
    (["--set", "damping.total_ratio=1.5"], "damping.total_ratio: must be < 1, got 1.5"),
    (["--set", "bar.taper_ratio=0"], "bar.taper_ratio: must be > 0"),
    (["--set", "damping.total_ratio=0.0001", "--set", "bar.layup=[90]_8"], "is below the internal damping"),
])
def test_bad_config_exits_2_with_one_line(args, fragment):
    r = run_cli("analyze", EX2, "--json", *args)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("chatter-monitor: error: ")
    assert fragment in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_file_and_non_bar_config(tmp_path):
    r = run_cli("analyze", tmp_path / "nope.yaml")
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("analyze", ROOT / "config" / "example4_lumped.yaml")
    assert r.returncode == 2 and "needs a 'bar:' section" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("bar: {length: 0.6, tip_outer_radius: 0.02\n", encoding="utf-8")
    r = run_cli("analyze", bad)
    assert r.returncode == 2 and "invalid YAML" in r.stderr and "Traceback" not in r.stderr


def test_campbell_csv(tmp_path, ex2_json):
    out = tmp_path / "campbell.csv"
    r = run_cli("analyze", EX2, "--campbell", out)
    assert r.returncode == 0, r.stderr
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 500                                   # analysis.campbell_points
    cols = ["speed_rad_s"] + [f"{k}{j}_{u}" for j in (1, 2, 3)
                              for k, u in (("fw", "hz"), ("bw", "hz"), ("fw", "decay_per_s"),
                                           ("bw", "decay_per_s"))]
    assert list(rows[0]) == cols
    data = {c: np.array([float(row[c]) for row in rows]) for c in cols}
    speed = data["speed_rad_s"]
    f = ex2_json["natural_frequencies_hz"]
    assert speed[0] == 0.0 and np.all(np.diff(speed) > 0)
    assert speed[-1] == pytest.approx(100 * 2 * math.pi * f[0], rel=1e-5)   # default search limit
    for j in (1, 2, 3):
        assert data[f"fw{j}_hz"][0] == pytest.approx(f[j - 1], rel=1e-3)    # damped ~ undamped
        assert data[f"bw{j}_hz"][0] == pytest.approx(data[f"fw{j}_hz"][0], rel=1e-7)
        assert np.all(data[f"fw{j}_hz"] >= data[f"bw{j}_hz"])
        assert np.all(data[f"bw{j}_decay_per_s"] < 0)                       # BW always stable
    # the FW2 decay rate crosses zero in the grid interval holding the JSON threshold
    t2 = ex2_json["mode_instability_thresholds_rad_s"][1]
    i = np.searchsorted(speed, t2)
    assert data["fw2_decay_per_s"][i - 1] < 0 < data["fw2_decay_per_s"][i]
    assert np.all(data["fw2_decay_per_s"][:i] < 0)
    # the readable summary is printed without --json
    assert "system threshold" in r.stdout and "Campbell data" in r.stdout


def test_human_summary(ex2_json):
    r = run_cli("analyze", EX2)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    freq_line = next(line for line in lines if line.startswith("natural frequencies"))
    printed = [float(v.strip(",")) for v in freq_line[len("natural frequencies"):].split()[:-1]]
    assert printed == pytest.approx(ex2_json["natural_frequencies_hz"], abs=0.006)
    assert "specific damping capacity 0.4500 %" in r.stdout
    assert any(line.startswith("threshold FW2") and line.endswith("<- system threshold") for line in lines)
