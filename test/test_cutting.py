"""Directional coefficients (eq. 32, corrected per model-notes 2) and the
time-varying matrix of eq. (16)."""

import numpy as np
import pytest

from chatter_monitor.model.config import CuttingConfig
from chatter_monitor.stability.cutting import (alpha_for, directional_matrix, directional_matrix_numeric,
                                     in_cut)


@pytest.mark.parametrize("entry,exit_", [(0, 90), (90, 180), (0, 180), (30, 150), (0, 45),
                                         (120, 180), (10, 20)])
@pytest.mark.parametrize("kr", [0.0, 0.3, 1.1])
def test_closed_form_equals_numerical_average(entry, exit_, kr):
    """Up-milling, down-milling, slotting and partial immersions."""
    c = CuttingConfig(teeth=8, Kr=kr, entry_angle_deg=entry, exit_angle_deg=exit_)
    np.testing.assert_allclose(alpha_for(c), directional_matrix_numeric(c, samples=100000),
                               atol=5e-4)


def test_paper_printed_off_diagonal_is_wrong():
    """The paper's eq. (32) prints K_r sin 2 phi off the diagonal: that would
    disagree with the average of eq. (16) (model-notes 2)."""
    c = CuttingConfig(Kr=0.3, entry_angle_deg=0, exit_angle_deg=90)
    kr, p0, p1 = 0.3, 0.0, np.pi / 2
    printed_yz = 0.5 * ((-np.sin(2 * p1) - 2 * p1 + kr * np.sin(2 * p1))
                        - (-np.sin(2 * p0) - 2 * p0 + kr * np.sin(2 * p0)))
    numeric = directional_matrix_numeric(c)
    assert abs(printed_yz - numeric[0, 1]) > 0.2
    assert abs(alpha_for(c)[0, 1] - numeric[0, 1]) < 1e-4


def test_slotting_known_values():
    """Full immersion: alpha = [[-pi Kr, -pi], [pi, -pi Kr]] (Altintas' slotting result)."""
    c = CuttingConfig(Kr=0.3, entry_angle_deg=0, exit_angle_deg=180)
    np.testing.assert_allclose(alpha_for(c), [[-0.3 * np.pi, -np.pi], [np.pi, -0.3 * np.pi]],
                               atol=1e-12)


def test_window_and_periodicity():
    c = CuttingConfig(teeth=4, entry_angle_deg=0, exit_angle_deg=90)
    assert in_cut(np.radians([45.0]), 0, np.pi / 2)[0] == 1.0
    assert in_cut(np.radians([135.0]), 0, np.pi / 2)[0] == 0.0
    theta = np.linspace(0, 2 * np.pi, 50)
    np.testing.assert_allclose(directional_matrix(theta, c),
                               directional_matrix(theta + 2 * np.pi / 4, c), atol=1e-12)
