"""Regenerative cutting stability (pure numpy/scipy): directional coefficients, tip receptance,
stability lobes and the map file, and the time-domain simulation that checks them."""
