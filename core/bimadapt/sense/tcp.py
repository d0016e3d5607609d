"""The nozzle's tool centre point (TCP) by the four-point method.

The operator jogs the robot so that the nozzle tip touches one fixed point (a calibration spike)
from four or more clearly different flange orientations and records each flange pose. Every pose
i then satisfies R_i @ tcp + t_i = p for the unknown TCP ``tcp`` (flange frame) and the unknown
fixed point ``p`` (base frame), a linear system in the 6 unknowns::

    [R_i  -I] [tcp; p] = -t_i        (3 equations per pose)

solved by linear least squares; its residuals give the touch-up error and, with (A^T A)^-1, the
1-sigma of the TCP. This is the method of the KUKA controller's XYZ 4-point menu, computed from
the recorded poses so that its uncertainty is known; the orientation of the tool frame is the
flange's (or set by the ABC 2-point method on the controller).

Example::

    from bimadapt.sense.tcp import four_point_tcp
    res = four_point_tcp(T_base_flange)        # (P, 4, 4), P >= 4
    res.tcp_mm, res.sigma_mm, res.residual_rms_mm
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .handeye import CalibrationRefused, Refusal

MIN_POSES = 4
MIN_SPREAD_DEG = 30.0
"""The poses' orientations must span at least this angle, or the TCP along the common axis is blind."""


@dataclass(frozen=True)
class TcpResult:
    """tcp_mm : (3,) the TCP in the flange frame. point_mm : (3,) the touched point in the base.
    covariance : (3, 3) of tcp_mm; sigma_mm : (3,). residual_rms_mm : RMS per coordinate of the
    touches. condition_number : of the system matrix. n_poses."""

    tcp_mm: np.ndarray
    point_mm: np.ndarray
    covariance: np.ndarray
    sigma_mm: np.ndarray
    residual_rms_mm: float
    condition_number: float
    n_poses: int


def four_point_tcp(T_base_flange, touch_sigma_mm: float | None = None) -> TcpResult:
    """TCP from P >= 4 flange poses (P, 4, 4) mm touching one point.

    touch_sigma_mm : the 1-sigma of a touch (None: estimated from the residuals; with exactly
    four poses there are 12 equations for 6 unknowns, so the estimate has 6 degrees of freedom).
    Raises CalibrationRefused when there are too few poses or their orientations are too alike.
    """
    from .handeye import _spread_deg

    T = np.asarray(T_base_flange, float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"T_base_flange: expected (P, 4, 4), got shape {T.shape}")
    P = len(T)
    if P < MIN_POSES:
        raise CalibrationRefused(Refusal.TOO_FEW_POSES, f"too few poses: {P}; the four-point method needs {MIN_POSES}")
    spread = _spread_deg(T)
    if spread < MIN_SPREAD_DEG:
        raise CalibrationRefused(Refusal.ILL_CONDITIONED,
                                 f"flange orientations span only {spread:.1f} deg (need {MIN_SPREAD_DEG:g}): "
                                 "the TCP is not determined")
    A = np.zeros((3 * P, 6))
    b = np.zeros(3 * P)
    for i, Ti in enumerate(T):
        A[3 * i:3 * i + 3, :3] = Ti[:3, :3]
        A[3 * i:3 * i + 3, 3:] = -np.eye(3)
        b[3 * i:3 * i + 3] = -Ti[:3, 3]
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = A @ x - b
    dof = 3 * P - 6
    s2 = touch_sigma_mm**2 if touch_sigma_mm is not None else float(r @ r) / dof
    sv = np.linalg.svd(A, compute_uv=False)
    cov = s2 * np.linalg.inv(A.T @ A)
    return TcpResult(tcp_mm=x[:3], point_mm=x[3:], covariance=cov[:3, :3], sigma_mm=np.sqrt(np.diag(cov)[:3]),
                     residual_rms_mm=float(math.sqrt(np.mean(r**2))), condition_number=float(sv[0] / sv[-1]),
                     n_poses=P)


POSE_COLUMNS = ("x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg")
"""The touch-up CSV: one recorded flange pose per row ($POS_ACT with $TOOL=$NULLFRAME), KUKA
X, Y, Z (mm) and A, B, C (deg; A about Z, B about Y, C about X), any one base for all rows; other
columns (e.g. ``pose``) are ignored."""


def read_flange_poses_csv(path) -> np.ndarray:
    """(P, 4, 4) flange poses from a CSV with the columns POSE_COLUMNS. CalibrationFileError
    naming the file, row and column."""
    import csv
    from pathlib import Path

    from ..errors import CalibrationFileError
    from ..frames import pose_from_xyzabc

    p = Path(path)
    if not p.is_file():
        raise CalibrationFileError(f"{path}: touch-up poses file not found")
    try:
        with p.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as e:
        raise CalibrationFileError(f"{path}: not a CSV file ({e})") from None
    if not rows:
        raise CalibrationFileError(f"{path}: no rows")
    missing = [c for c in POSE_COLUMNS if c not in rows[0]]
    if missing:
        raise CalibrationFileError(f"{path}: missing column(s) {', '.join(missing)} (columns: {', '.join(POSE_COLUMNS)})")
    out = []
    for i, r in enumerate(rows):
        v = []
        for c in POSE_COLUMNS:
            try:
                x = float(r[c])
            except (TypeError, ValueError):
                raise CalibrationFileError(f"{path}: row {i + 1}: {c}: not a number ({r[c]!r})") from None
            if not math.isfinite(x) or abs(x) > (20000.0 if c.endswith("_mm") else 360.0):
                raise CalibrationFileError(f"{path}: row {i + 1}: {c}: {r[c]} is not a finite "
                                           + ("position within +-20000 mm" if c.endswith("_mm") else "angle within +-360 deg"))
            v.append(x)
        x, y, z, a, b, c = v
        out.append(pose_from_xyzabc(x, y, z, c, b, a))
    return np.stack(out)


def calibrate_tcp_cell(cell_path, poses_csv, out_path, robot: str | None = None,
                       touch_sigma_mm: float | None = None, date: str | None = None):
    """`bimadapt cell calibrate-tcp`: the TCP of ``robot`` (default: the dispenser's) by the
    four-point method from the touch-up poses in ``poses_csv``, written into a NEW cell file: the
    tool's x, y, z (its frame, or the value of its TOOL_DATA number; the orientation a, b, c is kept)
    and ``tool_calibration`` (method, date, poses, residual RMS, 1-sigma). Returns (Cell, TcpResult).
    Refuses ``out_path`` equal to the input (OutputError, exit 2) and a bad touch-up set
    (CalibrationRefused, exit 1)."""
    import dataclasses
    import datetime
    from pathlib import Path

    from ..errors import CellFileError, OutputError
    from ..model.cell import Frame, FrameRef, ToolCalibration, load_cell, write_cell

    if Path(out_path).resolve() == Path(cell_path).resolve():
        raise OutputError(f"{out_path}: refusing to overwrite the input cell file; write a new one with -o")
    cell = load_cell(cell_path)
    name = robot or (cell.dispenser.robot if cell.dispenser else None)
    if name is None:
        raise CellFileError(f"{cell_path}: no dispenser; name the robot whose tool to calibrate with --robot")
    try:
        r = cell.robot(name)
    except KeyError as e:
        raise CellFileError(str(e.args[0])) from None
    if r.tool.is_null:
        raise CellFileError(f"{cell_path}: robots.{name}.tool: $NULLFRAME (number 0) is the bare flange; "
                            "give the tool a frame or a TOOL_DATA number to calibrate")
    res = four_point_tcp(read_flange_poses_csv(poses_csv), touch_sigma_mm)
    old = r.tool.frame if r.tool.frame is not None else (r.tool.value or Frame())
    new = dataclasses.replace(old, x=float(res.tcp_mm[0]), y=float(res.tcp_mm[1]), z=float(res.tcp_mm[2]))
    tool = FrameRef(frame=new) if r.tool.frame is not None else FrameRef(number=r.tool.number, value=new)
    date = date or datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    rec = ToolCalibration(method="four-point (bimadapt.sense.tcp)", date=date, poses=res.n_poses,
                          residual_rms_mm=round(res.residual_rms_mm, 6),
                          sigma_mm=tuple(round(float(v), 6) for v in res.sigma_mm))
    robots = tuple(dataclasses.replace(x, tool=tool, tool_calibration=rec) if x.name == name else x for x in cell.robots)
    write_cell(dataclasses.replace(cell, robots=robots, source=str(out_path)), out_path)
    return load_cell(out_path), res
