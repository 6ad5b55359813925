"""A small hand-built stability map shared by the evaluator and node tests (SI units).

Grid 100..2000 rad/s every 100 rad/s, depth_max 5 mm, system threshold 1800 rad/s:
a classical lobe from 1 mm almost everywhere, a pocket (stable to 3 mm) at
1000-1200 rad/s, a deep lobe from 0.85 mm at 1500 rad/s, and above the threshold
the high-speed region [0, 0.5 mm] under a lobe from 1 mm.
"""

import numpy as np

from chatter_monitor.stability.stability_map import StabilityMap

MM = 1e-3


def make_map(threshold: float | None = 1800.0) -> StabilityMap:
    speeds = np.arange(100.0, 2001.0, 100.0)
    intervals = []
    for s in speeds:
        if s >= 1800:
            intervals.append([[0.0, 0.5 * MM], [1.0 * MM, 5.0 * MM]])
        elif 1000 <= s <= 1200:
            intervals.append([[3.0 * MM, 5.0 * MM]])
        elif s == 1500:
            intervals.append([[0.85 * MM, 3.1 * MM]])
        else:
            intervals.append([[1.0 * MM, 5.0 * MM]])
    return StabilityMap(speeds=speeds, depth_max=5.0 * MM, intervals=intervals,
                        system_threshold=threshold, config_hash="test")
