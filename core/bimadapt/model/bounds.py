"""Conservative bounding boxes of IFC elements read from their representation, without the kernel.

Loading a joint's scene tessellates only the elements near the joint (model/scene.py): finding them
must not tessellate the building first. The box of a representation item is computed from its
parameters: an extrusion from its profile's extent and its depth, a revolved solid from the cylinder
its profile sweeps, a mapped item through its mapping, a Boolean result from its first operand; any
other item (B-reps, face sets, swept disks, curves) from every point it references, grown by the
largest circle radius and swept-disk radius it holds. Boxes are conservative (never smaller than the
shape; openings are not subtracted). An item this module does not know gives None, and the caller
falls back on the kernel.

Example::

    import ifcopenshell
    from bimadapt.model.bounds import element_box
    f = ifcopenshell.open("ifc_samples/specimen_butt_joint.ifc")
    box = element_box(f.by_type("IfcBuildingElementProxy")[0])  # (2, 3) file units, world; or None
"""

from __future__ import annotations

import math

import numpy as np

# parameterised profiles: half extents (x, y) about the profile's Position, from these attributes
_PROFILE_X = ("XDim", "OverallWidth", "Width", "FlangeWidth", "BottomFlangeWidth", "TopFlangeWidth")
_PROFILE_Y = ("YDim", "OverallDepth", "Depth")


class Unknown(Exception):
    """An item whose box this module cannot bound."""


def _corners(lo, hi) -> np.ndarray:
    """(8, 3) corners of a box."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _apply(T, pts) -> np.ndarray:
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    return pts @ T[:3, :3].T + T[:3, 3]


def _unit(v):
    n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) ** 0.5
    return (v[0] / n, v[1] / n, v[2] / n)


def _direction(ratios) -> np.ndarray:
    """(3,) unit vector of an IfcDirection's ratios (2D as z = 0); Unknown for a zero or non-finite one
    (no direction: the kernel decides what such an item is)."""
    r = tuple(ratios) + (0.0, 0.0)
    x, y, z = float(r[0]), float(r[1]), float(r[2])
    n = (x * x + y * y + z * z) ** 0.5
    if not (math.isfinite(n) and n > 0.0):
        raise Unknown("a zero or non-finite direction")
    return np.array((x / n, y / n, z / n))


def axis2placement(p) -> np.ndarray:
    """(4, 4) of an IfcAxis2Placement3D or 2D, file units: ifcopenshell.util.placement's, computed with
    plain floats (it is called once per element and item on loading: numpy's small-array calls dominate)."""
    if p is None:
        return np.eye(4)
    t = p.is_a()
    # attributes by position (a third of a read by name; every schema's): Location 0, then Axis 1 and
    # RefDirection 2 (3D) or RefDirection 1 (2D); IfcCartesianPoint.Coordinates, IfcDirection.DirectionRatios 0
    loc = p[0] if t in ("IfcAxis2Placement3D", "IfcAxis2Placement2D") else None
    if loc is None or loc.is_a() != "IfcCartesianPoint":
        t = None  # another kind of placement or point (IFC4X3's IfcPointByDistanceExpression): ifcopenshell's
    if t == "IfcAxis2Placement3D":
        c = loc[0]
        o = (float(c[0]), float(c[1]), float(c[2]) if len(c) > 2 else 0.0)
        axis, ref = p[1], p[2]
        z = _unit(axis[0]) if axis else (0.0, 0.0, 1.0)
        x = tuple(ref[0]) if ref else (1.0, 0.0, 0.0)
    elif t == "IfcAxis2Placement2D":
        c = loc[0]
        ref = p[1]
        o, z = (float(c[0]), float(c[1]), 0.0), (0.0, 0.0, 1.0)
        x = (tuple(ref[0]) + (0.0,))[:3] if ref else (1.0, 0.0, 0.0)
    else:
        import ifcopenshell.util.placement as up

        return np.asarray(up.get_axis2placement(p), dtype=np.float64)
    d = x[0] * z[0] + x[1] * z[1] + x[2] * z[2]
    x = _unit((x[0] - d * z[0], x[1] - d * z[1], x[2] - d * z[2]))
    y = (z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0])
    return np.array([[x[0], y[0], z[0], o[0]], [x[1], y[1], z[1], o[1]], [x[2], y[2], z[2], o[2]], [0.0, 0.0, 0.0, 1.0]])


_a2p = axis2placement


def mapped_item_transform(item) -> np.ndarray:
    """(4, 4) of an IfcMappedItem (its target operator after its source's origin), file units:
    ifcopenshell.util.placement.get_mappeditem_transformation's, computed with plain floats (a type's
    occurrences, panels and windows, are thousands in a building); a 2D or unusual operator is left
    to it."""
    tgt = item.MappingTarget
    t = tgt.is_a()
    if t not in ("IfcCartesianTransformationOperator3D", "IfcCartesianTransformationOperator3DnonUniform"):
        import ifcopenshell.util.placement as up

        return np.asarray(up.get_mappeditem_transformation(item), dtype=np.float64)
    c = tgt.LocalOrigin.Coordinates
    o = (float(c[0]), float(c[1]), float(c[2]) if len(c) > 2 else 0.0)
    x = _unit(tgt.Axis1.DirectionRatios) if tgt.Axis1 else (1.0, 0.0, 0.0)
    a2 = tuple(tgt.Axis2.DirectionRatios) if tgt.Axis2 else (0.0, 1.0, 0.0)
    z = _unit(tgt.Axis3.DirectionRatios) if tgt.Axis3 else (0.0, 0.0, 1.0)
    y = _unit((z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]))
    if y[0] * a2[0] + y[1] * a2[1] + y[2] * a2[2] < 0.0:  # a mirroring operator
        y = (-y[0], -y[1], -y[2])
    s1 = float(tgt.Scale) if tgt.Scale else 1.0
    s2 = s3 = s1
    if t == "IfcCartesianTransformationOperator3DnonUniform":
        s2 = float(tgt.Scale2) if tgt.Scale2 is not None else s1
        s3 = float(tgt.Scale3) if tgt.Scale3 is not None else s1
    T = np.array([[x[0] * s1, y[0] * s2, z[0] * s3, o[0]], [x[1] * s1, y[1] * s2, z[1] * s3, o[1]],
                  [x[2] * s1, y[2] * s2, z[2] * s3, o[2]], [0.0, 0.0, 0.0, 1.0]])
    return T @ axis2placement(item.MappingSource.MappingOrigin)


def _referenced_points(item) -> tuple[np.ndarray, float]:
    """Every point coordinate referenced by ``item`` (as 3D, z = 0 for 2D) and the largest radius."""
    f = item.file
    pts, grow = [], 0.0
    for e in f.traverse(item):
        t = e.is_a()
        if t == "IfcCartesianPoint":
            c = list(e.Coordinates) + [0.0] * (3 - len(e.Coordinates))
            pts.append(c[:3])
        elif t in ("IfcCartesianPointList3D", "IfcCartesianPointList2D"):
            a = np.asarray(e.CoordList, dtype=np.float64)
            if a.shape[1] == 2:
                a = np.column_stack([a, np.zeros(len(a))])
            pts.extend(a.tolist())
        elif t in ("IfcCircle",) or t == "IfcSweptDiskSolid" or t == "IfcSweptDiskSolidPolygonal":
            grow = max(grow, float(e.Radius))
        elif t == "IfcEllipse":
            grow = max(grow, float(e.SemiAxis1), float(e.SemiAxis2))
    if not pts:
        raise Unknown(item.is_a())
    return np.asarray(pts, dtype=np.float64), grow


def _profile_points(prof) -> np.ndarray:
    """(k, 3) points bounding a profile in its own plane (z = 0), profile units."""
    t = prof.is_a()
    if prof.is_a("IfcCompositeProfileDef"):
        return np.vstack([_profile_points(p) for p in prof.Profiles])
    if prof.is_a("IfcDerivedProfileDef"):
        import ifcopenshell.util.placement as up

        inner = _profile_points(prof.ParentProfile)
        op = prof.Operator
        o = np.array(list(op.LocalOrigin.Coordinates) + [0.0])[:3]
        x = np.array(list(op.Axis1.DirectionRatios) + [0.0])[:3] if op.Axis1 else np.array([1.0, 0.0, 0.0])
        T = np.asarray(up.a2p(o, (0.0, 0.0, 1.0), x), dtype=np.float64)
        s = float(op.Scale) if getattr(op, "Scale", None) else 1.0
        T[:3, :3] *= s
        if prof.is_a("IfcMirroredProfileDef"):
            inner = inner * np.array([-1.0, 1.0, 1.0])
        return _apply(T, inner)
    if prof.is_a("IfcArbitraryClosedProfileDef") or prof.is_a("IfcArbitraryOpenProfileDef"):
        pts, grow = _referenced_points(prof)
        lo, hi = pts.min(axis=0) - grow, pts.max(axis=0) + grow
        lo[2] = hi[2] = 0.0
        return _corners(lo, hi)
    if prof.is_a("IfcParameterizedProfileDef"):
        attrs = prof.get_info(recursive=True, include_identifier=False)  # IfcOpenShell's C++ path (the numbers alone are used)
        num = {k: float(v) for k, v in attrs.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        radius = max((num[a] for a in ("Radius", "SemiAxis1", "SemiAxis2") if a in num), default=0.0)
        hx = max([0.5 * num[a] for a in _PROFILE_X if a in num] + [radius])
        hy = max([0.5 * num[a] for a in _PROFILE_Y if a in num] + [radius])
        if hx <= 0.0 and hy <= 0.0:
            raise Unknown(t)
        # asymmetric sections (L, Z, ...) may sit off their centre: bound by the larger half extent
        h = max(hx, hy) if not prof.is_a("IfcRectangleProfileDef") and not prof.is_a("IfcCircleProfileDef") else None
        if h is not None:
            hx = hy = h
        pts = _corners([-hx, -hy, 0.0], [hx, hy, 0.0])
        return _apply(_a2p(getattr(prof, "Position", None)), pts)
    raise Unknown(t)


def item_points(item, memo: dict | None = None) -> np.ndarray:
    """(k, 3) points whose box bounds the representation item, in the item's coordinate system.

    memo: {step id of an IfcRepresentationMap: its points}, shared by the elements of one file: a type's
    mapped representation (panels, windows of one type) is bounded once, not once per occurrence."""
    if item.is_a("IfcExtrudedAreaSolid"):  # SweptArea, Position, ExtrudedDirection, Depth by position
        prof = _profile_points(item[0])
        d = _direction(item[2][0]) * float(item[3])
        return _apply(_a2p(item[1]), np.vstack([prof, prof + d]))
    if item.is_a("IfcRevolvedAreaSolid"):
        prof = _profile_points(item.SweptArea)
        ax = item.Axis
        o = np.array(list(ax.Location.Coordinates) + [0.0])[:3]
        a = _direction(ax.Axis.DirectionRatios) if ax.Axis else np.array([0.0, 0.0, 1.0])
        rel = prof - o
        along = rel @ a
        r = float(np.linalg.norm(rel - np.outer(along, a), axis=1).max())
        e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        pts = [o + t * a + i * r * e1 + j * r * e2 for t in (along.min(), along.max()) for i in (-1, 1) for j in (-1, 1)]
        return _apply(_a2p(item.Position), pts)
    if item.is_a("IfcMappedItem"):
        src = item.MappingSource
        key = src.id()
        inner = None if memo is None else memo.get(key)
        if inner is None:
            inner = np.vstack([item_points(i, memo) for i in src.MappedRepresentation.Items])
            if memo is not None:
                memo[key] = inner
        return _apply(mapped_item_transform(item), inner)
    if item.is_a("IfcBooleanResult"):  # the result lies within its first operand (difference, clipping)
        if item.Operator == "UNION":
            return np.vstack([item_points(item.FirstOperand), item_points(item.SecondOperand)])
        return item_points(item.FirstOperand)
    if item.is_a("IfcBoundingBox"):
        c = np.array(item.Corner.Coordinates, dtype=np.float64)
        return _corners(c, c + [item.XDim, item.YDim, item.ZDim])
    if item.is_a("IfcHalfSpaceSolid") or item.is_a("IfcStyledItem"):
        raise Unknown(item.is_a())
    pts, grow = _referenced_points(item)
    return _corners(pts.min(axis=0) - grow, pts.max(axis=0) + grow)


def body_items(element) -> list:
    """The items of the element's Body representations (those the tessellation draws)."""
    # by position (every schema's; a third of a read by name, and every element is bounded on a first
    # load): IfcProduct.Representation 6, .Representations 2, IfcRepresentation's ContextOfItems 0,
    # RepresentationIdentifier 1, Items 3, IfcGeometricRepresentationSubContext.TargetView 8
    rep = element[6]
    if rep is None:
        return []
    return [i for r in rep[2] if r[1] in ("Body", "Facetation", None) and _target_view(r[0]) != "USERDEFINED"
            for i in r[3]]


def _target_view(context):
    """A representation context's TargetView (None for a context that has none)."""
    return context[8] if context is not None and context.is_a() == "IfcGeometricRepresentationSubContext" else None


def element_box(element, placement: np.ndarray | None = None, memo: dict | None = None) -> np.ndarray | None:
    """(2, 3) min and max corner of the element's Body, file units, world; None if it cannot be bound.

    placement : (4, 4) the element's world placement in file units (default: from its ObjectPlacement).
    memo: shared by the calls on the elements of one file (item_points).
    """
    import ifcopenshell.util.placement as up

    items = body_items(element)
    if not items:
        return None
    try:
        pts = np.vstack([item_points(i, memo) for i in items])
    except (Unknown, AttributeError, TypeError, ValueError, IndexError):
        return None
    if placement is None:
        placement = np.asarray(up.get_local_placement(element.ObjectPlacement), dtype=np.float64)
    w = _apply(placement, pts)
    if not np.all(np.isfinite(w)):
        return None
    return np.vstack([w.min(axis=0), w.max(axis=0)])
