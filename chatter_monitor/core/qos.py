"""The one QoS model: a publisher's offered profile as rosbag2 stores it (no ROS import).

Used for the monitor's topic table (:mod:`chatter_monitor.monitor.outputs`), the
``offered_qos_profiles`` the MCAP recorder and the bag writer store, the profiles read
back from a bag's ``metadata.yaml`` (versions 4-9), and -- in :mod:`chatter_monitor.ros`
only -- the rclpy QoSProfile of a publisher or subscription.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from chatter_monitor.core.errors import BagError, ConfigError

#: RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec)
INFINITE = (9223372036, 854775807)
_NAMES = {   # policy -> names, and the enum numbers metadata versions <= 8 stored
    "history": {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"},
    "reliability": {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                    4: "best_available"},
    "durability": {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
                   4: "best_available"},
    "liveliness": {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
                   5: "best_available"},
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


@dataclass(frozen=True)
class Qos:
    """One QoS profile, policy names lower-case; defaults are rclpy's default publisher
    profile (reliable, volatile, keep_last 10).  Durations are (sec, nsec): (0, 0) is the
    RMW default and :data:`INFINITE` infinite, as in rosbag2's own files."""

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 10
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_dict(self) -> dict[str, Any]:
        """The profile as a rosbag2 (metadata version 9) mapping."""
        d: dict[str, Any] = {"history": self.history, "depth": int(self.depth),
                             "reliability": self.reliability, "durability": self.durability}
        for key in ("deadline", "lifespan"):
            d[key] = {"sec": int(getattr(self, key)[0]), "nsec": int(getattr(self, key)[1])}
        d["liveliness"] = self.liveliness
        sec, nsec = self.liveliness_lease_duration
        d["liveliness_lease_duration"] = {"sec": int(sec), "nsec": int(nsec)}
        d["avoid_ros_namespace_conventions"] = bool(self.avoid_ros_namespace_conventions)
        return d

    def yaml(self) -> str:
        """``offered_qos_profiles`` of one publisher (a one-item YAML list), as rosbag2 Jazzy
        writes it in an MCAP channel's metadata; ConfigError for a policy name it does not know."""
        for key in _NAMES:
            if getattr(self, key) not in _NAMES[key].values():
                raise ConfigError(f"qos {key}: {getattr(self, key)!r} is not one of "
                                  f"{', '.join(_NAMES[key].values())}")
        import yaml
        return yaml.safe_dump([self.to_dict()], sort_keys=False, default_flow_style=False).rstrip()

    @classmethod
    def from_dict(cls, d: Any, source: str) -> "Qos":
        """A profile of a bag's ``metadata.yaml`` (names, or the enum numbers of versions <= 8)."""
        if not isinstance(d, dict):
            raise BagError(f"{source}: offered_qos_profiles entry is not a mapping")
        values: dict[str, Any] = {}
        for key, names in _NAMES.items():
            v = d.get(key, getattr(cls, key))
            values[key] = (names.get(v, "unknown") if isinstance(v, int) and not isinstance(v, bool)
                           else str(v).lower())
        for key in _DURATIONS:
            v = d.get(key)
            try:
                values[key] = getattr(cls, key) if v is None else (int(v["sec"]), int(v["nsec"]))
            except (KeyError, TypeError, ValueError):
                raise BagError(f"{source}: offered_qos_profiles {key} must have sec and nsec") from None
        try:
            values["depth"] = int(d.get("depth", 0))
        except (TypeError, ValueError):
            raise BagError(f"{source}: offered_qos_profiles depth {str(d.get('depth'))[:40]!r} "
                           f"is not an integer") from None
        values["avoid_ros_namespace_conventions"] = bool(d.get("avoid_ros_namespace_conventions",
                                                               False))
        return cls(**values)


def parse_qos_list(value: Any, source: str) -> list[Qos]:
    """offered_qos_profiles as a YAML list (version 9) or a YAML string (versions 4-8)."""
    from chatter_monitor.core import yamlio
    if value in (None, "", []):
        return []
    if isinstance(value, str):
        try:       # bounded: aliases, depth and size are limited (core/yamlio)
            value = yamlio.loads(value, source=source, error=BagError)
        except BagError:
            raise BagError(f"{source}: offered_qos_profiles is not valid YAML") from None
        if value is None:
            return []
    if not isinstance(value, list):
        raise BagError(f"{source}: offered_qos_profiles must be a list")
    return [Qos.from_dict(d, source) for d in value]


__all__ = ["Qos", "INFINITE", "parse_qos_list"]
