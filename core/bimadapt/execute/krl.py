"""KUKA KRL (KSS 8.x, KR C4) programs from a fill plan: the adapted toolpath as the robot runs it.

A FillPlan (bimadapt.plan.planner) holds per waypoint the tool frame T_world_tool (eq 4.39) and the
path speed |v| = V_dot / A (eq 4.41) in the cell world. The dispenser robot runs in its own BASE,
registered in the cell world as T_world_base (bimadapt.model.cell), so every target is written as
T_base_tool = inv(T_world_base) @ T_world_tool, with A, B, C the Z-Y-X Euler angles of KUKA, which
are the fixed-axis X, Y, Z angles of the gap frames (eqs 4.19-4.27): (rx, ry, rz) = (C, B, A).

One program is a main module ``NAME.src``/``NAME.dat`` (INI with BAS(#INITMOV,0), $BASE, $TOOL,
$ADVANCE, orientation speeds, approximation distance, pressure, the dispenser-off interrupt) that
calls one module per part of each planned segment (``NAME_S1P1`` ...), split so that no file
exceeds about ``max_lines`` lines. A segment is: PTP to the approach point at the cell's safe height
above the first waypoint (along the gap opening normal, the fill side), LIN down, the fill path as
LIN moves approximated with C_DIS and a $VEL.CP per move from the planned speeds, the dispenser
switched on and off by path-related TRIGGERs (a plain $OUT assignment would stop the advance run
and break the approximated motion), then LIN back up to the safe height. The dispenser is switched
off at the normal end and by an interrupt on $STOPMESS (an error stop); files use CRLF.

Example::

    from bimadapt.execute.krl import write_krl
    from bimadapt.model.cell import default_cell
    paths = write_krl(plan, default_cell(), "out", model="specimen_butt_joint.ifc",
                      created="2026-12-14T00:00:00Z")
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import write_bytes
from ..frames import invert, matrix_to_euler_xyz

MAX_NAME = 24
"""KRL identifiers: at most 24 characters."""
NAME_RE = re.compile(r"^[A-Za-z_$][A-Za-z0-9_$]{0,23}$")
"""A valid KRL identifier."""
RESERVED = frozenset("""
ANIN ANOUT AND B_AND B_NOT B_OR B_EXOR BOOL BRAKE C_DIS C_ORI C_PTP C_VEL CASE CAST_FROM CAST_TO CHAR
CIRC CIRC_REL CONST CONTINUE DECL DEF DEFAULT DEFDAT DEFFCT DELAY DISTANCE DO ELSE END ENDDAT ENDFCT
ENDFOR ENDIF ENDLOOP ENDSWITCH ENDWHILE ENUM EXIT EXOR EXT EXTFCT FALSE FOR FRAME GLOBAL GOTO HALT IF
IMPORT INT INTERRUPT IS LIN LIN_REL LOOP MAXIMUM MINIMUM NOT OR PATH POS PRIO PTP PTP_REL PUBLIC REAL
REPEAT RESUME RETURN SEC SIGNAL STRUC STEP SWITCH THEN TO TRIGGER TRUE UNTIL WAIT WHEN WHILE AXIS E6POS
E6AXIS
""".split())
"""KRL keywords and type names that a derived name must not equal."""
_SUFFIX_ROOM = 6
"""Characters kept free after the program name for the part suffix ``_S9P99``."""


@dataclass(frozen=True)
class KrlOptions:
    """How a plan becomes KRL.

    max_lines: lines per .src/.dat file before the path moves on into a new part (default 1400,
        the split of common KR C4 posts).
    cdis_mm: $APO.CDIS, the approximation distance of the fill moves (default 0.5 mm: below the
        2 mm profile step of seed 4.4, so the path stays within the position tolerance; the
        controller further limits it to half of each move).
    advance: $ADVANCE, the advance run (default 3; approximation needs at least 1).
    ptp_percent: $VEL_AXIS[1..6] of the PTP approach, percent (default 20).
    approach_speed_mm_s: LIN speed down to the first and up from the last waypoint (default 50).
    on_delay_ms: DELAY of the dispenser-on trigger at the first waypoint (DISTANCE=0); positive
        opens later, negative earlier (default 0; set it to the valve's lag). off_delay_ms: DELAY of
        the dispenser-off trigger at the last waypoint (DISTANCE=1); negative closes before it
        (default 0).
    off_interrupt: priority of the $STOPMESS interrupt that switches the dispenser off (default 2,
        before BAS's IR_STOPM at 3; 1, 2, 4..39 and 81..128 are free for user interrupts).
    decimals: decimals of X, Y, Z (mm) and A, B, C (deg) (default 4: 0.1 um, 0.0001 deg).
    """

    max_lines: int = 1400
    cdis_mm: float = 0.5
    advance: int = 3
    ptp_percent: float = 20.0
    approach_speed_mm_s: float = 50.0
    on_delay_ms: float = 0.0
    off_delay_ms: float = 0.0
    off_interrupt: int = 2
    decimals: int = 4

    def __post_init__(self):
        if self.max_lines < 60:
            raise ValueError(f"max_lines: expected >= 60, got {self.max_lines}")
        if not self.cdis_mm > 0:
            raise ValueError(f"cdis_mm: expected > 0, got {self.cdis_mm}")
        if not 1 <= self.advance <= 5:
            raise ValueError(f"advance: expected 1..5, got {self.advance}")
        if not 0 < self.ptp_percent <= 100:
            raise ValueError(f"ptp_percent: expected in (0, 100], got {self.ptp_percent}")
        if not self.approach_speed_mm_s > 0:
            raise ValueError(f"approach_speed_mm_s: expected > 0, got {self.approach_speed_mm_s}")
        if self.off_interrupt not in (1, 2, *range(4, 40), *range(81, 129)):
            raise ValueError(f"off_interrupt: {self.off_interrupt} is not a free interrupt priority")
        if not 1 <= self.decimals <= 6:
            raise ValueError(f"decimals: expected 1..6, got {self.decimals}")


@dataclass(frozen=True, eq=False)
class KrlProgram:
    """A generated program: file name -> text (LF line ends; CRLF is applied on writing).

    main: the main module's name. parts: the part modules' names in call order. targets: name ->
    (4, 4) T_base_tool, mm, of every declared point. notes: remarks (clamped speeds...).
    """

    main: str
    files: dict
    parts: tuple
    targets: dict
    notes: tuple


def sanitize_name(text: str, max_len: int = MAX_NAME) -> str:
    """A KRL identifier derived from ``text``: characters outside [A-Za-z0-9_] become '_', a leading
    digit or a keyword gets a 'J' prefix, and a name longer than ``max_len`` keeps its start and a
    4-hex hash of ``text`` (so that two long ids stay distinct)."""
    if not isinstance(text, str) or not text:
        raise ValueError("text: expected a non-empty string")
    if max_len < 6:
        raise ValueError(f"max_len: expected >= 6, got {max_len}")
    s = re.sub(r"[^A-Za-z0-9_]", "_", text)
    if s[0].isdigit() or s.upper() in RESERVED:
        s = "J" + s
    if len(s) > max_len:
        h = hashlib.sha1(text.encode("utf-8")).hexdigest()[:4].upper()
        s = s[: max_len - 5] + "_" + h
    return s


def kuka_abc(R) -> tuple[float, float, float]:
    """KUKA A, B, C (deg) of a (3, 3) rotation: Z-Y-X Euler = fixed-axis X, Y, Z (C, B, A)."""
    rx, ry, rz = matrix_to_euler_xyz(R)
    return rz, ry, rx


def _num(v: float, decimals: int) -> str:
    s = f"{v:.{decimals}f}"
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]
    return s


def _frame(T, d: int) -> str:
    a, b, c = kuka_abc(T[:3, :3])
    x, y, z = T[:3, 3]
    return "{" + ",".join(f"{k} {_num(v, d)}" for k, v in zip("XYZABC", (x, y, z, a, b, c))) + "}"


def _ref_text(ref, kind: str) -> str:
    """BASE_DATA[n] / TOOL_DATA[n] for a controller number, else the program's frame name."""
    return f"{kind}_DATA[{ref.number}]" if ref.is_number else f"frame X{kind}"


def _check_plan(plan):
    from ..plan.planner import FillPlan

    if not isinstance(plan, FillPlan):
        raise ValueError("plan: expected a bimadapt.plan.planner.FillPlan")
    if plan.is_refused:
        raise ValueError(f"plan: refused ({plan.refused}); no program can be written")
    T = np.asarray(plan.T_world_tool)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) != plan.n:
        raise ValueError(f"plan.T_world_tool: expected ({plan.n}, 4, 4), got {T.shape}")
    if not plan.segments:
        raise ValueError("plan.segments: no planned segment")
    for a, b in plan.segments:
        if not (0 <= a < b <= plan.n) or b - a < 2:
            raise ValueError(f"plan.segments: bad segment ({a}, {b}) for {plan.n} waypoints")
        if not np.all(np.isfinite(T[a:b])) or not np.all(np.isfinite(plan.speed_mm_s[a:b])):
            raise ValueError(f"plan: segment ({a}, {b}) holds waypoints without a frame or speed")
        if np.any(plan.speed_mm_s[a:b] <= 0):
            raise ValueError(f"plan.speed_mm_s: non-positive speed in segment ({a}, {b})")


def _move_speeds(P_base, R_base, v, limit_mm_s, ori_limit_deg_s):
    """Per move i -> i+1 of one segment: $VEL.CP (mm/s), and notes.

    The speed keeps the plan's travel time (trapezoid in 1/v, as plan.calibration.segment_times),
    is clamped to the path speed limit, and lowered where the turn of the move would need more
    than the orientation speed limit (the controller would slow down there anyway)."""
    step = np.linalg.norm(np.diff(P_base, axis=0), axis=1)
    inv = 1.0 / v
    vs = 2.0 / (inv[:-1] + inv[1:])
    notes = []
    out = vs.copy()
    for i in range(len(vs)):
        turn = math.degrees(math.acos(np.clip((np.trace(R_base[i].T @ R_base[i + 1]) - 1.0) / 2.0, -1.0, 1.0)))
        cap = limit_mm_s
        why = "path speed limit"
        if turn > 0 and step[i] > 0:
            ori_cap = ori_limit_deg_s * step[i] / turn
            if ori_cap < cap:
                cap, why = ori_cap, "orientation speed limit"
        if out[i] > cap:
            notes.append(f"move {i}: {out[i]:.2f} mm/s lowered to {cap:.2f} mm/s ({why})")
            out[i] = cap
    return out, notes


def build_krl(plan, cell, name: str | None = None, model: str = "", created: str = "",
              options: KrlOptions | None = None) -> KrlProgram:
    """The KRL program of ``plan`` (a FillPlan in the cell world) for the dispenser robot of ``cell``.

    name: the main program's name (default: sanitized from the joint id); at most 18 characters
    are kept so that part names fit 24. model: the model file named in the comments. created: the
    plan's creation time (an ISO string; a parameter so that outputs are reproducible). Returns a
    KrlProgram; ValueError names a bad argument (refused plan, no dispenser, bad name).
    """
    from .. import __version__

    o = options or KrlOptions()
    _check_plan(plan)
    if cell is None or cell.dispenser is None:
        raise ValueError("cell: no dispenser; a fill program needs the cell's dispenser robot")
    robot = cell.robot(cell.dispenser.robot)
    disp = cell.dispenser
    base_len = MAX_NAME - _SUFFIX_ROOM
    if name is None:
        name = sanitize_name(plan.joint_id, base_len)
    elif not NAME_RE.match(name) or len(name) > base_len or name.upper() in RESERVED or "$" in name:
        raise ValueError(f"name: '{name}' is not a KRL program name of at most {base_len} characters "
                         "from [A-Za-z0-9_] not starting with a digit")
    d = o.decimals
    T_base_world = invert(robot.T_world_base)
    limit = cell.path_speed_limit_mm_s(robot.name)
    ori_limit = cell.motion.orientation_speed_limit_deg_s
    h = cell.motion.safe_approach_height_mm
    approach = min(o.approach_speed_mm_s, limit)
    out_n = disp.on_output
    comments = [
        f"; bimadapt {__version__}: KRL for KUKA KSS 8.x (KR C4)",
        f"; model: {model or '(not given)'}",
        f"; joint: {plan.joint_id}",
        f"; plan created: {created or '(not given)'}",
        f"; robot: {robot.name} ({robot.model}), base {_ref_text(robot.base, 'BASE')}, tool {_ref_text(robot.tool, 'TOOL')}",
        "; targets: tool frames in the robot's BASE, mm; A, B, C deg (Z-Y-X = fixed X, Y, Z)",
    ]
    comments = [_comment(c) for c in comments]
    targets: dict[str, np.ndarray] = {}
    notes: list[str] = []
    parts: list[tuple[str, list[str], list[str]]] = []  # (name, src body, dat body)
    # lines around a part's moves: header, DEF, comments, part comment, approach/retract, END
    reserve = 2 + 1 + len(comments) + 1 + 3 + 2 + 1

    for si, (a, b) in enumerate(plan.segments, start=1):
        T_seg = np.einsum("ij,njk->nik", T_base_world, plan.T_world_tool[a:b])
        gap = plan.T_world_gap[a:b]
        up = gap[:, :3, 1] if np.all(np.isfinite(gap)) else plan.T_world_tool[a:b, :3, 1]
        up_base = up @ T_base_world[:3, :3].T
        vel, seg_notes = _move_speeds(T_seg[:, :3, 3], T_seg[:, :3, :3], plan.speed_mm_s[a:b], limit, ori_limit)
        notes += [f"segment {si}: {m}" for m in seg_notes]
        T_app = T_seg[0].copy()
        T_app[:3, 3] += h * up_base[0]
        T_ret = T_seg[-1].copy()
        T_ret[:3, 3] += h * up_base[-1]
        app, ret = f"XA{si}", f"XR{si}"
        targets[app], targets[ret] = T_app, T_ret
        n = b - a
        # each waypoint's lines: its LIN (exact stop at the start, where the flow opens; C_DIS
        # inside; exact stop at the end), the $VEL.CP of the move into it, the triggers
        moves = []
        for k in range(n):
            idx = a + k
            wp = f"XW{idx:04d}"
            targets[wp] = T_seg[k]
            lines = []
            if k == 1:
                lines.append(f"TRIGGER WHEN DISTANCE=0 DELAY={_num(o.on_delay_ms, 0)} DO $OUT[{out_n}]=TRUE")
            if k == n - 1:
                lines.append(f"TRIGGER WHEN DISTANCE=1 DELAY={_num(o.off_delay_ms, 0)} DO $OUT[{out_n}]=FALSE")
            if not plan.ok[idx]:
                lines.append(_comment(f"; waypoint {idx} not ok: {plan.reasons[idx]}"))
            if k > 0:
                lines.append(f"$VEL.CP={_num(vel[k - 1] / 1000.0, 6)}")
            lines.append(f"LIN {wp}" + (" C_DIS" if 0 < k < n - 1 else ""))
            moves.append((lines, f"DECL FRAME {wp}={_frame(T_seg[k], d)}"))
        chunks, cur, used = [], [], 0
        for m in moves:
            if cur and used + len(m[0]) + reserve > o.max_lines:
                chunks.append(cur)
                cur, used = [], 0
            cur.append(m)
            used += len(m[0])
        chunks.append(cur)
        first = 0
        for pi, chunk in enumerate(chunks, start=1):
            last = first + len(chunk) - 1
            src = [_comment(f"; segment {si} of {len(plan.segments)}, part {pi} of {len(chunks)}: "
                            f"waypoints {a + first}..{a + last}")]
            dat = []
            if pi == 1:
                src += [f"PTP {app}", f"$VEL.CP={_num(approach / 1000.0, 6)}"]
                dat.append(f"DECL FRAME {app}={_frame(T_app, d)}")
            for lines, decl in chunk:
                src += lines
                dat.append(decl)
            if pi == len(chunks):
                src += [f"$VEL.CP={_num(approach / 1000.0, 6)}", f"LIN {ret}"]
                dat.append(f"DECL FRAME {ret}={_frame(T_ret, d)}")
            parts.append((f"{name}_S{si}P{pi}", src, dat))
            first = last + 1

    for pname, _, _ in parts:
        if len(pname) > MAX_NAME:
            raise ValueError(f"name: part '{pname}' exceeds {MAX_NAME} characters; give a shorter name")
    files: dict[str, str] = {}
    for pname, src, dat in parts:
        files[f"{pname}.src"] = _src(pname, comments, src)
        files[f"{pname}.dat"] = _dat(pname, comments, dat)

    off = f"{name}_OFF"
    pressure = disp.pressure
    main_dat, main = [], []
    if not robot.base.is_number:
        main_dat.append(f"DECL FRAME XBASE={_frame(robot.base.frame.T, d)}")
    if not robot.tool.is_number:
        main_dat.append(f"DECL FRAME XTOOL={_frame(robot.tool.frame.T, d)}")
    main += [
        ";FOLD INI",
        "  ;FOLD BASISTECH INI",
        "    GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )",
        "    INTERRUPT ON 3",
        "    BAS (#INITMOV,0 )",
        "  ;ENDFOLD (BASISTECH INI)",
        "  ;FOLD USER INI",
        "    ; dispenser off on an error stop",
        f"    INTERRUPT DECL {o.off_interrupt} WHEN $STOPMESS==TRUE DO {off} ( )",
        f"    INTERRUPT ON {o.off_interrupt}",
        "  ;ENDFOLD (USER INI)",
        ";ENDFOLD (INI)",
        "$BASE=" + (f"BASE_DATA[{robot.base.number}]" if robot.base.is_number else "XBASE"),
        "$TOOL=" + (f"TOOL_DATA[{robot.tool.number}]" if robot.tool.is_number else "XTOOL"),
        "$IPO_MODE=#BASE",
        f"$ADVANCE={o.advance}",
        "$ORI_TYPE=#VAR",
        f"$VEL.ORI1={_num(ori_limit, 3)}",
        f"$VEL.ORI2={_num(ori_limit, 3)}",
        f"$APO.CDIS={_num(o.cdis_mm, 3)}",
    ]
    main += [f"$VEL_AXIS[{i}]={_num(o.ptp_percent, 1)}" for i in range(1, 7)]
    main.append(f"$OUT[{out_n}]=FALSE")
    if pressure is not None:
        v = pressure.value_for(disp.operating_pressure_psi)
        main.append(_comment(f"; pressure {disp.operating_pressure_psi:g} psi at {pressure.psi_per_unit:g} psi per unit"))
        main.append(f"$ANOUT[{pressure.number}]={_num(v, 4)}")
    main += [f"{p} ( )" for p, _, _ in parts]
    main += [f"{off} ( )", f"INTERRUPT OFF {o.off_interrupt}"]
    off_body = [f"$OUT[{out_n}]=FALSE"]
    if pressure is not None:
        off_body.append(f"$ANOUT[{pressure.number}]=0.0")
    head = comments + [
        _comment(f"; dispenser: $OUT[{out_n}]" + (f", pressure $ANOUT[{pressure.number}]" if pressure else "")
                 + f"; {len(plan.segments)} segment(s), {sum(b - a for a, b in plan.segments)} waypoints, "
                 f"{plan.length_mm:.1f} mm, {plan.duration_s:.1f} s planned"),
    ] + [_comment(f"; note: {n}") for n in notes]
    src = _src(name, head, main) + "\n".join(
        ["", f"DEF {off}( )", "; the dispenser off: at the normal end and on an error stop ($STOPMESS)", *off_body, "END"]
    ) + "\n"
    files = {f"{name}.src": src, f"{name}.dat": _dat(name, comments, main_dat), **files}
    for fname, text in files.items():
        n_lines = text.count("\n")
        if n_lines > o.max_lines:
            raise ValueError(f"options.max_lines: {fname} needs {n_lines} lines (more than {o.max_lines})")
    return KrlProgram(main=name, files=files, parts=tuple(p for p, _, _ in parts), targets=targets, notes=tuple(notes))


def _comment(text: str) -> str:
    """A one-line KRL comment (no line breaks, printable ASCII)."""
    text = " ".join(str(text).split())
    return "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in text)


def _src(name: str, comments: list[str], body: list[str]) -> str:
    lines = ["&ACCESS RVP", "&REL 1", f"DEF {name}( )", *comments, *body, "END"]
    return "\n".join(lines) + "\n"


def _dat(name: str, comments: list[str], decls: list[str]) -> str:
    lines = ["&ACCESS RVP", "&REL 1", f"DEFDAT {name}", *comments, *decls, "ENDDAT"]
    return "\n".join(lines) + "\n"


def write_krl(plan, cell, out_dir, name: str | None = None, model: str = "", created: str = "",
              options: KrlOptions | None = None) -> list[Path]:
    """Write the KRL program of ``plan`` for ``cell`` into ``out_dir``: NAME.src/.dat and one
    .src/.dat pair per part, CRLF line ends, each file written atomically. Returns the paths
    (main first). See build_krl for the arguments."""
    prog = build_krl(plan, cell, name=name, model=model, created=created, options=options)
    out = Path(out_dir)
    paths = []
    for fname, text in prog.files.items():
        data = text.replace("\r\n", "\n").replace("\n", "\r\n").encode("ascii")
        paths.append(write_bytes(out / fname, data))
    return paths
