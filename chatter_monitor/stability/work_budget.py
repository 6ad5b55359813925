"""How long a stability map will take, estimated before it is computed, and the limit.

The configuration schema bounds each key (``map.speed_points`` <= 200 000,
``modes`` <= 12, 50 lumped modes per axis, ...), but the cost is their product:
200 000 speeds with ``modes: 12`` would take about 1.7 hours, with
``map.method: sd`` and ``steps_in_cut: 200`` days.  :func:`check` refuses,
before any work, a map whose estimate exceeds :data:`MAX_MAP_SECONDS`, naming
the keys that drive the cost.  So the slowest configuration accepted finishes
in about :data:`MAX_MAP_SECONDS` on the reference machine (2 cores shared with
other work; ``test/benchmarks/bench_work_budget.py`` prints estimate and
measurement side by side).

Cost model (per grid speed, measured on example2_sigma05 and a lumped model):

* zero-order (``zoa``): ``0.2 ms + 0.21 ms x n`` with ``n`` the structure's
  degrees of freedom (2 x modes for a bar, the number of lumped modes in y and z);
* semi-discretisation (``sd``): ``0.1 s x (n / 24) x (depth_points / 28) x
  (steps_in_cut / 10) ** 2.3`` on top of the zero-order pass;
* the argument-principle check of every ``verify_every``-th speed (default 50):
  ``55 ms x n`` per checked speed (it dominates the zero-order map);
* the bar's Campbell / threshold search: ``0.3 ms x (n / 24)`` per Campbell point;
* 1.5 s fixed (model assembly, thresholds' root search, lobe curves).
"""

from __future__ import annotations

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.model.config import ModelConfig

#: Longest estimated map computation accepted, s.
MAX_MAP_SECONDS = 900.0


def degrees_of_freedom(cfg: ModelConfig) -> int:
    """Degrees of freedom of the structure in the cost model (FRF: 4)."""
    if cfg.bar is not None:
        return 2 * cfg.modes
    if cfg.lumped is not None:
        return len(cfg.lumped.y) + len(cfg.lumped.z)
    return 4


def estimate_seconds(cfg: ModelConfig, method: str = "zoa", verify_every: int = 50) -> float:
    """Estimated wall time of :func:`~chatter_monitor.stability.lobes.compute_map`, s."""
    n = degrees_of_freedom(cfg)
    grid = cfg.map
    per_point = 0.2e-3 + 0.21e-3 * n
    if verify_every:
        per_point += 55e-3 * n / verify_every
    if method == "sd":
        steps = getattr(grid, "steps_in_cut", 10)
        depths = getattr(grid, "depth_points", 28)
        per_point += 0.1 * (n / 24.0) * (depths / 28.0) * (steps / 10.0) ** 2.3
    total = 1.5 + per_point * grid.speed_points
    if cfg.bar is not None:
        total += 0.3e-3 * (n / 24.0) * cfg.analysis.campbell_points
    return total


def check(cfg: ModelConfig, method: str = "zoa", verify_every: int = 50) -> float:
    """The estimate, s; a ConfigError naming the keys when it exceeds :data:`MAX_MAP_SECONDS`."""
    seconds = estimate_seconds(cfg, method, verify_every)
    if seconds > MAX_MAP_SECONDS:
        keys = ["map.speed_points", "modes" if cfg.bar is not None else "lumped modes"]
        if method == "sd":
            keys += ["map.steps_in_cut", "map.depth_points"]
        if cfg.bar is not None:
            keys.append("analysis.campbell_points")
        raise ConfigError(f"{', '.join(keys)}: the map would take about {seconds:.0f} s "
                          f"({method}, {cfg.map.speed_points} speeds), more than the "
                          f"{MAX_MAP_SECONDS:.0f} s allowed; reduce one of them")
    return seconds
