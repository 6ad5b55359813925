"""Structural model of the cutter bar (pure numpy/scipy): configuration, materials, laminate,
section, Galerkin discretisation, damping calibration and the rotor (Campbell, thresholds)."""
