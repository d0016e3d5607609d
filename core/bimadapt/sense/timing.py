"""Sensor poses by timestamp: a pose stream recorded at another rate than the profiles.

A robot controller reports its flange (or sensor) pose at its own rate (e.g. 83 Hz for KUKA RSI
at 12 ms), the profiler stamps its profiles at another (up to 5 kHz for the Gocator). Each
profile gets the pose at its stamp plus a fixed ``latency_s`` (profile stamp + latency is looked
up in the pose stream; a positive latency means the pose stream lags the profiles), interpolated
between the two neighbouring stream poses:

- ``"slerp"``: rotation by spherical linear interpolation (scipy.spatial.transform.Slerp),
  translation linear. Exact for a rotation at constant rate about a fixed axis through the frame
  origin combined with a constant-velocity translation.
- ``"se3"``: the SE(3) geodesic T0 @ exp(u log(T0^-1 T1)): constant twist in the body frame.
  Exact for any screw motion at constant rate (e.g. a sensor on a turntable).

Stamps outside the stream raise ScanFileError naming the first profile at fault; there is no
extrapolation.

Example::

    from bimadapt.sense.timing import interpolate_poses
    T = interpolate_poses(stream_stamps, stream_poses, scan.stamps, latency_s=0.004)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import ScanFileError
from .scanfile import Scan, _rigid_mask

METHODS = ("slerp", "se3")
# Below this rotation angle (rad) the SE(3) series coefficients switch to their Taylor
# expansions; the closed forms lose precision there (cancellation), the series are exact to
# float64 at this angle.
_SERIES_RAD = 1e-3


def _hat(w: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K, 3, 3) skew matrices."""
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def _coefficients(theta: np.ndarray):
    """A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3, with series for small t."""
    small = theta < _SERIES_RAD
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    A = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(t) / t)
    B = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(t)) / t**2)
    C = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (t - np.sin(t)) / t**3)
    return A, B, C


def se3_log(T) -> np.ndarray:
    """Twist (K, 6) = (rho, omega), mm and rad, of poses T (K, 4, 4): T = exp(hat(twist)).

    Rotation angles must be below pi (the stream's neighbouring poses are close).
    """
    T = np.asarray(T, dtype=np.float64)
    w = Rotation.from_matrix(T[:, :3, :3]).as_rotvec()
    theta = np.linalg.norm(w, axis=1)
    W = _hat(w)
    W2 = W @ W
    A, B, _ = _coefficients(theta)
    # V^-1 = I - W/2 + (1 - A / (2 B)) / theta^2 W^2; series 1/12 + theta^2/720 for small theta.
    small = theta < _SERIES_RAD
    t2 = np.where(small, 1.0, theta**2)
    D = np.where(small, 1 / 12 + theta**2 / 720, (1 - A / (2 * B)) / t2)
    Vinv = np.eye(3) - 0.5 * W + D[:, None, None] * W2
    rho = np.einsum("kij,kj->ki", Vinv, T[:, :3, 3])
    return np.hstack([rho, w])


def se3_exp(twist) -> np.ndarray:
    """Poses (K, 4, 4) of twists (K, 6) = (rho mm, omega rad)."""
    twist = np.asarray(twist, dtype=np.float64)
    rho, w = twist[:, :3], twist[:, 3:]
    theta = np.linalg.norm(w, axis=1)
    W = _hat(w)
    W2 = W @ W
    A, B, C = _coefficients(theta)
    I = np.eye(3)
    R = I + A[:, None, None] * W + B[:, None, None] * W2
    V = I + B[:, None, None] * W + C[:, None, None] * W2
    T = np.zeros((len(twist), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.einsum("kij,kj->ki", V, rho)
    T[:, 3, 3] = 1.0
    return T


def _check_stream(stream_stamps, stream_poses):
    t = np.asarray(stream_stamps, dtype=np.float64)
    T = np.asarray(stream_poses, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"stream_stamps: expected (M,) with M >= 2, got shape {t.shape}")
    if T.shape != (t.shape[0], 4, 4):
        raise ValueError(f"stream_poses: expected ({t.shape[0]}, 4, 4) to match stream_stamps, got {T.shape}")
    if not np.isfinite(t).all():
        raise ValueError("stream_stamps: holds a non-finite stamp")
    if not np.isfinite(T).all():
        raise ValueError("stream_poses: holds a non-finite pose")
    dt = np.diff(t)
    if dt.min() <= 0:
        i = int(np.argmax(dt <= 0))
        raise ValueError(f"stream_stamps: not strictly increasing at sample {i + 1} ({t[i]!r} -> {t[i + 1]!r} s)")
    rigid = _rigid_mask(T)
    if not rigid.all():
        raise ValueError(f"stream_poses: sample {int(np.argmax(~rigid))} is not a rigid transform")
    return t, T


def interpolate_poses(stream_stamps, stream_poses, stamps, latency_s: float = 0.0, method: str = "slerp") -> np.ndarray:
    """Poses at ``stamps + latency_s`` interpolated in a pose stream.

    stream_stamps : (M,) float, s, strictly increasing. stream_poses : (M, 4, 4) float, mm,
    T_world_sensor (or any T_a_b) at those stamps. stamps : (Q,) float, s, profile stamps.
    latency_s: added to each profile stamp before the look-up. method: "slerp" or "se3".
    Returns (Q, 4, 4) float64. A look-up time outside [stream_stamps[0], stream_stamps[-1]]
    raises ScanFileError naming the first profile at fault.
    """
    if method not in METHODS:
        raise ValueError(f"method: must be one of {', '.join(METHODS)}, got {method!r}")
    if not math.isfinite(latency_s):
        raise ValueError(f"latency_s: must be finite, got {latency_s}")
    t, T = _check_stream(stream_stamps, stream_poses)
    q = np.asarray(stamps, dtype=np.float64)
    if q.ndim != 1:
        raise ValueError(f"stamps: expected (Q,), got shape {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"stamps: profile {int(np.argmax(~np.isfinite(q)))} has a non-finite stamp")
    tq = q + float(latency_s)
    out = (tq < t[0]) | (tq > t[-1])
    if out.any():
        i = int(np.argmax(out))
        raise ScanFileError(
            f"profile {i}: stamp {float(q[i])!r} s + latency {float(latency_s)!r} s = {float(tq[i])!r} s is outside "
            f"the pose stream [{float(t[0])!r}, {float(t[-1])!r}] s ({int(out.sum())} of {len(q)} profiles out of range)"
        )
    if len(q) == 0:
        return np.zeros((0, 4, 4))
    # segment k: t[k] <= tq <= t[k+1]
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
    u = (tq - t[k]) / (t[k + 1] - t[k])
    res = np.zeros((len(q), 4, 4))
    res[:, 3, 3] = 1.0
    if method == "slerp":
        rot = Slerp(t, Rotation.from_matrix(T[:, :3, :3]))(tq)
        res[:, :3, :3] = rot.as_matrix()
        res[:, :3, 3] = (1 - u)[:, None] * T[k, :3, 3] + u[:, None] * T[k + 1, :3, 3]
    else:
        T0 = T[k]
        T0inv = np.zeros_like(T0)
        T0inv[:, :3, :3] = np.transpose(T0[:, :3, :3], (0, 2, 1))
        T0inv[:, :3, 3] = -np.einsum("kji,kj->ki", T0[:, :3, :3], T0[:, :3, 3])
        T0inv[:, 3, 3] = 1.0
        xi = se3_log(T0inv @ T[k + 1])
        res = T0 @ se3_exp(u[:, None] * xi)
    # exact hits keep the recorded pose bit for bit
    hit = tq == t[k]
    res[hit] = T[k[hit]]
    hit = tq == t[k + 1]
    res[hit] = T[k[hit] + 1]
    return res


def with_stream_poses(scan: Scan, stream_stamps, stream_poses, latency_s: float = 0.0, method: str = "slerp") -> Scan:
    """A copy of ``scan`` whose poses are looked up in a pose stream at its profile stamps.

    scan must carry ``stamps``. The latency and method are recorded in ``meta["timing"]``.
    """
    if not isinstance(scan, Scan):
        raise ValueError(f"scan: expected a Scan, got {type(scan).__name__}")
    if scan.stamps is None:
        raise ScanFileError(f"{scan.source or 'scan'}: has no profile stamps to look poses up by")
    poses = interpolate_poses(stream_stamps, stream_poses, scan.stamps, latency_s, method)
    meta = {**scan.meta, "timing": {"latency_s": float(latency_s), "method": method}}
    return replace(scan, poses=poses, meta=meta)
