"""2D laser profiler models. Presets are data: adding a sensor means adding an entry.

Sensor frame (docs/architecture.md): origin at the emitter, +z along the central beam away from the sensor,
+x along the laser line; the scan plane is x-z and a profile point is (x, z).

Two kinds:
- 'triangulation' (LMI Gocator): a laser sheet fanned from the emitter in the x-z plane, imaged by
  a camera offset by ``baseline_mm`` along ``baseline_axis`` and tilted by the triangulation angle
  towards the middle of the measurement range. A point is measured only where the laser reaches it
  and the camera sees it. The field of view is a trapezoid: ``near_width_mm`` wide at ``near_mm``,
  ``far_width_mm`` at ``far_mm`` (both along +z).
- 'scanning' (Hokuyo URG): a single coaxial beam swept in bearing; the field of view is a fan of
  +-``half_angle_deg`` between ``near_mm`` and ``far_mm`` of radial range.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from ..errors import SensorSpecError
from ..jsonio import read_json


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


MAX_RANGE_MM = 1e5
"""Largest range, line width or baseline of a profiler spec (100 m): beyond it the spec is a typo."""
MIN_SPACING_MM = 1e-4
"""Finest point spacing of a profiler spec (0.1 um): finer asks for more points than any sensor has."""


def spec_problem(v: dict) -> tuple[str, str] | None:
    """(field, what is wrong) for the first inconsistent field of ProfilerSpec values ``v``, or None.

    The one set of rules for presets, variants and user specs: lengths in mm, angles in degrees.
    """
    def num(name, lo=None, hi=None, lo_open=False, optional=False, hi_open=False):
        x = v.get(name)
        if x is None and optional:
            return None
        if not _number(x):
            return name, f"must be a finite number, got {x!r}"
        if lo is not None and (x <= lo if lo_open else x < lo):
            return name, f"must be {'>' if lo_open else '>='} {lo:g}, got {x!r}"
        if hi is not None and (x >= hi if hi_open else x > hi):
            return name, f"must be {'<' if hi_open else '<='} {hi:g}, got {x!r}"
        return None

    if not isinstance(v.get("name"), str) or not v.get("name"):
        return "name", f"must be a non-empty string, got {v.get('name')!r}"
    if v.get("kind") not in ("triangulation", "scanning"):
        return "kind", f"must be 'triangulation' or 'scanning', got {v.get('kind')!r}"
    tri = v["kind"] == "triangulation"
    L, S = MAX_RANGE_MM, MIN_SPACING_MM
    checks = [num("near_mm", 0.0, L), num("far_mm", 0.0, L, lo_open=True)]
    if not any(checks) and v["far_mm"] <= v["near_mm"]:
        return "far_mm", f"must be greater than near_mm ({v['near_mm']:g}), got {v['far_mm']!r}"
    checks += [num("half_angle_deg", 0.0, 90.0, lo_open=True, hi_open=True), num("sigma_range_mm", 0.0, 100.0),
               num("rate_hz", 0.0, 1e6, lo_open=True), num("max_incidence_deg", 0.0, 90.0, lo_open=True),
               num("near_width_mm", 0.0, L, lo_open=True, optional=not tri),
               num("far_width_mm", 0.0, L, lo_open=True, optional=not tri),
               num("x_spacing_near_mm", S, 100.0, optional=not tri),
               num("x_spacing_far_mm", S, 100.0, optional=not tri),
               num("bearing_step_deg", 0.0, 90.0, lo_open=True, optional=tri),  # fine steps: limits.py
               num("repeatability_mm", 0.0, 100.0, optional=True), num("baseline_mm", 0.0, L)]
    for c in checks:
        if c:
            if c[0] in ("near_width_mm", "far_width_mm", "x_spacing_near_mm", "x_spacing_far_mm") and v.get(c[0]) is None:
                return c[0], "is required for a triangulation profiler (kind 'triangulation')"
            if c[0] == "bearing_step_deg" and v.get(c[0]) is None:
                return c[0], "is required for a scanning profiler (kind 'scanning')"
            return c
    if not tri and v.get("x_spacing_near_mm") is not None and v.get("x_spacing_far_mm") is None:
        return "x_spacing_far_mm", "is required with x_spacing_near_mm"
    if v.get("baseline_axis") not in ("x", "y"):
        return "baseline_axis", f"must be 'x' or 'y', got {v.get('baseline_axis')!r}"
    st = v.get("standoff_mm")
    if st is not None and not (_number(st) and v["near_mm"] <= st <= v["far_mm"]):
        return "standoff_mm", f"must be a number within near_mm..far_mm ({v['near_mm']:g}..{v['far_mm']:g}), got {st!r}"
    return None


@dataclass(frozen=True)
class ProfilerSpec:
    """One profiler model. Lengths in mm, angles in degrees, noise as 1-sigma.

    x_spacing_near_mm / x_spacing_far_mm: point spacing along +x at near_mm / far_mm (triangulation;
    linear in range between them). bearing_step_deg: angular step (scanning).
    sigma_range_mm: Gaussian range noise along the beam; repeatability_mm: the datasheet figure.
    max_incidence_deg: returns whose beam makes a larger angle with the surface normal are dropped.
    """

    name: str
    kind: str
    near_mm: float
    far_mm: float
    half_angle_deg: float
    sigma_range_mm: float
    rate_hz: float
    max_incidence_deg: float = 80.0
    near_width_mm: float | None = None
    far_width_mm: float | None = None
    x_spacing_near_mm: float | None = None
    x_spacing_far_mm: float | None = None
    bearing_step_deg: float | None = None
    repeatability_mm: float | None = None
    baseline_mm: float = 0.0
    baseline_axis: str = "y"
    standoff_mm: float | None = None

    def __post_init__(self):
        problem = spec_problem(self.__dict__)
        if problem:
            raise ValueError(f"profiler {self.name}: {problem[0]} {problem[1]}")

    @property
    def default_standoff_mm(self) -> float:
        """Emitter-to-target distance at which the sensor is aimed: the middle of its range."""
        return self.standoff_mm if self.standoff_mm is not None else 0.5 * (self.near_mm + self.far_mm)

    @property
    def triangulation_angle_deg(self) -> float:
        """Angle between the central beam and the camera's line of sight at the standoff."""
        return math.degrees(math.atan2(self.baseline_mm, self.default_standoff_mm))

    def width_at(self, z_mm: float) -> float:
        """Field-of-view width (mm) along +x at depth ``z_mm`` (triangulation: the trapezoid)."""
        if self.kind == "triangulation":
            f = (z_mm - self.near_mm) / (self.far_mm - self.near_mm)
            return self.near_width_mm + f * (self.far_width_mm - self.near_width_mm)
        return 2.0 * z_mm * math.tan(math.radians(self.half_angle_deg))

    def x_spacing_at(self, z_mm: float) -> float:
        """Point spacing (mm) along +x at depth ``z_mm``."""
        if self.kind == "triangulation" and self.x_spacing_near_mm is not None:
            f = (z_mm - self.near_mm) / (self.far_mm - self.near_mm)
            return self.x_spacing_near_mm + f * (self.x_spacing_far_mm - self.x_spacing_near_mm)
        step = self.bearing_step_deg if self.bearing_step_deg else 0.0
        return z_mm * math.radians(step)

    def in_view(self, x_mm, z_mm):
        """Boolean mask of (x, z) points (mm, arrays) inside the field of view."""
        import numpy as np

        x, z = np.asarray(x_mm, float), np.asarray(z_mm, float)
        if self.kind == "triangulation":
            f = (z - self.near_mm) / (self.far_mm - self.near_mm)
            half = 0.5 * (self.near_width_mm + f * (self.far_width_mm - self.near_width_mm))
            return (z >= self.near_mm) & (z <= self.far_mm) & (np.abs(x) <= half)
        r = np.hypot(x, z)
        ang = np.degrees(np.arctan2(x, z))
        return (r >= self.near_mm) & (r <= self.far_mm) & (np.abs(ang) <= self.half_angle_deg) & (z > 0)

    def with_(self, **changes) -> "ProfilerSpec":
        """A copy with some fields changed (a user-configured variant of a preset)."""
        return replace(self, **changes)


def _fan_half_angle(near_mm, far_mm, near_w, far_w) -> float:
    """Half angle (deg) of the emitter fan that spans the trapezoid's far edge."""
    return math.degrees(math.atan2(0.5 * far_w, far_mm))


GOCATOR_2350 = ProfilerSpec(
    name="gocator2350",
    kind="triangulation",
    near_mm=300.0,  # clearance
    far_mm=700.0,  # clearance + 400 mm measurement range
    near_width_mm=158.0,
    far_width_mm=365.0,
    half_angle_deg=_fan_half_angle(300.0, 700.0, 158.0, 365.0),
    x_spacing_near_mm=0.150,
    x_spacing_far_mm=0.300,
    repeatability_mm=0.002,
    sigma_range_mm=0.02,  # realistic default on matte plastic; the datasheet's 2 um is repeatability
    rate_hz=5000.0,
    max_incidence_deg=80.0,
    # The camera sits beside the laser, out of the laser plane; the distance is estimated from the
    # housing (the datasheet gives no baseline).
    baseline_mm=150.0,
    baseline_axis="y",
)

HOKUYO_URG04LX = ProfilerSpec(
    name="hokuyo-urg04lx",
    kind="scanning",
    near_mm=20.0,
    far_mm=4000.0,
    half_angle_deg=30.0,  # the seed's scan window; +-45 for the arbitrary object
    bearing_step_deg=0.352,  # 360 / 1024
    sigma_range_mm=3.0,
    rate_hz=10.0,
    max_incidence_deg=85.0,
)

PRESETS: dict[str, ProfilerSpec] = {p.name: p for p in (GOCATOR_2350, HOKUYO_URG04LX)}


def preset(name: str) -> ProfilerSpec:
    """The preset called ``name``; raises ValueError listing the known names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown sensor '{name}' (known: {', '.join(sorted(PRESETS))})") from None


def generic(name: str, **params) -> ProfilerSpec:
    """A profiler built from user parameters (see ProfilerSpec for the fields)."""
    return ProfilerSpec(name=name, **params)


# ---------------------------------------------------------------------------------------------
# a profiler described by the user: SPEC.json, meta.sensor, a host request's sensor object

OPTIONAL_FIELDS = ("max_incidence_deg", "near_width_mm", "far_width_mm", "x_spacing_near_mm", "x_spacing_far_mm",
                   "bearing_step_deg", "repeatability_mm", "baseline_mm", "baseline_axis", "standoff_mm")
"""ProfilerSpec fields with a default; the others are required (half_angle_deg of a triangulation
profiler defaults to the fan that spans far_width_mm at far_mm)."""


def spec_from_dict(d, where: str = "sensor") -> ProfilerSpec:
    """The ProfilerSpec described by ``d`` (a SPEC.json's object, a scan's meta.sensor).

    ``d`` holds ProfilerSpec's fields. With a preset's name the preset's fields are the defaults
    (``{"name": "gocator2350"}`` alone is the preset; more fields make a variant of it); any other
    name needs every required field. Raises SensorSpecError naming ``where`` and the field.
    """
    if not isinstance(d, dict):
        raise SensorSpecError(f"{where}: a sensor spec must be a JSON object of ProfilerSpec fields, got {type(d).__name__}")
    known = [f.name for f in fields(ProfilerSpec)]
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise SensorSpecError(f"{where}: unknown field '{unknown[0]}' (fields: {', '.join(known)})")
    base = PRESETS.get(d.get("name")) if isinstance(d.get("name"), str) else None
    values = {**(asdict(base) if base else {}), **d}
    if base is None:
        if "kind" in values and values["kind"] not in ("triangulation", "scanning"):
            raise SensorSpecError(f"{where}: field 'kind' must be 'triangulation' or 'scanning', got {values['kind']!r}")
        if values.get("kind") == "triangulation" and values.get("half_angle_deg") is None \
                and _number(values.get("far_width_mm")) and _number(values.get("far_mm")):
            values["half_angle_deg"] = _fan_half_angle(values.get("near_mm"), values["far_mm"], None,
                                                       values["far_width_mm"])
        missing = [f.name for f in fields(ProfilerSpec) if f.name not in values and f.name not in OPTIONAL_FIELDS]
        if missing:
            raise SensorSpecError(f"{where}: missing field '{missing[0]}' (a sensor that is not a preset "
                                  f"({', '.join(sorted(PRESETS))}) needs {', '.join(n for n in known if n not in OPTIONAL_FIELDS)})")
    defaults = {f.name: f.default for f in fields(ProfilerSpec) if f.name in OPTIONAL_FIELDS}
    problem = spec_problem({**defaults, **values})
    if problem:
        raise SensorSpecError(f"{where}: field '{problem[0]}' {problem[1]}")
    return ProfilerSpec(**values)


def read_sensor_spec(path) -> ProfilerSpec:
    """The ProfilerSpec of a SPEC.json file (see spec_from_dict); SensorSpecError naming the file."""
    path = Path(path)
    return spec_from_dict(read_json(path, SensorSpecError, missing="{path}: no such sensor spec file"), where=str(path))


def sensor_from(value, where: str = "sensor") -> ProfilerSpec:
    """The profiler a user names: a ProfilerSpec, a preset name, a SPEC.json path, or a dict of fields.

    Example::

        sensor_from("gocator2350")                 # the preset
        sensor_from("my_profiler.json")            # a sensor that is not a preset
        sensor_from({"name": "gocator2350", "sigma_range_mm": 0.05})   # a variant of the preset
    """
    if isinstance(value, ProfilerSpec):
        return value
    if isinstance(value, dict):
        return spec_from_dict(value, where)
    if isinstance(value, Path) or (isinstance(value, str) and value.lower().endswith(".json")):
        return read_sensor_spec(value)
    if isinstance(value, str) and value in PRESETS:
        return PRESETS[value]
    if isinstance(value, str):
        raise SensorSpecError(f"{where}: unknown sensor '{value}' (known: {', '.join(sorted(PRESETS))}, or a SPEC.json)")
    raise SensorSpecError(f"{where}: expected a sensor name, a SPEC.json path or an object of ProfilerSpec fields, "
                          f"got {type(value).__name__}")
