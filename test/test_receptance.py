"""Tip receptance: pole-residue form against a direct solve of eq. (37)."""

import numpy as np
import pytest

from chatter_monitor.model import config
from chatter_monitor.stability.receptance import FrfStructure, LumpedStructure, build_structure
from chatter_monitor.core.errors import ConfigError


@pytest.mark.parametrize("reading", ["energy", "paper"])
@pytest.mark.parametrize("speed", [0.0, 4000.0, 30000.0])
def test_bar_receptance_equals_direct_solve(config_dir, reading, speed):
    cfg = config.load(config_dir / "example2_sigma05.yaml", [f"galerkin.rotary_inertia={reading}"])
    st = build_structure(cfg)
    omega = np.geomspace(300.0, 60000.0, 23)
    r = st.receptance(omega[None, :], np.array([speed]))
    m, c, k, psi = st.real_system(speed)
    for j, w in enumerate(omega):
        phi = psi.T @ np.linalg.solve(-w * w * m + 1j * w * c + k, psi)
        got = np.array([[r.yy[0, j], r.yz[0, j]], [r.zy[0, j], r.zz[0, j]]])
        np.testing.assert_allclose(got, phi, rtol=1e-7, atol=1e-9 * np.abs(phi).max())


def test_rotation_creates_cross_terms(config_dir):
    cfg = config.load(config_dir / "example2_sigma05.yaml")
    st = build_structure(cfg)
    w = np.array([[2100.0]])
    r0 = st.receptance(w, np.array([0.0]))
    r1 = st.receptance(w, np.array([20000.0]))
    assert abs(r0.yz[0, 0]) < 1e-12 * abs(r0.yy[0, 0])
    assert abs(r1.yz[0, 0]) > 1e-3 * abs(r1.yy[0, 0])
    np.testing.assert_allclose(r1.zy, -r1.yz)


def test_lumped_receptance_formula(config_dir):
    cfg = config.load(config_dir / "example4_lumped.yaml")
    st = LumpedStructure(cfg.lumped)
    wn, k, z = 2 * np.pi * 389, 5.54e7, 0.04
    r = st.receptance(np.array([wn]), np.array([1000.0]))
    np.testing.assert_allclose(r.yy, 1 / (k * 2j * z))
    m, c, kk, psi = st.real_system(1000.0)
    np.testing.assert_allclose(np.sqrt(np.diag(kk) / np.diag(m)), [2 * np.pi * 389, 2 * np.pi * 348])


def _write(tmp_path, text):
    p = tmp_path / "frf.csv"
    p.write_text(text)
    return p


HEADER = "frequency_hz,yy_re,yy_im,yz_re,yz_im,zy_re,zy_im,zz_re,zz_im\n"


def test_frf_interpolation(tmp_path):
    rows = "".join(f"{f},{1e-6 * f},{-1e-6},0,0,0,0,{2e-6},0\n" for f in (100, 200, 300, 400))
    st = FrfStructure(_write(tmp_path, HEADER + rows))
    r = st.receptance(np.array([2 * np.pi * 150]), np.array([100.0]))
    np.testing.assert_allclose(r.yy, 1.5e-4 - 1e-6j)


@pytest.mark.parametrize("body,needle", [
    ("freq,yy\n1,2\n", "header must be"),
    (HEADER + "100,1,0,0,0,0,0,1,0\n300,1,0,0,0,0,0,1,0\n200,1,0,0,0,0,0,1,0\n400,1,0,0,0,0,0,1,0\n",
     "strictly increasing"),
    (HEADER + "100,1,0,0,0,0,0,1\n", "expected 9 columns"),
    (HEADER + "100,x,0,0,0,0,0,1,0\n", "not a number"),
    (HEADER + "100,1,0,0,0,0,0,1,0\n", "at least 4"),
    (HEADER + "".join(f"{f},1e300,1e300,1e300,1e300,1e300,1e300,1e300,1e300\n" for f in range(10, 50, 5)),
     r"line 2: \|yy\| = 1.41e\+300 m/N, more than any tool's compliance"),
    (HEADER + "".join(f"{f},{0.5 * f},-2,0,0,0,0,2,0\n" for f in range(10, 50, 5)),
     r"are the values in um/N or mm/N"),
    (HEADER + "".join(f"{f},0,0,0,0,0,0,0,0\n" for f in range(10, 50, 5)), "zero at every frequency"),
    (HEADER + "# measured 2026-12-01\n#\n100,1e-6,0,0,0,0,0,1e-6,0\n200,1e-6,0,0,0,0,0,1e-6,0\n"
     "150,1e-6,0,0,0,0,0,1e-6,0\n400,1e-6,0,0,0,0,0,1e-6,0\n", r"strictly increasing \(line 6\)"),
    (HEADER + "-5,1e-6,0,0,0,0,0,1e-6,0\n" + "".join(f"{f},1e-6,0,0,0,0,0,1e-6,0\n" for f in (1, 2, 3)),
     r"non-negative \(line 2\)"),
])
def test_frf_malformed(tmp_path, body, needle):
    with pytest.raises(ConfigError, match=needle):
        FrfStructure(_write(tmp_path, body))


def test_frf_with_excels_byte_order_mark_reads(tmp_path):
    rows = "".join(f"{f},{1e-6 * f},{-1e-6},0,0,0,0,{2e-6},0\n" for f in (100, 200, 300, 400))
    p = tmp_path / "frf.csv"
    p.write_text("\ufeff" + HEADER + rows, encoding="utf-8")
    st = FrfStructure(p)
    assert st.receptance(np.array([2 * np.pi * 150]), np.array([100.0])).yy == pytest.approx(1.5e-4 - 1e-6j)


def test_frf_config_resolves_relative_path(tmp_path):
    rows = "".join(f"{f},0,{-1e-6},0,0,0,0,0,{-1e-6}\n" for f in (100, 200, 300, 400))
    _write(tmp_path, HEADER + rows)
    (tmp_path / "c.yaml").write_text("frf_csv: frf.csv\n")
    cfg = config.load(tmp_path / "c.yaml")
    assert cfg.frf_csv == str(tmp_path / "frf.csv")
    assert isinstance(build_structure(cfg), FrfStructure)
