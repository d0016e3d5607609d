"""Pictures for people: what the robot expects to see, and (later) the adapted plan's report.

Every writer renders with matplotlib's Agg backend and writes atomically.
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
