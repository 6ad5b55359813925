"""The result of evaluating one operating point: what the node publishes,
records and shows.  Shared by the evaluator, the ROS node, the MCAP and
Rerun recorders and the offline bag tools (no ROS import).

Levels follow ``diagnostic_msgs/DiagnosticStatus``: OK=0, WARN=1, ERROR=2, STALE=3.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}

STABLE = "stable"                    # OK
NEAR_LIMIT = "near_limit"            # WARN: stable, depth margin below warn_margin
CHATTER = "chatter"                  # ERROR: inside an unstable depth interval
NEAR_THRESHOLD = "near_threshold"    # WARN: speed above threshold_warn_fraction * threshold
ABOVE_THRESHOLD = "above_threshold"  # ERROR: above the system instability threshold
STALE_INPUT = "stale"                # STALE: no input within stale_timeout_s
INVALID_INPUT = "invalid_input"      # ERROR: NaN, inf, negative or beyond the map's range

VERDICT_LEVEL = {STABLE: OK, NEAR_LIMIT: WARN, CHATTER: ERROR, NEAR_THRESHOLD: WARN,
                 ABOVE_THRESHOLD: ERROR, STALE_INPUT: STALE, INVALID_INPUT: ERROR}
VERDICTS = tuple(VERDICT_LEVEL)

# From the vibration signal (issue 9, monitor/fusion.py): measured chatter is an ERROR
# whatever the model says; it is not a verdict of the map, so VERDICTS keeps the model's.
CHATTER_DETECTED = "chatter_detected"  # ERROR: the signal shows regenerative chatter
SIGNAL_VERDICT_LEVEL = {CHATTER_DETECTED: ERROR}
#: model_mismatch kinds (the flag on the vibration status)
MISMATCH_UNPREDICTED = "chatter_measured_where_map_stable"
MISMATCH_NOT_MEASURED = "clean_signal_inside_predicted_lobe"


@dataclass(frozen=True)
class Evaluation:
    """One verdict with its numbers (SI: rad/s, m; margins are fractions).

    depth_margin = (limit_depth - depth) / limit_depth (negative inside a lobe);
    threshold_margin = (threshold - speed) / threshold.
    Fields that do not apply (no threshold, invalid input) are None.
    """

    verdict: str
    level: int
    message: str
    spindle_speed_rad_s: float | None
    depth_of_cut_m: float | None
    limit_depth_m: float | None
    depth_margin: float | None
    instability_threshold_rad_s: float | None
    threshold_margin: float | None
    recommended_spindle_speed_rad_s: float | None
    stamp_ns: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def stability_margin(ev: Evaluation) -> float:
    """The ``~/stability_margin`` value: min(depth_margin, threshold_margin) over those
    that apply; NaN if none, or when the input is invalid or stale (no operating
    point to judge)."""
    if ev.verdict in (INVALID_INPUT, STALE_INPUT):
        return float("nan")
    margins = [m for m in (ev.depth_margin, ev.threshold_margin) if m is not None]
    return min(margins) if margins else float("nan")
