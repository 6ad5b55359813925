"""Configuration: ONE schema, loading, ``--set`` overrides, validation and dump (SI units).

A configuration describes one cutter (``bar:`` composite model, ``lumped:``
modal model or ``frf_csv:`` measured FRF), its damping and discretisation,
and optionally the cutting process (``cutting:``) and the stability-map grid
(``map:``).

The schema is the dataclasses below and nothing else: each field carries, in
its metadata, a :class:`Key` -- type, hard (physical) limits, a plausible
range with its unit, a description -- and the dataclass default is the one
default.  :func:`validate` walks that schema, :meth:`ModelConfig.to_dict` /
:func:`dump` write it back, and ``validate(cfg.to_dict()) == cfg`` (load and
dump are symmetric; ``null`` means "absent" for optional keys).
:func:`schema_rows` lists every key for documentation.  To add a key, add one
field with ``key(...)`` (a cross-key rule goes into the section's check in
``_CHECKS``).

Every error is one line naming the dotted path, the rule and the value
(values are shortened, never formatted unbounded)::

    bar.length: must be > 0, got -0.6
    cutting.Kt: must be within the plausible range 1e+07 to 2e+10 Pa, got 1e+300
    damping.totl_ratio: unknown key (did you mean 'total_ratio'?)
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import json
import math
from dataclasses import MISSING, asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from chatter_monitor.core import yamlio
from chatter_monitor.core.text import short
from chatter_monitor.core.errors import ConfigError

#: Most plies a layup may expand to (a real tube has tens; 10**10 would be a petabyte).
MAX_PLIES = 1000
#: Most modes per axis of a lumped model.
MAX_LUMPED_MODES = 50
#: Longest free-text value (name, layup string), characters.
MAX_TEXT = 200


@dataclass(frozen=True)
class Key:
    """Schema entry of one configuration key.

    kind: 'float', 'int', 'bool', 'choice', 'str', 'layup', 'fractions', 'path'
    gt/ge/lt/le: hard limits (outside them the value has no physical meaning)
    plausible: inclusive (low, high) range in ``unit`` for a real cutter/process
    optional: ``null`` (or absence) means "not set"; required: must be given
    """

    kind: str
    unit: str = ""
    description: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    plausible: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()
    optional: bool = False
    required: bool = False
    omit_default: bool = False   # left out of to_dict() at its default (keys added later keep old hashes)


@dataclass(frozen=True)
class Section:
    """Schema entry of a nested section (``cls``) or of a list of them (``many``)."""

    cls: type
    description: str = ""
    optional: bool = False
    required: bool = False
    many: int = 0          # > 0: a non-empty list of at most ``many`` entries (tuple)
    omit_default: bool = False


def key(default: Any = MISSING, kind: str = "float", **spec: Any):
    """A dataclass field whose metadata is its :class:`Key` (the default is ``default``)."""
    meta = {"schema": Key(kind, **spec)}
    return field(metadata=meta) if default is MISSING else field(default=default, metadata=meta)


def section(cls: type, *, optional: bool = False, required: bool = False,
            many: int = 0, omit_default: bool = False, description: str = ""):
    """A dataclass field holding a nested section (default: the section's defaults;
    ``optional``: None unless given)."""
    meta = {"schema": Section(cls, description, optional, required, many, omit_default)}
    if optional or required or many:
        return field(default=None, metadata=meta)
    return field(default_factory=cls, metadata=meta)


# ----------------------------------------------------------------------------
# The schema (all SI: m, kg/m^3, Pa, rad/s; angles in degrees where named _deg)
# ----------------------------------------------------------------------------

_PSI = dict(ge=0.0, lt=1.0, plausible=(0.0, 0.9), unit="",
            description="ply specific damping capacity (fraction of energy lost per cycle)")


@dataclass(frozen=True)
class SpecificDampingCapacities:
    """Ply specific damping capacities psi (fractions, Table 2 'eta' values)."""

    psi1: float = key(0.0045, **_PSI)
    psi2: float = key(0.0422, **_PSI)
    psi4: float = key(0.0705, **_PSI)
    psi5: float = key(0.0705, **_PSI)
    psi6: float = key(0.0705, **_PSI)


@dataclass(frozen=True)
class MaterialConfig:
    """Orthotropic ply (Table 2 defaults): density kg/m^3, moduli Pa."""

    density: float = key(1446.2, gt=0, plausible=(100.0, 25000.0), unit="kg/m^3",
                         description="ply density")
    E11: float = key(172.7e9, gt=0, plausible=(1e8, 1.5e12), unit="Pa",
                     description="fibre-direction Young's modulus")
    E22: float = key(7.2e9, gt=0, plausible=(1e8, 1.5e12), unit="Pa",
                     description="transverse Young's modulus")
    G12: float = key(3.76e9, gt=0, plausible=(1e7, 1e12), unit="Pa",
                     description="in-plane shear modulus")
    nu12: float = key(0.3, ge=0, plausible=(0.0, 0.9), unit="",
                      description="major Poisson ratio")
    sdc: SpecificDampingCapacities = section(SpecificDampingCapacities,
                                             description="specific damping capacities")


@dataclass(frozen=True)
class TipMassConfig:
    """Rigid head (cutter, insert holder) at the free end x = l: mass kg, moments of
    inertia kg m^2 about a diameter (``diametral_inertia``) and about the bar axis
    (``polar_inertia``), both through the head's centre of mass taken at x = l."""

    mass: float = key(gt=0, plausible=(1e-4, 500.0), unit="kg", required=True,
                      description="head mass")
    diametral_inertia: float = key(0.0, ge=0, plausible=(0.0, 100.0), unit="kg m^2",
                                   description="head inertia about a diameter")
    polar_inertia: float = key(0.0, ge=0, plausible=(0.0, 100.0), unit="kg m^2",
                               description="head inertia about the bar axis")


@dataclass(frozen=True)
class BarConfig:
    """Tapered bar: length m, tip outer radius m, sigma = R_tip/R_root, layup
    (innermost ply first), wall thickness m (None: solid section), optional ply
    thickness fractions, optional tip mass (the head at x = l)."""

    length: float = key(gt=0, plausible=(0.005, 5.0), unit="m", required=True,
                        description="overhang from the clamp to the tip")
    tip_outer_radius: float = key(gt=0, plausible=(5e-4, 0.5), unit="m", required=True,
                                  description="outer radius at the free (tool) end")
    taper_ratio: float = key(gt=0, le=10.0, plausible=(0.1, 10.0), unit="", required=True,
                             description="sigma = R_tip / R_root")
    layup: str = key(kind="layup", required=True,
                     description=f"ply angles, innermost first, e.g. [±0]_8 (at most {MAX_PLIES} plies)")
    wall_thickness: float | None = key(None, gt=0, plausible=(1e-4, 0.5), unit="m", optional=True,
                                       description="tube wall; null: solid section")
    ply_fractions: tuple[float, ...] | None = key(None, kind="fractions", optional=True,
                                                  description="relative ply thicknesses, one per ply")
    tip_mass: TipMassConfig | None = section(TipMassConfig, optional=True, omit_default=True,
                                             description="rigid head at the tip")

    @property
    def root_outer_radius(self) -> float:
        """Outer radius at the clamped end, m."""
        return self.tip_outer_radius / self.taper_ratio


@dataclass(frozen=True)
class DampingConfig:
    """Total damping ratio of mode 1 (eq. 22) and switches for each mechanism."""

    total_ratio: float = key(0.01, gt=0, lt=1, plausible=(1e-5, 0.5), unit="",
                             description="total damping ratio zeta of mode 1 (eq. 22)")
    internal: bool = key(True, kind="bool", description="internal (Kelvin-Voigt) damping on")
    external: bool = key(True, kind="bool", description="external (viscous) damping on")


@dataclass(frozen=True)
class GalerkinConfig:
    """Rotary-inertia reading (model-notes 5) and quadrature order."""

    rotary_inertia: str = key("energy", kind="choice", choices=("energy", "paper"),
                              description="rotary-inertia reading (model-notes 5)")
    quadrature_points: int = key(96, kind="int", ge=16, le=2000, unit="",
                                 description="Gauss points along the bar")


@dataclass(frozen=True)
class AnalysisConfig:
    """Speed range of the Campbell / threshold search, rad/s (None: 100 x omega_1)."""

    speed_max_rad_s: float | None = key(None, gt=0, plausible=(1.0, 1e6), unit="rad/s", optional=True,
                                        description="top of the Campbell search; null: 100 x omega_1")
    campbell_points: int = key(500, kind="int", ge=2, le=200000, unit="",
                               description="speeds of the Campbell diagram")


@dataclass(frozen=True)
class CuttingConfig:
    """Milling process: teeth, Kt and Kr (eq. 15), immersion angles in degrees."""

    teeth: int = key(8, kind="int", ge=1, le=100, unit="", description="cutter teeth")
    Kt: float = key(1.5e9, gt=0, plausible=(1e7, 2e10), unit="Pa",
                    description="tangential cutting coefficient (eq. 15)")
    Kr: float = key(0.3, ge=0, plausible=(0.0, 5.0), unit="",
                    description="radial-to-tangential force ratio (eq. 15)")
    entry_angle_deg: float = key(0.0, ge=0, le=180, unit="deg", description="immersion entry angle")
    exit_angle_deg: float = key(90.0, ge=0, le=180, unit="deg", description="immersion exit angle")
    spin_sense: str = key("with_teeth", kind="choice", choices=("with_teeth", "against_teeth"),
                          description="bar spin vs the teeth of eq. (16): with_teeth (physical, "
                                      "model-notes 9) or against_teeth (the old literal combination)")


@dataclass(frozen=True)
class MapConfig:
    """Stability-map grid: spindle speeds rad/s, depth of cut m."""

    speed_min_rad_s: float = key(500.0, gt=0, plausible=(1.0, 1e6), unit="rad/s",
                                 description="lowest map speed")
    speed_max_rad_s: float = key(60000.0, gt=0, plausible=(1.0, 1e6), unit="rad/s",
                                 description="highest map speed")
    speed_points: int = key(2000, kind="int", ge=2, le=200000, unit="", description="map grid speeds")
    depth_max_m: float = key(0.01, gt=0, le=1.0, plausible=(1e-5, 0.5), unit="m",
                             description="deepest cut on the map")
    rotating_structure: bool = key(True, kind="bool",
                                   description="false: bar evaluated at rest (paper's non-rotating case)")
    method: str = key("auto", kind="choice", choices=("auto", "zoa", "sd"),
                      description="zoa: zero-order (averaged A(t)); sd: semi-discretisation with "
                                  "Floquet multipliers (keeps flip and secondary lobes); auto: zoa "
                                  "only where the cut's harmonic content shows it agrees")
    steps_in_cut: int = key(8, kind="int", ge=2, le=200, unit="",
                            description="sd: least time steps inside each tooth's cut window")
    depth_points: int = key(16, kind="int", ge=4, le=400, unit="",
                            description="sd: depths scanned per speed (geometric, down to "
                                        "1e-4 depth_max; every sign change refined)")


@dataclass(frozen=True)
class SpindleConfig:
    """The machine's spindle speed range, rpm (as on the machine plate: the one place a
    configuration holds rpm).  Bounds every recommended speed and, by default, the map."""

    min_rpm: float = key(0.0, ge=0, plausible=(0.0, 300000.0), unit="rpm",
                         description="lowest spindle speed")
    max_rpm: float = key(24000.0, gt=0, plausible=(1.0, 300000.0), unit="rpm", required=True,
                         description="highest spindle speed")

    @property
    def min_rad_s(self) -> float:
        return self.min_rpm * 2.0 * math.pi / 60.0

    @property
    def max_rad_s(self) -> float:
        return self.max_rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class LumpedMode:
    """One modal-model mode: natural frequency Hz, modal stiffness N/m, damping ratio."""

    frequency_hz: float = key(gt=0, plausible=(0.1, 1e6), unit="Hz", required=True,
                              description="natural frequency")
    stiffness: float = key(gt=0, plausible=(1.0, 1e13), unit="N/m", required=True,
                           description="modal stiffness")
    damping_ratio: float = key(gt=0, lt=1, plausible=(1e-6, 0.9), unit="", required=True,
                               description="modal damping ratio")


@dataclass(frozen=True)
class LumpedConfig:
    """Lumped modal model of the tool tip in y and z (no rotation effects)."""

    y: tuple[LumpedMode, ...] = section(LumpedMode, required=True, many=MAX_LUMPED_MODES,
                                        description="modes in y")
    z: tuple[LumpedMode, ...] = section(LumpedMode, required=True, many=MAX_LUMPED_MODES,
                                        description="modes in z")


@dataclass(frozen=True)
class ModelConfig:
    """A whole validated configuration."""

    material: MaterialConfig = section(MaterialConfig, description="ply material (Table 2)")
    bar: BarConfig | None = section(BarConfig, optional=True, description="composite bar model")
    lumped: LumpedConfig | None = section(LumpedConfig, optional=True, description="lumped modal model")
    frf_csv: str | None = key(None, kind="path", optional=True,
                              description="measured FRF file (relative to the config file)")
    damping: DampingConfig = section(DampingConfig, description="damping (eqs. 22-27)")
    galerkin: GalerkinConfig = section(GalerkinConfig, description="discretisation")
    modes: int = key(3, kind="int", ge=1, le=12, unit="", description="Galerkin functions N")
    analysis: AnalysisConfig = section(AnalysisConfig, description="Campbell / threshold search")
    cutting: CuttingConfig = section(CuttingConfig, description="milling process")
    map: MapConfig = section(MapConfig, description="stability-map grid")
    spindle: SpindleConfig | None = section(SpindleConfig, optional=True, omit_default=True,
                                            description="machine spindle range; null: no limits")
    name: str = key("", kind="str", description="label")
    source: str = field(default="", metadata={"internal": True})  # file it came from

    @property
    def structure_kind(self) -> str:
        """'bar', 'lumped' or 'frf'."""
        if self.bar is not None:
            return "bar"
        if self.lumped is not None:
            return "lumped"
        return "frf"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON-serialisable), without ``source``; ``validate`` reads it back."""
        d = asdict(self)
        d.pop("source", None)
        _omit_default(type(self), d)
        return d

    as_dict = to_dict

    def hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated configuration."""
        return config_hash(self.to_dict())


def _omit_default(cls: type, d: dict) -> None:
    """Drop keys marked ``omit_default`` that hold their default (None for an optional
    section), recursively, so that adding a key leaves the hash (and the cached maps)
    of older configurations alone."""
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("schema")
        if spec is None or f.name not in d:
            continue
        default = None if f.default is MISSING else f.default
        if spec.omit_default and d[f.name] == default:
            del d[f.name]
        elif isinstance(spec, Section) and isinstance(d[f.name], dict):
            _omit_default(spec.cls, d[f.name])


#: Top-level keys accepted but not stored.
IGNORED_TOP_KEYS = ("description",)


def config_hash(data: Mapping[str, Any]) -> str:
    """SHA-256 hex digest of canonical JSON (sorted keys) of ``data``."""
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


# ----------------------------------------------------------------------------
# Bounded formatting of values for messages
# ----------------------------------------------------------------------------


_fmt = short


def _join(path: str, name: Any) -> str:
    plain = isinstance(name, str) and len(name) <= 60 and name.isprintable() and name.strip() == name
    name = name if plain else short(name)    # a key with a newline or control character is quoted
    return f"{path}.{name}" if path else str(name)


def _check_keys(data: Any, path: str, allowed, required=()) -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or 'config'}: must be a mapping, got {short(data)}")
    for name in data:
        if name not in allowed:
            close = difflib.get_close_matches(str(name)[:100], sorted(allowed), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (allowed: {', '.join(sorted(allowed))})"
            raise ConfigError(f"{_join(path, name)}: unknown key{hint}")
    for name in required:
        if name not in data or data[name] is None:
            raise ConfigError(f"{_join(path, name)}: missing required key")


# ----------------------------------------------------------------------------
# Parsing one value by its schema entry
# ----------------------------------------------------------------------------


def _bounds(value: float, spec: Key, where: str) -> None:
    unit = f" {spec.unit}" if spec.unit else ""
    for op, limit, ok in (("> ", spec.gt, lambda v, b: v > b), (">= ", spec.ge, lambda v, b: v >= b),
                          ("< ", spec.lt, lambda v, b: v < b), ("<= ", spec.le, lambda v, b: v <= b)):
        if limit is not None and not ok(value, limit):
            raise ConfigError(f"{where}: must be {op}{limit:g}, got {short(value)}")
    if spec.plausible is not None:
        lo, hi = spec.plausible
        if not lo <= value <= hi:
            raise ConfigError(f"{where}: must be within the plausible range {lo:g} to {hi:g}{unit}, "
                              f"got {short(value)}")


def _parse_value(value: Any, spec: Key, where: str) -> Any:
    kind = spec.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be a number, got {short(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{where}: must be finite, got {short(value)}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {short(value)}")
        _bounds(value, spec, where)
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be an integer, got {short(value)}")
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{where}: must be an integer, got {short(value)}")
            value = int(value)
        _bounds(value, spec, where)
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {short(value)}")
        return value
    if kind == "choice":
        if value not in spec.choices:
            raise ConfigError(f"{where}: must be one of {', '.join(spec.choices)}, got {short(value)}")
        return value
    if kind in ("str", "path", "layup"):
        if not isinstance(value, str):
            what = {"str": "a string", "path": "a file path",
                    "layup": "a string such as \"[0]_16\""}[kind]
            raise ConfigError(f"{where}: must be {what}, got {short(value)}")
        if len(value) > MAX_TEXT:
            raise ConfigError(f"{where}: longer than {MAX_TEXT} characters, got {short(value)}")
        if kind == "path" and not value:
            raise ConfigError(f"{where}: must be a file path, got {short(value)}")
        if kind == "layup":
            layup_plies(value, where)
        return value
    if kind == "fractions":     # checked against the ply count in _check_bar
        return value
    raise AssertionError(f"unknown schema kind {kind}")  # pragma: no cover - schema bug


def layup_plies(text: str, where: str = "bar.layup") -> list[float]:
    """Ply angles of a layup string, refusing more than :data:`MAX_PLIES` plies."""
    from chatter_monitor.model.laminate import parse_layup  # local: laminate imports errors only
    return parse_layup(text, where=where, max_plies=MAX_PLIES)


def _parse_section(cls: type, data: Any, path: str, base_dir: Path | None) -> Any:
    """Validate ``data`` (a mapping) against the dataclass ``cls`` and build it."""
    schema = [f for f in dataclasses.fields(cls) if "schema" in f.metadata]
    allowed = {f.name for f in schema}
    if cls is ModelConfig:
        allowed |= set(IGNORED_TOP_KEYS)
    if data is None:
        data = {}
    _check_keys(data, path, allowed,
                [f.name for f in schema if getattr(f.metadata["schema"], "required", False)])
    values: dict[str, Any] = {}
    for f in schema:
        spec = f.metadata["schema"]
        where = _join(path, f.name)
        raw = data.get(f.name)
        if isinstance(spec, Section):
            if spec.many:
                if not isinstance(raw, list) or not raw:
                    raise ConfigError(f"{where}: must be a non-empty list of modes, got {short(raw)}")
                if len(raw) > spec.many:
                    raise ConfigError(f"{where}: at most {spec.many} entries, got {len(raw)}")
                values[f.name] = tuple(_parse_section(spec.cls, item, f"{where}[{i}]", base_dir)
                                       for i, item in enumerate(raw))
            elif raw is None:
                values[f.name] = None if spec.optional else spec.cls()
            else:
                if not isinstance(raw, Mapping):
                    raise ConfigError(f"{where}: must be a mapping, got {short(raw)}")
                values[f.name] = _parse_section(spec.cls, raw, where, base_dir)
        elif raw is None:
            if f.name in data and not spec.optional and f.default is not MISSING and spec.kind != "str":
                raise ConfigError(f"{where}: must not be null (omit it for the default "
                                  f"{short(f.default)})")
            values[f.name] = None if f.default is MISSING else f.default
        else:
            value = _parse_value(raw, spec, where)
            if spec.kind == "path" and base_dir is not None and not Path(value).is_absolute():
                value = str(base_dir / value)
            values[f.name] = value
    check = _CHECKS.get(cls)
    if check is not None:
        values = check(values, path, data) or values
    return cls(**values)


# ----------------------------------------------------------------------------
# Rules across keys (one function per section)
# ----------------------------------------------------------------------------


def _check_material(v: dict, path: str, raw: Mapping) -> None:
    if v["nu12"] ** 2 * v["E22"] / v["E11"] >= 1.0:
        raise ConfigError(f"{_join(path, 'nu12')}: {v['nu12']} makes the ply stiffness indefinite "
                          f"(nu12^2 E22/E11 must be < 1)")


def _check_bar(v: dict, path: str, raw: Mapping) -> None:
    r_tip, sigma, wall = v["tip_outer_radius"], v["taper_ratio"], v["wall_thickness"]
    r_min = min(r_tip, r_tip / sigma)
    if wall is not None and wall >= r_min:
        raise ConfigError(f"{_join(path, 'wall_thickness')}: must be < the smallest outer radius "
                          f"({r_min:g} m), got {wall}; omit it for a solid section")
    fractions = v["ply_fractions"]
    if fractions is not None:
        plies = len(layup_plies(v["layup"], _join(path, "layup")))
        if (not isinstance(fractions, (list, tuple)) or len(fractions) != plies
                or not all(isinstance(f, (int, float)) and not isinstance(f, bool)
                           and 0 < f < 1e300 for f in fractions)):
            raise ConfigError(f"{_join(path, 'ply_fractions')}: must be a list of {plies} positive "
                              f"numbers (one per ply), got {short(fractions)}")
        total = math.fsum(float(f) for f in fractions)
        v["ply_fractions"] = tuple(float(f) / total for f in fractions)


def _check_cutting(v: dict, path: str, raw: Mapping) -> None:
    if not v["exit_angle_deg"] > v["entry_angle_deg"]:
        raise ConfigError(f"{_join(path, 'exit_angle_deg')}: must be > entry_angle_deg "
                          f"({v['entry_angle_deg']:g}), got {v['exit_angle_deg']:g}")


def _check_map(v: dict, path: str, raw: Mapping) -> None:
    if not v["speed_max_rad_s"] > v["speed_min_rad_s"]:
        raise ConfigError(f"{_join(path, 'speed_max_rad_s')}: must be > speed_min_rad_s "
                          f"({v['speed_min_rad_s']:g}), got {v['speed_max_rad_s']:g}")


def _check_spindle(v: dict, path: str, raw: Mapping) -> None:
    if not v["max_rpm"] > v["min_rpm"]:
        raise ConfigError(f"{_join(path, 'max_rpm')}: must be > min_rpm ({v['min_rpm']:g}), "
                          f"got {v['max_rpm']:g}")


def map_speed_defaults(spindle: SpindleConfig | None) -> tuple[float, float]:
    """Default map speed range, rad/s: the spindle's range when one is given (a map
    that starts at the spindle's minimum covers every speed the machine can run;
    a minimum of 0 rpm starts the map at 1 % of the maximum, since the lobes
    crowd towards zero speed), else 500-60000 rad/s."""
    if spindle is None:
        return MapConfig.speed_min_rad_s, MapConfig.speed_max_rad_s
    low = spindle.min_rad_s if spindle.min_rpm > 0 else 0.01 * spindle.max_rad_s
    return low, spindle.max_rad_s


def _check_model(v: dict, path: str, raw: Mapping) -> None:
    kinds = [k for k in ("bar", "lumped", "frf_csv") if v[k] is not None]
    if len(kinds) != 1:
        got = ", ".join(kinds) if kinds else "none"
        raise ConfigError(f"config: exactly one of bar, lumped, frf_csv is required, got {got}")
    if v["spindle"] is not None:     # the spindle's range is the map's default range
        given = raw.get("map") or {}
        low, high = map_speed_defaults(v["spindle"])
        defaults = {k: val for k, val in (("speed_min_rad_s", low), ("speed_max_rad_s", high))
                    if given.get(k) is None}
        if defaults:
            grid = dataclasses.replace(v["map"], **defaults)
            try:
                _check_map(dataclasses.asdict(grid), "map", given)
            except ConfigError:     # (name the value the user wrote, and where the other came from)
                sp = v["spindle"]
                if "speed_max_rad_s" in defaults:
                    raise ConfigError(
                        f"map.speed_min_rad_s: must be below the map's highest speed, the spindle's "
                        f"maximum (spindle.max_rpm {sp.max_rpm:g} = {grid.speed_max_rad_s:.6g} rad/s), "
                        f"got {grid.speed_min_rad_s:g}") from None
                raise ConfigError(
                    f"map.speed_max_rad_s: must be above the map's lowest speed, from the spindle "
                    f"(spindle.min_rpm {sp.min_rpm:g}: {grid.speed_min_rad_s:.6g} rad/s), got "
                    f"{grid.speed_max_rad_s:g}") from None
            v["map"] = grid


_CHECKS: dict[type, Callable[[dict, str, Mapping], dict | None]] = {
    MaterialConfig: _check_material, BarConfig: _check_bar, CuttingConfig: _check_cutting,
    MapConfig: _check_map, SpindleConfig: _check_spindle, ModelConfig: _check_model,
}


# ----------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------


def validate(raw: Any, source: str = "", base_dir: str | Path | None = None) -> ModelConfig:
    """Validate a raw mapping (as loaded from YAML, or :meth:`ModelConfig.to_dict`) into a
    :class:`ModelConfig`; a relative ``frf_csv`` is resolved against ``base_dir``."""
    cfg = _parse_section(ModelConfig, raw, "", Path(base_dir) if base_dir is not None else None)
    return dataclasses.replace(cfg, source=source) if source else cfg


def require_damped(cfg: ModelConfig) -> None:
    """Refuse a bar with both damping mechanisms switched off for a stability question.

    Without damping every mode is marginal (eigenvalues on the imaginary axis):
    no instability threshold, and the limiting depth of cut is zero at every
    resonance, so a map would say nothing useful.
    """
    if cfg.bar is not None and not cfg.damping.internal and not cfg.damping.external:
        raise ConfigError("damping.internal, damping.external: both false is an undamped bar: "
                          "every free mode is marginal (no instability threshold) and the "
                          "stability limit falls to zero depth at every resonance; switch at "
                          "least one on")


def apply_overrides(raw: Any, overrides: list[str]) -> dict:
    """Apply ``dotted.key=value`` overrides (values parsed as YAML) to a raw mapping."""
    data = copy.deepcopy(raw) if raw is not None else {}
    if not isinstance(data, dict):
        raise ConfigError(f"config: must be a mapping, got {short(data)}")
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {short(item)[1:-1]}: expected dotted.key=value")
        name, text = item.split("=", 1)
        parts = name.strip().split(".")
        if not all(parts):
            raise ConfigError(f"--set {short(item)[1:-1]}: empty key component in {short(name)}")
        node = data
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(f"--set {short(item)[1:-1]}: {'.'.join(parts[:i + 1])} is not a mapping")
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
    try:
        raw = apply_overrides(raw, overrides or [])
        return validate(raw, source=str(p), base_dir=p.parent)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None


def from_dict(raw: Mapping[str, Any], overrides: list[str] | None = None) -> ModelConfig:
    """Validate an in-memory mapping (tests, programmatic use)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config: must be a mapping, got {short(raw)}")
    return validate(apply_overrides(dict(raw), overrides or []))


def reconstruct(data: Mapping[str, Any]) -> ModelConfig:
    """Rebuild a ModelConfig from :meth:`ModelConfig.to_dict` output (map files): the
    same validation as a file (the schema reads ``null`` as "absent")."""
    return validate(json.loads(json.dumps(dict(data))))


def dump(cfg: ModelConfig, path: str | Path | None = None) -> str:
    """The configuration as YAML text (written to ``path`` if given); :func:`load` reads it back."""
    import yaml

    text = yaml.safe_dump(json.loads(json.dumps(cfg.to_dict())), sort_keys=False,
                          allow_unicode=True, default_flow_style=False)
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def schema_rows(cls: type = ModelConfig, path: str = "") -> list[tuple[str, str, str, str, str]]:
    """(dotted key, type, default, limits and plausible range with unit, description) for every key."""
    rows = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("schema")
        if spec is None:
            continue
        where = _join(path, f.name)
        if isinstance(spec, Section):
            rows.extend(schema_rows(spec.cls, where + ("[]" if spec.many else "")))
            continue
        limits = [f"{op} {b:g}" for op, b in ((">", spec.gt), (">=", spec.ge), ("<", spec.lt),
                                                ("<=", spec.le)) if b is not None]
        if spec.plausible is not None:
            limits.append(f"plausible {spec.plausible[0]:g} to {spec.plausible[1]:g}")
        if spec.choices:
            limits.append(" | ".join(spec.choices))
        unit = f" {spec.unit}" if spec.unit and limits else ""
        default = ("required" if f.default is MISSING else "null" if f.default is None
                   else f"{f.default:g}" if isinstance(f.default, float) else str(f.default))
        rows.append((where, spec.kind, default, ", ".join(limits) + unit, spec.description))
    return rows


def markdown_table() -> str:
    """The README's configuration-key table (from :func:`schema_rows`; test_hostile_inputs
    checks that README.md holds exactly this)."""
    lines = ["| key | type | default | limits (SI) | meaning |", "|---|---|---|---|---|"]
    for key_, kind, default, limits, desc in schema_rows():
        lines.append(f"| `{key_}` | {kind} | {default} | {limits} | {desc.replace('|', '/')} |")
    return "\n".join(lines)
