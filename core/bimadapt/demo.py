"""The README's main job on the shipped sample, end to end.

The shipped specimen model is validated and its joint decomposed (``expected_view.png``: what a
Gocator 2350 is expected to see from the collection plan's middle pose); a scan of a simulated
as-built (the left-right specimen by default, "realistic" condition) is taken with its ground truth;
then ``adapt`` perceives the joint, plans the fill and writes the KRL, the tables, the result models
and ``report.html``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .defaults import DEFAULT_SENSOR, DEMO_CONDITION
from .errors import ModelFileError

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"


def _verdict(met) -> str:
    return "not measured" if met is None else "met" if met else "not met (a quality verdict)"


def _max_turn_deg(fill_plan, joint) -> float:
    """Largest angle (deg) between the planned path tangent and the designed joint direction."""
    g = np.asarray(fill_plan.T_world_gap)[:, :3, 2]
    g = g[np.all(np.isfinite(g), axis=1)]
    if not len(g):
        return float("nan")
    return float(np.degrees(np.arccos(np.clip(g @ joint.direction, -1.0, 1.0))).max())


def _first_reasons(pj, n: int = 2) -> str:
    """The most frequent reasons why profiles were not usable, e.g. 'no fit (80); mismatch (21)'."""
    from collections import Counter

    c = Counter(m for m, ok in zip(pj.messages, pj.ok) if not ok and m)
    return "; ".join(f"{m} ({k})" for m, k in c.most_common(n))


def run_demo(out_dir, model=None, joint_id=None, sensor: str = DEFAULT_SENSOR, as_built: str | None = None,
             condition: str = DEMO_CONDITION, seed: int = 1, progress=None) -> dict:
    """Run the demo; returns a summary dict (``lines`` holds the human-readable summary).

    as_built : a generator name or a SPEC.json; None: sense.scenario.default_as_built (left-right
    on the shipped specimen)."""
    from .decompose.section import JointDecomposition
    from .decompose.visibility import default_line_of_sight, visible_surfaces
    from .model import load_model
    from .model.validate import validate_model
    from .report import expected_view_png
    from .sense.plan import collection_plan
    from .sense.profiler import preset

    t0 = time.perf_counter()
    model = Path(model) if model else DEFAULT_MODEL
    if not model.is_file():
        raise ModelFileError(f"{model}: shipped sample not found (run from a checkout, or pass --model)")
    out_dir = Path(out_dir)
    verdict = validate_model(model)
    scene = load_model(model)
    joint = scene.joint(joint_id) if joint_id else scene.joints[sorted(scene.joints, key=lambda k: scene.joints[k].name)[0]]
    decomposition = JointDecomposition(scene, joint)
    s_mid = 0.5 * joint.length_mm
    section = decomposition.section_at(s_mid)
    spec = preset(sensor)
    plan = collection_plan(joint, spec)
    i_mid = int(np.argmin(np.abs(plan.stations_mm - s_mid)))
    T = plan.poses[i_mid]
    visible = visible_surfaces(scene, T, spec, default_line_of_sight(spec))
    png = out_dir / "expected_view.png"
    expected_view_png(png, scene, joint, section, visible, spec, T,
                      title=f"{model.name}: joint {joint.name} ({joint.id}), {joint.kind}/{joint.preparation}")
    seen = {scene.objects[k].name: round(visible.length_mm(k), 2) for k in visible.polylines}

    # the scan of what is really there, then the adaptive loop
    from .pipeline import adapt
    from .sense.scenario import default_as_built, simulate_joint

    as_built = default_as_built(joint) if as_built is None else as_built
    run = simulate_joint(scene, joint, as_built, spec, condition=condition, seed=seed)
    scan_path = out_dir / f"{Path(str(as_built)).stem}.npz"  # a SPEC.json's scan by its stem, in out_dir
    run.save(scan_path, str(model))
    res = adapt(model, joint.id, scan_path, out_dir, progress=progress)
    fp, pj = res.plan, res.perceived
    took = time.perf_counter() - t0
    lines = [
        f"model     {model}",
        f"validated {'VALID' if verdict.passed else 'INVALID'}: " + ", ".join(
            f"{c.name} {'ok' if c.passed else 'FAIL'}" for c in verdict.checks),
        f"joint     {joint.name} ({joint.id}): {joint.kind}/{joint.preparation}, gap {joint.gap_width_mm:g} x "
        f"{joint.gap_depth_mm:g} mm, {joint.length_mm:g} mm long",
        f"section   at s = {s_mid:g} mm, uniform along the joint: {decomposition.uniform}",
        f"sensor    {spec.name} at {plan.standoff_mm:g} mm, {plan.n_poses} planned profiles every {plan.step_mm:g} mm",
        "seen (mm) " + ", ".join(f"{k}: {v:g}" for k, v in sorted(seen.items())),
        f"picture   {png}",
        f"as-built  {as_built} ({condition}, seed {seed}): {run.sim.scan.n_profiles} profiles, {run.sim.scan.n_points} points"
        f" -> {scan_path}",
        (f"perceived {int(pj.ok.sum())}/{pj.n_profiles} profiles, width {np.nanmin(pj.geometry.width_opening[pj.ok]):.2f}-"
         f"{np.nanmax(pj.geometry.width_opening[pj.ok]):.2f} mm, gap centre up to {np.nanmax(pj.deviation_mm[pj.ok]):.2f} mm "
         f"and the path up to {_max_turn_deg(fp, joint):.1f} deg off the design" if pj.ok.any() else
         f"perceived 0/{pj.n_profiles} profiles: " + (_first_reasons(pj) or "no usable fit")),
        f"plan      {int(np.sum(fp.ok))} waypoints, {fp.length_mm:.1f} mm, {fp.volume_mm3:.0f} mm3 of filler, "
        f"{fp.duration_s:.1f} s; construction tolerances "
        f"{_verdict(res.quality['construction_tolerances_met'])}",
        "program   " + (", ".join(p.name for p in res.files.get("krl", [])) if not res.refused
                        else "REFUSED: " + "; ".join(res.refusals)),
        f"report    {res.files['report.html']}",
        f"took      {took:.1f} s",
    ]
    return {
        "model": str(model), "valid": verdict.passed, "joint": joint.id, "uniform_section": decomposition.uniform,
        "station_mm": s_mid, "sensor": spec.name, "planned_profiles": plan.n_poses,
        "seen_length_mm": seen, "png": str(png), "seconds": took, "lines": lines,
        "as_built": as_built, "refused": res.refused, "refusals": list(res.refusals),
        "report": str(res.files["report.html"]), "krl": [str(p) for p in res.files.get("krl", [])],
    }
