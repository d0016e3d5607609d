"""Generate ifc_samples/sites/trench_site.ifc: a small excavation site model (IFC4, metres).

Contents (site frame: x east along the trench, y north, z up; metres in the file):
- design grade: an IfcGeographicElement with ObjectType 'DesignGrade' whose body is an
  IfcTriangulatedFaceSet: a level pad falling 1 % towards +x, cut by a trench along x (bottom
  1.0 m wide, 1.5 m below the pad, side slopes rising to 1.5 m either side of its centre line);
- a gas main, IfcPipeSegment, 200 mm diameter (IfcSweptDiskSolid), crossing the trench at
  x = 12 m, 1.9 m below the pad;
- a power cable, IfcCableSegment, 50 mm diameter, parallel to the trench at y = 2.2 m, 0.8 m deep.

Deterministic: GlobalIds are uuid5 of fixed keys and the header time stamp is fixed, so the file is
byte-reproducible. Run: .venv/bin/python scripts/make_site_sample.py [OUT.ifc]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

STAMP = "2026-01-01T00:00:00"
NAME = "trench_site"

PAD_SLOPE = -0.01  # dz/dx
TRENCH_DEPTH_M = 1.5
TRENCH_HALF_BOTTOM_M = 0.5
TRENCH_HALF_TOP_M = 1.5
LENGTH_M = 20.0
HALF_WIDTH_M = 6.0


def pad_z(x):
    return PAD_SLOPE * x


def grade_mesh():
    """(vertices (n, 3) m, faces (m, 3)) of the design grade."""
    ys = [-HALF_WIDTH_M, -TRENCH_HALF_TOP_M, -TRENCH_HALF_BOTTOM_M, TRENCH_HALF_BOTTOM_M, TRENCH_HALF_TOP_M, HALF_WIDTH_M]
    dz = [0.0, 0.0, -TRENCH_DEPTH_M, -TRENCH_DEPTH_M, 0.0, 0.0]
    xs = np.linspace(0.0, LENGTH_M, 5)
    V = [(x, y, pad_z(x) + d) for x in xs for y, d in zip(ys, dz)]
    F = []
    n = len(ys)
    for i in range(len(xs) - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            F += [(a, c, b), (b, c, d)]
    return np.array(V), np.array(F)


def build(out: Path) -> None:
    import ifcopenshell.api.aggregate
    import ifcopenshell.api.context
    import ifcopenshell.api.geometry
    import ifcopenshell.api.project
    import ifcopenshell.api.root
    import ifcopenshell.api.unit

    from bimadapt.model.ifc import deterministic_guid

    api = ifcopenshell.api
    f = api.project.create_file(version="IFC4")
    made = []

    def create(cls, name, key, predefined_type=None):
        e = api.root.create_entity(f, ifc_class=cls, name=name, predefined_type=predefined_type)
        e.GlobalId = deterministic_guid(NAME, key)
        made.append(e)
        return e

    project = create("IfcProject", "Trench site", "project")
    units = [api.unit.add_si_unit(f, unit_type="LENGTHUNIT"), api.unit.add_si_unit(f, unit_type="PLANEANGLEUNIT")]
    api.unit.assign_unit(f, units=units).Units = units  # the api keeps a set: fix the order
    model = api.context.add_context(f, context_type="Model")
    body = api.context.add_context(f, context_type="Model", context_identifier="Body", target_view="MODEL_VIEW", parent=model)
    site = create("IfcSite", "Site", "site")
    api.aggregate.assign_object(f, products=[site], relating_object=project)

    def placement(parent=None):
        origin = f.createIfcAxis2Placement3D(f.createIfcCartesianPoint((0.0, 0.0, 0.0)), None, None)
        return f.createIfcLocalPlacement(parent, origin)

    site.ObjectPlacement = placement()

    grade = create("IfcGeographicElement", "Design grade: trench", "grade", predefined_type="USERDEFINED")
    grade.ObjectType = "DesignGrade"
    V, F = grade_mesh()
    fs = f.createIfcTriangulatedFaceSet(f.createIfcCartesianPointList3D(V.tolist()), None, True, (F + 1).tolist(), None)
    api.geometry.assign_representation(f, product=grade, representation=f.createIfcShapeRepresentation(body, "Body", "Tessellation", [fs]))

    def utility(cls, name, key, pts, radius, predefined):
        e = create(cls, name, key, predefined_type=predefined)
        line = f.createIfcPolyline([f.createIfcCartesianPoint(tuple(map(float, p))) for p in pts])
        solid = f.createIfcSweptDiskSolid(line, float(radius), None, None, None)
        api.geometry.assign_representation(f, product=e, representation=f.createIfcShapeRepresentation(body, "Body", "AdvancedSweptSolid", [solid]))
        return e

    gas = utility("IfcPipeSegment", "Gas main DN200", "gas", [(12.0, -HALF_WIDTH_M, pad_z(12.0) - 1.9), (12.0, HALF_WIDTH_M, pad_z(12.0) - 1.9)], 0.1, "RIGIDSEGMENT")
    cable = utility("IfcCableSegment", "Power cable", "cable", [(0.0, 2.2, pad_z(0.0) - 0.8), (LENGTH_M, 2.2, pad_z(LENGTH_M) - 0.8)], 0.025, "CABLESEGMENT")
    for e in (grade, gas, cable):
        e.ObjectPlacement = placement(site.ObjectPlacement)
    # created by hand: api.spatial.assign_container orders products by a set and rewrites placements
    f.createIfcRelContainedInSpatialStructure(deterministic_guid(NAME, "contained"), None, None, None, [grade, gas, cable], site)
    assigned = {e.GlobalId for e in made}
    for e in f.by_type("IfcRoot"):
        if e.GlobalId not in assigned:
            e.GlobalId = deterministic_guid(NAME, f"{e.is_a()}#{e.id()}")
    f.header.file_name.name = out.name
    f.header.file_name.time_stamp = STAMP
    f.header.file_name.author = ("bimadapt",)
    f.header.file_name.organization = ("bimadapt",)
    from bimadapt.atomic import atomic_path

    with atomic_path(out) as tmp:
        f.write(str(tmp))


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    build(Path(sys.argv[1]) if len(sys.argv) > 1 else root / "ifc_samples" / "sites" / "trench_site.ifc")
