"""Loading a real building: joints without geometry, a joint's scene with only what can occlude it,
coarse occluders, a triangle budget, reinforcement left out (issue 16). Models from helpers_building."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers_building import write_building  # noqa: E402

import bimadapt.model.ifc as ifc  # noqa: E402
from bimadapt.model.bounds import element_box  # noqa: E402
from bimadapt.model.discover import discover_joints, write_discovered  # noqa: E402
from bimadapt.model.ifc import LoadOptions, open_ifc, read_ifc, tessellate_elements  # noqa: E402
from bimadapt.model.scene import LazyObjects  # noqa: E402

REACH_MM = 2 * 700.0 + 150.0  # the Gocator 2350's, as the pipeline computes it


@pytest.fixture(scope="module")
def building(tmp_path_factory):
    """(path of the realistic building with its discovered joints, path without joints)."""
    root = tmp_path_factory.mktemp("load")
    bare = root / "building.ifc"
    write_building(bare, realistic=True)
    joints = root / "building_joints.ifc"
    write_discovered(bare, discover_joints(bare), joints)
    return joints, bare


@pytest.fixture
def kernel_calls(monkeypatch):
    """The elements each kernel run tessellated, as lists of class names."""
    calls = []
    real = ifc._tessellate

    def counting(f, path, elements, mm, chord_error_mm=ifc.CHORD_ERROR_MM):
        calls.append(([e.is_a() for e in elements], chord_error_mm))
        return real(f, path, elements, mm, chord_error_mm)

    monkeypatch.setattr(ifc, "_tessellate", counting)
    return calls


def _window_joint(scene):
    return next(j for j in scene.joints.values() if "window" in j.name)


def test_listing_the_joints_tessellates_nothing(building, kernel_calls):
    scene = read_ifc(building[0])
    assert len(scene.joints) == 16
    assert isinstance(scene.objects, LazyObjects)
    j = _window_joint(scene)
    name, cls = scene.label(j.workpiece_b)
    assert name.startswith("WIN0.") and cls == "IfcWindow"
    assert kernel_calls == []


def test_reinforcement_and_openings_are_never_objects_unless_asked(building):
    scene = read_ifc(building[0])
    types = {t for _, t in scene.objects.info.values()}
    assert "IfcReinforcingBar" not in types and "IfcOpeningElement" not in types
    assert {"IfcWindow", "IfcColumn", "IfcFurniture", "IfcPipeSegment", "IfcPlate"} <= types
    asked = read_ifc(building[0], LoadOptions(include=("IfcReinforcingBar",)))
    assert sum(t == "IfcReinforcingBar" for _, t in asked.objects.info.values()) == 20


def test_a_joints_scene_holds_its_workpieces_finely_and_only_the_occluders_in_reach(building, kernel_calls):
    scene = read_ifc(building[0])
    j = _window_joint(scene)
    focused = scene.for_joint(j, REACH_MM)
    ids = list(focused.objects)
    assert ids[:2] == [j.workpiece_a, j.workpiece_b]
    near = set(scene.near(j, REACH_MM))
    assert set(ids) == near and len(near) < len(scene.objects)
    # the far block 3 m outside the wall and the other facade are out of reach
    names = {focused.objects[k].name for k in ids}
    assert not any(n.startswith(("F0.", "P0.")) for n in names)
    fine = [c for c in kernel_calls if c[1] == ifc.CHORD_ERROR_MM]
    assert len(fine) == 1 and sorted(fine[0][0]) == ["IfcWall", "IfcWindow"]
    coarse = [c for c in kernel_calls if c[1] == LoadOptions().coarse_chord_mm]
    assert len(coarse) == 1 and "IfcReinforcingBar" not in coarse[0][0]
    assert focused.warnings == []


def test_the_occluders_box_query_misses_nothing_the_kernel_would_place_in_reach(building):
    scene = read_ifc(building[0])
    j = _window_joint(scene)
    near = set(scene.near(j, REACH_MM))
    everything = dict(scene.objects.items())  # the kernel's own meshes of every element
    box = np.vstack([j.corners_world(0.0), j.corners_world(j.length_mm)])
    lo, hi = box.min(axis=0) - REACH_MM, box.max(axis=0) + REACH_MM
    inside = {k for k, o in everything.items() if np.all(o.bounds[0] <= hi) and np.all(o.bounds[1] >= lo)}
    assert inside <= near


def test_element_boxes_from_the_representation_bound_the_kernels_mesh(building):
    f = open_ifc(building[1])
    els = [e for e in f.by_type("IfcElement") if e.Representation is not None and not e.is_a("IfcOpeningElement")]
    meshes = tessellate_elements(f, els, 1.0)
    kinds = set()
    mm = ifc.length_scale_to_mm(f)
    for e in els:
        box = element_box(e)
        assert box is not None, e.Name
        v = meshes[e.GlobalId][0]
        assert np.all(box[0] * mm <= v.min(axis=0) + 1e-6) and np.all(box[1] * mm >= v.max(axis=0) - 1e-6), e.Name
        # tight on boxes, within the bar's radius on swept disks, the profile's extent on revolutions
        assert np.max(np.abs(np.r_[box[0] * mm - v.min(axis=0), box[1] * mm - v.max(axis=0)])) <= 6.0 + 1e-6, e.Name
        kinds.add(e.Representation.Representations[0].RepresentationType)
    assert {"SweptSolid", "Brep", "Tessellation", "MappedRepresentation"} <= kinds


def test_a_workpiece_over_the_triangle_budget_is_simplified_and_an_occluder_skipped_with_a_warning(building, caplog):
    scene = read_ifc(building[0], LoadOptions(triangle_budget=100))  # boxes have 12, the holed wall 68
    j = next(j for j in scene.joints.values() if "floor slab" in j.name)
    with caplog.at_level("WARNING", logger="bimadapt.model"):
        focused = scene.for_joint(j, REACH_MM)
    skipped = [w for w in focused.warnings if w.endswith("skipped")]
    assert any("R0 round column" in w for w in skipped), focused.warnings
    assert all(w in caplog.text for w in focused.warnings)
    assert "R0 round column 10 mm from W2" not in {o.name for o in focused.objects.values()}
    assert set(focused.objects) >= {j.workpiece_a, j.workpiece_b}


def test_a_curved_workpiece_over_the_budget_is_simplified_not_dropped(tmp_path):
    bare = tmp_path / "b.ifc"
    write_building(bare, realistic=True)
    f = open_ifc(bare)
    col = next(e for e in f.by_type("IfcColumn") if e.Name.startswith("RC0"))
    fine = len(tessellate_elements(f, [col], ifc.CHORD_ERROR_MM)[col.GlobalId][1])
    coarse = len(tessellate_elements(f, [col], 1.0)[col.GlobalId][1])
    assert fine > 4 * coarse  # the revolution's facets follow the chord error
    loader = ifc._IfcGeometry(f, bare, ifc.length_scale_to_mm(f), LoadOptions(triangle_budget=fine - 1))
    got, warnings = loader([col.GlobalId], fine={col.GlobalId})
    assert col.GlobalId in got and len(got[col.GlobalId].faces) < fine
    assert len(warnings) == 1 and warnings[0][0] == col.GlobalId
    assert "simplified to" in warnings[0][1] and "RC0 revolved column" in warnings[0][1]
    tiny = ifc._IfcGeometry(f, bare, ifc.length_scale_to_mm(f), LoadOptions(triangle_budget=4))
    got, warnings = tiny([col.GlobalId], fine={col.GlobalId})
    assert got == {} and warnings[-1][1].endswith("skipped")


def test_a_joint_whose_workpiece_was_skipped_is_a_one_line_geometry_error(building):
    from bimadapt.errors import GeometryError

    scene = read_ifc(building[0], LoadOptions(triangle_budget=4))
    j = _window_joint(scene)
    with pytest.raises(GeometryError, match=re.escape(f"workpiece A {j.workpiece_a} of joint {j.id} has no usable Body")):
        scene.for_joint(j, REACH_MM)


def test_adapt_reads_only_its_joints_metadata_and_an_unknown_id_still_lists_them_all(building):
    from bimadapt.errors import UnknownJointError

    every = read_ifc(building[0])
    jid = sorted(every.joints)[3]
    one = read_ifc(building[0], joint_ids=[jid])
    assert list(one.joints) == [jid] and one.joint(jid).name == every.joint(jid).name
    assert set(one.objects) == set(every.objects)
    unknown = read_ifc(building[0], joint_ids=["nope"])
    with pytest.raises(UnknownJointError, match="unknown joint 'nope'") as err:
        unknown.joint("nope")
    assert all(k in str(err.value) for k in every.joints)


def test_the_fast_placement_is_ifcopenshells(building):
    import ifcopenshell.util.placement as up

    from bimadapt.model.bounds import axis2placement

    f = open_ifc(building[0])
    ps = f.by_type("IfcAxis2Placement3D") + f.by_type("IfcAxis2Placement2D")
    assert len(ps) > 50
    for p in ps:
        np.testing.assert_allclose(axis2placement(p), up.get_axis2placement(p), atol=1e-12)


def test_the_fast_mapped_item_transform_is_ifcopenshells_also_mirrored_and_scaled(building):
    import ifcopenshell
    import ifcopenshell.util.placement as up

    from bimadapt.model.bounds import mapped_item_transform

    items = list(open_ifc(building[1]).by_type("IfcMappedItem"))
    assert len(items) > 20
    f = ifcopenshell.file(schema="IFC4")
    d = f.createIfcDirection
    origin = f.createIfcAxis2Placement3D(f.createIfcCartesianPoint((1.0, 2.0, 3.0)), d((0.0, 1.0, 0.0)), d((0.0, 0.0, 1.0)))
    rmap = f.createIfcRepresentationMap(origin, None)
    at = f.createIfcCartesianPoint((5.0, -1.0, 2.0))
    items += [f.createIfcMappedItem(rmap, f.createIfcCartesianTransformationOperator3D(d((0.6, 0.8, 0.0)), d((0.8, -0.6, 0.0)),
                                                                                        at, 2.5, d((0.0, 0.0, -1.0)))),
              f.createIfcMappedItem(rmap, f.createIfcCartesianTransformationOperator3DnonUniform(
                  None, d((0.0, -1.0, 0.0)), at, 2.0, None, 0.5, None))]
    for item in items:
        np.testing.assert_allclose(mapped_item_transform(item), up.get_mappeditem_transformation(item), atol=1e-12)


def test_the_joints_placements_from_one_memo_are_ifcopenshells(building):
    import ifcopenshell.util.placement as up

    f = open_ifc(building[0])
    memo = {}
    joints = ifc._joint_elements(f)
    assert len(joints) == 16
    for e in joints + list(f.by_type("IfcWall")):
        np.testing.assert_allclose(ifc._placement_mm(e, 1000.0, memo)[:3, :3], up.get_local_placement(e.ObjectPlacement)[:3, :3],
                                   atol=1e-12)
        np.testing.assert_allclose(ifc._placement_mm(e, 1000.0, memo)[:3, 3],
                                   1000.0 * up.get_local_placement(e.ObjectPlacement)[:3, 3], atol=1e-9)


@pytest.mark.parametrize("schema", ["IFC2X3", "IFC4", "IFC4X3_ADD2"])
def test_the_attribute_positions_the_loader_reads_are_each_schemas(schema):
    import ifcopenshell.ifcopenshell_wrapper as w

    s = w.schema_by_name(schema)
    for cls, attr, at in (("IfcWall", "GlobalId", 0), ("IfcWall", "Name", ifc._NAME), ("IfcPropertySet", "Name", ifc._NAME),
                          ("IfcBeam", "Representation", ifc._REPRESENTATION),
                          ("IfcProductDefinitionShape", "Representations", ifc._REPRESENTATIONS),
                          ("IfcShapeRepresentation", "RepresentationIdentifier", ifc._IDENTIFIER),
                          # the placements' (bounds.axis2placement, ifc._placement_memo)
                          ("IfcLocalPlacement", "PlacementRelTo", 0), ("IfcLocalPlacement", "RelativePlacement", 1),
                          ("IfcAxis2Placement3D", "Location", 0), ("IfcAxis2Placement3D", "Axis", 1),
                          ("IfcAxis2Placement3D", "RefDirection", 2), ("IfcAxis2Placement2D", "Location", 0),
                          ("IfcAxis2Placement2D", "RefDirection", 1), ("IfcCartesianPoint", "Coordinates", 0),
                          ("IfcDirection", "DirectionRatios", 0),
                          # the element boxes' (bounds.body_items, item_points)
                          ("IfcShapeRepresentation", "ContextOfItems", 0), ("IfcShapeRepresentation", "Items", 3),
                          ("IfcGeometricRepresentationSubContext", "TargetView", 8),
                          ("IfcExtrudedAreaSolid", "SweptArea", 0), ("IfcExtrudedAreaSolid", "Position", 1),
                          ("IfcExtrudedAreaSolid", "ExtrudedDirection", 2), ("IfcExtrudedAreaSolid", "Depth", 3)):
        assert s.declaration_by_name(cls).attribute_index(attr) == at, (cls, attr)


def test_validating_a_building_tessellates_nothing(building, kernel_calls):
    from bimadapt.model.validate import validate_model

    verdict = validate_model(building[0])
    assert verdict.passed and verdict.joints == 16, verdict.lines()
    assert kernel_calls == []


def test_validate_names_an_element_placed_beyond_the_coordinate_limit_from_its_box(building, tmp_path, kernel_calls):
    from bimadapt.model.validate import validate_model

    f = open_ifc(building[0])
    far = next(e for e in f.by_type("IfcFurniture") if e.Name.startswith("FU0.2"))
    far.ObjectPlacement.RelativePlacement.Location.Coordinates = (2.0e6, 0.0, 0.0)  # 2,000 km, the model is in m
    path = tmp_path / "far.ifc"
    f.write(str(path))
    verdict = validate_model(path)
    (check,) = [c for c in verdict.checks if c.name == "bimadapt joints"]
    assert not check.passed and any(f"element {far.Name} ({far.GlobalId}) has a vertex beyond" in i for i in check.issues)
    assert kernel_calls == []


def test_the_host_api_previews_and_simulates_with_only_the_joints_scene_tessellated(building, kernel_calls, tmp_path):
    from bimadapt import hostapi

    scene = read_ifc(building[0])
    j = _window_joint(scene)
    near = set(scene.near(j, REACH_MM))  # the Gocator 2350's reach, hostapi's default sensor
    assert len(near) < len(scene.objects)
    res = hostapi.simulate(str(building[0]), joint=j.id, out=str(tmp_path / "scan.npz"), step_mm=100.0,
                           as_built="field")  # the window joint's own sections, deviated
    assert res["profiles"] > 0 and res["points"] > 0
    tessellated = sum(len(c[0]) for c in kernel_calls)
    assert tessellated == len(near)
    kernel_calls.clear()
    geo = hostapi.preview(str(building[0]), joint=j.id)
    assert {it["strings"]["Id"] for it in geo["layers"]["Design"]} == near
    assert sum(len(c[0]) for c in kernel_calls) == len(near)


def test_a_models_element_boxes_are_cached_by_its_content_and_read_back_on_the_next_load(building, tmp_path, monkeypatch):
    import bimadapt.model.bounds as bounds

    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(ifc, "BOXES_CACHED_FROM", 1)
    calls = []
    real = bounds.element_box
    monkeypatch.setattr(bounds, "element_box", lambda e, p=None, memo=None: calls.append(e.GlobalId) or real(e, p, memo))
    first = read_ifc(building[0])
    boxes = {k: first.objects.bounds.get(k) for k in first.objects}
    assert len(calls) == len(first.objects) and len(list((tmp_path / "cache" / "boxes").iterdir())) == 1
    calls.clear()
    again = read_ifc(building[0])
    assert {k: again.objects.bounds.get(k) is None for k in again.objects} == {k: v is None for k, v in boxes.items()}
    for k, b in boxes.items():
        if b is not None:
            np.testing.assert_array_equal(again.objects.bounds.get(k), b)
    assert calls == []  # read back, not estimated
    moved = tmp_path / "moved.ifc"  # another content: its own entry
    moved.write_bytes(building[0].read_bytes().replace(b"FILE_NAME(", b"FILE_NAME( ", 1))
    read_ifc(moved).objects.bounds.get(next(iter(boxes)))
    assert len(calls) == len(boxes) and len(list((tmp_path / "cache" / "boxes").iterdir())) == 2


def test_an_extrusion_without_a_direction_has_no_box_and_no_runtime_warning(tmp_path):
    import warnings

    f = open_ifc(Path(__file__).resolve().parents[2] / "ifc_samples" / "specimen_butt_joint.ifc")
    solid = f.by_type("IfcExtrudedAreaSolid")[0]
    element = next(e for e in f.by_type("IfcElement") if e.Representation is not None
                   and solid in [i for r in e.Representation.Representations for i in r.Items])
    assert element_box(element) is not None
    solid.ExtrudedDirection = f.createIfcDirection((0.0, 0.0, 0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert element_box(element) is None  # the kernel decides what such an item is


def _with_joint_kind(src, dst, kind: str):
    """A copy of ``src`` whose first joint's BIMADAPT_Joint.JointKind is ``kind``; that joint's id."""
    f = open_ifc(src)
    joint = ifc._joint_elements(f)[0]
    prop = next(p for p in ifc.psets_of(joint)["BIMADAPT_Joint"].values() if p.Name == "JointKind")
    prop.NominalValue = f.createIfcLabel(kind)
    f.write(str(dst))
    return joint.GlobalId


def test_validate_checks_a_small_file_whole_and_says_so(building):
    from bimadapt.model.validate import EXPRESS, IDS, JOINTS, validate_model

    verdict = validate_model(building[0])  # 0.1 MB: auto is the whole file
    assert verdict.scope == "full" and verdict.passed
    assert verdict.checked == [EXPRESS, IDS, JOINTS] and verdict.not_checked == []
    assert "checked: the whole file" in verdict.lines()[0]


def test_validate_in_the_joint_scope_names_what_it_left_out_and_still_fails_a_bad_joint(building, tmp_path,
                                                                                         kernel_calls, monkeypatch):
    import bimadapt.model.validate as V

    good = V.validate_model(building[0], scope="joints")
    assert good.passed and good.scope == "joints" and good.joints == 16
    assert good.checked == [V.JOINTS] and good.not_checked == [V.EXPRESS, V.IDS]
    text = "\n".join(good.lines())
    assert "checked: the joint contract only" in text and text.count("[not run]") == 2 and "--schema full" in text
    assert "[not run] " + V.EXPRESS + ": --schema joints" in text  # asked for: the reason is the option
    bad = tmp_path / "bad_kind.ifc"
    jid = _with_joint_kind(building[0], bad, "zigzag")
    for scope in ("joints", "full"):
        v = V.validate_model(bad, scope=scope)
        (check,) = [c for c in v.checks if c.name == V.JOINTS]
        assert not v.passed and not check.passed, scope
        assert any(jid in i and "BIMADAPT_Joint.JointKind" in i and "zigzag" in i for i in check.issues), check.issues
    full = V.validate_model(bad, scope="full")
    assert not next(c for c in full.checks if c.name == V.IDS).passed  # ifctester says so too
    monkeypatch.setattr(V, "FULL_CHECK_MAX_BYTES", 1000)  # auto: a file over the limit gets the joint scope
    auto = V.validate_model(bad)
    assert auto.scope == "joints" and not auto.passed
    assert any("over the 0.001 MB that validate checks whole by default" in line for line in auto.lines())
    assert kernel_calls == []


def test_a_value_of_a_type_declared_from_the_propertys_type_is_read_as_before():
    import ifcopenshell

    f = ifcopenshell.file(schema="IFC4")
    for name, expected in (("IfcPositiveLengthMeasure", "IfcLengthMeasure"), ("IfcLengthMeasure", "IfcLengthMeasure"),
                           ("IfcLabel", "IfcText"), ("IfcReal", "IfcLengthMeasure"), ("IfcLabel", "IfcLabel")):
        v = f.create_entity(name, 1.0 if "Measure" in name or name == "IfcReal" else "x")
        assert ifc._declared_is("IFC4", name, expected) == v.is_a(expected), (name, expected)


def test_listing_a_buildings_joints_from_the_command_line_loads_no_geometry(building, kernel_calls, monkeypatch, capsys):
    import json

    import bimadapt.model.bounds as bounds
    from bimadapt.cli import main

    def no_boxes(*a, **k):
        raise AssertionError("listing joints estimated an element's box")

    monkeypatch.setattr(bounds, "element_box", no_boxes)
    assert main(["joints", str(building[0]), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["joints"]
    assert len(rows) == 16 and all(r["workpiece_a"]["name"] and r["workpiece_b"]["name"] for r in rows)
    assert kernel_calls == []


def test_validate_from_the_command_line_takes_the_scope_and_refuses_a_bad_joint_in_it(building, tmp_path, capsys):
    from bimadapt.cli import main

    assert main(["validate", str(building[0]), "--schema", "joints"]) == 0
    out = capsys.readouterr().out
    assert "[ok] bimadapt joints" in out and out.count("[not run]") == 2
    bad = tmp_path / "bad_kind.ifc"
    _with_joint_kind(building[0], bad, "zigzag")
    assert main(["validate", str(bad), "--schema", "joints"]) == 1
    assert "[FAIL] bimadapt joints" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["validate", str(bad), "--schema", "everything"])
    assert exc.value.code == 2 and "--schema" in capsys.readouterr().err  # an unknown scope: a usage error


def test_a_types_mapped_representation_bounded_once_gives_every_occurrence_the_same_box(building):
    f = open_ifc(building[1])
    memo = {}
    plates = [e for e in f.by_type("IfcPlate") if e.Representation is not None]
    mapped = [e for e in plates if any(i.is_a("IfcMappedItem") for r in e.Representation.Representations for i in r.Items)]
    assert len(mapped) >= 4
    for e in f.by_type("IfcElement"):
        a, b = element_box(e), element_box(e, None, memo)
        assert (a is None and b is None) or np.array_equal(a, b), e
    assert len(memo) == 2  # the panels' type and the reinforcing bars' shared shape


def test_a_large_models_element_index_is_cached_by_its_content_and_gives_the_same_scene(building, tmp_path, monkeypatch):
    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(ifc, "INDEX_CACHED_FROM", 1)
    first = read_ifc(building[0])
    some = sorted(first.joints)[3:5]
    part = read_ifc(building[0], joint_ids=some)
    assert len(list((tmp_path / "cache" / "boxes").glob("*-index-*"))) == 1

    def no_walk(*a, **k):
        raise AssertionError("walked the model's elements although its index is cached")

    monkeypatch.setattr(ifc, "_body_elements", no_walk)
    monkeypatch.setattr(ifc, "_joint_elements", no_walk)
    again, part_again = read_ifc(building[0]), read_ifc(building[0], joint_ids=some)
    assert list(again.joints) == list(first.joints) and list(part_again.joints) == list(part.joints) == sorted(
        part.joints, key=lambda g: open_ifc(building[0]).by_guid(g).id())
    assert again.objects.info == first.objects.info and part_again.objects.info == part.objects.info
    asked = LoadOptions(include=("IfcReinforcingBar",))  # other classes: another entry
    monkeypatch.undo()
    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(ifc, "INDEX_CACHED_FROM", 1)
    assert len(read_ifc(building[0], asked).objects) > len(first.objects)
    assert len(list((tmp_path / "cache" / "boxes").glob("*-index-*"))) == 2
