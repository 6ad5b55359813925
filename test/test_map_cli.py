"""Map files and the lobes / check / simulate command lines."""

import gzip
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from chatter_monitor.core.errors import MapFileError
from chatter_monitor.stability.stability_map import StabilityMap

ROOT = Path(__file__).parents[1]


def cli(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "chatter_monitor.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


@pytest.fixture(scope="module")
def lumped_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "lumped.json.gz"
    proc = cli("lobes", ROOT / "config/example4_lumped.yaml", "-o", out, "--json")
    return out, json.loads(proc.stdout), proc


def test_lobes_json_keys_and_progress(lumped_map):
    out, summary, proc = lumped_map
    assert set(summary) == {"critical_depth_m", "instability_threshold_rad_s",
                            "high_speed_region_onset_rad_s", "speed_range_rad_s", "method",
                            "resolution"}
    # auto: half immersion with 8 teeth, but the zero-order map fails the auto check
    # (6 % optimistic at 621 rad/s), so the map is by semi-discretisation
    assert summary["method"] == "sd" and summary["resolution"]["auto_check"]["worst_zoa_over_sd"] > 1.025
    assert summary["speed_range_rad_s"] == [500.0, 6000.0]
    assert summary["instability_threshold_rad_s"] is None
    assert 0.003 < summary["critical_depth_m"] < 0.004
    assert "100.0 %" in proc.stderr                      # progress shown on stderr
    smap = StabilityMap.load(out)
    assert smap.config["lumped"]["y"][0]["frequency_hz"] == 389
    assert len(smap.config_hash) == 64 and smap.solver_version


def test_map_file_round_trip(lumped_map, tmp_path):
    smap = StabilityMap.load(lumped_map[0])
    p = smap.save(tmp_path / "m.json")
    again = StabilityMap.load(p)
    np.testing.assert_array_equal(again.speeds, smap.speeds)
    for a, b in zip(again.intervals, smap.intervals):
        np.testing.assert_array_equal(a, b)
    assert again.critical_depth == smap.critical_depth and again.config_hash == smap.config_hash
    envelope = json.loads(p.read_text())["envelope_m"]
    assert len(envelope) == smap.speeds.size
    assert min(e for e in envelope if e is not None) == pytest.approx(smap.critical_depth)


def test_map_file_refuses_bad_files(lumped_map, tmp_path):
    d = json.loads(gzip.decompress(lumped_map[0].read_bytes()))
    d["version"] = 99
    (tmp_path / "v.json").write_text(json.dumps(d))
    with pytest.raises(MapFileError, match="unsupported map version 99"):
        StabilityMap.load(tmp_path / "v.json")
    (tmp_path / "c.json").write_bytes(b"{\"format\": \"chatter_mon")
    with pytest.raises(MapFileError, match="corrupt"):
        StabilityMap.load(tmp_path / "c.json")
    (tmp_path / "p.pkl").write_bytes(b"\x80\x04\x95")           # a pickle is never executed
    with pytest.raises(MapFileError):
        StabilityMap.load(tmp_path / "p.pkl")
    d = json.loads(gzip.decompress(lumped_map[0].read_bytes()))
    del d["unstable_intervals_m"]
    (tmp_path / "k.json").write_text(json.dumps(d))
    with pytest.raises(MapFileError, match="corrupt stability map"):
        StabilityMap.load(tmp_path / "k.json")
    raw = lumped_map[0].read_bytes()
    (tmp_path / "z.json.gz").write_bytes(raw[:10] + bytes(b ^ 0x55 for b in raw[10:200]) + raw[200:])
    with pytest.raises(MapFileError, match="corrupt"):
        StabilityMap.load(tmp_path / "z.json.gz")                 # damaged gzip stream
    with pytest.raises(MapFileError, match="no such"):
        StabilityMap.load(tmp_path / "missing.json")


def test_check_json(lumped_map):
    out = lumped_map[0]
    smap = StabilityMap.load(out)
    i = int(np.argmin(smap.first_unstable_depth))
    speed, limit = float(smap.speeds[i]), float(smap.first_unstable_depth[i])
    ok_proc = cli("check", out, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", speed, "--depth", 0.5 * limit, "--json")
    assert ok_proc.returncode == 0                  # stable: exit 0
    ok = json.loads(ok_proc.stdout)
    assert set(ok) >= {"stable", "unstable_intervals_m", "limit_depth_m", "depth_margin",
                       "instability_threshold_rad_s", "recommended_spindle_speed_rad_s"}
    assert ok["stable"] is True
    assert ok["limit_depth_m"] == pytest.approx(limit)
    assert ok["depth_margin"] == pytest.approx(0.5)
    bad_proc = cli("check", out, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", speed, "--depth", 1.5 * limit, "--json", check=False)
    assert bad_proc.returncode == 1, bad_proc.stderr   # not stable: exit 1
    bad = json.loads(bad_proc.stdout)
    assert bad["stable"] is False and bad["exit_status"] == 1
    plain = cli("check", out, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", speed, "--depth", 1.5 * limit, check=False)
    assert plain.returncode == 1 and "NOT STABLE" in plain.stdout
    rec = bad["recommended_spindle_speed_rad_s"]
    assert rec is not None and smap.is_stable(rec, 1.5 * limit)
    # a grid speed where the depth is stable from zero up with the default margin and
    # hysteresis band: depth <= (1 - 0.2 - 0.02) x the first unstable depth there
    (k,) = np.flatnonzero(smap.speeds == rec)
    iv = smap.intervals_at(rec)
    first = iv[0, 0] if iv.size else smap.depth_max
    assert first == pytest.approx(min(smap.first_unstable_depth[k], smap.depth_max))
    assert 1.5 * limit <= (1 - 0.2 - 0.02) * first


def test_check_and_simulate_bad_input(lumped_map):
    out = lumped_map[0]
    p = cli("check", out, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", 1e9, "--depth", 0.001, check=False)
    assert p.returncode == 2 and "outside the map" in p.stderr and "Traceback" not in p.stderr
    p = cli("check", out, "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", "nan", "--depth", 0.001, check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    p = cli("simulate", ROOT / "config/example4_lumped.yaml", "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", -5, "--depth", 0.001, check=False)
    assert p.returncode == 2 and "--speed" in p.stderr and "Traceback" not in p.stderr


def test_simulate_json_and_csv(tmp_path):
    csv_path = tmp_path / "tip.csv"
    p = cli("simulate", ROOT / "config/example4_lumped.yaml", "--speed-unit", "rad_s", "--depth-unit", "m", "--speed", 1000, "--depth", 0.001,
            "--duration", 0.2, "--json", "--csv", csv_path)
    out = json.loads(p.stdout)
    assert out["stable"] is True and out["growth_rate_per_s"] < 0
    # the step is reported, and resolves the cut (>= 32 steps in each tooth's window)
    assert out["steps_in_cut_window"] >= 32
    assert out["time_step_s"] == pytest.approx(2 * np.pi / (8 * 1000) / out["steps_per_tooth_period"])
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "time_s,tip_y_m,tip_z_m" and len(rows) > 1000
