"""The fill plan as plain data for other tools: a CSV table and COMPAS frames (compas_fab users).

Both list the waypoints of a FillPlan (bimadapt.plan.planner) with their tool frame T_world_tool
(eq 4.39) and path speed (eq 4.41). Frames are in the plan's world (the cell world), or in the
dispenser robot's BASE when a cell is given (T_base_tool = inv(T_world_base) @ T_world_tool, as
the KRL program has them). Lengths mm, angles deg; A, B, C are KUKA's Z-Y-X Euler angles, equal to
the fixed-axis X, Y, Z angles of the gap frames (eqs 4.19-4.27).

Example::

    from bimadapt.execute.export import write_plan_csv, write_compas_frames
    write_plan_csv(plan, "out/plan.csv")
    write_compas_frames(plan, "out/plan_frames.json")
    import compas
    waypoints = compas.json_load("out/plan_frames.json")   # [{"frame": Frame, "speed_mm_s": ...}, ...]
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..frames import invert
from .krl import kuka_abc

PLAN_CSV_COLUMNS = ("waypoint", "segment", "s_mm", "x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg",
                    "speed_mm_s", "flowrate_mm3_s", "width_mm", "area_mm2", "ok", "reason")
"""The plan CSV's columns: one row per waypoint; segment is 1-based (0 = not in a planned
segment); x, y, z and a, b, c the tool frame; empty cells where the plan has no value."""


def _check(plan):
    from ..plan.planner import FillPlan

    if not isinstance(plan, FillPlan):
        raise ValueError("plan: expected a bimadapt.plan.planner.FillPlan")
    T = np.asarray(plan.T_world_tool)
    if T.shape != (plan.n, 4, 4):
        raise ValueError(f"plan.T_world_tool: expected ({plan.n}, 4, 4), got {T.shape}")


def _tool_frames(plan, cell) -> np.ndarray:
    """(N, 4, 4) tool frames, in the world or in the dispenser robot's base."""
    T = np.asarray(plan.T_world_tool, dtype=np.float64)
    if cell is None:
        return T
    if cell.dispenser is None:
        raise ValueError("cell: no dispenser; give cell=None for frames in the world")
    T_base_world = invert(cell.robot(cell.dispenser.robot).T_world_base)
    return np.einsum("ij,njk->nik", T_base_world, T)


def _segment_of(plan) -> np.ndarray:
    seg = np.zeros(plan.n, dtype=int)
    for k, (a, b) in enumerate(plan.segments, start=1):
        seg[a:b] = k
    return seg


def _cell(v: float) -> str:
    return f"{v:.6f}" if math.isfinite(v) else ""


def plan_csv_text(plan, cell=None) -> str:
    """The plan CSV (PLAN_CSV_COLUMNS) as text, LF line ends, numbers with 6 decimals."""
    _check(plan)
    T = _tool_frames(plan, cell)
    seg = _segment_of(plan)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PLAN_CSV_COLUMNS)
    for i in range(plan.n):
        if np.all(np.isfinite(T[i])):
            xyz = [float(v) for v in T[i, :3, 3]]
            abc = list(kuka_abc(T[i, :3, :3]))
        else:
            xyz = abc = [math.nan] * 3
        w.writerow([i, int(seg[i]), _cell(float(plan.stations_mm[i])), *map(_cell, xyz), *map(_cell, abc),
                    _cell(float(plan.speed_mm_s[i])), _cell(float(plan.flowrate_mm3_s[i])),
                    _cell(float(plan.width_mm[i])), _cell(float(plan.area_mm2[i])), int(bool(plan.ok[i])),
                    plan.reasons[i]])
    return buf.getvalue()


def write_plan_csv(plan, path, cell=None) -> Path:
    """Write the plan CSV of ``plan`` (one row per waypoint) to ``path`` atomically; frames in the
    world, or in the dispenser robot's base with ``cell``. Returns the path."""
    return write_text(Path(path), plan_csv_text(plan, cell))


def compas_waypoints(plan, cell=None) -> list[dict]:
    """The planned waypoints (those with a frame) as dicts: waypoint, segment, s_mm, frame (a
    compas.geometry.Frame, mm), speed_mm_s, flowrate_mm3_s, ok."""
    from compas.geometry import Frame

    _check(plan)
    T = _tool_frames(plan, cell)
    seg = _segment_of(plan)
    out = []
    for i in range(plan.n):
        if not np.all(np.isfinite(T[i])):
            continue
        R = T[i, :3, :3]
        out.append({
            "waypoint": i, "segment": int(seg[i]), "s_mm": float(plan.stations_mm[i]),
            "frame": Frame([float(v) for v in T[i, :3, 3]], [float(v) for v in R[:, 0]], [float(v) for v in R[:, 1]]),
            "speed_mm_s": float(plan.speed_mm_s[i]), "flowrate_mm3_s": float(plan.flowrate_mm3_s[i]),
            "ok": bool(plan.ok[i]),
        })
    return out


def write_compas_frames(plan, path, cell=None) -> Path:
    """Write the planned waypoints as COMPAS data (compas 2.x json_dumps, a JSON list of dicts with a
    compas.geometry.Frame and the speed) to ``path`` atomically; ``compas.json_load`` reads it back.
    No guids, so the file is reproducible. Returns the path."""
    import compas

    return write_text(Path(path), compas.json_dumps(compas_waypoints(plan, cell), pretty=True, minimal=True) + "\n")
