"""Dispenser and robot calibrations (seed 4.3.6) as records of their data and fit.

Three calibrations turn the plan's geometry into commands and predictions:

- caulk specific volume (4.3.6.1): tubes weighed and measured before and after dispensing; the
  mean and standard deviation of volume / mass (seed: 631 mm^3/g, sd 8, 8 tubes);
- caulk flowrate against air pressure (4.3.6.2, Fig 4.12): weight over time at a mean pressure,
  converted to volume with the specific volume; a least-squares line with its prediction sigma
  (seed: 239 mm^3/s at 12.5 psi, 278 mm^3/s per psi, sigma 35 at exactly 12.5 psi, 40 within
  +-0.1 psi);
- robot speed percentage (Fig 4.13): measured speed over commanded percentage, a line through the
  origin (seed: 205 mm/s at 100 %).

Each record is built from a CSV file (the columns are in core/bimadapt/data/calibration/README.md,
the shipped sample is reconstructed from the seed's summary figures) and keeps its data. With them
a plan's speeds become percentages and its deposited volume a prediction with an uncertainty, per
waypoint and for the joint.

Example::

    from bimadapt.plan.calibration import load_calibrations
    cal = load_calibrations()                                  # the shipped sample data set
    cal.flowrate.predict(12.5), cal.flowrate.prediction_sigma(12.5)   # ~ (239.0, 35.0)
    cal.robot_speed.percent_for(41.0)                          # % for 41 mm/s
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import CalibrationFileError



SPECIFIC_VOLUME_CSV = "caulk_specific_volume.csv"
FLOWRATE_CSV = "caulk_flowrate.csv"
ROBOT_SPEED_CSV = "robot_speed.csv"


def default_calibration_dir() -> Path:
    """The shipped sample data set, core/bimadapt/data/calibration/ (reconstructed, see its README)."""
    return Path(str(resources.files("bimadapt") / "data" / "calibration"))


def _read_csv(path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise CalibrationFileError(f"{path}: calibration file not found")
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise CalibrationFileError(f"{path}: cannot read: {e}") from None
    if not rows:
        raise CalibrationFileError(f"{path}: no data rows")
    out = {}
    for c in columns:
        if c not in rows[0]:
            raise CalibrationFileError(f"{path}: missing column '{c}' (expected: {', '.join(columns)})")
        vals = []
        for i, r in enumerate(rows):
            try:
                v = float(r[c])
            except (TypeError, ValueError):
                raise CalibrationFileError(f"{path}: row {i + 2}, column '{c}': not a number ({r[c]!r})") from None
            if not math.isfinite(v):
                raise CalibrationFileError(f"{path}: row {i + 2}, column '{c}': not finite")
            vals.append(v)
        out[c] = np.array(vals)
    return out


@dataclass(frozen=True, eq=False)
class SpecificVolumeCalibration:
    """Specific volume of the filler (seed 4.3.6.1).

    volume_mm3, mass_g, specific_volume_mm3_g : (n,) per tube. mean_mm3_g, sd_mm3_g: mean and sample
    standard deviation (ddof 1). source: the file.
    """

    volume_mm3: np.ndarray
    mass_g: np.ndarray
    specific_volume_mm3_g: np.ndarray
    mean_mm3_g: float
    sd_mm3_g: float
    source: str = ""

    @property
    def n(self) -> int:
        return len(self.mass_g)

    @classmethod
    def fit(cls, volume_mm3, mass_g, source: str = "") -> "SpecificVolumeCalibration":
        v, m = np.asarray(volume_mm3, float), np.asarray(mass_g, float)
        if v.shape != m.shape or v.ndim != 1 or len(v) < 2 or np.any(m <= 0) or np.any(v <= 0):
            raise ValueError("volume_mm3, mass_g: expected two (n,) positive arrays, n >= 2")
        sv = v / m
        return cls(v, m, sv, float(sv.mean()), float(sv.std(ddof=1)), source)

    @classmethod
    def from_csv(cls, path) -> "SpecificVolumeCalibration":
        """Tubes: inner_diameter_mm, plunger_before_mm, plunger_after_mm, mass_before_g, mass_after_g.
        Volume = pi d^2 / 4 * plunger travel; mass = weight difference."""
        d = _read_csv(path, ("inner_diameter_mm", "plunger_before_mm", "plunger_after_mm", "mass_before_g", "mass_after_g"))
        vol = math.pi * d["inner_diameter_mm"] ** 2 / 4.0 * (d["plunger_before_mm"] - d["plunger_after_mm"])
        mass = d["mass_before_g"] - d["mass_after_g"]
        if np.any(vol <= 0) or np.any(mass <= 0):
            raise CalibrationFileError(f"{path}: each tube needs a positive plunger travel and weight loss")
        return cls.fit(vol, mass, str(path))


@dataclass(frozen=True, eq=False)
class FlowrateCalibration:
    """Volumetric flowrate against mean pressure: least-squares line q = a + b (p - p_mean) (4.3.6.2).

    pressure_psi, flowrate_mm3_s : (n,) data. slope: mm^3/s per psi (the local sensitivity).
    residual_sigma: sqrt(SSE / (n - 2)). p_mean, sxx: mean and sum of squared deviations of p.
    """

    pressure_psi: np.ndarray
    flowrate_mm3_s: np.ndarray
    intercept_at_mean: float
    slope: float
    residual_sigma: float
    p_mean: float
    sxx: float
    source: str = ""

    @property
    def n(self) -> int:
        return len(self.pressure_psi)

    @classmethod
    def fit(cls, pressure_psi, flowrate_mm3_s, source: str = "") -> "FlowrateCalibration":
        p, q = np.asarray(pressure_psi, float), np.asarray(flowrate_mm3_s, float)
        if p.shape != q.shape or p.ndim != 1 or len(p) < 3:
            raise ValueError("pressure_psi, flowrate_mm3_s: expected two (n,) arrays, n >= 3")
        pm = float(p.mean())
        sxx = float(np.sum((p - pm) ** 2))
        if sxx <= 0:
            raise ValueError("pressure_psi: needs at least two distinct pressures")
        b = float(np.sum((p - pm) * (q - q.mean())) / sxx)
        a = float(q.mean())
        sse = float(np.sum((q - a - b * (p - pm)) ** 2))
        return cls(p, q, a, b, math.sqrt(sse / (len(p) - 2)), pm, sxx, source)

    @classmethod
    def from_csv(cls, path, specific_volume_mm3_g: float) -> "FlowrateCalibration":
        """Trials: pressure_start_psi, pressure_end_psi, duration_s, mass_g; the mean pressure is the
        average of start and end, the flowrate mass / duration * specific volume."""
        d = _read_csv(path, ("pressure_start_psi", "pressure_end_psi", "duration_s", "mass_g"))
        if np.any(d["duration_s"] <= 0):
            raise CalibrationFileError(f"{path}: duration_s must be > 0")
        p = 0.5 * (d["pressure_start_psi"] + d["pressure_end_psi"])
        q = d["mass_g"] / d["duration_s"] * float(specific_volume_mm3_g)
        return cls.fit(p, q, str(path))

    def predict(self, pressure_psi) -> np.ndarray | float:
        """Mean flowrate (mm^3/s) at ``pressure_psi`` (scalar or array)."""
        r = self.intercept_at_mean + self.slope * (np.asarray(pressure_psi, float) - self.p_mean)
        return float(r) if np.ndim(r) == 0 else r

    def prediction_sigma(self, pressure_psi, pressure_sigma_psi: float = 0.0) -> float:
        """1-sigma of one run's flowrate at ``pressure_psi``: the prediction interval's sigma,
        s sqrt(1 + 1/n + (p - p_mean)^2 / Sxx), combined with ``pressure_sigma_psi`` through the slope."""
        p = float(pressure_psi)
        var = self.residual_sigma**2 * (1.0 + 1.0 / self.n + (p - self.p_mean) ** 2 / self.sxx)
        return math.sqrt(var + (self.slope * pressure_sigma_psi) ** 2)

    def prediction_sigma_within(self, pressure_psi: float, half_range_psi: float) -> float:
        """1-sigma of one run's flowrate when its mean pressure lies anywhere (uniformly) within
        ``pressure_psi`` +- ``half_range_psi`` (the seed's on/off regulator: +-0.1 psi)."""
        return self.prediction_sigma(pressure_psi, half_range_psi / math.sqrt(3.0))


@dataclass(frozen=True, eq=False)
class RobotSpeedCalibration:
    """Measured path speed against the commanded speed percentage: a line through the origin (Fig 4.13).

    percent, speed_mm_s : (n,) data. speed_at_100_percent_mm_s: the fitted speed at 100 %.
    """

    percent: np.ndarray
    speed_mm_s: np.ndarray
    speed_at_100_percent_mm_s: float
    source: str = ""

    @classmethod
    def fit(cls, percent, speed_mm_s, source: str = "") -> "RobotSpeedCalibration":
        p, v = np.asarray(percent, float), np.asarray(speed_mm_s, float)
        if p.shape != v.shape or p.ndim != 1 or len(p) < 1 or np.any(p <= 0):
            raise ValueError("percent, speed_mm_s: expected two (n,) arrays with positive percentages")
        return cls(p, v, float(100.0 * np.sum(p * v) / np.sum(p * p)), source)

    @classmethod
    def from_csv(cls, path) -> "RobotSpeedCalibration":
        """Trials: percent, distance_mm, duration_s; speed = distance / duration."""
        d = _read_csv(path, ("percent", "distance_mm", "duration_s"))
        if np.any(d["duration_s"] <= 0) or np.any(d["percent"] <= 0):
            raise CalibrationFileError(f"{path}: percent and duration_s must be > 0")
        return cls.fit(d["percent"], d["distance_mm"] / d["duration_s"], str(path))

    def percent_for(self, speed_mm_s):
        """Speed percentage (%) commanding ``speed_mm_s`` (scalar or array, mm/s)."""
        r = 100.0 * np.asarray(speed_mm_s, float) / self.speed_at_100_percent_mm_s
        return float(r) if np.ndim(r) == 0 else r


@dataclass(frozen=True, eq=False)
class Calibrations:
    """The three calibrations and the operating point of the dispenser.

    operating_pressure_psi: the regulator setting (seed: 12.5 psi). pressure_half_range_psi: how far
    a run's mean pressure strays (seed: +-0.1 psi); 0 = exactly at the setting.
    """

    specific_volume: SpecificVolumeCalibration
    flowrate: FlowrateCalibration
    robot_speed: RobotSpeedCalibration
    operating_pressure_psi: float = 12.5
    pressure_half_range_psi: float = 0.1

    @property
    def flowrate_mm3_s(self) -> float:
        """Calibrated mean flowrate at the operating pressure."""
        return float(self.flowrate.predict(self.operating_pressure_psi))

    @property
    def flowrate_sigma_mm3_s(self) -> float:
        """1-sigma of one run's flowrate at the operating pressure (with the pressure's stray)."""
        return self.flowrate.prediction_sigma_within(self.operating_pressure_psi, self.pressure_half_range_psi)


def load_calibrations(folder=None, operating_pressure_psi: float = 12.5, pressure_half_range_psi: float = 0.1) -> Calibrations:
    """The calibrations from ``folder`` (default: the shipped, reconstructed sample data set)."""
    folder = Path(folder) if folder is not None else default_calibration_dir()
    sv = SpecificVolumeCalibration.from_csv(folder / SPECIFIC_VOLUME_CSV)
    fr = FlowrateCalibration.from_csv(folder / FLOWRATE_CSV, sv.mean_mm3_g)
    rs = RobotSpeedCalibration.from_csv(folder / ROBOT_SPEED_CSV)
    return Calibrations(sv, fr, rs, operating_pressure_psi, pressure_half_range_psi)


@dataclass(frozen=True, eq=False)
class DepositPrediction:
    """Predicted deposit of a plan.

    area_mm2, area_sigma_mm2 : (N,) cross-sectional area each waypoint deposits (flowrate / speed)
    and its 1-sigma. waypoint_volume_mm3, waypoint_volume_sigma_mm3 : (N,) the volume deposited
    over each waypoint's share of the path (half of each adjacent step) and its 1-sigma.
    volume_mm3, volume_sigma_mm3: the joint's volume; mass_g, mass_sigma_g: its
    mass (through the specific volume); duration_s: the fill time. The flowrate's error is taken as
    common to the whole run (one pressure setting), so the joint's sigma adds up linearly.
    """

    area_mm2: np.ndarray
    area_sigma_mm2: np.ndarray
    waypoint_volume_mm3: np.ndarray
    waypoint_volume_sigma_mm3: np.ndarray
    volume_mm3: float
    volume_sigma_mm3: float
    mass_g: float
    mass_sigma_g: float
    duration_s: float


def segment_times(step_mm, speed_mm_s) -> np.ndarray:
    """(N-1,) travel time (s) of each step (N-1,) mm between waypoints of speed (N,) mm/s
    (trapezoid in 1/v)."""
    ds = np.asarray(step_mm, float)
    inv = 1.0 / np.asarray(speed_mm_s, float)
    return ds * 0.5 * (inv[:-1] + inv[1:])


def predict_deposit(step_mm, speed_mm_s, flowrate_mm3_s, flowrate_sigma_mm3_s: float = 0.0,
                    specific_volume_mm3_g: float = 631.0, specific_volume_sigma_mm3_g: float = 0.0) -> DepositPrediction:
    """Deposited area per waypoint and volume / mass of the joint, with 1-sigma uncertainties.

    step_mm : (N-1,) path steps; speed_mm_s : (N,); flowrate_mm3_s : scalar or (N,) commanded
    flowrate; flowrate_sigma_mm3_s : its 1-sigma (relative to a scalar flowrate it scales along).
    """
    v = np.asarray(speed_mm_s, float)
    ds = np.asarray(step_mm, float)
    if v.ndim != 1 or ds.shape != (max(len(v) - 1, 0),):
        raise ValueError(f"step_mm, speed_mm_s: expected (N-1,) and (N,), got {ds.shape} and {v.shape}")
    q = np.broadcast_to(np.asarray(flowrate_mm3_s, float), v.shape)
    rel = float(flowrate_sigma_mm3_s) / float(np.mean(q)) if np.mean(q) > 0 else 0.0
    area = q / v
    dt = segment_times(ds, v)
    qm = 0.5 * (q[:-1] + q[1:])
    seg = qm * dt
    share = np.zeros(len(v))
    share[:-1] += 0.5 * seg
    share[1:] += 0.5 * seg
    vol = float(np.sum(seg))
    vol_sig = rel * vol
    sv = float(specific_volume_mm3_g)
    mass = vol / sv
    mass_sig = math.hypot(vol_sig / sv, vol * specific_volume_sigma_mm3_g / sv**2)
    return DepositPrediction(area, rel * area, share, rel * share, vol, vol_sig, mass, mass_sig, float(np.sum(dt)))
