"""2D laser profiler models. Presets are data: adding a sensor means adding an entry.

Sensor frame (DESIGN.md): origin at the emitter, +z along the central beam away from the sensor,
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
from dataclasses import dataclass, replace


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
        if self.kind not in ("triangulation", "scanning"):
            raise ValueError(f"profiler {self.name}: kind must be 'triangulation' or 'scanning', not {self.kind!r}")
        if not 0 <= self.near_mm < self.far_mm:
            raise ValueError(f"profiler {self.name}: need 0 <= near_mm < far_mm")
        if self.kind == "triangulation" and (self.near_width_mm is None or self.far_width_mm is None):
            raise ValueError(f"profiler {self.name}: a triangulation profiler needs near_width_mm and far_width_mm")
        if self.kind == "scanning" and not self.bearing_step_deg:
            raise ValueError(f"profiler {self.name}: a scanning profiler needs bearing_step_deg")
        if self.baseline_axis not in ("x", "y"):
            raise ValueError(f"profiler {self.name}: baseline_axis must be 'x' or 'y'")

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
