"""What a fresh ``bimadapt adapt`` process imports: the heavy modules only its branches need stay out.

Issue 17 (latency): open3d (1.3 s to import: its visualisation stack) only for the ICP baseline and
PLY/PCD; the other matchers' and plotters' imports only where they are asked for.
"""

from __future__ import annotations

import json
import subprocess
import sys

# modules adapt (default matcher, .npz scan, IFC model) must not import, and who needs them
NOT_ON_ADAPTS_PATH = {
    "open3d": "ICP baseline, PLY/PCD scans",
    "matplotlib": "PNG plots (demo, scan preview)",
    "scipy.signal": "savgol smoothing routes",
    "scipy.cluster": "CICP baseline",
    "dash": "open3d's visualisation",
    "pxr": "USD models (this one is IFC)",
}


def test_a_fresh_adapt_process_imports_none_of_the_branch_only_modules(root, tmp_path):
    from bimadapt.model import load_model
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scenario import simulate_joint

    model = root / "ifc_samples" / "specimen_butt_joint.ifc"
    scene = load_model(model)
    run = simulate_joint(scene, scene.only_joint(), "left-right", "gocator2350", condition="realistic", seed=0,
                         plan_options=PlanOptions(step_mm=10.0))
    scan, _ = run.save(tmp_path / "scan.npz", str(model))
    code = ("import json, sys\n"
            "from bimadapt.cli import main\n"
            f"rc = main(['adapt', {str(model)!r}, '--scan', {str(scan)!r}, '--out', {str(tmp_path / 'out')!r}])\n"
            "print(json.dumps([rc, sorted(sys.modules)]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    rc, mods = json.loads(p.stdout.strip().splitlines()[-1])
    assert rc in (0, 1) and (tmp_path / "out" / "report.html").is_file()
    assert "embreex.rtcore_scene" in mods  # it did cast the expected views
    loaded = {m: why for m, why in NOT_ON_ADAPTS_PATH.items() if any(x == m or x.startswith(m + ".") for x in mods)}
    assert not loaded, f"adapt imported {loaded}"
