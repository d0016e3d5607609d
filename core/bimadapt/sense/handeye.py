"""Hand-eye calibration of a 2D laser profiler: T_flange_sensor from scans of a calibration artefact.

The robot scans an artefact of known geometry (a precision sphere, a step block or a plate with a
hole: bimadapt.sense.artefact) from many flange poses. Every profile point (x, z) of pose i,
mapped through the recorded flange pose and the unknown hand-eye transform, lies on the artefact::

    p_base = T_base_flange_i @ T_flange_sensor @ [x, 0, z, 1],    d(T_base_artefact^-1 p_base) = 0

(d the artefact's signed distance; |p - c| - R for the sphere), so the hand-eye transform (6
parameters) and the artefact's pose (the sphere's centre, 3; the others' 5 observable axes) follow
from nonlinear least squares on the point-to-surface distances (scipy.optimize.least_squares, 'trf'
with a robust soft-L1 loss whose scale is the expected point noise). The dissertation calibrated
its cell by hand (seed 4.4); this is the data-driven replacement.

Parameters: T_flange_sensor = [Exp(w) R0 | t0 + v], v (mm) and w (rad, rotation vector) in the
flange frame about the believed mount (R0, t0); so the reported sigmas are along and about the
flange's axes.

Noise and uncertainty: the residuals of one profile share its pose's repeatability error, so their
covariance is S_i = s^2 I + G_i D G_i^T (s the profiler's range noise, D the repeatability per
axis, G_i the residuals' derivative by the pose error). After the robust fit, generalised least
squares whitens each profile by S_i; its covariance (J^T S^-1 J)^-1 is the Cramer-Rao bound, the
best any unbiased estimate from these profiles can do (information_bound, plan_bound). With plain
least squares (weighting="ols") the covariance is the sandwich H^-1 (J^T S J) H^-1.

Checks (a bad calibration set is refused, never returned; Refusal is the typed reason): fewer than
``min_poses`` usable poses; a condition number of the column-equilibrated Jacobian beyond
``max_condition`` (poses that leave a parameter unobservable, e.g. all parallel); a residual RMS
beyond ``residual_factor`` x what the sensor noise and the robot's repeatability explain, or a
fitted size (the sphere's diameter, the step's height, the hole's diameter set free in a second
fit) that differs from the nominal one (a wrong artefact size).

Example::

    from bimadapt.sense.handeye import calibrate_hand_eye, HandEyeOptions
    from bimadapt.sense.artefact import Sphere
    res = calibrate_hand_eye(T_base_flange, profiles, T_flange_sensor_believed, Sphere(50.0))
    res.T_flange_sensor, res.sigma_mm, res.sigma_deg, res.condition_number
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from ..errors import EXIT_REFUSED, BimAdaptError
from ..frames import check_pose, geodesic_deg, invert, rotvec_matrix, small_pose
from ..hardware.repeatability import DEFAULT as DEFAULT_REPEATABILITY
from ..hardware.repeatability import of_sensor_robot
from .artefact import Sphere, artefact_pose
from .scanfile import Scan


CALIBRATION_KEY = "calibration"
"""meta key of a calibration scan: {"kind": "hand-eye", "artefact": spec, "T_flange_sensor": believed}."""


class Refusal(enum.Enum):
    """Why a calibration set was refused (typed; the message says the figures)."""

    TOO_FEW_POSES = "too_few_poses"
    ILL_CONDITIONED = "ill_conditioned"
    RESIDUALS = "residuals"
    WRONG_SIZE = "wrong_size"
    NOT_CONVERGED = "not_converged"


class CalibrationRefused(BimAdaptError):
    """A calibration set that does not determine the result (exit 1: it ran and refused)."""

    exit_code = EXIT_REFUSED

    def __init__(self, reason: Refusal, message: str):
        super().__init__(f"{message} [refused: {reason.value}]")
        self.reason = reason


@dataclass(frozen=True)
class HandEyeOptions:
    """Noise model and acceptance limits. Lengths mm, angles deg, 1-sigma.

    sensor_sigma_mm : point noise along the beam (default: the profiler's sigma_range_mm, given by
        the caller; 0.02 for the Gocator 2350 preset).
    pose_sigma_mm / pose_sigma_deg : the robot's repeatability as a 1-sigma per axis on a recorded
        flange pose (default: the ISO 9283 datasheet figures +-0.03 mm / +-0.01 deg of
        bimadapt.hardware.repeatability.DEFAULT converted, 0.0083 mm / 0.0033 deg; for_cell takes
        the cell's).
    min_poses : fewest usable poses (default 8: 9 unknowns, 3 constraints per profile, so 3 is
        the bare minimum; 8 leaves redundancy to see an outlying pose).
    min_points : fewest sphere points for a profile to count (default 20).
    max_points : each profile is thinned evenly to at most this many points (default 200: on the
        development seeds the plate's 30-pose p95 goes from 0.0120 mm at 80 points to 0.0093 mm at
        200, for about twice the CPU, ~4.5 s per calibration).
    max_condition : largest condition number of the column-equilibrated Jacobian (default 1e3;
        a good set of 30 poses gives about 10-30, parallel poses 1e6 and more).
    residual_factor : refuse when the residual RMS exceeds this many times the expected RMS.
    diameter_tolerance_mm : refuse when the fitted size (the sphere's diameter, the step's height,
        the hole's diameter) differs from the nominal one by more than this plus 4 of its sigmas
        (default 0.05 mm; a precision artefact is true to microns).
    weighting : "gls" (default) whitens each pose's residuals by their covariance (sensor noise and
        repeatability), the estimator that attains the Cramer-Rao bound; "ols" plain least squares.
    edge_margin_mm : points nearer than this to an artefact's edge (a step block's riser, a hole's
        rims; artefact.edge_distance) are left out of the final GLS fit, its covariance and the plan's
        bound: there a pose error moves a point across the edge, its distance is not linear in the
        error and the stated sigma would be optimistic (default 1.0 mm).
    sensor_noise : how the range noise enters a point's distance to the surface: "normal" (default)
        sigma along the normal whatever the incidence; "beam" along the laser's ray, so sigma
        |cos(incidence)| along the normal (a profiler measures range; BEAM_COS_FLOOR near grazing),
        in the GLS weights, the covariance and the plan's bound. "beam" states the plate's sigmas
        truer on the development seeds but slightly optimistic on the held-out ones (docs/robot-cell.md),
        so the conservative "normal" stays the default. The residual check and the outlier gate keep
        the full sigma.
    """

    sensor_sigma_mm: float = 0.02
    pose_sigma_mm: float = DEFAULT_REPEATABILITY.sigma_mm
    pose_sigma_deg: float = DEFAULT_REPEATABILITY.sigma_deg
    min_poses: int = 8
    min_points: int = 20
    max_points: int = 200
    max_condition: float = 1e3
    residual_factor: float = 1.5
    diameter_tolerance_mm: float = 0.05
    weighting: str = "gls"
    edge_margin_mm: float = 1.0
    sensor_noise: str = "normal"

    def __post_init__(self):
        if self.sensor_noise not in ("beam", "normal"):
            raise ValueError(f"sensor_noise: expected 'beam' or 'normal', got {self.sensor_noise!r}")

    @classmethod
    def for_cell(cls, cell, **changes) -> "HandEyeOptions":
        """The noise model of a cell: its profiler's range noise and its sensor robot's ISO 9283
        repeatability as a per-axis 1-sigma (bimadapt.hardware.repeatability.of_sensor_robot)."""
        rp = of_sensor_robot(cell)
        kw = {"sensor_sigma_mm": cell.sensor.spec.sigma_range_mm, "pose_sigma_mm": rp.sigma_mm,
              "pose_sigma_deg": rp.sigma_deg}
        return cls(**{**kw, **changes})


@dataclass(frozen=True)
class HandEyeResult:
    """A calibrated hand-eye transform.

    T_flange_sensor : (4, 4) mm. centre_mm : (3,) the artefact's origin (the sphere's centre) in
    the robot's base; T_base_artefact : (4, 4) its pose.
    covariance : (6+k, 6+k) of (v mm, w deg, the artefact pose's k free axes mm / deg): v, w the
        translation and rotation of the hand-eye transform along / about the flange's axes.
    sigma_mm, sigma_deg : (3,) 1-sigma of v and w. residual_rms_mm : RMS point-to-sphere distance.
    expected_rms_mm : what sensor noise and repeatability explain. condition_number : of the
    column-equilibrated Jacobian. fitted_diameter_mm / _sigma_mm : the diameter set free.
    n_poses, n_points : used. spread_deg : largest angle between two flange orientations.
    """

    T_flange_sensor: np.ndarray
    centre_mm: np.ndarray
    covariance: np.ndarray
    sigma_mm: np.ndarray
    sigma_deg: np.ndarray
    residual_rms_mm: float
    expected_rms_mm: float
    condition_number: float
    fitted_diameter_mm: float
    fitted_diameter_sigma_mm: float
    n_poses: int
    n_points: int
    spread_deg: float
    T_base_artefact: np.ndarray | None = None

    @property
    def position_sigma_mm(self) -> float:
        """Per-axis RMS 1-sigma of the translation, mm."""
        return float(math.sqrt(np.mean(self.sigma_mm**2)))

    @property
    def orientation_sigma_deg(self) -> float:
        """Per-axis RMS 1-sigma of the rotation, deg."""
        return float(math.sqrt(np.mean(self.sigma_deg**2)))


def _skew_rows(q):
    """(n, 3, 3) cross-product matrices [q]_x of q (n, 3)."""
    K = np.zeros((len(q), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -q[:, 2], q[:, 1], -q[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = q[:, 2], -q[:, 1], q[:, 0]
    return K


def _small(d):
    """(4, 4) [Exp(w) | t] of d = (t mm 3, w rad 3)."""
    return small_pose(d[3:6], d[:3])


class _Problem:
    """The stacked residuals of all points; parameters (v 3, w 3, a k[, size]).

    v, w : the hand-eye correction about the believed mount (R0, t0). a : the artefact pose's free
    axes (artefact.free_axes) of T_base_artefact = T_ba0 @ [Exp(a_w) | a_t]. size : the artefact's
    checked dimension (artefact.size_mm) when set free.
    """

    def __init__(self, T_base_flange, pts_s, pose_of, T0, artefact, T_ba0):
        self.Tbf = T_base_flange
        self.ps = pts_s  # (n, 3) sensor-frame points [x, 0, z]
        self.pose = pose_of  # (n,) pose index
        self.R0, self.t0 = T0[:3, :3], T0[:3, 3]
        self.art = artefact
        self.Tba0 = np.asarray(T_ba0, float)
        self.free = np.flatnonzero(artefact.free_axes)
        self.k = len(self.free)
        self.Rbf = T_base_flange[pose_of, :3, :3]
        self.tbf = T_base_flange[pose_of, :3, 3]

    def hand_eye(self, x):
        T = np.eye(4)
        T[:3, :3] = rotvec_matrix(x[3:6]) @ self.R0
        T[:3, 3] = self.t0 + x[:3]
        return T

    def artefact_pose(self, x):
        d = np.zeros(6)
        d[self.free] = x[6:6 + self.k]
        return self.Tba0 @ _small(d)

    def size(self, x):
        return x[6 + self.k] if len(x) > 6 + self.k else None

    def points(self, x):
        T = self.hand_eye(x)
        pf = self.ps @ T[:3, :3].T + T[:3, 3]
        pb = np.einsum("nij,nj->ni", self.Rbf, pf) + self.tbf
        return pf, pb

    def local(self, x):
        pf, pb = self.points(x)
        Ta = self.artefact_pose(x)
        return pf, (pb - Ta[:3, 3]) @ Ta[:3, :3], Ta

    def residuals(self, x):
        _, q, _ = self.local(x)
        return self.art.local_distance(q, self.size(x))[0]

    def jacobian(self, x):
        """(n, 6+k[+1]) d residual / d parameters (w and a left/right-trivialised, exact at 0)."""
        pf, q, Ta = self.local(x)
        size = self.size(x)
        _, g = self.art.local_distance(q, size)
        n = g @ Ta[:3, :3].T  # the surface normal in the base
        nf = np.einsum("ni,nij->nj", n, self.Rbf)  # ... and in the flange frame
        J = np.empty((len(q), len(x)))
        J[:, 0:3] = nf
        J[:, 3:6] = np.cross(pf, nf)  # n^T R [-[pf]x] = (pf x nf)
        J[:, 6:6 + self.k] = np.hstack([-g, -np.cross(q, g)])[:, self.free]
        if size is not None:
            eps = 1e-4 * max(abs(size), 1.0)
            J[:, -1] = (self.art.local_distance(q, size + eps)[0] - self.art.local_distance(q, size - eps)[0]) / (2 * eps)
        return J, nf, pf

    def rebased(self, x):
        """The same problem linearised at x (x becomes zeros but the size)."""
        return _Problem(self.Tbf, self.ps, self.pose, self.hand_eye(x), self.art, self.artefact_pose(x))


def _point_variance(sensor_sigma, n):
    """(n,) the sensor noise's variance on each residual: sensor_sigma a scalar or (n,) per point."""
    return np.broadcast_to(np.maximum(np.asarray(sensor_sigma, float), 1e-6) ** 2, (n,))


def _pose_blocks(J, g_t, g_w, pose_of, sensor_sigma, pose_sigma_mm, pose_sigma_rad):
    """Per pose: (mask, S_i) the covariance of its residuals: sensor noise on every point plus the
    robot's repeatability moving the whole profile (S_i = diag(s^2) + G_i D G_i^T, G_i = [g_t g_w];
    sensor_sigma a scalar or (n,) per point)."""
    D = np.diag([pose_sigma_mm**2] * 3 + [pose_sigma_rad**2] * 3)
    s2 = _point_variance(sensor_sigma, len(J))
    out = []
    for i in np.unique(pose_of):
        sel = pose_of == i
        G = np.hstack([g_t[sel], g_w[sel]])
        out.append((sel, np.diag(s2[sel]) + G @ D @ G.T))
    return out


def _pose_fisher(J, g_t, g_w, pose_of, sensor_sigma, pose_sigma_mm, pose_sigma_rad):
    """Per pose (in np.unique(pose_of) order): its information J_i^T S_i^-1 J_i (k, k), S_i of
    _pose_blocks, by the push-through identity S_i^-1 = W - W G (I + D G^T W G)^-1 D G^T W
    (W = diag(s^-2); 6 x 6 solves, so a profile of any length costs little; D may be singular)."""
    D = np.diag([pose_sigma_mm**2] * 3 + [pose_sigma_rad**2] * 3)
    w = 1.0 / _point_variance(sensor_sigma, len(J))
    out = []
    for i in np.unique(pose_of):
        sel = pose_of == i
        G, Ji, wi = np.hstack([g_t[sel], g_w[sel]]), J[sel], w[sel][:, None]
        GJ = G.T @ (wi * Ji)
        out.append(Ji.T @ (wi * Ji) - GJ.T @ np.linalg.solve(np.eye(6) + D @ (G.T @ (wi * G)), D @ GJ))
    return out


def information_bound(J, g_t, g_w, pose_of, sensor_sigma, pose_sigma_mm, pose_sigma_rad) -> np.ndarray:
    """The Cramer-Rao bound (J^T S^-1 J)^-1 of the parameters (k, k) for the noise model of
    _pose_blocks: no unbiased estimator from these profiles does better (Gaussian noise, linearised
    at the solution); the generalised least squares of calibrate_hand_eye attains it."""
    return np.linalg.inv(sum(_pose_fisher(J, g_t, g_w, pose_of, sensor_sigma, pose_sigma_mm, pose_sigma_rad)))


def _sandwich(J, g_t, g_w, pose_of, sensor_sigma, pose_sigma_mm, pose_sigma_rad):
    """Covariance H^-1 (J^T S J) H^-1 of the parameters: S = sensor noise on each point plus the
    repeatability of each pose (g_t, g_w (n, 3): d residual / d pose translation, rotation)."""
    H = J.T @ J
    Hi = np.linalg.inv(H)
    M = J.T @ (_point_variance(sensor_sigma, len(J))[:, None] * J)
    D = np.diag([pose_sigma_mm**2] * 3 + [pose_sigma_rad**2] * 3)
    for i in np.unique(pose_of):
        sel = pose_of == i
        A = J[sel].T @ np.hstack([g_t[sel], g_w[sel]])
        M += A @ D @ A.T
    return Hi @ M @ Hi


BEAM_COS_FLOOR = 0.25
"""Least |cos| of the angle between the beam and the surface normal that sensor_noise="beam" scales
the range noise by (about 75 deg of incidence: nearer grazing a real profiler's spot smears)."""


def _sensor_sigmas(prob, x, nf, o) -> np.ndarray:
    """(n,) the sensor noise's 1-sigma on each residual (a distance along the surface normal), mm:
    sensor_noise "beam": the range noise along the laser's ray through the point (from the sensor's
    origin, in its x-z plane) seen along the normal, sigma |cos(incidence)| (at least BEAM_COS_FLOOR
    of it); "normal": sigma on every residual."""
    if o.sensor_noise == "normal":
        return np.full(len(nf), o.sensor_sigma_mm)
    ns = nf @ prob.hand_eye(x)[:3, :3]  # the normals in the sensor frame
    c = np.abs(np.einsum("ij,ij->i", ns, prob.ps)) / np.maximum(np.linalg.norm(prob.ps, axis=1), 1e-9)
    return o.sensor_sigma_mm * np.maximum(c, BEAM_COS_FLOOR)


def _condition(J) -> float:
    """Condition number of the column-equilibrated Jacobian J (n, k)."""
    norms = np.linalg.norm(J, axis=0)
    sv = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def _check_condition(J, spread: float, limit: float) -> float:
    cond = _condition(J)
    if not cond <= limit:
        raise CalibrationRefused(Refusal.ILL_CONDITIONED,
                                 f"poses do not determine the hand-eye transform: condition number {cond:.3g} > "
                                 f"{limit:g} (flange orientations span {spread:.1f} deg"
                                 + ("; all poses are parallel" if spread < 1.0 else "") + ")")
    return cond


def _spread_deg(T_base_flange) -> float:
    R = T_base_flange[:, :3, :3]
    best = 0.0
    for i in range(len(R)):
        c = (np.einsum("ij,nij->n", R[i], R) - 1.0) / 2.0
        best = max(best, float(np.degrees(np.arccos(np.clip(c, -1, 1))).max()))
    return best


def _initial_centre(pb):
    """Algebraic sphere fit (|p|^2 = 2 c.p + k): the centre, (3,) mm."""
    A = np.column_stack([2 * pb, np.ones(len(pb))])
    sol, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", pb, pb), rcond=None)
    return sol[:3]


def _artefact_frame(T):
    """T_base_artefact (4, 4) from a pose (4, 4) or a centre (3,)."""
    T = np.asarray(T, float)
    if T.shape == (3,):
        P = np.eye(4)
        P[:3, 3] = T
        return P
    return check_pose(T, "T_base_artefact")


def _lsq(fun, jac, x, f_scale, tol=1e-12, nfev=200):
    from scipy.optimize import least_squares

    return least_squares(fun, x, jac=jac, method="trf", loss="soft_l1", f_scale=f_scale, x_scale="jac",
                         xtol=tol, ftol=tol, gtol=tol, max_nfev=nfev)


def calibrate_hand_eye(T_base_flange, profiles, T_flange_sensor_init, artefact,
                       options: HandEyeOptions = HandEyeOptions(), T_base_artefact=None) -> HandEyeResult:
    """Estimate T_flange_sensor from profiles of a calibration artefact.

    T_base_flange : (P, 4, 4) recorded flange poses, mm. profiles : P arrays (n_i, 2) x, z mm in
    each pose's scan plane (points on the artefact only; the stand cut away by the range window).
    T_flange_sensor_init : (4, 4) the believed hand-eye transform (the start of the search).
    artefact : a Sphere, StepBlock or PlateWithHole (bimadapt.sense.artefact).
    T_base_artefact : (4, 4) the artefact's rough pose in the base (needed for a step block or a
        plate: within a few mm and deg, its z up); a sphere's centre is found from the points.
    Returns HandEyeResult; raises CalibrationRefused with the reason.
    """
    Tbf = np.asarray(T_base_flange, dtype=np.float64)
    if Tbf.ndim != 3 or Tbf.shape[1:] != (4, 4):
        raise ValueError(f"T_base_flange: expected (P, 4, 4), got shape {Tbf.shape}")
    if len(profiles) != len(Tbf):
        raise ValueError(f"profiles: {len(profiles)} profiles for {len(Tbf)} poses")
    T0 = check_pose(T_flange_sensor_init, "T_flange_sensor_init")
    if not hasattr(artefact, "local_distance"):
        raise ValueError(f"artefact: expected a calibration artefact, got {type(artefact).__name__}")
    sphere = isinstance(artefact, Sphere)
    if T_base_artefact is None and not sphere:
        raise ValueError(f"T_base_artefact: the rough pose of the {artefact.spec} is needed")
    o = options
    keep = [i for i, p in enumerate(profiles) if len(p) >= o.min_points]
    if len(keep) < o.min_poses:
        raise CalibrationRefused(Refusal.TOO_FEW_POSES,
                                 f"too few poses: {len(keep)} pose(s) with >= {o.min_points} points on the artefact "
                                 f"(of {len(Tbf)}); need at least {o.min_poses}")
    Tbf = Tbf[keep]
    profs = [np.asarray(profiles[i], float).reshape(-1, 2) for i in keep]
    profs = [p[np.unique(np.linspace(0, len(p) - 1, o.max_points).round().astype(int))] if len(p) > o.max_points else p
             for p in profs]
    xz = np.concatenate(profs)
    ps = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
    pose_of = np.repeat(np.arange(len(profs)), [len(p) for p in profs])
    sig_w = math.radians(o.pose_sigma_deg)
    f_scale = 2.0 * math.hypot(o.sensor_sigma_mm, o.pose_sigma_mm + 500.0 * sig_w)
    spread = _spread_deg(Tbf)

    if sphere:
        prob = _Problem(Tbf, ps, pose_of, T0, artefact, np.eye(4))
        Ta = _artefact_frame(_initial_centre(prob.points(np.zeros(6 + prob.k))[1]) if T_base_artefact is None
                             else _artefact_frame(T_base_artefact)[:3, 3])
        prob = _Problem(Tbf, ps, pose_of, T0, artefact, Ta)
    else:
        prob = _Problem(Tbf, ps, pose_of, T0, artefact, _artefact_frame(T_base_artefact))
        # the artefact's pose alone first (the believed mount), so the faces are matched right
        fa = _lsq(lambda a: prob.residuals(np.concatenate([np.zeros(6), a])),
                  lambda a: prob.jacobian(np.concatenate([np.zeros(6), a]))[0][:, 6:], np.zeros(prob.k), f_scale,
                  tol=1e-10, nfev=100)
        prob = prob.rebased(np.concatenate([np.zeros(6), fa.x]))
    x = np.zeros(6 + prob.k)

    def expected(prob, x):
        J, nf, pf = prob.jacobian(x)
        g_t = nf  # d r / d pose translation (flange frame)
        g_w = np.cross(pf, nf)
        var_pose = (o.pose_sigma_mm**2) * np.einsum("ij,ij->i", g_t, g_t) + sig_w**2 * np.einsum("ij,ij->i", g_w, g_w)
        return J, g_t, g_w, var_pose, _sensor_sigmas(prob, x, nf, o)

    _check_condition(prob.jacobian(x)[0], spread, o.max_condition)
    jac = (lambda p: (lambda x: p.jacobian(x)[0]))
    fit = _lsq(prob.residuals, jac(prob), x, f_scale)
    # re-base at the solution (w = 0 there, the trivialised Jacobian is exact) and polish
    prob = prob.rebased(fit.x)
    fit = _lsq(prob.residuals, jac(prob), x, f_scale, tol=1e-14, nfev=50)
    inl = np.ones(len(ps), bool)
    if o.weighting == "gls":
        # generalised least squares: whiten each pose's residuals by their covariance (the
        # repeatability moves a profile as a whole), which attains the Cramer-Rao bound; the points
        # the robust fit left off (beyond 4 sigma of their expected spread) stay off
        prob = prob.rebased(fit.x)
        _, _, _, var_pose, _ = expected(prob, x)
        inl = np.abs(prob.residuals(x)) <= 4.0 * np.sqrt(o.sensor_sigma_mm**2 + var_pose)
        inl &= artefact.edge_distance(prob.local(x)[1]) >= o.edge_margin_mm
        sub = _Problem(Tbf, ps[inl], pose_of[inl], prob.hand_eye(x), artefact, prob.artefact_pose(x))
        J, g_t, g_w, _, ss = expected(sub, x)
        Ws = [(sel, np.linalg.inv(np.linalg.cholesky(S)))
              for sel, S in _pose_blocks(J, g_t, g_w, pose_of[inl], ss, o.pose_sigma_mm, sig_w)]

        def white(v):
            return np.concatenate([W @ v[sel] for sel, W in Ws], axis=0)

        for tol, nfev in ((1e-12, 200), (1e-14, 50)):
            fit = _lsq(lambda x: white(sub.residuals(x)), lambda x: white(sub.jacobian(x)[0]), x, 3.0, tol, nfev)
            sub = sub.rebased(fit.x)
        prob = _Problem(Tbf, ps, pose_of, sub.hand_eye(x), artefact, sub.artefact_pose(x))
        fit.x = x
    x = fit.x
    T_fs = prob.hand_eye(x)
    T_ba = prob.artefact_pose(x)
    r = prob.residuals(x)
    J, g_t, g_w, var_pose, ss = expected(prob, x)
    _check_condition(J, spread, o.max_condition)
    if fit.status <= 0:
        raise CalibrationRefused(Refusal.NOT_CONVERGED, f"the fit did not converge: {fit.message}")
    rms = float(np.sqrt(np.mean(r**2)))
    exp_rms = float(np.sqrt(np.mean(o.sensor_sigma_mm**2 + var_pose)))

    # covariance: the bound for GLS, the sandwich for plain least squares
    if o.weighting == "gls":
        cov = information_bound(J[inl], g_t[inl], g_w[inl], pose_of[inl], ss[inl], o.pose_sigma_mm, sig_w)
    else:
        cov = _sandwich(J, g_t, g_w, pose_of, ss, o.pose_sigma_mm, sig_w)
    scale = _param_scale(prob)
    cov = cov * np.outer(scale, scale)
    with np.errstate(invalid="ignore"):
        sig = np.sqrt(np.diag(cov))  # NaN where the fit's information is not positive definite: refused below

    # the size set free (a check of the artefact: the sphere's diameter, the step, the hole)
    prob_r = prob.rebased(x)
    xr = np.concatenate([np.zeros(6 + prob.k), [artefact.size_mm]])
    fr = _lsq(prob_r.residuals, jac(prob_r), xr, f_scale, tol=1e-8, nfev=50)
    Jr, nfr, pfr = prob_r.jacobian(fr.x)
    try:
        cov_r = _sandwich(Jr, nfr, np.cross(pfr, nfr), pose_of, o.sensor_sigma_mm, o.pose_sigma_mm, sig_w)
        d_sigma = math.sqrt(cov_r[-1, -1])
    except np.linalg.LinAlgError:
        d_sigma = float("inf")
    d_fit = float(fr.x[-1])
    if rms > o.residual_factor * exp_rms:
        raise CalibrationRefused(Refusal.RESIDUALS,
                                 f"residuals RMS {rms:.4f} mm exceed {o.residual_factor:g} x the {exp_rms:.4f} mm that "
                                 f"sensor noise and repeatability explain (fitted {artefact.size_name} {d_fit:.3f} mm, "
                                 f"nominal {artefact.size_mm:g} mm): a wrong artefact size, a moved artefact "
                                 "or points off the artefact")
    if abs(d_fit - artefact.size_mm) > o.diameter_tolerance_mm + 4.0 * d_sigma:
        raise CalibrationRefused(Refusal.WRONG_SIZE,
                                 f"wrong artefact size: fitted {artefact.size_name} {d_fit:.3f} +- {d_sigma:.3f} mm, nominal "
                                 f"{artefact.size_mm:g} mm ({artefact.spec}; tolerance {o.diameter_tolerance_mm:g} mm)")
    if not np.all(np.isfinite(sig)):
        raise CalibrationRefused(Refusal.ILL_CONDITIONED,
                                 "the fit's covariance is not positive definite (a parameter the points left "
                                 "undetermined)")
    return HandEyeResult(
        T_flange_sensor=T_fs, centre_mm=T_ba[:3, 3].copy(), covariance=cov, sigma_mm=sig[0:3], sigma_deg=sig[3:6],
        residual_rms_mm=rms, expected_rms_mm=exp_rms, condition_number=_condition(J), fitted_diameter_mm=d_fit,
        fitted_diameter_sigma_mm=d_sigma, n_poses=len(profs), n_points=len(r), spread_deg=spread, T_base_artefact=T_ba,
    )


def hand_eye_error(T_est, T_true) -> tuple[float, float]:
    """(translation error mm, rotation error deg) between two hand-eye transforms (4, 4)."""
    D = invert(T_true) @ np.asarray(T_est, float)
    return float(np.linalg.norm(np.asarray(T_est)[:3, 3] - np.asarray(T_true)[:3, 3])), geodesic_deg(np.eye(3), D[:3, :3])


def condition_number(T_base_flange, profiles, T_flange_sensor, artefact, centre) -> float:
    """Condition number of the column-equilibrated Jacobian of a pose set at a known solution
    (for planning: noise-free profiles from bimadapt.sense.artefact.artefact_profiles).
    centre : the sphere's centre (3,) or the artefact's pose T_base_artefact (4, 4)."""
    Tbf = np.asarray(T_base_flange, float)
    keep = [i for i, p in enumerate(profiles) if len(p)]
    if not keep:
        return float("inf")
    xz = np.concatenate([np.asarray(profiles[i], float).reshape(-1, 2) for i in keep])
    ps = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
    pose_of = np.repeat(np.arange(len(keep)), [len(profiles[i]) for i in keep])
    prob = _Problem(Tbf[keep], ps, pose_of, check_pose(T_flange_sensor, "T_flange_sensor"), artefact,
                    _artefact_frame(centre))
    return _condition(prob.jacobian(np.zeros(6 + prob.k))[0])


def _param_scale(prob) -> np.ndarray:
    """(6+k,) factors from the parameters' units (mm, rad) to the reported ones (mm, deg)."""
    return np.array([1, 1, 1, *(3 * [math.degrees(1.0)]), *[1 if a < 3 else math.degrees(1.0) for a in prob.free]])


def pose_information(T_base_flange, profiles, T_flange_sensor, artefact, T_base_artefact,
                     options: HandEyeOptions = HandEyeOptions()):
    """The Fisher information each pose's profile carries, at a known solution: (F (P, 6+k, 6+k)
    in the reported units (mm, deg), seen (P,) bool: the profile has >= min_points points; F = 0
    where it has not). F_i = J_i^T S_i^-1 J_i (S_i: sensor noise and repeatability, _pose_blocks);
    the poses' repeatability errors are independent, so a set's information is the sum and its
    Cramer-Rao bound the inverse (plan_bound). Profiles thinned as the calibration thins them."""
    o = options
    Tbf = np.asarray(T_base_flange, float)
    profs = [np.asarray(p, float).reshape(-1, 2) for p in profiles]
    seen = np.array([len(p) >= o.min_points for p in profs], bool)
    keep = np.flatnonzero(seen)
    k = int(np.sum(artefact.free_axes))
    F = np.zeros((len(profs), 6 + k, 6 + k))
    if not len(keep):
        return F, seen
    profs = [profs[i][np.unique(np.linspace(0, len(profs[i]) - 1, o.max_points).round().astype(int))]
             if len(profs[i]) > o.max_points else profs[i] for i in keep]
    xz = np.concatenate(profs)
    ps = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
    pose_of = np.repeat(np.arange(len(profs)), [len(p) for p in profs])
    prob = _Problem(Tbf[keep], ps, pose_of, check_pose(T_flange_sensor, "T_flange_sensor"), artefact,
                    _artefact_frame(T_base_artefact))
    x0 = np.zeros(6 + prob.k)
    far = artefact.edge_distance(prob.local(x0)[1]) >= o.edge_margin_mm  # as the calibration leaves them off
    if not far.all():
        prob = _Problem(Tbf[keep], ps[far], pose_of[far], prob.hand_eye(x0), artefact, prob.artefact_pose(x0))
        pose_of = pose_of[far]
    J, nf, pf = prob.jacobian(x0)
    blocks = _pose_fisher(J, nf, np.cross(pf, nf), pose_of, _sensor_sigmas(prob, x0, nf, o), o.pose_sigma_mm,
                          math.radians(o.pose_sigma_deg))
    keep = keep[np.unique(pose_of)]
    si = 1.0 / _param_scale(prob)
    for idx, Fi in zip(keep, blocks):
        F[idx] = Fi * np.outer(si, si)
    return F, seen


def plan_bound(T_base_flange, profiles, T_flange_sensor, artefact, T_base_artefact,
               options: HandEyeOptions = HandEyeOptions()) -> np.ndarray:
    """The Cramer-Rao bound (6+k, 6+k; mm and deg) of a pose set at a known solution: noise-free
    profiles (bimadapt.sense.artefact.artefact_profiles, thinned as the calibration thins them)
    and the noise of ``options`` (sensor noise on every point, repeatability on every pose)."""
    F, _ = pose_information(T_base_flange, profiles, T_flange_sensor, artefact, T_base_artefact, options)
    return np.linalg.inv(F.sum(axis=0))


def flange_poses(scan: Scan, T_flange_sensor_fallback=None) -> tuple[np.ndarray, np.ndarray]:
    """(T_base_flange (P, 4, 4), T_flange_sensor believed (4, 4)) of a calibration scan.

    The scan's poses are T_base_sensor through the believed hand-eye recorded in
    ``meta["calibration"]["T_flange_sensor"]`` (else ``T_flange_sensor_fallback``, the cell's).
    """
    rec = scan.meta.get(CALIBRATION_KEY) or {}
    T = rec.get("T_flange_sensor")
    if T is None:
        if T_flange_sensor_fallback is None:
            raise ValueError(f"{scan.source or 'scan'}: meta.calibration.T_flange_sensor missing and no fallback")
        T = T_flange_sensor_fallback
    T = np.asarray(T, float)
    return scan.poses @ invert(T), T


def calibrate_cell(cell_path, scan_paths, out_path, artefact=None, options: HandEyeOptions | None = None,
                   date: str | None = None, at=None):
    """`bimadapt cell calibrate-sensor`: calibrate the sensor's mount of the cell file ``cell_path``
    from calibration scans and write a NEW cell file ``out_path`` with the mount, its 1-sigma and
    the record of the calibration ([sensor.calibration]). Returns (Cell, HandEyeResult).

    artefact : a spec ("sphere:d=50", "step:h=20", "plate:d=30,t=10"); default: the one named in
        the scans' metadata. at : a step block's or a plate's rough pose (x, y, z mm [, a deg] or
        (4, 4); bimadapt.sense.artefact.artefact_pose); default: meta.calibration.T_base_artefact.
    The scans' poses are T_base_sensor through the believed hand-eye in meta.calibration
    (docs/scan-format.md), else through the cell's mount. Refuses ``out_path`` equal to the input
    (OutputError, exit 2) and a bad calibration set (CalibrationRefused, exit 1).
    """
    import dataclasses
    import datetime
    from pathlib import Path

    from ..errors import OutputError, ScanFileError
    from ..model.cell import Frame, SensorCalibration, load_cell, write_cell
    from .artefact import parse_artefact
    from .scanfile import read_scan

    if Path(out_path).resolve() == Path(cell_path).resolve():
        raise OutputError(f"{out_path}: refusing to overwrite the input cell file; write a new one with -o")
    cell = load_cell(cell_path)
    if not scan_paths:
        raise ScanFileError("calibrate-sensor: no calibration scan given")
    Tbf, profiles, named, rough = [], [], set(), None
    for path in scan_paths:
        scan = read_scan(path)
        rec = scan.meta.get(CALIBRATION_KEY) or {}
        if rec.get("artefact"):
            named.add(rec["artefact"])
        if rough is None and rec.get("T_base_artefact") is not None:
            try:
                rough = check_pose(np.asarray(rec["T_base_artefact"], float), "T_base_artefact")
            except (ValueError, TypeError) as e:
                raise ScanFileError(f"{path}: meta.calibration.T_base_artefact: {e}") from None
        T, _ = flange_poses(scan, cell.sensor.T_flange_sensor)
        Tbf.append(T)
        profiles += [scan.profile(i) for i in range(scan.n_profiles)]
    if artefact is None:
        if len(named) != 1:
            raise ScanFileError(f"{scan_paths[0]}: meta.calibration.artefact "
                                + ("missing" if not named else f"differs between scans ({', '.join(sorted(named))})")
                                + "; name it with --artefact")
        artefact = next(iter(named))
    sphere = parse_artefact(artefact)
    if at is not None:
        rough = artefact_pose(at)
    if rough is None and not isinstance(sphere, Sphere):
        raise ScanFileError(f"{scan_paths[0]}: the rough pose of the {sphere.spec} is needed: give --at X,Y,Z[,A] "
                            "(or meta.calibration.T_base_artefact)")
    if options is None:
        options = HandEyeOptions.for_cell(cell)
    res = calibrate_hand_eye(np.concatenate(Tbf), profiles, cell.sensor.T_flange_sensor, sphere, options,
                             T_base_artefact=None if isinstance(sphere, Sphere) else rough)
    date = date or datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    record = SensorCalibration(
        method=f"{sphere.spec.partition(':')[0]} least squares (bimadapt.sense.handeye, {options.weighting}, soft-L1)",
        artefact=sphere.spec, date=date,
        poses=res.n_poses, points=res.n_points, residual_rms_mm=round(res.residual_rms_mm, 6),
        condition_number=round(res.condition_number, 3), sigma_mm=tuple(round(float(v), 6) for v in res.sigma_mm),
        sigma_deg=tuple(round(float(v), 6) for v in res.sigma_deg), fitted_diameter_mm=round(res.fitted_diameter_mm, 4))
    sensor = dataclasses.replace(cell.sensor, mount=Frame.from_pose(res.T_flange_sensor), calibration=record)
    # a sensor arm whose TOOL is the sensor (recorded poses are T_base_sensor) gets the new mount too
    from ..model.cell import FrameRef

    robots = tuple(
        dataclasses.replace(r, tool=FrameRef(frame=sensor.mount))
        if r.name == sensor.robot and not r.tool.is_number and np.allclose(r.tool.T, cell.sensor.T_flange_sensor, atol=1e-9)
        else r for r in cell.robots)
    new = dataclasses.replace(cell, robots=robots, sensor=sensor, source=str(out_path))
    write_cell(new, out_path)
    return load_cell(out_path), res
