"""Joint discovery on the test building (tests/model/helpers_building.py): the designed joints and no more."""

import csv
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers_building import build_building, write_building  # noqa: E402

from bimadapt.decompose.section import joint_section  # noqa: E402
from bimadapt.errors import BimAdaptError, GeometryError, ModelFileError, OutputError  # noqa: E402
from bimadapt.model.discover import (  # noqa: E402
    REVIEW_COLUMNS,
    DiscoverOptions,
    candidate_pairs,
    discover_joints,
    parse_gap_range,
    planar_faces,
    ray_hits,
    write_discovered,
)
from bimadapt.model.ifc import ids_report, read_ifc, validate_ifc_file  # noqa: E402
from bimadapt.model.validate import ids_file  # noqa: E402

VARIANTS = [("IFC4", "m"), ("IFC4", "mm"), ("IFC4", "ft"), ("IFC2X3", "m"), ("IFC2X3", "ft"), ("IFC4X3", "m"),
            ("IFC4X3", "mm")]


@pytest.fixture(scope="module")
def buildings(tmp_path_factory):
    """{(schema, unit): (path, truth)} written once for the module."""
    root = tmp_path_factory.mktemp("buildings")
    out = {}
    for schema, unit in VARIANTS:
        path = root / f"building_{schema}_{unit}.ifc"
        out[(schema, unit)] = (path, write_building(path, schema=schema, unit=unit))
    return out


@pytest.fixture(scope="module")
def discovered(buildings, tmp_path_factory):
    """{(schema, unit): (proposals, output path, review path)}, discovery written for every variant."""
    root = tmp_path_factory.mktemp("discovered")
    out = {}
    for key, (path, _truth) in buildings.items():
        proposals = discover_joints(path, gap_mm=(2.0, 25.0))
        ifc = root / f"{path.stem}_joints.ifc"
        review = root / f"{path.stem}_joints.csv"
        write_discovered(path, proposals, ifc, review)
        out[key] = (proposals, ifc, review)
    return out


def _match(proposals, truth):
    by_pair = {}
    for p in proposals:
        by_pair.setdefault(frozenset((p.element_a, p.element_b)), []).append(p)
    return by_pair, {t.pair: t for t in truth}


@pytest.mark.parametrize("variant", VARIANTS, ids=[f"{s}-{u}" for s, u in VARIANTS])
def test_discovery_finds_exactly_the_designed_joints(buildings, discovered, variant):
    proposals, _, _ = discovered[variant]
    _, truth = buildings[variant]
    by_pair, designed = _match(proposals, truth)
    assert set(by_pair) == set(designed), "found pairs differ from the designed ones"
    for pair, t in designed.items():
        (p,) = by_pair[pair]  # one joint per designed pair
        assert abs(p.gap_mm - t.gap_mm) < 0.1, t.label
        assert abs(p.length_mm - t.length_mm) < 0.1, t.label
        assert p.kind == t.kind, t.label
        np.testing.assert_allclose(p.fill_dir, t.fill_dir, atol=1e-6, err_msg=t.label)


def test_the_building_has_every_kind_of_designed_joint_and_distractor(buildings):
    _, truth = buildings[("IFC4", "m")]
    labels = " ".join(t.label for t in truth)
    assert len(truth) == 7 and "reveal" in labels and "panel joint" in labels and "slab edge" in labels
    f, _ = build_building("IFC4", "m")
    reps = {item.is_a() for r in f.by_type("IfcShapeRepresentation") for item in r.Items}
    assert {"IfcExtrudedAreaSolid", "IfcMappedItem", "IfcFacetedBrep", "IfcTriangulatedFaceSet",
            "IfcPolygonalFaceSet"} <= reps
    assert f.by_type("IfcRelVoidsElement") and f.by_type("IfcRelFillsElement")


def test_the_lining_gaps_open_away_from_the_casings_and_the_slab_joint_upwards(discovered):
    proposals, _, _ = discovered[("IFC4", "m")]
    linings = [p for p in proposals if "lining" in p.name_a + p.name_b]
    assert len(linings) == 3 and all(p.fill_side == "+Y" and p.confidence == "high" for p in linings)
    (slab,) = [p for p in proposals if p.class_a == "IfcSlab" or p.class_b == "IfcSlab"]
    assert slab.fill_side == "+Z" and slab.kind == "tee"


@pytest.mark.parametrize("variant", [("IFC4", "m"), ("IFC4X3", "mm"), ("IFC2X3", "ft")], ids=str)
def test_the_output_passes_the_express_rules(discovered, variant):
    _, ifc, _ = discovered[variant]
    assert validate_ifc_file(ifc) == []


@pytest.mark.parametrize("variant", [("IFC4", "m"), ("IFC4", "ft"), ("IFC4X3", "mm")], ids=str)
def test_the_output_passes_the_ids(discovered, variant):
    # the shipped IDS names IFC4 and IFC4X3 only (and ifctester 0.9 cannot read IFC2X3 bounded values)
    _, ifc, _ = discovered[variant]
    ok, failures = ids_report(ifc, ids_file())
    assert ok, failures


@pytest.mark.parametrize("variant", VARIANTS, ids=[f"{s}-{u}" for s, u in VARIANTS])
def test_every_proposed_joint_loads_with_both_workpieces(discovered, buildings, variant):
    proposals, ifc, _ = discovered[variant]
    scene = read_ifc(ifc)
    assert set(scene.joints) == {p.id for p in proposals}
    for p in proposals:
        j = scene.joint(p.id)
        a, b = scene.workpieces(j)
        assert (a.id, b.id) == (p.element_a, p.element_b)
        assert abs(j.gap_width_mm - p.gap_mm) < 1e-6 and abs(j.length_mm - p.length_mm) < 1e-6
        assert j.fill.material and j.fill.dispenser.flowrate_mm3_s > 0
        assert j.process.orientation_deg.upper == pytest.approx(5.0)  # the model's angles are radians
        np.testing.assert_allclose(j.T_world_joint, p.joint.T_world_joint, atol=1e-6)
    path, _ = buildings[variant]
    original = read_ifc(path)
    assert set(original.objects) <= set(scene.objects) and not original.joints


def _distance_to_polylines(p, polylines):
    best = np.inf
    for pl in polylines:
        a, b = pl[:-1], pl[1:]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(a + t[:, None] * ab - p, axis=1).min()))
    return best


def test_the_corners_lie_on_the_workpieces_section_at_mid_joint(discovered):
    _, ifc, _ = discovered[("IFC4", "ft")]
    scene = read_ifc(ifc)
    for j in scene.joints.values():
        a, b = scene.workpieces(j)
        sec = joint_section({a.id: a, b.id: b}, j, 0.5 * j.length_mm)
        assert sec.polylines[a.id] and sec.polylines[b.id], j.name
        for i, owner in ((0, a.id), (1, a.id), (2, b.id), (3, b.id)):
            assert _distance_to_polylines(j.corners[i], sec.polylines[owner]) < 0.01, (j.name, i)


def test_discovery_leaves_the_input_file_byte_identical(tmp_path):
    path = tmp_path / "building.ifc"
    write_building(path, schema="IFC4", unit="m")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    proposals = discover_joints(path)
    write_discovered(path, proposals, tmp_path / "out.ifc", tmp_path / "out.json")
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def test_refusing_to_write_over_the_input_model(buildings):
    path, _ = buildings[("IFC4", "m")]
    with pytest.raises(OutputError, match="refusing to overwrite"):
        write_discovered(path, [], path)


def test_discovering_again_on_the_output_proposes_nothing_new(discovered):
    _, ifc, _ = discovered[("IFC4", "mm")]
    assert discover_joints(ifc) == []


def test_the_gap_range_edges_are_inclusive(buildings):
    path, truth = buildings[("IFC4", "mm")]
    at_8 = discover_joints(path, gap_mm=(8.0, 8.0))
    assert {frozenset((p.element_a, p.element_b)) for p in at_8} == {t.pair for t in truth if t.gap_mm == 8.0}
    above = discover_joints(path, gap_mm=(8.1, 25.0))  # edges are inclusive within plane_tol_mm (0.05)
    assert len(above) == len(truth) - 3
    # the blocks 50 mm apart and the panels' 50 mm cavity are joints only once the range reaches 50 mm
    names = lambda ps: {(p.name_a, p.name_b) for p in ps}  # noqa: E731
    assert not any("50 mm away" in a + b for a, b in names(discover_joints(path, gap_mm=(2.0, 49.9))))
    wide = discover_joints(path, gap_mm=(2.0, 50.0))
    assert any("50 mm away" in a + b for a, b in names(wide))
    assert sum("facade panel" in a + b and "W2" in a + b for a, b in names(wide)) == 4


def test_door_leaves_are_left_out_by_rule_not_by_chance(buildings):
    path, truth = buildings[("IFC4", "m")]
    everything = discover_joints(path, options=DiscoverOptions(never_paired=()))
    leaf = [p for p in everything if "door leaf" in p.name_a + p.name_b]
    assert len(leaf) == 3 and all(abs(p.gap_mm - 3.0) < 0.1 for p in leaf)
    assert len(everything) == len(truth) + 3


def test_the_review_list_has_one_row_per_proposed_joint(discovered, tmp_path):
    proposals, _, review = discovered[("IFC4", "m")]
    with open(review, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == REVIEW_COLUMNS
    assert [r["joint_id"] for r in rows] == [p.id for p in proposals]
    assert all(r["kind"] in ("butt", "tee", "lap") and float(r["gap_mm"]) > 0 for r in rows)
    from bimadapt.model.discover import write_review

    write_review(tmp_path / "r.json", proposals)
    data = json.loads((tmp_path / "r.json").read_text())
    assert [d["joint_id"] for d in data] == [p.id for p in proposals]


def test_a_model_without_elements_gives_a_one_line_error(tmp_path):
    import ifcopenshell.api.project
    import ifcopenshell.api.root

    f = ifcopenshell.api.project.create_file(version="IFC4")
    ifcopenshell.api.root.create_entity(f, ifc_class="IfcProject", name="empty")
    path = tmp_path / "empty.ifc"
    f.write(str(path))
    with pytest.raises(GeometryError) as e:
        discover_joints(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_a_file_that_is_not_ifc_gives_a_one_line_error(tmp_path):
    path = tmp_path / "notes.ifc"
    path.write_text("hello\n")
    with pytest.raises(ModelFileError) as e:
        discover_joints(path)
    assert isinstance(e.value, BimAdaptError) and "not an IFC file" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("bad", [(5.0, 2.0), (-1.0, 3.0), (1.0, float("nan")), (1.0,), "2..25"])
def test_rejecting_a_bad_gap_range(buildings, bad):
    path, _ = buildings[("IFC4", "m")]
    with pytest.raises(ValueError, match="gap_mm"):
        discover_joints(path, gap_mm=bad)


def test_parsing_the_cli_gap_range():
    assert parse_gap_range("2..25") == (2.0, 25.0)
    assert parse_gap_range("0.5..8") == (0.5, 8.0)
    for bad in ("2-25", "25..2", "a..b", "2..25..30"):
        with pytest.raises(ValueError):
            parse_gap_range(bad)


# --- the stages against naive references, on seeded data


def test_planar_faces_of_a_box_are_its_six_sides():
    v = np.array([[x, y, z] for x in (0, 30) for y in (0, 20) for z in (0, 10)], dtype=float)
    import scipy.spatial

    hull = scipy.spatial.ConvexHull(v)
    tri = hull.simplices.copy()
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    inward = (n * hull.equations[:, :3]).sum(axis=1) < 0
    tri[inward] = tri[inward][:, ::-1]  # outward, as IfcOpenShell's kernel gives them
    faces = planar_faces(v, tri)
    assert len(faces) == 6
    assert sorted(round(f.area) for f in faces) == [200, 200, 300, 300, 600, 600]
    with pytest.raises(ValueError, match="vertices"):
        planar_faces(np.zeros((3, 2)), tri)


def test_the_sweep_finds_the_same_box_pairs_as_all_pairs(rng):
    lo = rng.uniform(0, 1000, size=(120, 3))
    hi = lo + rng.uniform(1, 120, size=(120, 3))
    grow = 15.0
    naive = sorted((i, j) for i in range(120) for j in range(i + 1, 120)
                   if np.all(lo[j] <= hi[i] + grow) and np.all(lo[i] <= hi[j] + grow))
    assert candidate_pairs(lo, hi, grow) == naive and naive


def test_ray_hits_match_a_per_triangle_reference(rng):
    tris = rng.uniform(-50, 50, size=(40, 3, 3))
    o = rng.uniform(-60, 60, size=(25, 3))
    d = rng.normal(size=(25, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = ray_hits(o, d, tris, 200.0)
    for r in range(len(o)):
        best = np.inf
        for t in tris:
            # plane hit, then barycentric inside test
            n = np.cross(t[1] - t[0], t[2] - t[0])
            den = n @ d[r]
            if abs(den) < 1e-12:
                continue
            s = n @ (t[0] - o[r]) / den
            if not (1e-6 < s <= 200.0):
                continue
            p = o[r] + s * d[r]
            c = [np.cross(t[(k + 1) % 3] - t[k], p - t[k]) @ n for k in range(3)]
            if all(x >= -1e-9 for x in c) or all(x <= 1e-9 for x in c):
                best = min(best, s)
        assert got[r] == pytest.approx(best) if np.isfinite(best) else not np.isfinite(got[r])
    assert np.isfinite(got).any()


def _strip_joints(src, dst):
    """Copy of a sample model without its joints (elements, connections, tasks stay otherwise)."""
    import ifcopenshell
    import ifcopenshell.api.root

    scene = read_ifc(src)
    f = ifcopenshell.open(str(src))
    for gid in scene.joints:
        el = f.by_guid(gid)
        for rel in el.IsConnectionRealization:
            f.remove(rel)
        ifcopenshell.api.root.remove_product(f, product=el)
    f.write(str(dst))
    return scene


@pytest.mark.parametrize("sample", ["butt_square", "tee_square", "specimen_with_background", "door_casing_joint"])
def test_discovery_refinds_a_sample_joint_once_its_metadata_is_stripped(root, tmp_path, sample):
    bare = tmp_path / f"{sample}_bare.ifc"
    scene = _strip_joints(root / "ifc_samples" / f"{sample}.ifc", bare)
    (design,) = scene.joints.values()
    (p,) = discover_joints(bare)
    assert {p.element_a, p.element_b} == {design.workpiece_a, design.workpiece_b}
    assert p.kind == design.kind
    assert p.gap_mm == pytest.approx(design.gap_width_mm, abs=0.01)
    assert p.depth_mm == pytest.approx(design.gap_depth_mm, abs=0.01)
    assert p.length_mm == pytest.approx(design.length_mm, abs=0.01)
    np.testing.assert_allclose(p.fill_dir, design.T_world_joint[:3, 1], atol=1e-6)
    # the same four corners in the world, whichever element discovery calls A
    found = p.joint.corners_world(0.5 * p.length_mm)
    designed = design.corners_world(0.5 * design.length_mm)
    gaps = np.linalg.norm(designed[:, None, :] - found[None, :, :], axis=2)
    assert gaps.min(axis=1).max() < 0.01 and gaps.min(axis=0).max() < 0.01


def test_the_building_and_the_discovery_are_reproducible(tmp_path):
    a, b = tmp_path / "a.ifc", tmp_path / "b.ifc"
    write_building(a, schema="IFC2X3", unit="ft")
    write_building(b, schema="IFC2X3", unit="ft")
    assert a.read_bytes() == b.read_bytes()
    pa, pb = discover_joints(a), discover_joints(b)
    assert [p.id for p in pa] == [p.id for p in pb] and len(pa) == 7
    write_discovered(a, pa, tmp_path / "a_out.ifc")
    write_discovered(b, pb, tmp_path / "b_out.ifc")
    assert (tmp_path / "a_out.ifc").read_bytes() == (tmp_path / "b_out.ifc").read_bytes()


def test_discovery_finds_the_designed_joints_in_a_building_turned_off_the_axes(tmp_path):
    path = tmp_path / "turned.ifc"
    truth = write_building(path, schema="IFC4", unit="mm", rotate_deg=33.0)
    by_pair, designed = _match(discover_joints(path), truth)
    assert set(by_pair) == set(designed)
    for pair, t in designed.items():
        (p,) = by_pair[pair]
        assert abs(p.gap_mm - t.gap_mm) < 0.1 and abs(p.length_mm - t.length_mm) < 0.1 and p.kind == t.kind
        np.testing.assert_allclose(p.fill_dir, t.fill_dir, atol=1e-6, err_msg=t.label)


def test_faces_with_another_element_between_them_are_not_a_joint(buildings):
    # at up to 30 mm the jambs' tops face the opening's head 28 mm away, but the lining head sits between
    path, truth = buildings[("IFC4", "m")]
    found = {frozenset((p.element_a, p.element_b)) for p in discover_joints(path, gap_mm=(2.0, 30.0))}
    assert found == {t.pair for t in truth}
    # without the clearance rule the jambs would pair with the wall twice
    loose = discover_joints(path, gap_mm=(2.0, 30.0), options=DiscoverOptions(min_clear=0.0))
    assert len(loose) == len(truth) + 2


def test_facets_are_marked_as_by_comparing_every_pair_of_faces(rng):
    from bimadapt.model.discover import mark_facets

    def naive(faces, angle_tol_deg=1.0, smooth_deg=25.0):
        import math

        keys = [{tuple(np.round(p, 3)) for p in f.tris.reshape(-1, 3)} for f in faces]
        lo_cos, hi_cos = math.cos(math.radians(smooth_deg)), math.cos(math.radians(angle_tol_deg))
        return [any(i != j and lo_cos <= float(faces[i].normal @ faces[j].normal) < hi_cos and len(keys[i] & keys[j]) >= 2
                    for j in range(len(faces))) for i in range(len(faces))]

    for k in range(6):  # prisms of 3..40 sides (facets at 9..120 deg) with random radius and height
        sides = int(rng.integers(3, 41))
        a = np.linspace(0, 2 * np.pi, sides, endpoint=False) + rng.uniform(0, 1)
        r, h = rng.uniform(20, 200), rng.uniform(50, 500)
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        v = np.vstack([np.column_stack([ring, np.zeros(sides)]), np.column_stack([ring, np.full(sides, h)])])
        tri = [[i, (i + 1) % sides, sides + i] for i in range(sides)] + \
              [[(i + 1) % sides, sides + (i + 1) % sides, sides + i] for i in range(sides)]
        tri += [[0, i + 1, i] for i in range(1, sides - 1)] + [[sides, sides + i, sides + i + 1] for i in range(1, sides - 1)]
        faces = planar_faces(v, np.array(tri))
        got = [f.facet for f in mark_facets(faces)]
        assert got == naive(faces), sides
        assert any(got) == (sides >= 15)  # 360/15 = 24 deg < 25: a smooth surface


def test_corner_stubs_are_found_as_by_comparing_every_pair_of_strips(rng):
    from types import SimpleNamespace

    from bimadapt.model.discover import corner_stubs, stub_of

    def naive(strips, tol_mm, angle_tol_deg=1.0):
        # every ordered pair that shares an element, no index
        import math

        out = {}
        cos_tol = math.cos(math.radians(angle_tol_deg))
        for k, (a1, b1, s1) in enumerate(strips):
            for h, (a2, b2, s2) in enumerate(strips):
                if h != k and {a1, b1} & {a2, b2} and stub_of(s1, s2, tol_mm, cos_tol):
                    out[k] = h
                    break
        return out

    x, y, z = np.eye(3)
    strips = []
    for k in range(80):  # hosts along z in the x-normal plane, stubs at their ends, and noise
        L, d = float(rng.choice([200.0, 400.0])), float(rng.choice([100.0, 150.0]))
        host = SimpleNamespace(n=x, gap=10.0, centre=np.array([0.0, 0.0, 1000.0 * k]), along=z, across=y, length=L, depth=d)
        ga, gb = f"A{k % 7}", f"B{k % 5}"
        strips.append((ga, gb, host))
        w = float(rng.choice([20.0, 30.0, 300.0]))  # the short one a stub, the long one not
        stub = SimpleNamespace(n=x, gap=10.0 + float(rng.choice([0.0, 0.03, 1.0])),
                               centre=host.centre + (0.5 * L + 0.5 * w) * z + float(rng.uniform(-20, 20)) * y,
                               along=y, across=z, length=float(rng.uniform(0.5, 1.0)) * d, depth=w)
        strips.append((str(rng.choice([ga, gb, "C"])), f"D{k % 3}", stub))
    want = naive(strips, 0.05)
    assert corner_stubs(strips, 0.05) == want and want and len(want) < len(strips) // 2


def test_writing_many_joints_with_one_editor_writes_what_an_editor_per_joint_writes(tmp_path, monkeypatch):
    import bimadapt.model.discover as D
    from bimadapt.model import ifc

    path = tmp_path / "b.ifc"
    write_building(path, schema="IFC4", unit="m", bays=2)
    props = discover_joints(path)
    assert len(props) > 10
    write_discovered(path, props, tmp_path / "one.ifc")
    made = []
    real = ifc.ModelEditor

    class Counting(real):
        def __init__(self, *a, **k):
            made.append(1)
            super().__init__(*a, **k)

    monkeypatch.setattr(D, "ModelEditor", Counting)
    write_discovered(path, props, tmp_path / "one_again.ifc")
    assert len(made) == 1
    monkeypatch.setattr(D, "add_joint", lambda *a, editor=None, **k: ifc.add_joint(*a, **k))  # a new editor each
    write_discovered(path, props, tmp_path / "each.ifc")
    assert (tmp_path / "one.ifc").read_bytes() == (tmp_path / "each.ifc").read_bytes()
