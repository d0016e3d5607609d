"""Simulated hand-eye calibration scans: profiles of a sphere from planned flange poses.

What a cell does, in order: the robot moves its flange to the commanded pose (and lands within its
repeatability: T_base_flange_true = T_base_flange_cmd @ J_i, J_i a small rigid error in the flange
frame, Gaussian per axis with the 1-sigma of the sensor robot's ISO 9283 repeatability: +-0.03 mm /
+-0.01 deg on the datasheet are 0.0083 mm / 0.0033 deg, bimadapt.hardware.repeatability); the profiler, mounted at the
TRUE hand-eye transform (T_flange_sensor_true = T_flange_sensor_believed @ E), measures the sphere;
the robot records its commanded flange pose. The scan file records T_world_sensor =
T_base_flange_cmd @ T_flange_sensor_believed (a scan is a scan, docs/scan-format.md) and the believed
hand-eye in ``meta["calibration"]``, so the flange poses are recovered exactly.

Rays are cast analytically on the sphere in each scan plane: the triangulation profiler's bearings
spaced by ``x_spacing_at(standoff)``, the field of view (ProfilerSpec.in_view), the incidence limit
and the camera's line of sight (the camera ``baseline_mm`` along the sensor's +y must see the point:
(camera - p) . n > 0 on a sphere), then Gaussian range noise ``sigma_range_mm`` along the beam.

Random draws, all from ``numpy.random.default_rng(seed)`` in this order: the true hand-eye error E
(translation direction, rotation axis, then magnitudes when drawn), the pose jitter J (P x 6), the
range noise of all points.

Example::

    from bimadapt.sense.handeye_sim import simulate_calibration
    sim = simulate_calibration(cell, Sphere(50.0), at=(1500, 0, 500), n_poses=30, seed=1,
                               hand_eye_error=(1.0, 0.5))
    sim.scan, sim.T_flange_sensor_true
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frames import invert, small_pose
from ..hardware.repeatability import of_sensor_robot
from .artefact import Sphere, artefact_pose, artefact_profiles, sphere_profiles  # noqa: F401 (re-exported)
from .handeye import CALIBRATION_KEY, flange_poses  # noqa: F401 (re-exported)
from .handeye_plan import plan_poses
from .profiler import ProfilerSpec
from .scanfile import Scan, default_meta, sensor_meta


@dataclass(frozen=True, eq=False)
class SimulatedCalibration:
    """scan : the Scan (poses T_base_sensor as believed). T_base_flange : (P, 4, 4) recorded (commanded)
    flange poses. T_flange_sensor_true / _believed : (4, 4). centre_mm : (3,) the artefact's true
    origin (the sphere's centre); T_base_artefact : (4, 4) its true pose. seed : int."""

    scan: Scan
    T_base_flange: np.ndarray
    T_flange_sensor_true: np.ndarray
    T_flange_sensor_believed: np.ndarray
    centre_mm: np.ndarray
    artefact: object
    seed: int
    T_base_artefact: np.ndarray | None = None

    def truth_dict(self) -> dict:
        d = {"T_flange_sensor_true": self.T_flange_sensor_true.tolist(),
             "T_flange_sensor_believed": self.T_flange_sensor_believed.tolist(),
             "centre_mm": self.centre_mm.tolist(), "artefact": self.artefact.spec, "seed": int(self.seed)}
        if self.T_base_artefact is not None:
            d["T_base_artefact"] = np.asarray(self.T_base_artefact).tolist()
        return d


PLACEMENT_ERROR = (2.0, 1.0)
"""How far (mm, deg; 1-sigma per axis) a step block's or a plate's true pose is from the nominal
one the crew gives (drawn after the hand-eye error; a sphere's centre is found from its points)."""


def simulate_calibration(cell, sphere, at, n_poses: int = 30, seed: int = 0,
                         hand_eye_error=(1.0, 0.5), pose_sigma_mm: float | None = None, pose_sigma_deg: float | None = None,
                         noise_scale: float = 1.0, T_base_flange=None) -> SimulatedCalibration:
    """Simulate a calibration scan of the artefact ``sphere`` (a Sphere, StepBlock or PlateWithHole)
    at ``at`` in the sensor robot's base: the centre (3,) mm, or for the others their nominal pose
    (artefact_pose: (3,), (4,) with a turn about the vertical in deg, or (4, 4)); the true pose of a
    step block or a plate differs from it by PLACEMENT_ERROR.

    cell : bimadapt.model.cell.Cell (its sensor's believed mount and profiler).
    hand_eye_error : (mm, deg) magnitudes of the true hand-eye error E, or None to draw them
        uniformly in [0, 2 mm] and [0, 1 deg] (directions always drawn). pose_sigma_mm/_deg : robot
        repeatability on the recorded flange poses, 1-sigma per axis (0 = ideal robot; None: the
        cell's sensor robot's ISO 9283 figures converted, hardware.repeatability). T_base_flange : (P, 4, 4)
        commanded flange poses (default: plan_poses for the cell).
    """
    spec = cell.sensor.spec
    T_b = cell.sensor.T_flange_sensor
    rp = of_sensor_robot(cell)
    pose_sigma_mm = rp.sigma_mm if pose_sigma_mm is None else pose_sigma_mm
    pose_sigma_deg = rp.sigma_deg if pose_sigma_deg is None else pose_sigma_deg
    T_nominal = artefact_pose(at)
    centre = T_nominal[:3, 3].copy()
    rng = np.random.default_rng(seed)
    axis_t = rng.normal(size=3)
    axis_t /= np.linalg.norm(axis_t)
    axis_r = rng.normal(size=3)
    axis_r /= np.linalg.norm(axis_r)
    if hand_eye_error is None:
        mm, deg = rng.uniform(0.0, 2.0), rng.uniform(0.0, 1.0)
    else:
        mm, deg = float(hand_eye_error[0]), float(hand_eye_error[1])
    E = small_pose(axis_r * math.radians(deg), axis_t * mm)
    T_true = T_b @ E
    T_art = T_nominal.copy()
    if not isinstance(sphere, Sphere):
        e = rng.normal(size=6) * np.repeat([PLACEMENT_ERROR[0], math.radians(PLACEMENT_ERROR[1])], 3)
        T_art = T_nominal @ small_pose(e[3:], e[:3])
    if T_base_flange is None:
        T_base_flange = plan_poses(T_nominal, sphere, spec, T_b, n_poses).T_base_flange
    Tbf = np.asarray(T_base_flange, float)
    P = len(Tbf)
    jt = rng.normal(scale=pose_sigma_mm, size=(P, 3))
    jr = rng.normal(scale=math.radians(pose_sigma_deg), size=(P, 3))
    Tbf_true = np.stack([Tbf[i] @ small_pose(jr[i], jt[i]) for i in range(P)])
    profiles = artefact_profiles(sphere, T_art, Tbf_true @ T_true, spec, rng, noise_scale)
    rec = {"kind": "hand-eye", "artefact": sphere.spec, "robot": cell.sensor.robot, "T_flange_sensor": T_b.tolist()}
    if not isinstance(sphere, Sphere):
        rec["T_base_artefact"] = T_nominal.tolist()  # the rough pose the crew gives
    meta = default_meta(sensor_meta(spec), **{CALIBRATION_KEY: rec}, simulation={"seed": int(seed)})
    scan = Scan.from_profiles(Tbf @ T_b, profiles, meta=meta)
    return SimulatedCalibration(scan, Tbf, T_true, T_b, T_art[:3, 3].copy(), sphere, int(seed), T_art)


def write_simulated_calibration(cell_path, artefact, out_dir, at=None, n_poses: int = 30, seed: int = 0,
                                hand_eye_error=None, realistic: bool = True,
                                plan: str = "optimal") -> tuple[SimulatedCalibration, list]:
    """`bimadapt cell simulate-calibration`: DIR/calibration.npz and DIR/calibration.truth.json.

    at : the artefact's place in the sensor robot's base (artefact_pose; default (1500, 0, 300)).
    hand_eye_error : (mm, deg) or None (drawn up to 2 mm / 1 deg). realistic : the sensor robot's
    repeatability (its ISO 9283 figures as a per-axis 1-sigma) on the recorded poses (else an ideal robot).
    plan : the commanded poses, "optimal" (handeye_plan.optimal_plan, as plan-calibration makes
    them) or "spread" (handeye_plan.plan_poses).
    """
    from pathlib import Path

    from ..model.cell import load_cell
    from .artefact import parse_artefact
    from .scanfile import write_scan, write_truth

    cell = load_cell(cell_path)
    sphere = parse_artefact(artefact)
    at = DEFAULT_AT if at is None else at
    T_bf = None
    if plan == "optimal":
        from .handeye_plan import optimal_plan

        T_bf = optimal_plan(artefact_pose(at), sphere, cell, n_poses).plan.T_base_flange
    sim = simulate_calibration(cell, sphere, at, n_poses, seed, hand_eye_error,
                               pose_sigma_mm=None if realistic else 0.0, pose_sigma_deg=None if realistic else 0.0,
                               T_base_flange=T_bf)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scan_path = write_scan(sim.scan, out / "calibration.npz")
    truth = write_truth(sim.truth_dict(), scan_path)
    return sim, [scan_path, truth]


DEFAULT_AT = (1500.0, 0.0, 300.0)
"""Default sphere centre (mm, in the sensor robot's base): 1.5 m in front of the robot, 0.3 m up."""
