"""The report says which tolerance fails, by how much and where, lists the profiles not used as
measured, names its inputs and outputs, and embeds the result in 3D (its browser test is
test_report_browser.py)."""

import io
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bimadapt import report
from bimadapt.joint.perceive import DEVIATION, NO_FIT
from helpers_pipeline import left_right

ROOT = Path(__file__).resolve().parents[1]
SPECIMEN = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"


def adapted_with_gaps(out_dir):
    """adapt() on a left-right scan (5 mm step) whose first profile and fourth profile are empty:
    the first cannot be bridged (the joint's end), the fourth is bridged. Returns (result, scan path)."""
    from bimadapt.model import load_model
    from bimadapt.pipeline import adapt
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scanfile import Scan, write_scan
    from bimadapt.sense.scenario import simulate_joint

    scene = load_model(SPECIMEN)
    joint = scene.only_joint()
    scan = simulate_joint(scene, joint, "left-right", "gocator2350", condition="realistic", seed=2,
                          plan_options=PlanOptions(step_mm=5.0)).sim.scan
    keep = np.ones(scan.n_points, bool)
    for i in (0, 3):
        keep[scan.offsets[i]:scan.offsets[i + 1]] = False
    counts = np.diff(scan.offsets) * np.array([i not in (0, 3) for i in range(scan.n_profiles)])
    gappy = Scan(scan.poses, scan.points[keep], np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), scan.meta)
    path = Path(out_dir) / "gappy left-right.npz"
    write_scan(gappy, path)
    return adapt(SPECIMEN, None, path, Path(out_dir) / "run"), path


@pytest.fixture(scope="module")
def gappy(tmp_path_factory):
    return adapted_with_gaps(tmp_path_factory.mktemp("report"))


def test_the_report_names_the_scan_the_cell_and_every_file_it_wrote(gappy):
    res, scan = gappy
    html = res.files["report.html"].read_text()
    assert str(scan) in html and "dissertation_kr120.toml" in html
    assert res.files["krl"], "the left-right specimen gets a program"
    for p in [*res.files["krl"], res.files["joint.csv"], res.files["plan.json"], res.files["result.3dm"], res.files["model"]]:
        assert Path(p).is_file() and Path(p).name in html, p


def test_the_report_says_which_construction_tolerance_fails_by_how_much_and_where(gappy):
    res, _ = gappy
    pj, joint = res.perceived, res.joint
    html = res.files["report.html"].read_text()
    checks = {c["name"]: c for c in report.construction_checks(joint, pj)}
    failing = [c for c in checks.values() if c["beyond"].any()]
    assert failing, "the left-right specimen deviates beyond its construction tolerances"
    for c in failing:
        i = c["worst"]
        line = next(ln for ln in report.construction_lines(joint, pj) if ln.startswith(c["name"]))
        assert f"{int(c['beyond'].sum())} profile(s) beyond" in line and f"profile {i} " in line
        assert f"{c['excess']:.2f} {c['unit']} beyond" in line and "at s = " in line
        assert line.replace("'", "&#x27;") in html
    # the worst excess is the worst value's distance past the limit
    c = checks["position"]
    assert c["excess"] == pytest.approx(pj.deviation_mm[c["worst"]] - joint.construction.position_mm.upper)


@pytest.mark.parametrize("tight", ["width", "angle", "position"])
def test_the_tolerances_one_by_one_add_up_to_the_deviation_flag(tight):
    from bimadapt.model.scene import Bound
    from bimadapt.pipeline import perceive
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scenario import simulate_joint

    scene, joint, pj, _ = left_right(SPECIMEN)
    ct = joint.construction
    # a tolerance tight enough that some but not all profiles fail it
    field = {"width": "gap_width_mm", "angle": "angle_deg", "position": "position_mm"}[tight]
    values = {"width": pj.geometry.width_opening, "angle": pj.deviation_deg, "position": pj.deviation_mm}[tight]
    mid = float(np.nanmedian(values[pj.ok]))
    bound = Bound(-1e9, mid) if tight == "position" else Bound(mid - 1e-9, 1e9)
    tightened = replace(joint, construction=replace(ct, **{field: bound},
                                                    **({} if tight == "position" else {"position_mm": Bound(0, 1e9)})))
    scan = simulate_joint(scene, tightened, "left-right", "gocator2350", condition="realistic", seed=0,
                          plan_options=PlanOptions(step_mm=10.0)).sim.scan
    pj2 = perceive(scene, tightened, scan)
    checks = report.construction_checks(tightened, pj2)
    union = np.any([c["beyond"] for c in checks], axis=0)
    np.testing.assert_array_equal(union, pj2.ok & ((pj2.flags & DEVIATION) > 0))
    named = {c["name"] for c in checks if c["beyond"].any()}
    assert tight in named and 0 < union.sum() < pj2.ok.sum()


def test_unusable_bridged_and_replaced_profiles_are_listed_with_their_reason(gappy):
    res, _ = gappy
    statuses = {r["profile"]: r for r in report.profile_statuses(res.perceived, res.plan)}
    assert res.perceived.flags[0] & NO_FIT and res.perceived.flags[3] & NO_FIT
    assert statuses[0]["status"] == "unusable" and "no fit" in statuses[0]["reason"]
    assert statuses[3]["status"] == "bridged" and res.plan.bridged[3] and res.plan.ok[3]
    for i, r in statuses.items():  # typed: the plan's own arrays, not its text
        if r["status"] == "outlier replaced":
            assert res.plan.replaced[i]
    html = res.files["report.html"].read_text()
    rows = re.findall(r'<tr class="profile-status" data-status="([^"]+)"><td>(\d+)</td>', html)
    assert ("unusable", "0") in rows and ("bridged", "3") in rows


def test_the_3d_view_holds_the_design_the_perceived_workpieces_the_toolpath_and_the_deviations(gappy):
    import base64

    import trimesh

    res, _ = gappy
    html = res.files["report.html"].read_text()
    assert "<model-viewer" in html
    # the viewer itself, inlined: gzip in base64, byte for byte the installed script
    import gzip

    packed = re.search(r'<script id="view3d-viewer" type="application/gzip;base64">([^<]+)</script>', html).group(1)
    assert gzip.decompress(base64.b64decode(packed)) == report.viewer_script_path().read_bytes()
    assert not re.search(r'<script[^>]+src=', html), "no external script"
    glb = base64.b64decode(re.search(r'src="data:model/gltf-binary;base64,([^"]+)"', html).group(1))
    # the viewer fetches decoders from a CDN only for compressed models (Draco, KTX2, meshopt): none here
    import json
    import struct

    n = struct.unpack("<I", glb[12:16])[0]
    assert not json.loads(glb[20:20 + n]).get("extensionsUsed")
    names = set(trimesh.load(io.BytesIO(glb), file_type="glb").graph.nodes)
    pj = res.perceived
    for a in ("design:", "as-perceived:", "toolpath:0"):
        assert any(n.startswith(a) for n in names), (a, sorted(names)[:10])
    assert {f"deviation:{i}" for i in np.flatnonzero(pj.ok)} <= names
    assert {"unusable:0", "unusable:3"} <= names


def test_the_packed_viewer_is_made_once_and_a_damaged_cached_copy_is_made_again(tmp_path, monkeypatch):
    import gzip

    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(report, "_VIEWER_GZ", {})
    js = tmp_path / "viewer.js"
    js.write_bytes(b"customElements.define('x-y', class extends HTMLElement {});\n" * 200)
    first = report.viewer_gzip(js)
    assert gzip.decompress(first) == js.read_bytes()
    (cached,) = (tmp_path / "cache" / "viewer").iterdir()
    assert cached.read_bytes() == first
    cached.write_bytes(first[:-9])  # damaged on disk
    monkeypatch.setattr(report, "_VIEWER_GZ", {})
    assert report.viewer_gzip(js) == first and cached.read_bytes() == first


def test_the_report_is_still_written_with_a_note_when_the_viewer_is_missing(gappy, tmp_path, monkeypatch):
    from bimadapt.sense.scanfile import read_scan

    res, scan = gappy
    monkeypatch.setattr(report, "VIEWER_JS", tmp_path / "missing.js")
    out = tmp_path / "report.html"
    report.write_report(out, model="m.ifc", joint=res.joint, scan=read_scan(scan), perceived=res.perceived,
                        fill_plan=res.plan, refusals=[], quality=res.quality, timings=None, scene=res.scene)
    html = out.read_text()
    assert 'id="view3d-missing"' in html and "missing.js) is not installed" in html and "<model-viewer" not in html


def test_the_timings_say_when_perception_time_was_a_one_time_compilation():
    _, _, pj, _ = left_right(SPECIMEN)
    t = {"load_s": 0.1, "perceive_s": 23.4, "plan_s": 0.2}
    assert "one-time numba compilation of 24 kernel" in report.timings_text(t, pj, compiled=24)
    assert "compilation" not in report.timings_text(t, pj, compiled=0)

