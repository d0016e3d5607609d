"""Generalized mapping calibration (sections 2.4.4-2.4.5): learn T_stickmarker_tooth as a function
of one scalar input while the bucket sweeps its range, then estimate the tooth without a bucket marker.

Calibration records pairs (u_k, T_stickmarker_tooth_k): u is the cable potentiometer's stroke
(mm), or the key marker's (or the belt-driven rotary marker's) turn about its own axis relative
to the stick marker (deg); T_stickmarker_tooth_k comes from the temporary bucket marker through its
surveyed offset to the teeth. The fit knows nothing of the machine's dimensions:
1. the tooth frame turns about one fixed axis (the bucket pin): its direction is the dominant axis
   of the relative rotations R_k R_0^T; each sample's turn phi_k follows;
2. a point on the axis solves (I - Rot(phi_k)) p = t_k - Rot(phi_k) t_0 in least squares;
3. a reference pose T_ref (phi = 0) is the rotation-averaged mean of Rot(-phi_k) T_k;
4. phi(u) is a least-squares cubic B-spline in u with ``knots`` uniform interior knots (the
   four-bar is strongly nonlinear near the stroke ends, where one polynomial leaves mm-level
   residuals; knots=0 is one cubic, enough for the rotary marker's 1:1 belt); T(u) = Rot(axis, phi(u)) T_ref.
A marker input (key, rotary) is itself a turn about an axis; ``RotaryInput`` fits that axis from
the calibration poses of the marker and reads u from a new pose.

Resolution (the problem that sank the bucket-linkage design, section 2.4.4): dp_tooth/du =
phi'(u) x (distance of the tooth from the axis), so sigma_tooth = |phi'(u)| r sigma_u. The key marker
sits on a short rocker whose turn is transmitted to the bucket at ~1.4-2x (Fig 2.21), and its angle
comes from a camera-marker pose pair; the cable potentiometer reads the stroke to a fraction of a mm.

Example::

    m = fit_mapping(strokes_mm, T_stickmarker_tooth_list, knots=10, input_name="stroke_mm")
    T = m.T_at(412.0)
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..frames import check_pose, make_pose
from .errors import CalibrationError


def rot_axis(axis, angle_deg: float) -> np.ndarray:
    """(3, 3) rotation by angle_deg about the unit vector axis (3,)."""
    import cv2

    a = np.asarray(axis, float)
    return cv2.Rodrigues((a / np.linalg.norm(a) * np.radians(angle_deg)).reshape(3, 1))[0]


def _log_rot(R) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(R, float))[0].ravel()


def _project_rotation(M) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R


@dataclass(frozen=True)
class Turn:
    """A fitted fixed-axis turn: axis direction (3,), a point on it (3,) mm, reference pose (4, 4)."""

    axis: np.ndarray
    point: np.ndarray
    T_ref: np.ndarray

    def pose(self, phi_deg: float) -> np.ndarray:
        """T = Rot(axis through point, phi) @ T_ref."""
        R = rot_axis(self.axis, phi_deg)
        A = make_pose(R, self.point - R @ self.point)
        return A @ self.T_ref

    def angle_of(self, T) -> float:
        """Signed turn (deg) of a pose T (4, 4) about the axis, from T_ref (rotation part)."""
        w = _log_rot(np.asarray(T)[:3, :3] @ self.T_ref[:3, :3].T)
        return float(np.degrees(w @ self.axis))


def fit_turn(poses) -> tuple[Turn, np.ndarray]:
    """Fit a fixed-axis turn to poses (k, 4, 4), k >= 3, ordered along the sweep (consecutive
    poses less than 180 deg apart; the whole sweep may exceed 180 deg). Returns (Turn, phi_k (k,) deg),
    phi measured from the reference pose in the middle of the sweep.

    Raises CalibrationError when the poses do not turn (less than 5 deg in all).
    """
    Ts = np.asarray(poses, float)
    if Ts.ndim != 3 or Ts.shape[1:] != (4, 4) or len(Ts) < 3:
        raise ValueError(f"poses: expected (k >= 3, 4, 4), got {Ts.shape}")
    W = np.array([_log_rot(Ts[k, :3, :3] @ Ts[k - 1, :3, :3].T) for k in range(1, len(Ts))])
    _, _, vt = np.linalg.svd(W)
    axis = vt[0]
    if axis @ W.sum(axis=0) < 0:
        axis = -axis
    phi = np.concatenate([[0.0], np.cumsum(np.degrees(W @ axis))])
    if np.ptp(phi) < 5.0:
        raise CalibrationError("mapping calibration: the bucket turned less than 5 deg during the sweep")
    k_mid = int(np.argmin(np.abs(phi - 0.5 * (phi.min() + phi.max()))))
    phi = phi - phi[k_mid]
    t_mid = Ts[k_mid, :3, 3]
    A, b = [], []
    for T, p in zip(Ts, phi):
        R = rot_axis(axis, p)
        A.append(np.eye(3) - R)
        b.append(T[:3, 3] - R @ t_mid)
    A.append(axis[None, :])
    b.append(np.array([axis @ Ts[:, :3, 3].mean(axis=0)]))
    point = np.linalg.lstsq(np.vstack(A), np.concatenate(b), rcond=None)[0]
    back = [Turn(axis, point, T).pose(-p) for T, p in zip(Ts, phi)]
    Rm = _project_rotation(sum(B[:3, :3] for B in back))
    T_ref = make_pose(Rm, np.mean([B[:3, 3] for B in back], axis=0))
    turn = Turn(axis, point, T_ref)
    return turn, np.array([turn.angle_of(T) for T in Ts])


@dataclass(frozen=True)
class GeneralizedMapping:
    """T_stickmarker_tooth(u) = turn.pose(phi(u)), phi a cubic B-spline (knots t, coefficients c).

    u_range: calibrated (min, max) of u; input_name: 'stroke_mm', 'key_deg' or 'rotary_deg';
    residual_mm: RMS tooth position residual over the calibration samples.
    """

    turn: Turn
    knots: tuple[float, ...]
    coefficients: tuple[float, ...]
    u_range: tuple[float, float]
    input_name: str
    residual_mm: float = float("nan")

    def _spline(self):
        from scipy.interpolate import BSpline

        return BSpline(np.asarray(self.knots), np.asarray(self.coefficients), 3, extrapolate=True)

    def phi(self, u) -> float:
        """Bucket turn (deg) for input u."""
        return float(self._spline()(float(u)))

    def dphi_du(self, u) -> float:
        """d phi / d u (deg per input unit)."""
        return float(self._spline().derivative()(float(u)))

    def in_range(self, u, margin: float = 0.02) -> bool:
        lo, hi = self.u_range
        m = margin * (hi - lo)
        return bool(lo - m <= u <= hi + m)

    def T_at(self, u) -> np.ndarray:
        """(4, 4) T_stickmarker_tooth for input u."""
        return self.turn.pose(self.phi(u))

    def tooth_sensitivity_mm(self, u) -> float:
        """|d p_tooth / d u| in mm per input unit at u."""
        T = self.T_at(u)
        r = T[:3, 3] - self.turn.point
        r_perp = r - (r @ self.turn.axis) * self.turn.axis
        return abs(self.dphi_du(u)) * np.radians(1.0) * float(np.linalg.norm(r_perp))

    def to_dict(self) -> dict:
        return {
            "format": "bimadapt-mapping", "version": 1, "input": self.input_name,
            "axis": self.turn.axis.tolist(), "point_mm": self.turn.point.tolist(), "T_ref": self.turn.T_ref.tolist(),
            "knots": list(self.knots), "coefficients": list(self.coefficients), "u_range": list(self.u_range),
            "residual_mm": self.residual_mm,
        }


def mapping_from_dict(d: dict, source: str = "mapping") -> GeneralizedMapping:
    from .errors import RigFileError

    try:
        turn = Turn(np.asarray(d["axis"], float), np.asarray(d["point_mm"], float), check_pose(d["T_ref"], f"{source}: T_ref"))
        return GeneralizedMapping(turn, tuple(float(c) for c in d["knots"]), tuple(float(c) for c in d["coefficients"]),
                                  (float(d["u_range"][0]), float(d["u_range"][1])), str(d["input"]),
                                  float(d.get("residual_mm", float("nan"))))
    except (KeyError, TypeError, ValueError) as e:
        raise RigFileError(f"{source}: malformed generalized mapping ({e})") from None


def fit_mapping(inputs, poses, knots: int = 10, input_name: str = "stroke_mm") -> GeneralizedMapping:
    """Fit the 1-DOF generalized mapping.

    inputs : (k,) float, the input per sample (mm or deg); poses : (k, 4, 4) T_stickmarker_tooth, mm.
    Needs k >= 2 (knots + 4) samples spanning the input range.
    """
    from scipy.interpolate import make_lsq_spline

    u = np.asarray(inputs, float).ravel()
    Ts = np.asarray(poses, float)
    if Ts.shape != (len(u), 4, 4):
        raise ValueError(f"poses: expected ({len(u)}, 4, 4), got {Ts.shape}")
    need = max(3, 2 * (knots + 4))
    if len(u) < need:
        raise CalibrationError(f"mapping calibration: {len(u)} samples for a {knots}-knot mapping, need {need}")
    if not np.all(np.isfinite(u)) or np.ptp(u) <= 0:
        raise CalibrationError("mapping calibration: the input did not vary during the sweep")
    order = np.argsort(u)
    u, Ts = u[order], Ts[order]
    turn, phi = fit_turn(Ts)
    lo, hi = float(u[0]), float(u[-1])
    t = np.concatenate([[lo] * 4, np.linspace(lo, hi, knots + 2)[1:-1], [hi] * 4])
    try:
        spl = make_lsq_spline(u, phi, t, k=3)
    except (ValueError, np.linalg.LinAlgError) as e:
        raise CalibrationError(f"mapping calibration: the samples do not cover the input range evenly ({e})") from None
    m = GeneralizedMapping(turn, tuple(map(float, spl.t)), tuple(map(float, spl.c)), (lo, hi), input_name)
    res = np.array([m.T_at(ui)[:3, 3] - T[:3, 3] for ui, T in zip(u, Ts)])
    return GeneralizedMapping(turn, m.knots, m.coefficients, m.u_range, input_name, float(np.sqrt(np.mean(np.sum(res**2, axis=1)))))


@dataclass(frozen=True)
class RotaryInput:
    """A marker input that turns about its own axis relative to the stick marker (key or rotary marker)."""

    turn: Turn

    def read(self, T_stickmarker_input) -> float:
        """The input u (deg) of a measured T_stickmarker_<key|rotary>marker (4, 4)."""
        return self.turn.angle_of(T_stickmarker_input)

    def to_dict(self) -> dict:
        return {"axis": self.turn.axis.tolist(), "point_mm": self.turn.point.tolist(), "T_ref": self.turn.T_ref.tolist()}


def fit_rotary_input(poses) -> tuple[RotaryInput, np.ndarray]:
    """Fit a marker input from its calibration poses (k, 4, 4) T_stickmarker_marker, ordered along
    the sweep; returns (RotaryInput, u_k deg)."""
    turn, phi = fit_turn(poses)
    return RotaryInput(turn), phi


def save_mapping(mapping: GeneralizedMapping, path, rotary: RotaryInput | None = None) -> None:
    from ..atomic import write_text

    d = mapping.to_dict()
    if rotary is not None:
        d["input_marker"] = rotary.to_dict()
    write_text(path, json.dumps(d, indent=1) + "\n")
