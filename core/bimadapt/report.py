"""Pictures for people: what the robot expects to see, and (later) the adapted plan's report.

The expected view renders with matplotlib's Agg backend; the adapted plan's report draws its figures
as SVG straight from numpy (svgplot.py: no plotting library on adapt's path). Every writer writes
atomically.
"""

from __future__ import annotations

import numpy as np

from .atomic import atomic_path

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def expected_view_png(out_png, scene, joint, section, visible, spec, T_world_sensor, title: str = "") -> None:
    """Two panels: the designed cross-section of ``joint`` at its station (joint frame x, y, with
    corners p1..p4), and the sensor's scan plane (x, z): every object's section in grey, the parts
    the sensor is expected to see in colour, the field of view and the emitter.

    section : decompose.section.Section of the joint; visible : decompose.visibility.VisibleSurfaces.
    """
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))
    names = {k: scene.objects[k].name if k in scene.objects else k for k in section.polylines}
    colour = {k: _COLOURS[i % len(_COLOURS)] for i, k in enumerate(sorted(section.polylines, key=lambda k: names[k]))}

    for k, pls in section.polylines.items():
        for j, p in enumerate(pls):
            ax1.plot(p[:, 0], p[:, 1], "-", color=colour[k], lw=1.5, label=names[k] if j == 0 else None)
    c = joint.corners
    ax1.plot(c[:, 0], c[:, 1], "ko", ms=4)
    for i, (x, y) in enumerate(c):
        ax1.annotate(f"p{i + 1}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=9)
    ax1.annotate("", xy=(0, 8), xytext=(0, 0), arrowprops=dict(arrowstyle="->", color="k"))
    ax1.text(0.5, 8, "n (fill side)", fontsize=8)
    ax1.set_aspect("equal")
    ax1.set_xlabel("x_joint (mm)")
    ax1.set_ylabel("y_joint (mm)")
    ax1.set_title(f"designed section at s = {section.station_mm:g} mm")
    w = max(20.0, 4 * joint.gap_width_mm)
    ax1.set_xlim(-w, w)
    ax1.set_ylim(min(c[:, 1].min() - 0.5 * w, -w), 0.6 * w)
    ax1.legend(fontsize=8, loc="lower left")

    full = visible.section
    for k, pls in full.polylines.items():
        for p in pls:
            ax2.plot(p[:, 0], p[:, 1], "-", color="0.75", lw=1.0)
    for k, pls in visible.polylines.items():
        for j, p in enumerate(pls):
            ax2.plot(p[:, 0], p[:, 1], "-", color=colour.get(k, "k"), lw=2.5,
                     label=f"seen: {names.get(k, k)}" if j == 0 else None)
    if getattr(spec, "kind", "") == "triangulation":
        zs = np.array([spec.near_mm, spec.far_mm])
        hw = np.array([spec.width_at(z) for z in zs]) / 2
        ax2.plot([-hw[0], hw[0], hw[1], -hw[1], -hw[0]], [zs[0], zs[0], zs[1], zs[1], zs[0]], "--", color="0.5", lw=0.8,
                 label="field of view")
    ax2.plot([0], [0], "k^", label="emitter")
    ax2.invert_yaxis()
    ax2.set_xlabel("sensor x (mm)")
    ax2.set_ylabel("sensor z (mm), along the beam")
    ax2.set_title(f"expected visible surfaces ({spec.name})")
    # zoom to the seen surfaces with some context
    pts = [p for pls in full.polylines.values() for p in pls]
    if pts:
        allp = np.vstack(pts)
        zc = np.median(allp[:, 1])
        ax2.set_xlim(-0.6 * spec.width_at(zc), 0.6 * spec.width_at(zc))
        ax2.set_ylim(allp[:, 1].max() + 20, allp[:, 1].min() - 20)
    ax2.legend(fontsize=8, loc="lower right")
    # inset: the gap opening, where occlusion decides what is seen
    c_w = section.to_world(joint.corners)
    from .frames import invert

    c_s = (invert(T_world_sensor) @ np.column_stack([c_w, np.ones(4)]).T).T[:, [0, 2]]
    ins = ax2.inset_axes([0.57, 0.37, 0.24, 0.33])
    for k, pls in full.polylines.items():
        for p in pls:
            ins.plot(p[:, 0], p[:, 1], "-", color="0.75", lw=1.0)
    for k, pls in visible.polylines.items():
        for p in pls:
            ins.plot(p[:, 0], p[:, 1], "-", color=colour.get(k, "k"), lw=2.5)
    ins.plot(c_s[:, 0], c_s[:, 1], "ko", ms=3)
    m = 1.5 * joint.gap_width_mm
    ins.set_xlim(c_s[:, 0].min() - m, c_s[:, 0].max() + m)
    ins.set_ylim(c_s[:, 1].max() + m, c_s[:, 1].min() - m)
    ins.set_aspect("equal")
    ins.tick_params(labelsize=7)
    ins.set_title("the gap", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(out_png, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _figure(rows, cols, *, figsize, **layout):
    """(figure, (rows, cols) object array of axes) of an SVG figure (svgplot: drawn from numpy, no
    plotting library on adapt's path). layout: svgplot.Figure.axes_grid's margins and sharex."""
    from .svgplot import Figure

    fig = Figure(figsize)
    return fig, np.array(fig.axes_grid(rows, cols, **layout), dtype=object)


def _along_joint_figure(joint, perceived, fill_plan):
    """Design against perceived along the joint (like seed Figs 4.32-4.34): Y, Z, Rot-X/Y/Z, width, area."""
    from .frames import invert, matrix_to_euler_xyz

    s = np.asarray(fill_plan.stations_mm)
    T_design = np.stack([joint.frame_at(v) for v in s])
    planned = np.all(np.isfinite(fill_plan.T_world_gap), axis=(1, 2))
    # positions and angles in the designed joint frame at s = 0: x across, y up (fill side), z along
    E = invert(joint.T_world_joint)
    pos_d = np.einsum("ij,nj->ni", E, np.column_stack([T_design[:, :3, 3], np.ones(len(s))]))[:, :3]
    pos_p = np.full_like(pos_d, np.nan)
    ang_d = np.array([matrix_to_euler_xyz(E[:3, :3] @ T[:3, :3]) for T in T_design])
    ang_p = np.full_like(ang_d, np.nan)
    for i in np.flatnonzero(planned):
        T = fill_plan.T_world_gap[i]
        pos_p[i] = (E @ np.append(T[:3, 3], 1.0))[:3]
        ang_p[i] = matrix_to_euler_xyz(E[:3, :3] @ T[:3, :3])
    raw = 0.5 * (perceived.corners[:, 0] + perceived.corners[:, 2])
    raw_j = np.einsum("ij,nj->ni", E, np.column_stack([raw, np.ones(len(raw))]))[:, :3]
    raw_j[~perceived.ok] = np.nan
    fig, axes = _figure(4, 2, figsize=(12, 11), sharex=True, left=0.07, right=0.98, bottom=0.05, top=0.95, wspace=0.18,
                        hspace=0.12)
    rows = [
        (axes[0, 0], "lateral (mm)", pos_d[:, 0], pos_p[:, 0], raw_j[:, 0] if len(raw_j) == len(s) else None),
        (axes[0, 1], "height (mm)", pos_d[:, 1], pos_p[:, 1], raw_j[:, 1] if len(raw_j) == len(s) else None),
        (axes[1, 0], "Rot-X (deg)", ang_d[:, 0], ang_p[:, 0], None),
        (axes[1, 1], "Rot-Y (deg)", ang_d[:, 1], ang_p[:, 1], None),
        (axes[2, 0], "Rot-Z (deg)", ang_d[:, 2], ang_p[:, 2], None),
        (axes[2, 1], "width (mm)", np.full(len(s), joint.gap_width_mm), np.asarray(fill_plan.width_mm), None),
        (axes[3, 0], "fill area (mm^2)", np.full(len(s), joint.gap_width_mm ** 2 * joint.fill.depth_to_width),
         np.asarray(fill_plan.area_mm2), None),
    ]
    for ax, label, d, p, r in rows:
        ax.plot(s, d, "--", color="0.4", label="design")
        if r is not None:
            ax.plot(s, r, ".", color="#1f77b4", ms=3, alpha=0.5, label="per profile")
        ax.plot(s, p, "-", color="#d62728", label="adapted plan")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _tolerance_overlays({label: (ax, d) for ax, label, d, _, _ in rows}, list(axes.flat), joint, perceived, fill_plan, E)
    axes[0, 0].legend(fontsize=6, ncol=2, loc="upper right")  # a fixed place: "best" costs a search
    ax = axes[3, 1]
    ax.plot(s, fill_plan.speed_mm_s, "-", color="#2ca02c")
    ax.set_ylabel("tool speed (mm/s)")
    ax.grid(alpha=0.3)
    for a in axes[3]:
        a.set_xlabel("station s (mm)")
    fig.suptitle("design against perceived along the joint (joint frame: x across, y towards the fill side)")
    return fig.data_uri()


def _sections_figure(scan, perceived, picks):
    fig, axes = _figure(1, len(picks), figsize=(4 * len(picks), 4), left=0.06, right=0.98, bottom=0.12, top=0.86,
                        wspace=0.25)
    for ax, i in zip(axes[0], picks):
        pts = scan.profile(i)
        c = perceived.corners_sensor[i]
        d = perceived.designed_sensor[i]
        cx, cz = 0.5 * (c[0] + c[2])
        w = max(6.0, 3.0 * float(np.nan_to_num(perceived.geometry.width_opening[i], nan=4.0)))
        near = (np.abs(pts[:, 0] - cx) < 2 * w) & (np.abs(pts[:, 1] - cz) < 2 * w)
        ax.plot(pts[near, 0], pts[near, 1], ".", ms=2, color="0.5", label="scan points")
        ax.plot(d[[1, 0, 2, 3], 0], d[[1, 0, 2, 3], 1], "--", color="0.3", lw=1, label="design")
        ax.plot(c[[1, 0]][:, 0], c[[1, 0]][:, 1], "-o", color="#d62728", ms=3, label="perceived A")
        ax.plot(c[[2, 3]][:, 0], c[[2, 3]][:, 1], "-o", color="#1f77b4", ms=3, label="perceived B")
        g = perceived.geometry
        ax.set_title(f"profile {i}, s = {perceived.stations_mm[i]:.1f} mm\nwidth {g.width_opening[i]:.2f} mm, "
                     f"area {g.area[i]:.2f} mm^2", fontsize=9)
        ax.set_xlim(cx - 2 * w, cx + 2 * w)
        ax.set_ylim(cz + 2 * w, cz - w)
        ax.set_aspect("equal")
        ax.set_xlabel("sensor x (mm)")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("sensor z (mm)")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    return fig.data_uri()


def _axes_panel(reach, stations_mm) -> str:
    """A compact inline SVG: each axis A1..A6 along the path within its range (grey band, the margin
    shaded), with its value range in the label. Cheap: no plotting library."""
    import html

    q = np.asarray(reach.q_deg)
    good = np.all(np.isfinite(q), axis=1)
    if not good.any():
        return "<p>no axis values (the path was not reachable)</p>"
    s = np.asarray(stations_mm, dtype=np.float64)[good]
    q = q[good]
    W, H, left = 720, 34, 190
    s0, s1 = float(s.min()), float(max(s.max(), s.min() + 1e-9))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{6 * H + 18}" font-size="11" '
           'font-family="sans-serif">']
    for j in range(6):
        lo, hi = float(reach.lower_deg[j]), float(reach.upper_deg[j])
        y0 = j * H + 4
        x = left + (s - s0) / (s1 - s0) * (W - left - 10)
        y = y0 + (hi - q[:, j]) / (hi - lo) * (H - 8)
        m = reach.margin_deg / (hi - lo) * (H - 8)
        out.append(f'<rect x="{left}" y="{y0}" width="{W - left - 10}" height="{H - 8}" fill="#eee"/>')
        out.append(f'<rect x="{left}" y="{y0}" width="{W - left - 10}" height="{m:.2f}" fill="#f4c7c3"/>')
        out.append(f'<rect x="{left}" y="{y0 + H - 8 - m:.2f}" width="{W - left - 10}" height="{m:.2f}" fill="#f4c7c3"/>')
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(x, y))
        out.append(f'<polyline points="{pts}" fill="none" stroke="#1f77b4" stroke-width="1.5"/>')
        out.append(f'<text x="4" y="{y0 + H / 2:.0f}">A{j + 1} {q[:, j].min():.1f}..{q[:, j].max():.1f} deg '
                   f'[{lo:g}, {hi:g}]</text>')
    out.append(f'<text x="{left}" y="{6 * H + 14}">station {s0:.0f} .. {s1:.0f} mm; red: within '
               f'{reach.margin_deg:g} deg of a limit; {html.escape(reach.robot)}</text></svg>')
    return "".join(out)


def write_report(out_html, *, model: str, joint, scan, perceived, fill_plan, refusals, quality, timings: dict | None,
                 warnings=(), reach=None, forced: bool = False, scene=None, scan_file=None, cell_file=None,
                 outputs=None, compiled: int = 0, meshes: dict | None = None) -> None:
    """One self-contained HTML file (SVG plots, the glTF and its viewer embedded) that a designer
    reads at a glance.

    timings : {stage: seconds}; None leaves the timings row out (a reproducible report).
    warnings : one line each (e.g. a scan that records no joint); shown as a single warning line.
    reach : the plan's bimadapt.execute.kinematics.Reachability (None: not checked), shown as the
    axis values along the path with their limits. forced : the program was written past a refusal.
    scene : the model's Scene, for the 3D view (None leaves it out). scan_file, cell_file : the
    inputs' names (cell None: the default cell); outputs : the files written (paths); compiled :
    numba kernel signatures compiled during this run (see timings_text); meshes : the as-perceived
    workpieces for the 3D view (writeback.perceived_meshes; None: computed here).
    """
    import html
    from pathlib import Path

    from . import __version__
    from .plan.refusal import RefusalCode, codes_of

    ok = np.flatnonzero(perceived.ok)
    picks = [int(ok[k]) for k in np.linspace(0, len(ok) - 1, min(4, len(ok))).round().astype(int)] if len(ok) else []
    along = _along_joint_figure(joint, perceived, fill_plan)
    sections = _sections_figure(scan, perceived, picks) if picks else ""
    verdict = ("program written" if not refusals else
               "REFUSED, then FORCED (--force): a robot program was written past the refusals" if forced else
               "REFUSED: no robot program")
    rows = [
        ("model", model), *files_rows(model, scan_file, cell_file, outputs), ("joint", f"{joint.name} ({joint.id}), {joint.kind}/{joint.preparation}"),
        ("designed gap", f"{joint.gap_width_mm:g} x {joint.gap_depth_mm:g} mm, {joint.length_mm:g} mm long"),
        ("profiles", f"{perceived.n_profiles} scanned, {int(perceived.ok.sum())} usable"),
        ("plan", f"{int(np.sum(fill_plan.ok))} waypoints, {fill_plan.length_mm:.1f} mm, {fill_plan.volume_mm3:.0f} mm3 "
                 f"({fill_plan.mass_g:.2f} g) of {joint.fill.material}, {fill_plan.duration_s:.1f} s"),
        ("process tolerances", "not measured (no usable profile)" if not perceived.ok.any() else
         "NOT met: the robot must not fill" if RefusalCode.PERCEPTION_UNCERTAIN in codes_of(refusals) else "met"),
        ("construction tolerances", ("not measured (no usable profile)" if quality.get("construction_tolerances_met") is None
                                     else "met" if quality.get("construction_tolerances_met") else
                                     f"NOT met at {quality.get('profiles_beyond_construction_tolerances')} profile(s) "
                                     "(a quality verdict: the plan adapts to it)")),
        *(("construction: " + ln.split(" (")[0], ln) for ln in construction_lines(joint, perceived) if ln != "met"),
        ("verdict", verdict + ("".join(f"<br>- {html.escape(str(r))} ({r.code.value})" for r in refusals))),
    ]
    if forced and refusals:
        rows.append(("forced", "the program was written PAST the refusals above (--force)"))
    if reach is not None:
        rows.append(("reach", "reachable" if reach.ok else f"NOT reachable: {reach.message}"))
    if timings is not None:
        rows.append(("timings", timings_text(timings, perceived, compiled)))
    table = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{v if k == 'verdict' else html.escape(str(v))}</td></tr>"
                      for k, v in rows)
    colour = "#b00020" if refusals else "#1b7f3b"
    warning = (f'<p class="w">warning: {html.escape("; ".join(warnings))}</p>\n' if warnings else "")
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>bimadapt report: {html.escape(joint.name)}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1250px}} th{{text-align:left;padding-right:1em;vertical-align:top}}
td,th{{padding:3px 6px;border-bottom:1px solid #ddd}} .v{{color:{colour};font-weight:bold}} .w{{color:#a15c00}} img{{max-width:100%}}</style></head>
<body><h1>bimadapt: {html.escape(joint.name)}</h1>
<p class="v">{html.escape(verdict)}</p>
{warning}<table>{table}</table>
<h2>Along the joint</h2><img alt="design against perceived along the joint" src="{along}">
{'<h2>Robot axes along the path</h2>' + _axes_panel(reach, fill_plan.stations_mm) if reach is not None else ''}
<h2>Profiles not used as measured</h2>{_statuses_html(profile_statuses(perceived, fill_plan))}
<h2>In 3D</h2>{view3d_html(scene, joint, perceived, fill_plan, meshes)}
<h2>Perceived cross-sections over the raw points</h2>{'<img alt="cross-sections" src="' + sections + '">' if sections else '<p>no usable profile</p>'}
<p style="color:#777;font-size:small">bimadapt {__version__}</p>
</body></html>
"""
    from .atomic import write_text

    write_text(out_html, doc)


# ---------------------------------------------------------------------------------------------
# What the report says about tolerances, profiles, files and timings, and its 3D view. Each part is
# its own function (the verdict line and the panels are edited elsewhere).

_BEYOND, _SIGMA, _TOL = "#c51b7d", "#1f77b4", "#2ca02c"  # beyond: a colour no other line uses
_STATUS_COLOURS = {"unusable": "#d62728", "bridged": "#ff7f0e", "outlier replaced": "#9467bd", "not planned": "#7f7f7f"}


def construction_checks(joint, perceived) -> list[dict]:
    """The construction tolerances one by one, as joint.perceive tests them for its DEVIATION flag:
    the opening width against gap_width_mm, the gap centre's offset from the design (deviation_mm)
    against position_mm.upper, the opening's angle (deviation_deg) against angle_deg; over the
    usable profiles (perceived.ok; a value that cannot be measured counts as beyond, as there).

    Returns one dict per tolerance: name, unit, lower, upper, beyond ((P,) bool), values ((P,)),
    worst (profile index or None), excess (how far the worst lies outside, in unit), runs (list of
    (s_from, s_to) mm of consecutive profiles beyond).
    """
    ct = joint.construction
    ok = np.asarray(perceived.ok, bool)
    s = np.asarray(perceived.stations_mm, float)
    tests = (("width", "mm", np.asarray(perceived.geometry.width_opening, float), ct.gap_width_mm.lower, ct.gap_width_mm.upper),
             ("position", "mm", np.asarray(perceived.deviation_mm, float), -np.inf, ct.position_mm.upper),
             ("angle", "deg", np.asarray(perceived.deviation_deg, float), ct.angle_deg.lower, ct.angle_deg.upper))
    out = []
    for name, unit, v, lo, hi in tests:
        with np.errstate(invalid="ignore"):
            # as in the flags: an unmeasurable width or angle is beyond, an unmeasurable offset is not
            inside = ~(v > hi) if name == "position" else (lo <= v) & (v <= hi)
            beyond = ok & ~inside
            excess = np.where(v > hi, v - hi, np.where(v < lo, lo - v, np.inf))
        idx = np.flatnonzero(beyond)
        worst = int(idx[np.argmax(excess[idx])]) if idx.size else None
        runs, start = [], None
        for k in range(len(s) + 1):
            on = k < len(s) and beyond[k]
            if on and start is None:
                start = k
            elif not on and start is not None:
                runs.append((float(s[start]), float(s[k - 1])))
                start = None
        out.append({"name": name, "unit": unit, "lower": float(lo), "upper": float(hi), "values": v, "beyond": beyond,
                    "worst": worst, "excess": float(excess[worst]) if worst is not None else 0.0, "runs": runs})
    return out


def _limit_text(c) -> str:
    u = c["unit"]
    if not np.isfinite(c["lower"]):
        return f"at most {c['upper']:g} {u}"
    return f"{c['lower']:g}..{c['upper']:g} {u}"


def _runs_text(runs, limit: int = 4) -> str:
    parts = [f"{a:.0f}" if a == b else f"{a:.0f}-{b:.0f}" for a, b in runs[:limit]]
    return "s = " + ", ".join(parts) + (f" and {len(runs) - limit} more" if len(runs) > limit else "") + " mm"


def construction_lines(joint, perceived) -> list[str]:
    """One line per construction tolerance not met: which, by how much, and where; ['met'] when all are."""
    lines = []
    for c in construction_checks(joint, perceived):
        n = int(c["beyond"].sum())
        if not n:
            continue
        i = c["worst"]
        v = c["values"][i]
        worst = (f"worst {v:.2f} {c['unit']} at profile {i} (s = {perceived.stations_mm[i]:.0f} mm), "
                 f"{c['excess']:.2f} {c['unit']} beyond" if np.isfinite(v) else f"not measurable at profile {i}")
        lines.append(f"{c['name']} ({_limit_text(c)}): {n} profile(s) beyond, {worst}; at {_runs_text(c['runs'])}")
    return lines or ["met"]


def profile_statuses(perceived, fill_plan) -> list[dict]:
    """The profiles that were not used as measured, each with its status and reason, in order.

    status: 'unusable' (perception: no fit or gross mismatch, uncertain beyond the process
    tolerances or not trusted on its own evidence, and not bridged), 'bridged' (such a profile interpolated from its neighbours),
    'outlier replaced' (a usable profile whose pose the outlier removal replaced), 'not planned'
    (usable but the plan leaves it out). Returns dicts {profile, s_mm, status, what, reason}.
    """
    from .joint.perceive import MISMATCH, NO_FIT, UNCERTAIN, UNTRUSTED

    flags = np.asarray(perceived.flags)
    ok_plan = np.asarray(fill_plan.ok, bool)
    n = min(len(flags), len(ok_plan))
    bridged = np.asarray(fill_plan.bridged, bool) if fill_plan.bridged is not None else np.zeros(n, bool)
    replaced = np.asarray(fill_plan.replaced, bool) if fill_plan.replaced is not None else np.zeros(n, bool)
    out = []
    for i in range(n):
        f = int(flags[i])
        what = "no fit" if f & NO_FIT else "gross mismatch" if f & MISMATCH else \
            "uncertain beyond process tolerances" if f & UNCERTAIN else \
            "not trusted on its own evidence" if f & UNTRUSTED else ""
        if what:
            status = "bridged" if bridged[i] and ok_plan[i] else "unusable"
            reason = perceived.messages[i] or what
            extra = [r for r in (fill_plan.reasons[i] or "").split("; ") if r and r != "not planned" and r not in reason]
            if status == "unusable" and extra:
                reason += "; " + "; ".join(extra)
        elif replaced[i]:
            status, what, reason = "outlier replaced", "outlier", fill_plan.reasons[i] or "outlier pose replaced"
        elif not ok_plan[i]:
            status, what, reason = "not planned", "plan", fill_plan.reasons[i] or "not planned"
        else:
            continue
        out.append({"profile": i, "s_mm": float(perceived.stations_mm[i]), "status": status, "what": what, "reason": reason})
    return out


def _spans(ax, stations, half, colour, label):
    """Shade the stations (mm) +- half on ``ax``, merging neighbours into one span each."""
    if not len(stations):
        return
    st = np.sort(np.asarray(stations, float))
    a = b = st[0]
    first = True
    for v in list(st[1:]) + [None]:
        if v is not None and v - b <= 2.01 * half:
            b = v
            continue
        ax.axvspan(a - half, b + half, color=colour, alpha=0.18, lw=0, label=label if first else None)
        first = False
        if v is not None:
            a = b = v


def _tolerance_overlays(panels, all_axes, joint, perceived, fill_plan, E) -> None:
    """On the along-the-joint panels: the construction tolerance bands (width; position on lateral
    and height; angle on Rot-Z), the profiles beyond them (x), the 2-sigma band of each perceived
    quantity, and the profiles not used as measured (shaded: unusable, bridged, outlier replaced,
    not planned). panels : {label: (axis, design values (P,))}; E : (4, 4) world -> joint frame."""
    from .frames import transform_points

    pj = perceived
    s = np.asarray(pj.stations_mm, float)
    P = len(s)
    if P == 0 or len(np.asarray(fill_plan.stations_mm)) != P:
        return
    ok = np.asarray(pj.ok, bool)
    raw = transform_points(E, 0.5 * (pj.corners[:, 0] + pj.corners[:, 2]))
    raw[~ok] = np.nan
    t = transform_points(E, pj.corners[:, 2]) - transform_points(E, pj.corners[:, 0])
    checks = {c["name"]: c for c in construction_checks(joint, pj)}
    tol_pos = joint.construction.position_mm.upper

    def band(label, centre, half, colour, name, alpha=0.2):
        if label in panels:
            panels[label][0].fill_between(s, centre - half, centre + half, color=colour, alpha=alpha, lw=0, label=name)

    def marks(label, values, beyond, name):
        if label in panels and beyond.any():
            panels[label][0].plot(s[beyond], values[beyond], "x", color=_BEYOND, ms=6, mew=1.5, label=name, zorder=5)

    sig2_lat, sig2_dep = 2 * np.asarray(pj.sigma_lateral_mm), 2 * np.asarray(pj.sigma_depth_mm)
    for label, k, sig2 in (("lateral (mm)", 0, sig2_lat), ("height (mm)", 1, sig2_dep)):
        if label in panels:
            d = panels[label][1]
            band(label, d, tol_pos, _TOL, f"tolerance +-{tol_pos:g} mm", 0.12)
            band(label, raw[:, k], sig2, _SIGMA, "2 sigma")
            marks(label, raw[:, k], checks["position"]["beyond"], "beyond the position tolerance (offset)")
    if "width (mm)" in panels:
        ax = panels["width (mm)"][0]
        w = np.where(ok, np.asarray(pj.geometry.width_opening, float), np.nan)
        c = checks["width"]
        ax.axhspan(c["lower"], c["upper"], color=_TOL, alpha=0.12, lw=0, label=f"tolerance {_limit_text(c)}")
        ax.plot(s, w, ".", color=_SIGMA, ms=3, alpha=0.5, label="per profile")
        band("width (mm)", w, 2 * np.asarray(pj.sigma_width_mm), _SIGMA, "2 sigma")
        marks("width (mm)", w, c["beyond"], "beyond tolerance")
    if "fill area (mm^2)" in panels:
        a = np.where(ok, np.asarray(pj.geometry.area, float), np.nan)
        wv = np.asarray(pj.geometry.width_opening, float)
        with np.errstate(invalid="ignore", divide="ignore"):
            sig2 = 2 * 2 * a * np.asarray(pj.sigma_width_mm) / wv  # A ~ w^2 for a fill of fixed depth-to-width
        panels["fill area (mm^2)"][0].plot(s, a, ".", color=_SIGMA, ms=3, alpha=0.5)
        band("fill area (mm^2)", a, sig2, _SIGMA, "2 sigma (from the width)")
    if "Rot-Z (deg)" in panels:
        d = panels["Rot-Z (deg)"][1]
        ang = np.degrees(np.arctan2(t[:, 1], t[:, 0]))
        ang = d + (ang - d + 180.0) % 360.0 - 180.0
        ang[~ok] = np.nan
        c = checks["angle"]
        panels["Rot-Z (deg)"][0].fill_between(s, d + c["lower"], d + c["upper"], color=_TOL, alpha=0.12, lw=0,
                                              label=f"tolerance {_limit_text(c)}")
        panels["Rot-Z (deg)"][0].plot(s, ang, ".", color=_SIGMA, ms=3, alpha=0.5)
        band("Rot-Z (deg)", ang, 2 * np.asarray(pj.sigma_angle_deg), _SIGMA, "2 sigma")
        marks("Rot-Z (deg)", ang, c["beyond"], "beyond tolerance")
    statuses = profile_statuses(pj, fill_plan)
    half = 0.5 * float(np.median(np.diff(s))) if P > 1 else 1.0
    for k, ax in enumerate(all_axes):
        for status, colour in _STATUS_COLOURS.items():
            _spans(ax, [r["s_mm"] for r in statuses if r["status"] == status], half, colour, status if k == 0 else None)
    # one legend (on the first panel) is cheaper to draw than one per panel: the others name their band
    for label, (ax, _) in panels.items():
        if label != "lateral (mm)":
            names = [b for b in ax.get_legend_handles_labels()[1] if "tolerance" in b or "sigma" in b]
            if names:
                ax.note(", ".join(names), fontsize=6, color="0.3")


def _statuses_html(statuses) -> str:
    import html

    if not statuses:
        return '<p id="profiles-none">every profile was used as measured</p>'
    counts = {}
    for r in statuses:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    head = ", ".join(f'<span style="color:{_STATUS_COLOURS[k]}">{n} {k}</span>' for k, n in counts.items())
    rows = "\n".join(f'<tr class="profile-status" data-status="{html.escape(r["status"])}"><td>{r["profile"]}</td>'
                     f'<td>{r["s_mm"]:.1f}</td><td style="color:{_STATUS_COLOURS[r["status"]]}">{html.escape(r["status"])}'
                     f'</td><td>{html.escape(r["reason"])}</td></tr>' for r in statuses)
    return (f'<p>{head} (shaded on the panels above)</p><table id="profiles"><tr><th>profile</th><th>s (mm)</th>'
            f'<th>status</th><th>reason</th></tr>\n{rows}</table>')


def files_rows(model, scan_file, cell_file, outputs) -> list[tuple[str, str]]:
    """Rows naming the inputs (model, scan, robot cell) and what was written (KRL files first):
    outputs in one folder are named once with the folder (none for bare names: a reproducible report)."""
    from pathlib import Path

    parents = {Path(p).parent for p in outputs or ()}
    folder = parents.pop() if len(parents) == 1 else None

    def rel(p):
        return Path(p).name if folder is not None else str(p)

    rows = [("scan file", str(scan_file) if scan_file else "(not named)"),
            ("robot cell file", str(cell_file) if cell_file else "the dissertation's cell (default, "
                                                                 "bimadapt/data/cells/dissertation_kr120.toml)")]
    if outputs is not None:
        names = [rel(p) for p in outputs]
        krl = [n for n in names if n.lower().endswith((".src", ".dat"))]
        rows.append(("KRL written", ", ".join(krl) if krl else "none: no robot program was written"))
        where = f"{folder}: " if folder is not None and folder != Path(".") else ""
        rows.append(("files written", where + ", ".join(n for n in names if n not in krl)))
    return rows


def timings_text(timings: dict, perceived, compiled: int = 0) -> str:
    """The timings row: each stage's seconds; ``compiled`` numba kernel signatures compiled during
    this run make its perceive time mostly a one-time compilation, and the text says so."""
    parts = []
    for k, v in timings.items():
        name = k.replace("_s", "")
        note = (f" (of which most is a one-time numba compilation of {compiled} kernel signature(s) in this "
                "process; later runs load them from numba's cache)") if name == "perceive" and compiled else ""
        parts.append(f"{name} {v:.2f} s{note}")
    return ", ".join(parts) + f"; modelling {1000 * np.nanmedian(perceived.seconds):.2f} ms per profile (median)"


VIEWER_JS = None
"""Path of the 3D viewer's script; None = the npm package installed by scripts/setup_system.sh
(core/bimadapt/viewer/node_modules/@google/model-viewer/dist/model-viewer.min.js)."""


def viewer_script_path():
    from pathlib import Path

    if VIEWER_JS is not None:
        return Path(VIEWER_JS)
    return Path(__file__).parent / "viewer" / "node_modules" / "@google" / "model-viewer" / "dist" / "model-viewer.min.js"


def view3d_html(scene, joint, perceived, fill_plan, meshes=None) -> str:
    """The report's 3D view: the result as an embedded glTF (execute/gltf.py) in Google's
    <model-viewer> web component, its script inlined (gzip, base64: viewer_gzip), so the page works
    offline and alone. Without the viewer's script (not installed) one line says so and how to
    install it."""
    import base64

    if scene is None:
        return '<p id="view3d-missing">3D view: no scene given</p>'
    path = viewer_script_path()
    if not path.is_file():
        return (f'<p id="view3d-missing">3D view left out: its viewer ({path.name}) is not installed; run '
                "scripts/setup_system.sh (npm ci in core/bimadapt/viewer)</p>")
    from .execute.gltf import deviation_colour, result_glb

    glb, scale = result_glb(scene, joint, perceived, fill_plan, meshes=meshes)
    packed = base64.b64encode(viewer_gzip(path)).decode("ascii")
    stops = ", ".join("rgb({:.0f},{:.0f},{:.0f}) {:.0f}%".format(*(255 * np.array(deviation_colour(f * scale, scale)[:3])), 100 * f)
                      for f in np.linspace(0, 1, 6))
    tol = joint.construction.position_mm.upper
    radius = 2.2 * joint.length_mm / 1000.0  # m, glTF: the joint fills the view
    legend = (f'<div style="font-size:small">design <span style="color:#9e9e9e">&#9632;</span> (translucent), '
              f'as perceived <span style="color:#e58c1f">&#9632;</span>, toolpath <span style="color:#1f59db">&#9632;'
              f'</span>, unusable profiles <span style="color:#d9001a">&#9632;</span>; deviation of the gap centre '
              f'(sphere, with a stick from the design): <span style="display:inline-block;width:160px;height:10px;'
              f'background:linear-gradient(to right, {stops})"></span> 0 .. {scale:.2f} mm (tolerance {tol:g} mm). '
              'Drag to turn, scroll to zoom.</div>')
    return (f'<model-viewer id="view3d" alt="the joint in 3D: design, as perceived, toolpath, deviations" camera-controls '
            f'loading="eager" reveal="auto" interaction-prompt="none" shadow-intensity="0" tone-mapping="neutral" '
            f'camera-target="0m 0m 0m" camera-orbit="-35deg 50deg {radius:.3f}m" min-camera-orbit="auto auto 0.005m" '
            f'style="width:100%;height:520px;background:#f4f4f4" '
            f'src="data:model/gltf-binary;base64,{base64.b64encode(glb).decode("ascii")}"></model-viewer>\n{legend}\n'
            f'<script id="view3d-viewer" type="application/gzip;base64">{packed}</script>\n'
            f'<script type="module">{_UNPACK_VIEWER}</script>')


_UNPACK_VIEWER = (
    'const v = document.getElementById("view3d"), z = document.getElementById("view3d-viewer");'
    'if (typeof DecompressionStream === "undefined") {'
    ' v.insertAdjacentHTML("afterend", "<p id=\\"view3d-missing\\">3D view: this browser cannot unpack its viewer'
    ' (DecompressionStream); open the report in a current one</p>"); }'
    'else { const b = Uint8Array.from(atob(z.textContent.trim()), c => c.charCodeAt(0));'
    ' const js = await new Response(new Blob([b]).stream().pipeThrough(new DecompressionStream("gzip"))).text();'
    ' const s = document.createElement("script"); s.type = "module"; s.textContent = js; document.head.append(s); }')
"""The report's loader of its inlined viewer: the script is stored gzip-compressed in base64 (a third
of its size) and run as an inline module script once unpacked, so the page needs no file beside it."""

_VIEWER_GZ: dict = {}


def viewer_gzip(path) -> bytes:
    """The viewer's script (``path``) gzip-compressed (level 9, no timestamp: the same bytes every
    time): from memory, from the cache folder (bimadapt.disk_cache, keyed by the script's SHA-256
    and checked on read), or compressed (~0.06 s) and stored there."""
    import gzip
    import hashlib
    import zlib
    from pathlib import Path

    src = Path(path).read_bytes()
    key = hashlib.sha256(src).hexdigest()
    if key in _VIEWER_GZ:
        return _VIEWER_GZ[key]
    from .disk_cache import cache_dir

    where = cache_dir("viewer") / f"{key[:32]}.js.gz"
    packed = None
    try:
        packed = where.read_bytes()
        if gzip.decompress(packed) != src:
            packed = None
    except (OSError, EOFError, gzip.BadGzipFile, zlib.error):
        packed = None  # absent or damaged: compressed again
    if packed is None:
        packed = gzip.compress(src, 9, mtime=0)
        from .atomic import write_bytes
        from .errors import OutputError

        try:
            write_bytes(where, packed)
        except (OSError, OutputError):
            pass  # a cache folder that cannot be written costs only the time
    _VIEWER_GZ[key] = packed
    return packed
