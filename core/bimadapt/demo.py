"""The README's main job on the shipped sample.

Until the perception and planning stages land, the demo loads the shipped sample model, validates
it, decomposes its joint (the designed section, uniform along the joint or not) and, from the data
collection plan's pose at the joint's middle, the surfaces a Gocator 2350 is expected to see; it
writes that picture as ``expected_view.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .errors import ModelFileError

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = ROOT / "ifc_samples" / "specimen_with_background.ifc"


def run_demo(out_dir, model=None, joint_id=None, sensor: str = "gocator2350") -> dict:
    """Run the demo; returns a summary dict (``lines`` holds the human-readable summary)."""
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
        f"took      {took:.1f} s",
    ]
    return {
        "model": str(model), "valid": verdict.passed, "joint": joint.id, "uniform_section": decomposition.uniform,
        "station_mm": s_mid, "sensor": spec.name, "planned_profiles": plan.n_poses,
        "seen_length_mm": seen, "png": str(png), "seconds": took, "lines": lines,
    }
