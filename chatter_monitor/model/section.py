"""Tapered laminated circular section: distributed properties along the bar.

R(x) = [1 - (1 - sigma) x / l] R_root with sigma = R_tip / R_root (section 2.1);
the bar narrows toward the free end when sigma < 1.  A solid section has its
plies sharing the radius; a tube (``wall_thickness``) has them sharing the wall.
All quantities SI: m, kg/m, kg m, m^4, N m^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chatter_monitor.model.config import BarConfig, MaterialConfig
from chatter_monitor.model.laminate import parse_layup
from chatter_monitor.model.materials import damping_stiffness_11, qbar11


@dataclass(frozen=True)
class SectionProperties:
    """Distributed properties at the stations ``x`` (m)."""

    x: np.ndarray
    outer_radius: np.ndarray      # R(x), m
    mass_per_length: np.ndarray   # m(x), eq. (2), kg/m
    rotary_inertia: np.ndarray    # I_m(x), eq. (2), kg m (per unit length)
    area_moment: np.ndarray       # I(x), m^4
    bending_stiffness: np.ndarray  # D11(x), eq. (4), N m^2
    damping_stiffness: np.ndarray  # D11^I(x), eq. (27), N m^2


class TaperedLaminatedBar:
    """Geometry + layup of the cutter bar; evaluates section properties."""

    def __init__(self, bar: BarConfig, material: MaterialConfig):
        self.bar = bar
        self.material = material
        self.angles_deg = np.array(parse_layup(bar.layup, where="bar.layup"))
        n = len(self.angles_deg)
        frac = np.full(n, 1.0 / n) if bar.ply_fractions is None else np.asarray(bar.ply_fractions)
        self.ply_fractions = frac
        self.ply_qbar11 = np.array([qbar11(material, a) for a in self.angles_deg])
        self.ply_damping11 = np.array([damping_stiffness_11(material, a) for a in self.angles_deg])

    @property
    def length(self) -> float:
        return self.bar.length

    def outer_radius(self, x: np.ndarray) -> np.ndarray:
        """R(x) in m."""
        b = self.bar
        return (1.0 - (1.0 - b.taper_ratio) * np.asarray(x) / b.length) * b.root_outer_radius

    def ply_radii(self, x: np.ndarray) -> np.ndarray:
        """Ply interface radii r_1 .. r_{M+1} at each x, shape (len(x), M+1), m."""
        r_out = self.outer_radius(x)
        if self.bar.wall_thickness is None:
            r_in = np.zeros_like(r_out)
        else:
            r_in = r_out - self.bar.wall_thickness
        edges = np.concatenate([[0.0], np.cumsum(self.ply_fractions)])
        edges[-1] = 1.0
        return r_in[:, None] + (r_out - r_in)[:, None] * edges[None, :]

    def properties(self, x: np.ndarray) -> SectionProperties:
        """Eqs. (2), (4), (27) ply by ply at stations x."""
        x = np.asarray(x, dtype=float)
        r = self.ply_radii(x)
        d2 = np.diff(r ** 2, axis=1)
        d4 = np.diff(r ** 4, axis=1)
        rho = self.material.density
        return SectionProperties(
            x=x,
            outer_radius=r[:, -1],
            mass_per_length=np.pi * rho * d2.sum(axis=1),
            rotary_inertia=0.25 * np.pi * rho * d4.sum(axis=1),
            area_moment=0.25 * np.pi * d4.sum(axis=1),
            bending_stiffness=0.25 * np.pi * d4 @ self.ply_qbar11,
            damping_stiffness=0.25 * np.pi * d4 @ self.ply_damping11,
        )
