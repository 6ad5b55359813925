"""Configuration: loading, ``--set`` overrides and validation (SI units).

A configuration describes one cutter (``bar:`` composite model, ``lumped:``
modal model or ``frf_csv:`` measured FRF), its damping and discretisation,
and optionally the cutting process (``cutting:``) and the stability-map grid
(``map:``).  Every value is checked; errors name the dotted path and value::

    bar.length: must be > 0, got -0.6
    damping.totl_ratio: unknown key (did you mean 'total_ratio'?)
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from chatter_monitor.core import yamlio
from chatter_monitor.core.errors import ConfigError

# ----------------------------------------------------------------------------
# Dataclasses (all SI: m, kg/m^3, Pa, rad/s; angles in degrees where named _deg)
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class SpecificDampingCapacities:
    """Ply specific damping capacities psi (fractions, Table 2 'eta' values)."""

    psi1: float = 0.0045
    psi2: float = 0.0422
    psi4: float = 0.0705
    psi5: float = 0.0705
    psi6: float = 0.0705


@dataclass(frozen=True)
class MaterialConfig:
    """Orthotropic ply (Table 2 defaults): density kg/m^3, moduli Pa."""

    density: float = 1446.2
    E11: float = 172.7e9
    E22: float = 7.2e9
    G12: float = 3.76e9
    nu12: float = 0.3
    sdc: SpecificDampingCapacities = field(default_factory=SpecificDampingCapacities)


@dataclass(frozen=True)
class TipMassConfig:
    """Rigid head (cutter, insert holder) at the free end x = l: mass kg, moments of
    inertia kg m^2 about a diameter (``diametral_inertia``) and about the bar axis
    (``polar_inertia``), both through the head's centre of mass taken at x = l."""

    mass: float
    diametral_inertia: float = 0.0
    polar_inertia: float = 0.0


@dataclass(frozen=True)
class BarConfig:
    """Tapered bar: length m, tip outer radius m, sigma = R_tip/R_root, layup
    (innermost ply first), wall thickness m (None: solid section), optional ply
    thickness fractions, optional tip mass (the head at x = l)."""

    length: float
    tip_outer_radius: float
    taper_ratio: float
    layup: str
    wall_thickness: float | None = None
    ply_fractions: tuple[float, ...] | None = None
    tip_mass: TipMassConfig | None = None

    @property
    def root_outer_radius(self) -> float:
        """Outer radius at the clamped end, m."""
        return self.tip_outer_radius / self.taper_ratio


@dataclass(frozen=True)
class DampingConfig:
    """Total damping ratio of mode 1 (eq. 22) and switches for each mechanism."""

    total_ratio: float = 0.01
    internal: bool = True
    external: bool = True


@dataclass(frozen=True)
class GalerkinConfig:
    """Rotary-inertia reading (model-notes 5) and quadrature order."""

    rotary_inertia: str = "energy"
    quadrature_points: int = 96


@dataclass(frozen=True)
class AnalysisConfig:
    """Speed range of the Campbell / threshold search, rad/s (None: 100 x omega_1)."""

    speed_max_rad_s: float | None = None
    campbell_points: int = 500


@dataclass(frozen=True)
class CuttingConfig:
    """Milling process: teeth, Kt and Kr (eq. 15), immersion angles in degrees."""

    teeth: int = 8
    Kt: float = 1.5e9
    Kr: float = 0.3
    entry_angle_deg: float = 0.0
    exit_angle_deg: float = 90.0


@dataclass(frozen=True)
class MapConfig:
    """Stability-map grid: spindle speeds rad/s, depth of cut m."""

    speed_min_rad_s: float = 500.0
    speed_max_rad_s: float = 60000.0
    speed_points: int = 2000
    depth_max_m: float = 0.01
    rotating_structure: bool = True  # False: bar evaluated at rest (paper's non-rotating case)


@dataclass(frozen=True)
class SpindleConfig:
    """The machine's spindle speed range, rpm (as on the machine plate: the one place a
    configuration holds rpm).  Bounds every recommended speed and, by default, the map."""

    min_rpm: float = 0.0
    max_rpm: float = 24000.0

    @property
    def min_rad_s(self) -> float:
        return self.min_rpm * 2.0 * math.pi / 60.0

    @property
    def max_rad_s(self) -> float:
        return self.max_rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class LumpedMode:
    """One modal-model mode: natural frequency Hz, modal stiffness N/m, damping ratio."""

    frequency_hz: float
    stiffness: float
    damping_ratio: float


@dataclass(frozen=True)
class LumpedConfig:
    """Lumped modal model of the tool tip in y and z (no rotation effects)."""

    y: tuple[LumpedMode, ...]
    z: tuple[LumpedMode, ...]


@dataclass(frozen=True)
class ModelConfig:
    """A whole validated configuration."""

    material: MaterialConfig = field(default_factory=MaterialConfig)
    bar: BarConfig | None = None
    lumped: LumpedConfig | None = None
    frf_csv: str | None = None
    damping: DampingConfig = field(default_factory=DampingConfig)
    galerkin: GalerkinConfig = field(default_factory=GalerkinConfig)
    modes: int = 3
    analysis: AnalysisConfig = field(default_factory=AnalysisConfig)
    cutting: CuttingConfig = field(default_factory=CuttingConfig)
    map: MapConfig = field(default_factory=MapConfig)
    spindle: SpindleConfig | None = None   # None: no machine limits given
    name: str = ""
    source: str = ""  # file the configuration came from ("" if built in code)

    @property
    def structure_kind(self) -> str:
        """'bar', 'lumped' or 'frf'."""
        if self.bar is not None:
            return "bar"
        if self.lumped is not None:
            return "lumped"
        return "frf"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON-serialisable), without ``source``."""
        d = asdict(self)
        d.pop("source", None)
        # optional sections added later are left out when absent, so the hash (and the
        # cached maps) of configurations without them stay what they were
        if d.get("spindle") is None:
            d.pop("spindle", None)
        if d.get("bar") is not None and d["bar"].get("tip_mass") is None:
            d["bar"].pop("tip_mass", None)
        return d

    def hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated configuration."""
        return config_hash(self.to_dict())


def config_hash(data: Mapping[str, Any]) -> str:
    """SHA-256 hex digest of canonical JSON (sorted keys) of ``data``."""
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


# ----------------------------------------------------------------------------
# Validation helpers
# ----------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def _check_keys(data: Any, path: str, allowed: set[str], required: set[str] = frozenset()):
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or 'config'}: must be a mapping, got {_fmt(data)}")
    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), sorted(allowed), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (allowed: {', '.join(sorted(allowed))})"
            raise ConfigError(f"{_join(path, key)}: unknown key{hint}")
    for key in sorted(required):
        if key not in data:
            raise ConfigError(f"{_join(path, key)}: missing required key")


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def _number(data: Mapping, path: str, key: str, default: Any = None, *,
            gt: float | None = None, ge: float | None = None,
            lt: float | None = None, le: float | None = None,
            required: bool = False, integer: bool = False) -> Any:
    where = _join(path, key)
    if key not in data:
        if required:
            raise ConfigError(f"{where}: missing required key")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{where}: must be {kind}, got {_fmt(value)}")
    if integer:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{where}: must be an integer, got {_fmt(value)}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {_fmt(value)}")
    if gt is not None and not value > gt:
        raise ConfigError(f"{where}: must be > {gt:g}, got {_fmt(value)}")
    if ge is not None and not value >= ge:
        raise ConfigError(f"{where}: must be >= {ge:g}, got {_fmt(value)}")
    if lt is not None and not value < lt:
        raise ConfigError(f"{where}: must be < {lt:g}, got {_fmt(value)}")
    if le is not None and not value <= le:
        raise ConfigError(f"{where}: must be <= {le:g}, got {_fmt(value)}")
    return value


def _bool(data: Mapping, path: str, key: str, default: bool) -> bool:
    if key not in data:
        return default
    value = data[key]
    if not isinstance(value, bool):
        raise ConfigError(f"{_join(path, key)}: must be true or false, got {_fmt(value)}")
    return value


def _choice(data: Mapping, path: str, key: str, default: str, choices: tuple[str, ...]) -> str:
    if key not in data:
        return default
    value = data[key]
    if value not in choices:
        raise ConfigError(f"{_join(path, key)}: must be one of {', '.join(choices)}, got {_fmt(value)}")
    return value


def _section(data: Mapping, key: str) -> Mapping:
    value = data.get(key)
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}: must be a mapping, got {_fmt(value)}")
    return value


# ----------------------------------------------------------------------------
# Sections
# ----------------------------------------------------------------------------

TOP_KEYS = {"name", "description", "material", "bar", "lumped", "frf_csv", "damping",
            "galerkin", "modes", "analysis", "cutting", "map", "spindle"}


def _material(data: Mapping) -> MaterialConfig:
    p = "material"
    _check_keys(data, p, {"density", "E11", "E22", "G12", "nu12", "sdc"})
    d = MaterialConfig()
    sdc_raw = data.get("sdc", {}) or {}
    _check_keys(sdc_raw, "material.sdc", {"psi1", "psi2", "psi4", "psi5", "psi6"})
    base = SpecificDampingCapacities()
    sdc = SpecificDampingCapacities(**{
        k: _number(sdc_raw, "material.sdc", k, getattr(base, k), ge=0.0, lt=1.0)
        for k in ("psi1", "psi2", "psi4", "psi5", "psi6")})
    m = MaterialConfig(
        density=_number(data, p, "density", d.density, gt=0),
        E11=_number(data, p, "E11", d.E11, gt=0),
        E22=_number(data, p, "E22", d.E22, gt=0),
        G12=_number(data, p, "G12", d.G12, gt=0),
        nu12=_number(data, p, "nu12", d.nu12, ge=0),
        sdc=sdc,
    )
    if m.nu12 ** 2 * m.E22 / m.E11 >= 1.0:
        raise ConfigError(f"material.nu12: {m.nu12} makes the ply stiffness indefinite "
                          f"(nu12^2 E22/E11 must be < 1)")
    return m


def _bar(data: Mapping) -> BarConfig:
    from chatter_monitor.model.laminate import parse_layup  # local: laminate imports errors only

    p = "bar"
    _check_keys(data, p, {"length", "tip_outer_radius", "taper_ratio", "layup",
                          "wall_thickness", "ply_fractions", "tip_mass"},
                {"length", "tip_outer_radius", "taper_ratio", "layup"})
    length = _number(data, p, "length", gt=0, required=True)
    r_tip = _number(data, p, "tip_outer_radius", gt=0, required=True)
    sigma = _number(data, p, "taper_ratio", gt=0, le=10.0, required=True)
    layup = data["layup"]
    if not isinstance(layup, str):
        raise ConfigError(f"bar.layup: must be a string such as \"[0]_16\", got {_fmt(layup)}")
    plies = parse_layup(layup, where="bar.layup")
    wall = _number(data, p, "wall_thickness", None, gt=0)
    r_min = min(r_tip, r_tip / sigma)
    if wall is not None and wall >= r_min:
        raise ConfigError(f"bar.wall_thickness: must be < the smallest outer radius "
                          f"({r_min:g} m), got {wall}; omit it for a solid section")
    fractions = data.get("ply_fractions")
    if fractions is not None:
        if (not isinstance(fractions, list) or len(fractions) != len(plies)
                or not all(isinstance(f, (int, float)) and not isinstance(f, bool) and f > 0
                           for f in fractions)):
            raise ConfigError(f"bar.ply_fractions: must be a list of {len(plies)} positive "
                              f"numbers (one per ply), got {_fmt(fractions)}")
        total = float(sum(fractions))
        fractions = tuple(float(f) / total for f in fractions)
    tip = None
    if data.get("tip_mass") is not None:
        tm = data["tip_mass"]
        tp = "bar.tip_mass"
        _check_keys(tm, tp, {"mass", "diametral_inertia", "polar_inertia"}, {"mass"})
        tip = TipMassConfig(mass=_number(tm, tp, "mass", gt=0, required=True),
                            diametral_inertia=_number(tm, tp, "diametral_inertia", 0.0, ge=0),
                            polar_inertia=_number(tm, tp, "polar_inertia", 0.0, ge=0))
    return BarConfig(length=length, tip_outer_radius=r_tip, taper_ratio=sigma,
                     layup=layup, wall_thickness=wall, ply_fractions=fractions, tip_mass=tip)


def _spindle(data: Mapping) -> SpindleConfig:
    p = "spindle"
    _check_keys(data, p, {"min_rpm", "max_rpm"}, {"max_rpm"})
    s = SpindleConfig(min_rpm=_number(data, p, "min_rpm", 0.0, ge=0),
                      max_rpm=_number(data, p, "max_rpm", gt=0, required=True))
    if not s.max_rpm > s.min_rpm:
        raise ConfigError(f"spindle.max_rpm: must be > min_rpm ({s.min_rpm:g}), got {s.max_rpm:g}")
    return s


def _lumped(data: Mapping) -> LumpedConfig:
    _check_keys(data, "lumped", {"y", "z"}, {"y", "z"})
    out = {}
    for axis in ("y", "z"):
        modes = data[axis]
        path = f"lumped.{axis}"
        if not isinstance(modes, list) or not modes:
            raise ConfigError(f"{path}: must be a non-empty list of modes, got {_fmt(modes)}")
        parsed = []
        for i, mode in enumerate(modes):
            mp = f"{path}[{i}]"
            _check_keys(mode, mp, {"frequency_hz", "stiffness", "damping_ratio"},
                        {"frequency_hz", "stiffness", "damping_ratio"})
            parsed.append(LumpedMode(
                frequency_hz=_number(mode, mp, "frequency_hz", gt=0, required=True),
                stiffness=_number(mode, mp, "stiffness", gt=0, required=True),
                damping_ratio=_number(mode, mp, "damping_ratio", gt=0, lt=1, required=True)))
        out[axis] = tuple(parsed)
    return LumpedConfig(**out)


def validate(raw: Any, source: str = "", base_dir: str | Path | None = None) -> ModelConfig:
    """Validate a raw mapping (as loaded from YAML) into a :class:`ModelConfig`."""
    if raw is None:
        raw = {}
    _check_keys(raw, "", TOP_KEYS)
    kinds = [k for k in ("bar", "lumped", "frf_csv") if raw.get(k) is not None]
    if len(kinds) != 1:
        got = ", ".join(kinds) if kinds else "none"
        raise ConfigError(f"config: exactly one of bar, lumped, frf_csv is required, got {got}")

    material = _material(_section(raw, "material"))
    bar = _bar(_section(raw, "bar")) if "bar" in kinds else None
    lumped = _lumped(_section(raw, "lumped")) if "lumped" in kinds else None
    frf = None
    if "frf_csv" in kinds:
        frf = raw["frf_csv"]
        if not isinstance(frf, str) or not frf:
            raise ConfigError(f"frf_csv: must be a file path, got {_fmt(frf)}")
        fp = Path(frf)
        if not fp.is_absolute() and base_dir is not None:
            fp = Path(base_dir) / fp
        frf = str(fp)

    dm = _section(raw, "damping")
    _check_keys(dm, "damping", {"total_ratio", "internal", "external"})
    damping = DampingConfig(
        total_ratio=_number(dm, "damping", "total_ratio", 0.01, gt=0, lt=1),
        internal=_bool(dm, "damping", "internal", True),
        external=_bool(dm, "damping", "external", True))

    gk = _section(raw, "galerkin")
    _check_keys(gk, "galerkin", {"rotary_inertia", "quadrature_points"})
    galerkin = GalerkinConfig(
        rotary_inertia=_choice(gk, "galerkin", "rotary_inertia", "energy", ("energy", "paper")),
        quadrature_points=_number(gk, "galerkin", "quadrature_points", 96, ge=16, le=2000,
                                  integer=True))

    modes = _number(raw, "", "modes", 3, ge=1, le=12, integer=True)

    an = _section(raw, "analysis")
    _check_keys(an, "analysis", {"speed_max_rad_s", "campbell_points"})
    analysis = AnalysisConfig(
        speed_max_rad_s=_number(an, "analysis", "speed_max_rad_s", None, gt=0),
        campbell_points=_number(an, "analysis", "campbell_points", 500, ge=2, le=200000,
                                integer=True))

    ct = _section(raw, "cutting")
    _check_keys(ct, "cutting", {"teeth", "Kt", "Kr", "entry_angle_deg", "exit_angle_deg"})
    cutting = CuttingConfig(
        teeth=_number(ct, "cutting", "teeth", 8, ge=1, le=100, integer=True),
        Kt=_number(ct, "cutting", "Kt", 1.5e9, gt=0),
        Kr=_number(ct, "cutting", "Kr", 0.3, ge=0),
        entry_angle_deg=_number(ct, "cutting", "entry_angle_deg", 0.0, ge=0, le=180),
        exit_angle_deg=_number(ct, "cutting", "exit_angle_deg", 90.0, ge=0, le=180))
    if not cutting.exit_angle_deg > cutting.entry_angle_deg:
        raise ConfigError(f"cutting.exit_angle_deg: must be > entry_angle_deg "
                          f"({cutting.entry_angle_deg:g}), got {cutting.exit_angle_deg:g}")

    spindle = _spindle(_section(raw, "spindle")) if raw.get("spindle") is not None else None
    mp = _section(raw, "map")
    _check_keys(mp, "map", {"speed_min_rad_s", "speed_max_rad_s", "speed_points", "depth_max_m",
                            "rotating_structure"})
    speed_min_default, speed_max_default = map_speed_defaults(spindle)
    grid = MapConfig(
        speed_min_rad_s=_number(mp, "map", "speed_min_rad_s", speed_min_default, gt=0),
        speed_max_rad_s=_number(mp, "map", "speed_max_rad_s", speed_max_default, gt=0),
        speed_points=_number(mp, "map", "speed_points", 2000, ge=2, le=200000, integer=True),
        depth_max_m=_number(mp, "map", "depth_max_m", 0.01, gt=0, le=1.0),
        rotating_structure=_bool(mp, "map", "rotating_structure", True))
    if not grid.speed_max_rad_s > grid.speed_min_rad_s:
        raise ConfigError(f"map.speed_max_rad_s: must be > speed_min_rad_s "
                          f"({grid.speed_min_rad_s:g}), got {grid.speed_max_rad_s:g}")

    name = raw.get("name", "") or ""
    if not isinstance(name, str):
        raise ConfigError(f"name: must be a string, got {_fmt(name)}")
    return ModelConfig(material=material, bar=bar, lumped=lumped, frf_csv=frf, damping=damping,
                       galerkin=galerkin, modes=modes, analysis=analysis, cutting=cutting,
                       map=grid, spindle=spindle, name=name, source=source)


def map_speed_defaults(spindle: SpindleConfig | None) -> tuple[float, float]:
    """Default map speed range, rad/s: the spindle's range when one is given (a map
    that starts at the spindle's minimum covers every speed the machine can run;
    a minimum of 0 rpm starts the map at 1 % of the maximum, since the lobes
    crowd towards zero speed), else 500-60000 rad/s."""
    if spindle is None:
        return 500.0, 60000.0
    low = spindle.min_rad_s if spindle.min_rpm > 0 else 0.01 * spindle.max_rad_s
    return low, spindle.max_rad_s


def apply_overrides(raw: Any, overrides: list[str]) -> dict:
    """Apply ``dotted.key=value`` overrides (values parsed as YAML) to a raw mapping."""
    data = copy.deepcopy(raw) if raw is not None else {}
    if not isinstance(data, dict):
        raise ConfigError(f"config: must be a mapping, got {_fmt(data)}")
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected dotted.key=value")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"--set {item}: empty key component in {key!r}")
        node = data
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(f"--set {item}: {'.'.join(parts[:i + 1])} is not a mapping")
            node = nxt
        if parts[-1] == "layup":   # layup notation is not YAML: keep the text as written
            node[parts[-1]] = text.strip().strip("'\"")
        else:
            node[parts[-1]] = yamlio.parse_scalar(text)
    return data


def load(path: str | Path, overrides: list[str] | None = None) -> ModelConfig:
    """Load, override and validate a configuration file."""
    p = Path(path)
    raw = yamlio.load_file(p)
    raw = apply_overrides(raw, overrides or [])
    try:
        return validate(raw, source=str(p), base_dir=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def from_dict(raw: Mapping[str, Any], overrides: list[str] | None = None) -> ModelConfig:
    """Validate an in-memory mapping (tests, programmatic use)."""
    return validate(apply_overrides(dict(raw), overrides or []))


def reconstruct(data: Mapping[str, Any]) -> ModelConfig:
    """Rebuild a ModelConfig from :meth:`ModelConfig.to_dict` output (map files)."""
    raw = json.loads(json.dumps(dict(data)))
    for key in ("material", "damping", "galerkin", "analysis", "cutting", "map", "spindle"):
        if raw.get(key) is None:
            raw.pop(key, None)
    if raw.get("bar"):
        bar = raw["bar"]
        for k in ("wall_thickness", "ply_fractions", "tip_mass"):
            if bar.get(k) is None:
                bar.pop(k, None)
        if "ply_fractions" in bar:
            bar["ply_fractions"] = list(bar["ply_fractions"])
    for k in ("bar", "lumped", "frf_csv"):
        if raw.get(k) is None:
            raw.pop(k, None)
    if raw.get("analysis", {}).get("speed_max_rad_s") is None:
        raw.get("analysis", {}).pop("speed_max_rad_s", None)
    return validate(raw)


