"""Simulated profiler scans of as-built meshes, with ground truth.

The seed's virtual experiments generate sensor data "by incrementing the sensor's bearing,
projecting a beam onto the incident joint face, finding the point of intersection, and adding a
normally distributed random range error corresponding to the sensor's standard deviation"
(section 3.6.2.1). This module does that against real meshes with a real ray caster
(bimadapt.decompose.raycast), and adds what a real cell adds:

- triangulation profilers (Gocator): a point is measured only where the laser reaches it first
  AND the camera (``baseline_mm`` along ``baseline_axis``) sees it; 'scanning' profilers (Hokuyo):
  the beam alone;
- the field of view (ProfilerSpec.in_view: range limits, the trapezoid of a triangulation sensor);
- point spacing: ProfilerSpec.x_spacing_at(z) along +x (triangulation; the bearings are laid out
  from a coarse first cast so the spacing follows the depth of what is hit), or a bearing every
  ``bearing_step_deg`` (scanning);
- returns at grazing incidence (laser-to-normal angle > ``max_incidence_deg``) are dropped;
- Gaussian range noise ``sigma_range_mm`` along the beam; optional outliers (a uniform range
  within the measurement range on the same beam) and mixed pixels at depth edges (a point at a
  random range between the two surfaces, at the bearing between them);
- robot repeatability jitter per pose and a fixed hand-eye error: each profile is measured from
  the true pose ``T_true = T_commanded @ J_i @ E`` (J_i, E small rigid perturbations in the sensor
  frame) but recorded with the commanded pose, as a robot records what it commanded.

Two named conditions: IDEAL (sensor noise only) and REALISTIC (sensor noise + repeatability
jitter + a fixed hand-eye error of 0.05 mm / 0.02 deg in a direction drawn from the seed). The
jitter is the robot's datasheet repeatability +-0.03 mm / +-0.01 deg read per ISO 9283 as the one
home bimadapt.hardware.repeatability reads it (the shipped cell's figures, its DEFAULT): 1-sigma
0.0083 mm / 0.0033 deg per axis, the same noise the hand-eye calibration and its simulation model. Every draw comes from ``numpy.random.default_rng(seed)`` in a
fixed order, so a scan is reproducible bit for bit.

The result is a bimadapt.sense.scanfile.Scan (labels = index into ``object_ids`` of the object
each point was measured on; -1 for outliers and mixed pixels) wrapped with its ground truth.

Example::

    from bimadapt.sense.simulate import simulate_scan, REALISTIC
    from bimadapt.sense.profiler import GOCATOR_2350
    sim = simulate_scan({"A": (vA, fA), "B": (vB, fB)}, GOCATOR_2350, poses, REALISTIC, seed=1)
    sim.scan.profile(0)       # (n, 2) x, z mm of the first profile
    sim.true_poses[0]         # the pose it was really measured from
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from ..decompose.raycast import MISS, RayCaster
from ..frames import check_pose
from ..hardware.repeatability import DEFAULT as REPEATABILITY
from ..limits import LIMITS, check_count
from ..model.scene import Scene
from ..tolerance import TOL
from .profiler import ProfilerSpec
from .scanfile import Scan, default_meta, sensor_meta

_HINT = "use a larger step (fewer profiles) or a sensor with a coarser point spacing"
SURFACE, MIXED, OUTLIER = 0, 1, 2
"""Point kinds in SimulatedScan.kinds."""


@dataclass(frozen=True)
class SimulationConditions:
    """The error model of a simulated scan. Lengths mm, angles deg, all 1-sigma unless noted.

    noise_scale : multiplies the profiler's sigma_range_mm (0 = noise-free ranges). Default 1.
    outlier_fraction : probability that a measured point is replaced by an outlier. Default 0.
    mixed_pixel_fraction : probability that a depth edge between two neighbouring measured points
        (range jump > mixed_pixel_jump_mm) yields a mixed pixel between them. Default 0.
    mixed_pixel_jump_mm : range jump that counts as a depth edge. Default 1 mm.
    pose_sigma_mm / pose_sigma_deg : robot repeatability jitter, per axis, per pose. Default 0.
    hand_eye_mm / hand_eye_deg : magnitude of the fixed hand-eye error (translation, rotation),
        its directions drawn from the seed. Default 0.
    """

    name: str = "ideal"
    noise_scale: float = 1.0
    outlier_fraction: float = 0.0
    mixed_pixel_fraction: float = 0.0
    mixed_pixel_jump_mm: float = 1.0
    pose_sigma_mm: float = 0.0
    pose_sigma_deg: float = 0.0
    hand_eye_mm: float = 0.0
    hand_eye_deg: float = 0.0

    def __post_init__(self):
        for f in ("noise_scale", "mixed_pixel_jump_mm", "pose_sigma_mm", "pose_sigma_deg", "hand_eye_mm", "hand_eye_deg"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{f}: must be a finite value >= 0, got {v}")
        for f in ("outlier_fraction", "mixed_pixel_fraction"):
            v = getattr(self, f)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{f}: must be a probability in [0, 1], got {v}")

    def with_(self, **changes) -> "SimulationConditions":
        """A copy with some fields changed."""
        return replace(self, **changes)


IDEAL = SimulationConditions(name="ideal")
REALISTIC = SimulationConditions(
    name="realistic", pose_sigma_mm=REPEATABILITY.sigma_mm, pose_sigma_deg=REPEATABILITY.sigma_deg, hand_eye_mm=0.05,
    hand_eye_deg=0.02
)
"""The robot's pose jitter per ISO 9283 (hardware.repeatability.DEFAULT, the shipped cell's +-0.03 mm /
+-0.01 deg: 0.0083 mm / 0.0033 deg per axis); until 2026-12-22 0.03 mm / 0.01 deg per axis."""
CONDITIONS: dict[str, SimulationConditions] = {c.name: c for c in (IDEAL, REALISTIC)}


def conditions(name: str) -> SimulationConditions:
    """The named condition preset; ValueError listing the known names."""
    try:
        return CONDITIONS[name]
    except KeyError:
        raise ValueError(f"unknown simulation condition '{name}' (known: {', '.join(sorted(CONDITIONS))})") from None


@dataclass(frozen=True)
class SimulationOptions:
    """Numerical knobs of the simulator.

    coarse_rays : rays of the first cast that finds the depth per bearing, from which the
        triangulation bearings are laid out to follow x_spacing_at(z). Default 512.
    """

    coarse_rays: int = 512

    def __post_init__(self):
        if self.coarse_rays < 2:
            raise ValueError(f"coarse_rays: need at least 2, got {self.coarse_rays}")


@dataclass(frozen=True, eq=False)
class SimulatedScan:
    """A simulated Scan and its ground truth.

    scan : Scan; poses (P, 4, 4) commanded T_world_sensor, points (N, 2) x, z mm, offsets (P+1,),
        labels (N,) int64 index into object_ids (-1: outlier or mixed pixel).
    true_poses : (P, 4, 4) the poses the profiles were really measured from.
    T_hand_eye_error : (4, 4) the fixed error E (T_true = T_commanded @ J_i @ E).
    object_ids : tuple of str, the label names. kinds : (N,) int8, SURFACE / MIXED / OUTLIER.
    conditions : the SimulationConditions used; seed : int.
    """

    scan: Scan
    true_poses: np.ndarray
    T_hand_eye_error: np.ndarray
    object_ids: tuple
    kinds: np.ndarray
    conditions: SimulationConditions
    seed: int

    @property
    def poses(self) -> np.ndarray:
        return self.scan.poses

    @property
    def points(self) -> np.ndarray:
        return self.scan.points

    @property
    def offsets(self) -> np.ndarray:
        return self.scan.offsets

    @property
    def labels(self) -> np.ndarray:
        return self.scan.labels

    def truth_dict(self) -> dict:
        """JSON-ready ground truth (for NAME.truth.json): object ids, condition, seed, true poses,
        hand-eye error."""
        from dataclasses import asdict

        return {
            "objects": list(self.object_ids),
            "conditions": asdict(self.conditions),
            "seed": int(self.seed),
            "true_poses": self.true_poses.tolist(),
            "T_hand_eye_error": self.T_hand_eye_error.tolist(),
            "label_missing": -1,
        }


def _rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations of rotation vectors w (n, 3) in radians (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)
    k = np.divide(w, th[:, None], out=np.zeros_like(w), where=th[:, None] > 0)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -k[:, 2], k[:, 1]
    K[:, 1, 0], K[:, 1, 2] = k[:, 2], -k[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _small_poses(rot_rad: np.ndarray, trans_mm: np.ndarray) -> np.ndarray:
    T = np.broadcast_to(np.eye(4), (len(rot_rad), 4, 4)).copy()
    T[:, :3, :3] = _rotvec_to_matrix(rot_rad)
    T[:, :3, 3] = trans_mm
    return T


CAST_CHUNK_RAYS = 1 << 18
"""Rays per ray-casting call of a simulation: bounds its memory (a 2 m joint scanned every 0.5 mm
is 4.4 M rays) without changing a ray's result."""


def _unit(rng, n=1) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _triangulation_bearings(caster, spec: ProfilerSpec, poses_true, options: SimulationOptions):
    """Per-profile bearings (rad) spaced so the x spacing follows spec.x_spacing_at(depth)."""
    if spec.x_spacing_near_mm is None or spec.x_spacing_far_mm is None:
        raise ValueError(f"spec: triangulation profiler {spec.name} needs x_spacing_near_mm and x_spacing_far_mm")
    P = len(poses_true)
    what = f"simulation: the rays of {P} profile(s) of {spec.name}"
    check_count(P * options.coarse_rays, LIMITS.simulated_rays, what + f" x {options.coarse_rays} coarse rays", _HINT)
    h = math.radians(spec.half_angle_deg)
    th_c = np.linspace(-h, h, options.coarse_rays)
    dirs_s = np.column_stack([np.sin(th_c), np.zeros_like(th_c), np.cos(th_c)])
    t = np.empty((P, len(th_c)))
    step = max(1, CAST_CHUNK_RAYS // len(th_c))
    for a in range(0, P, step):  # a bounded number of rays per cast (memory)
        pp = poses_true[a:a + step]
        o = np.repeat(pp[:, :3, 3], len(th_c), axis=0)
        d = np.einsum("pij,nj->pni", pp[:, :3, :3], dirs_s).reshape(-1, 3)
        t[a:a + step] = caster.cast(o, d).t.reshape(len(pp), -1)
    z = np.where(np.isfinite(t), t * np.cos(th_c)[None], spec.far_mm)
    z = np.clip(z, spec.near_mm, spec.far_mm)
    sp = spec.x_spacing_at(z)  # linear in z, elementwise
    rho = z / (np.cos(th_c)[None] ** 2 * sp)  # bearings per radian: dx = z sec^2(theta) dtheta
    cum = np.concatenate([np.zeros((P, 1)), np.cumsum(0.5 * (rho[:, 1:] + rho[:, :-1]) * np.diff(th_c)[None], axis=1)], axis=1)
    check_count(float(np.sum(cum[:, -1])), LIMITS.simulated_rays, what + " at its point spacing", _HINT)
    out = []
    for p in range(P):
        n = int(math.floor(cum[p, -1]))
        out.append(np.interp(np.arange(n) + 0.5, cum[p], th_c))
    return out


def simulate_scan(
    meshes,
    spec: ProfilerSpec,
    poses,
    conditions: SimulationConditions = IDEAL,
    seed: int = 0,
    caster: RayCaster | None = None,
    options: SimulationOptions = SimulationOptions(),
    record: dict | None = None,
) -> SimulatedScan:
    """Simulate one profile per commanded sensor pose.

    meshes : Scene, or mapping id -> Workpiece / (vertices (V, 3) mm, faces (F, 3)): the as-built
        geometry in the robot's world frame. Ignored when ``caster`` (over the same meshes) is given.
    spec : the ProfilerSpec. poses : (P, 4, 4) or (4, 4) commanded T_world_sensor, mm.
    conditions : error model (IDEAL, REALISTIC or a variant). seed : the one random seed.
    record : what the scan was taken of, added to its meta (scanfile.joint_record: model, joint).
    Returns a SimulatedScan (scan.points (N, 2) x, z mm in each profile's sensor plane).
    """
    if not isinstance(spec, ProfilerSpec):
        raise ValueError(f"spec: expected a ProfilerSpec, got {type(spec).__name__}")
    if not isinstance(conditions, SimulationConditions):
        raise ValueError(f"conditions: expected SimulationConditions, got {type(conditions).__name__}")
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape == (4, 4):
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise ValueError(f"poses: expected (P, 4, 4) with P >= 1, got shape {poses.shape}")
    for i, T in enumerate(poses):
        check_pose(T, f"poses[{i}]")
    if caster is None:
        objects = meshes.objects if isinstance(meshes, Scene) else meshes
        if not isinstance(objects, Mapping):
            raise ValueError("meshes: expected a Scene or a mapping id -> mesh")
        caster = RayCaster(objects)
    P = check_count(len(poses), LIMITS.profiles, "simulation: the profiles (poses)", _HINT)
    rng = np.random.default_rng(seed)

    # true poses: T_true = T_cmd @ J_i @ E (draw order: E, then all J)
    axis_t, axis_r = _unit(rng), _unit(rng)
    E = _small_poses(axis_r * math.radians(conditions.hand_eye_deg), axis_t * conditions.hand_eye_mm)[0]
    jt = rng.normal(scale=conditions.pose_sigma_mm, size=(P, 3))
    jr = rng.normal(scale=math.radians(conditions.pose_sigma_deg), size=(P, 3))
    J = _small_poses(jr, jt)
    true_poses = poses @ J @ E

    if spec.kind == "triangulation":
        bearings = _triangulation_bearings(caster, spec, true_poses, options)
    else:
        h = spec.half_angle_deg
        check_count(P * (2 * h / spec.bearing_step_deg + 1), LIMITS.simulated_rays,
                    f"simulation: the rays of {P} profile(s) of {spec.name} at its bearing step", _HINT)
        k = math.floor(h / spec.bearing_step_deg + TOL.angle_deg)
        b = np.radians(np.arange(-k, k + 1) * spec.bearing_step_deg)
        bearings = [b] * P
    counts = np.array([len(b) for b in bearings])
    th = np.concatenate(bearings) if counts.sum() else np.zeros(0)
    prof = np.repeat(np.arange(P), counts)
    N = len(th)
    t = np.zeros(N)
    label = np.zeros(N, np.int64)
    ok = np.zeros(N, dtype=bool)
    for a in range(0, N, CAST_CHUNK_RAYS):  # a bounded number of rays per cast (memory); per ray the same
        th_c, pr_c = th[a:a + CAST_CHUNK_RAYS], prof[a:a + CAST_CHUNK_RAYS]
        dirs_s = np.column_stack([np.sin(th_c), np.zeros_like(th_c), np.cos(th_c)])
        d = np.einsum("nij,nj->ni", true_poses[pr_c, :3, :3], dirs_s)
        o = true_poses[pr_c, :3, 3]
        hits = caster.cast(o, d)
        t_c, label_c = hits.t, hits.index
        ok_c = np.isfinite(t_c) & (label_c != MISS)
        t_hit = np.where(ok_c, t_c, 0.0)  # a miss has t = inf, and inf * sin(0) would be NaN
        x, z = t_hit * np.sin(th_c), t_hit * np.cos(th_c)
        with np.errstate(invalid="ignore"):
            ok_c &= np.asarray(spec.in_view(np.where(ok_c, x, 0.0), np.where(ok_c, z, 0.0)), dtype=bool)
        cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, d))
        ok_c &= cos_inc >= math.cos(math.radians(spec.max_incidence_deg))
        if spec.kind == "triangulation" and spec.baseline_mm > 0 and np.any(ok_c):
            axis = 0 if spec.baseline_axis == "x" else 1
            cam = true_poses[pr_c[ok_c], :3, 3] + spec.baseline_mm * true_poses[pr_c[ok_c], :3, axis]
            pts_w = o[ok_c] + t_c[ok_c, None] * d[ok_c]
            dist, tc = caster.first_hit_distance_to(cam, pts_w)
            seen = tc >= dist - TOL.ray_mm
            ok_c[np.nonzero(ok_c)[0][~seen]] = False
        t[a:a + CAST_CHUNK_RAYS], label[a:a + CAST_CHUNK_RAYS], ok[a:a + CAST_CHUNK_RAYS] = t_c, label_c, ok_c

    # the rest draws noise, in a fixed order: range noise, outliers, mixed pixels
    idx = np.nonzero(ok)[0]
    r = t[idx] + rng.normal(scale=spec.sigma_range_mm * conditions.noise_scale, size=len(idx))
    kind = np.full(len(idx), SURFACE, dtype=np.int8)
    lab = label[idx].astype(np.int64)
    is_out = rng.random(len(idx)) < conditions.outlier_fraction
    r_out = rng.uniform(spec.near_mm, spec.far_mm, size=len(idx))
    r = np.where(is_out, r_out, r)
    kind[is_out] = OUTLIER
    lab[is_out] = -1
    th_m, pr_m = th[idx], prof[idx]
    # mixed pixels: neighbouring bearings of one profile, both measured, at a depth edge
    nb = (np.diff(idx) == 1) & (pr_m[1:] == pr_m[:-1])
    edge = nb & (np.abs(np.diff(t[idx])) > conditions.mixed_pixel_jump_mm)
    u_mix = rng.random(len(edge))
    f_mix = rng.random(len(edge))
    mix = edge & (u_mix < conditions.mixed_pixel_fraction)
    if np.any(mix):
        j = np.nonzero(mix)[0]
        rm = r[j] + f_mix[j] * (r[j + 1] - r[j])
        thm = 0.5 * (th_m[j] + th_m[j + 1])
        r = np.concatenate([r, rm])
        th_m = np.concatenate([th_m, thm])
        pr_m = np.concatenate([pr_m, pr_m[j]])
        lab = np.concatenate([lab, np.full(len(j), -1, np.int64)])
        kind = np.concatenate([kind, np.full(len(j), MIXED, np.int8)])
        order = np.lexsort((th_m, pr_m))
        r, th_m, pr_m, lab, kind = r[order], th_m[order], pr_m[order], lab[order], kind[order]
    pts = np.column_stack([r * np.sin(th_m), r * np.cos(th_m)])
    offsets = np.concatenate([[0], np.cumsum(np.bincount(pr_m, minlength=P))]).astype(np.int64)
    meta = default_meta(
        sensor_meta(spec),
        simulation={"conditions": conditions.name, "seed": int(seed), "objects": list(caster.ids)},
        **(record or {}),
    )
    scan = Scan(poses=poses.copy(), points=pts, offsets=offsets, meta=meta, labels=lab)
    return SimulatedScan(
        scan=scan,
        true_poses=true_poses,
        T_hand_eye_error=E,
        object_ids=caster.ids,
        kinds=kind,
        conditions=conditions,
        seed=int(seed),
    )


def simulate_profile(
    meshes,
    spec: ProfilerSpec,
    T_world_sensor,
    conditions: SimulationConditions = IDEAL,
    seed: int = 0,
    caster: RayCaster | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One profile: (points (n, 2) x, z mm in the sensor plane, labels (n,) int64 object index).

    See simulate_scan; T_world_sensor : (4, 4) commanded pose.
    """
    sim = simulate_scan(meshes, spec, np.asarray(T_world_sensor, float)[None], conditions, seed, caster)
    return sim.scan.points, sim.scan.labels
