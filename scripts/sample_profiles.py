"""Parametric cross-sections of the sample models, authored with build123d.

Each sample joint is a set of 2D sections (workpiece A, workpiece B, background objects) drawn in
the joint frame's section plane (x_joint, y_joint) and extruded along +z_joint. The sections are
authored with build123d (BuildSketch, BuildLine, Line, ThreePointArc, fillet) and exported as a
neutral, deterministic description that the IFC/USD sample writers consume:

- ``Profile``: the closed outer boundary as an ordered, counter-clockwise tuple of
  ``("line", p0, p1)`` and ``("arc", p0, pmid, p1)`` segments, points (x, y) in mm in the joint
  frame rounded to 1e-6 mm, plus an extrusion length along +z_joint and a z offset.
- ``SampleSpec``: the profiles, the joint's designed corners p1..p4 (4, 2), kind, preparation, gap
  width and depth, the designed gap frame ``T_world_joint`` and a file name.

Conventions (DESIGN.md): the gap frame's origin is the gap opening centre (midpoint of p1, p3),
y_joint = n the opening normal towards the fill side, z_joint = g along the joint, x = n x g, so p1
(workpiece A) has x < 0 and p3 (workpiece B) x > 0. Samples are authored in a "section" frame
(u, v) that is convenient for drawing; the gap frame is then computed from p1 and p3 (seed eqs
4.29-4.36) and every profile is expressed in it. The two frames agree where p1 and p3 are level and
symmetric about u = 0; the tee bevel and tee flare frames are shifted along u, the lap frames tilted.

build123d is a scripts-only dependency; nothing in core/ imports this module.

Example::

    .venv/bin/python scripts/sample_profiles.py --out out/sample_profiles
    # or, from another script in scripts/:
    from sample_profiles import all_samples, extrude
    spec = all_samples()[0]
    vertices, faces = extrude(spec.profiles[0])
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bimadapt.tolerance import TOL

DECIMALS = 6
"""Profile coordinates are rounded to 10**-DECIMALS mm."""
CHORD_MM = 0.01
"""Largest chord error (sagitta) when an arc is discretised for the triangulation, mm."""
FORMAT = "bimadapt-sample-profiles"
VERSION = 1

Point = tuple[float, float]


# --------------------------------------------------------------------------------------------
# data


@dataclass(frozen=True)
class Profile:
    """One extruded object of a sample: a closed section swept along +z_joint.

    segments: ordered, counter-clockwise (seen from +z_joint) closed boundary; each segment is
    ``("line", p0, p1)`` or ``("arc", p0, pmid, p1)`` with points (x, y) in mm in the joint frame,
    rounded to 1e-6 mm; segment i ends where segment i+1 starts.
    The solid spans z_joint in [z_offset_mm, z_offset_mm + length_mm].
    role: 'workpiece_a' | 'workpiece_b' | 'background'. element_type: a suggested IFC class.
    """

    name: str
    role: str
    element_type: str
    segments: tuple
    length_mm: float
    z_offset_mm: float = 0.0

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "role": self.role,
            "element_type": self.element_type,
            "length_mm": self.length_mm,
            "z_offset_mm": self.z_offset_mm,
            "segments": [[s[0], *[list(p) for p in s[1:]]] for s in self.segments],
        }


@dataclass(frozen=True)
class SampleSpec:
    """Everything a writer needs for one sample model.

    corners: p1..p4 as four (x, y) points, mm, joint frame (p1, p2 on workpiece A; p3, p4 on B).
    T_world_joint: 4x4 nested tuple, mm, the designed gap frame at station s = 0 in the model's
    world; the joint runs along its +z for length_mm.
    gap_width_mm = |p3 - p1| (top corner to top corner, seed 3.6.2.1); gap_depth_mm = depth of the
    deeper inner corner below the opening line p1-p3.
    file_unit: the length unit the writer should use in the file ('mm' or 'm'); the profiles are
    always in mm. sensor_step_mm: the data collection step along the joint (seed 4.3.3).
    """

    name: str
    file_stem: str
    title: str
    kind: str
    preparation: str
    gap_width_mm: float
    gap_depth_mm: float
    corners: tuple
    length_mm: float
    T_world_joint: tuple
    profiles: tuple
    workpiece_a: str
    workpiece_b: str
    fill_side: str = "+Y"
    file_unit: str = "mm"
    sensor_step_mm: float = 2.0
    notes: str = ""

    @property
    def corners_array(self) -> np.ndarray:
        """(4, 2) float, mm, p1..p4 in the joint frame."""
        return np.array(self.corners, dtype=np.float64)

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) float64, mm, T_world_joint."""
        return np.array(self.T_world_joint, dtype=np.float64)

    def profile(self, name: str) -> Profile:
        for p in self.profiles:
            if p.name == name:
                return p
        raise KeyError(f"{self.name}: no profile '{name}' (profiles: {', '.join(p.name for p in self.profiles)})")

    def meshes(self, chord_mm: float = CHORD_MM) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Profile name -> (vertices (V, 3) mm, faces (F, 3) int), joint coordinates (see extrude)."""
        return {p.name: extrude(p, chord_mm) for p in self.profiles}

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "file_stem": self.file_stem,
            "title": self.title,
            "units": "mm",
            "file_unit": self.file_unit,
            "kind": self.kind,
            "preparation": self.preparation,
            "gap_width_mm": self.gap_width_mm,
            "gap_depth_mm": self.gap_depth_mm,
            "corners": [list(c) for c in self.corners],
            "length_mm": self.length_mm,
            "T_world_joint": [list(r) for r in self.T_world_joint],
            "workpiece_a": self.workpiece_a,
            "workpiece_b": self.workpiece_b,
            "fill_side": self.fill_side,
            "sensor_step_mm": self.sensor_step_mm,
            "notes": self.notes,
            "profiles": [p.to_dict() for p in self.profiles],
        }


# --------------------------------------------------------------------------------------------
# segment geometry (plain numpy; no build123d)


def _r(v: float) -> float:
    v = round(float(v), DECIMALS)
    return 0.0 if v == 0.0 else v  # no -0.0


def _rpose(v: float) -> float:
    v = round(float(v), 12)  # finer than DECIMALS so the rotation stays orthonormal within TOL.rigid
    return 0.0 if v == 0.0 else v


def _rp(p) -> Point:
    return (_r(p[0]), _r(p[1]))


def arc_circle(p0, pm, p1) -> tuple[np.ndarray, float, float, float]:
    """Centre (2,), radius, start angle and signed sweep (rad, > 0 counter-clockwise) of the arc
    from p0 through pm to p1 (each (2,) mm)."""
    a, b, c = (np.asarray(p, dtype=np.float64) for p in (p0, pm, p1))
    d = 2.0 * ((a[0] - c[0]) * (b[1] - c[1]) - (b[0] - c[0]) * (a[1] - c[1]))
    if abs(d) < TOL.length_mm**2:
        raise ValueError(f"arc through {p0}, {pm}, {p1} is degenerate (collinear points)")
    a2, b2, c2 = a @ a, b @ b, c @ c
    ux = ((a2 - c2) * (b[1] - c[1]) - (b2 - c2) * (a[1] - c[1])) / d
    uy = ((b2 - c2) * (a[0] - c[0]) - (a2 - c2) * (b[0] - c[0])) / d
    centre = np.array([ux, uy])
    r = float(np.linalg.norm(a - centre))
    t0 = math.atan2(a[1] - uy, a[0] - ux)
    t1 = math.atan2(c[1] - uy, c[0] - ux)
    ccw = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) > 0
    if ccw:
        sweep = (t1 - t0) % (2 * math.pi)
    else:
        sweep = -((t0 - t1) % (2 * math.pi))
    return centre, r, t0, sweep


def discretise(segments, chord_mm: float = CHORD_MM) -> np.ndarray:
    """(n, 2) float, mm: the closed boundary as a polygon (no repeated end point); arcs are split
    into equal chords whose sagitta is <= ``chord_mm``."""
    if not chord_mm > 0:
        raise ValueError(f"chord_mm: expected > 0, got {chord_mm}")
    out = []
    for s in segments:
        out.append(s[1])
        if s[0] == "arc":
            centre, r, t0, sweep = arc_circle(s[1], s[2], s[3])
            step = 2.0 * math.acos(max(-1.0, 1.0 - chord_mm / r)) if chord_mm < r else math.pi
            n = max(2, math.ceil(abs(sweep) / step))
            for k in range(1, n):
                t = t0 + sweep * k / n
                out.append((centre[0] + r * math.cos(t), centre[1] + r * math.sin(t)))
    return np.array(out, dtype=np.float64)


def signed_area(polygon) -> float:
    """Shoelace area (mm^2) of an (n, 2) polygon; > 0 when counter-clockwise."""
    p = np.asarray(polygon, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def segments_area(segments) -> float:
    """Exact signed area (mm^2) enclosed by line and arc segments (Green's theorem: the chord
    polygon plus each arc's circular segment r^2/2 (phi - sin phi))."""
    area = signed_area([s[1] for s in segments])
    for s in segments:
        if s[0] == "arc":
            _, r, _, sweep = arc_circle(s[1], s[2], s[3])
            area += 0.5 * r * r * (sweep - math.sin(sweep))
    return area


def distance_to_boundary(segments, point) -> float:
    """Shortest distance (mm) from ``point`` (2,) to the boundary made of ``segments``."""
    q = np.asarray(point, dtype=np.float64)
    best = math.inf
    for s in segments:
        if s[0] == "line":
            a, b = np.asarray(s[1]), np.asarray(s[2])
            ab = b - a
            t = float(np.clip((q - a) @ ab / (ab @ ab), 0.0, 1.0))
            d = float(np.linalg.norm(q - (a + t * ab)))
        else:
            centre, r, t0, sweep = arc_circle(s[1], s[2], s[3])
            t = math.atan2(q[1] - centre[1], q[0] - centre[0])
            rel = (t - t0) % (2 * math.pi) if sweep > 0 else (t0 - t) % (2 * math.pi)
            if rel <= abs(sweep):
                d = abs(float(np.linalg.norm(q - centre)) - r)
            else:
                d = min(float(np.linalg.norm(q - np.asarray(s[1]))), float(np.linalg.norm(q - np.asarray(s[3]))))
        best = min(best, d)
    return best


def triangulate_polygon(polygon) -> np.ndarray:
    """(n - 2, 3) int64 triangles of a simple counter-clockwise (n, 2) polygon, by ear clipping.

    Deterministic: ears are searched in vertex order from the last clipped position. Uses only the
    polygon's own vertices (no Steiner points), so the caps share the side walls' edges.
    """
    pts = np.asarray(polygon, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise ValueError(f"polygon: expected an (n >= 3, 2) array, got shape {pts.shape}")
    if signed_area(pts) <= 0:
        raise ValueError("polygon: expected a counter-clockwise polygon")
    eps = TOL.length_mm**2
    idx = list(range(len(pts)))
    tris = []
    start = 0
    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            j = (start + k) % m
            ia, ib, ic = idx[j - 1], idx[j], idx[(j + 1) % m]
            a, b, c = pts[ia], pts[ib], pts[ic]
            if (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) <= eps:
                continue  # reflex or flat
            rest = np.array([i for i in idx if i not in (ia, ib, ic)])
            q = pts[rest]
            c1 = (b[0] - a[0]) * (q[:, 1] - a[1]) - (b[1] - a[1]) * (q[:, 0] - a[0])
            c2 = (c[0] - b[0]) * (q[:, 1] - b[1]) - (c[1] - b[1]) * (q[:, 0] - b[0])
            c3 = (a[0] - c[0]) * (q[:, 1] - c[1]) - (a[1] - c[1]) * (q[:, 0] - c[0])
            if np.any((c1 >= -eps) & (c2 >= -eps) & (c3 >= -eps)):
                continue  # another vertex inside or on the ear
            tris.append((ia, ib, ic))
            del idx[j]
            start = j % len(idx)
            break
        else:
            raise ValueError("polygon: ear clipping found no ear (self-intersecting polygon?)")
    tris.append(tuple(idx))
    return np.array(tris, dtype=np.int64)


def extrude(profile: Profile, chord_mm: float = CHORD_MM) -> tuple[np.ndarray, np.ndarray]:
    """Watertight triangle mesh of ``profile`` swept along +z_joint, in joint coordinates.

    Returns vertices (2n, 3) float64 mm (ring at z_offset, then ring at z_offset + length) and
    faces (F, 3) int64 with outward normals. Arcs are discretised with chord error <= chord_mm.
    """
    poly = discretise(profile.segments, chord_mm)
    n = len(poly)
    z0, z1 = profile.z_offset_mm, profile.z_offset_mm + profile.length_mm
    vertices = np.vstack([np.column_stack([poly, np.full(n, z0)]), np.column_stack([poly, np.full(n, z1)])])
    cap = triangulate_polygon(poly)
    i = np.arange(n)
    j = (i + 1) % n
    sides = np.vstack([np.column_stack([i, j, n + j]), np.column_stack([i, n + j, n + i])])
    faces = np.vstack([cap[:, ::-1], cap + n, sides]).astype(np.int64)
    return vertices, faces


# --------------------------------------------------------------------------------------------
# authoring with build123d


def _face(start: Point, *steps, fillets=()):
    """A build123d face from a closed path drawn in the section frame (u, v), mm.

    steps: ("L", end) a line to ``end``; ("A", mid, end) an arc through ``mid`` to ``end``. The
    path is closed back to ``start`` with a line. fillets: ((u, v), radius) rounds a vertex.
    """
    from build123d import BuildLine, BuildSketch, Line, ThreePointArc, fillet, make_face

    with BuildSketch() as sketch:
        with BuildLine():
            cur = start
            for step in steps:
                if step[0] == "L":
                    Line(cur, step[1])
                    cur = step[1]
                else:
                    ThreePointArc(cur, step[1], step[2])
                    cur = step[2]
            if cur != start:
                Line(cur, start)
        make_face()
        for (u, v), radius in fillets:
            hits = [x for x in sketch.vertices() if abs(x.X - u) < TOL.merge_mm and abs(x.Y - v) < TOL.merge_mm]
            if len(hits) != 1:
                raise ValueError(f"fillet at ({u}, {v}): found {len(hits)} vertices")
            fillet(hits, radius=radius)
    faces = sketch.sketch.faces()
    if len(faces) != 1 or faces[0].inner_wires():
        raise ValueError("a section must be one face without holes")
    return faces[0]


def _rect(u0: float, v0: float, u1: float, v1: float, fillets=()):
    """An axis-aligned rectangle [u0, u1] x [v0, v1] (mm) as a build123d face."""
    return _face((u0, v0), ("L", (u1, v0)), ("L", (u1, v1)), ("L", (u0, v1)), fillets=fillets)


def _raw_segments(face) -> list:
    """Outer-wire edges of a build123d face as chained (line/arc) segments in (u, v)."""
    from build123d import GeomType

    raw = []
    for e in face.outer_wire().edges():
        a, b = e.position_at(0), e.position_at(1)
        if e.geom_type == GeomType.LINE:
            raw.append(("line", (a.X, a.Y), (b.X, b.Y)))
        elif e.geom_type == GeomType.CIRCLE:
            m = e.position_at(0.5)
            raw.append(("arc", (a.X, a.Y), (m.X, m.Y), (b.X, b.Y)))
        else:
            raise ValueError(f"unsupported edge type {e.geom_type} in a section")
    # chain head to tail, reversing edges where needed
    chain = [raw.pop(0)]
    while raw:
        end = np.asarray(chain[-1][-1])
        for k, s in enumerate(raw):
            if np.linalg.norm(np.asarray(s[1]) - end) < TOL.merge_mm:
                chain.append(raw.pop(k))
                break
            if np.linalg.norm(np.asarray(s[-1]) - end) < TOL.merge_mm:
                chain.append(_reverse(raw.pop(k)))
                break
        else:
            raise ValueError("section boundary is not a closed chain")
    return chain


def _reverse(s):
    return (s[0], *s[1:][::-1])


def _canonical(segments, T_joint_section: np.ndarray) -> tuple:
    """Segments mapped into the joint frame, collinear lines merged, counter-clockwise, starting
    at the lexicographically smallest (x, y) vertex, rounded to 1e-6 mm, ends snapped shut."""
    R, t = T_joint_section[:2, :2], T_joint_section[:2, 2]
    segs = [(s[0], *[tuple(R @ np.asarray(p) + t) for p in s[1:]]) for s in segments]
    if segments_area(segs) < 0:
        segs = [_reverse(s) for s in segs[::-1]]
    merged = []
    for s in segs:
        if merged and s[0] == "line" and merged[-1][0] == "line":
            a, b, c = (np.asarray(p) for p in (merged[-1][1], merged[-1][2], s[2]))
            u, w = b - a, c - b
            sin = (u[0] * w[1] - u[1] * w[0]) / (np.linalg.norm(u) * np.linalg.norm(w))
            if abs(sin) < math.radians(TOL.angle_deg) and u @ w > 0:
                merged[-1] = ("line", merged[-1][1], s[2])
                continue
        merged.append(s)
    if len(merged) > 1 and merged[0][0] == "line" and merged[-1][0] == "line":
        a, b, c = (np.asarray(p) for p in (merged[-1][1], merged[0][1], merged[0][2]))
        u, w = b - a, c - b
        if abs((u[0] * w[1] - u[1] * w[0]) / (np.linalg.norm(u) * np.linalg.norm(w))) < math.radians(TOL.angle_deg):
            merged[0] = ("line", merged[-1][1], merged[0][2])
            merged.pop()
    starts = [_rp(s[1]) for s in merged]
    k = min(range(len(merged)), key=lambda i: starts[i])
    merged = merged[k:] + merged[:k]
    starts = starts[k:] + starts[:k]
    out = []
    for i, s in enumerate(merged):
        p0, p1 = starts[i], starts[(i + 1) % len(merged)]
        out.append(("line", p0, p1) if s[0] == "line" else ("arc", p0, _rp(s[2]), p1))
    return tuple(out)


def _gap_frame_in_section(p1, p3) -> np.ndarray:
    """(3, 3) planar T_section_joint from the fill-side corners (seed eqs 4.29-4.36): origin at
    their midpoint, x along p1 -> p3, y = x rotated +90 deg (towards the fill side)."""
    p1, p3 = np.asarray(p1, float), np.asarray(p3, float)
    x = (p3 - p1) / np.linalg.norm(p3 - p1)
    y = np.array([-x[1], x[0]])
    T = np.eye(3)
    T[:2, 0], T[:2, 1], T[:2, 2] = x, y, 0.5 * (p1 + p3)
    return T


# section frame (u, v, along) -> world: joint along world +x, u = world +y, v = world +z (Fig 4.19)
_SPECIMEN_WORLD = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _sample(
    name: str,
    title: str,
    kind: str,
    preparation: str,
    corners_section,
    faces: list,
    length_mm: float,
    T_world_section: np.ndarray = _SPECIMEN_WORLD,
    sensor_step_mm: float = 2.0,
    notes: str = "",
    file_unit: str = "mm",
    file_stem: str | None = None,
) -> SampleSpec:
    """Assemble a SampleSpec. faces: (name, role, element_type, face, length, z_offset) in (u, v)."""
    c = np.asarray(corners_section, dtype=np.float64)
    T2 = _gap_frame_in_section(c[0], c[2])
    T_joint_section = np.linalg.inv(T2)
    corners = (T_joint_section[:2, :2] @ c.T).T + T_joint_section[:2, 2]
    T_section_joint = np.eye(4)
    T_section_joint[:2, :2], T_section_joint[:2, 3] = T2[:2, :2], T2[:2, 2]
    T_world_joint = T_world_section @ T_section_joint
    profiles = []
    for pname, role, etype, face, length, z0 in faces:
        segs = _canonical(_raw_segments(face), T_joint_section)
        profiles.append(Profile(pname, role, etype, segs, _r(length), _r(z0)))
    a = next(p.name for p in profiles if p.role == "workpiece_a")
    b = next(p.name for p in profiles if p.role == "workpiece_b")
    return SampleSpec(
        name=name,
        file_stem=file_stem or name,
        title=title,
        kind=kind,
        preparation=preparation,
        gap_width_mm=_r(np.linalg.norm(corners[2] - corners[0])),
        gap_depth_mm=_r(-min(corners[1][1], corners[3][1])),
        corners=tuple(_rp(p) for p in corners),
        length_mm=_r(length_mm),
        T_world_joint=tuple(tuple(_rpose(v) for v in row) for row in T_world_joint),
        profiles=tuple(profiles),
        workpiece_a=a,
        workpiece_b=b,
        sensor_step_mm=sensor_step_mm,
        notes=notes,
        file_unit=file_unit,
    )


# --------------------------------------------------------------------------------------------
# the samples


def specimen_butt_joint(name: str = "specimen_butt_joint", file_unit: str = "mm") -> SampleSpec:
    """The performance-specimen design of seed 4.4.3 (the straight joint, eqs 4.42-4.43).

    Two blocks 98 x 15 mm in section, 100 mm long, 200 mm outer width, a straight rectangular gap
    4 mm wide and 15 mm deep. World = specimen frame of Fig 4.19: the joint runs along world +x
    from 0 to 100 mm, up = world +z (fill side), A is the block on y < 0, B on y > 0.
    """
    faces = [
        ("specimen_block_a", "workpiece_a", "IfcBuildingElementProxy", _rect(-100, -15, -2, 0), 100.0, 0.0),
        ("specimen_block_b", "workpiece_b", "IfcBuildingElementProxy", _rect(2, -15, 100, 0), 100.0, 0.0),
    ]
    notes = "seed 4.4.3 straight specimen; eqs 4.42-4.51 'wrkpc 1' = B (+y), 'wrkpc 2' = A (-y)"
    if file_unit != "mm":
        notes += f"; the writer stores lengths in {file_unit} (unit conversion test), the profiles stay in mm"
    return _sample(
        name, "Straight performance specimen, 4 x 15 mm gap", "butt", "square",
        [(-2, 0), (-2, -15), (2, 0), (2, -15)], faces, 100.0, notes=notes, file_unit=file_unit,
    )


def virtual_butt_joint() -> SampleSpec:
    """The virtual-joint design of seed 3.6.2.1: square butt, 25 mm gap (top corner to top corner),
    workpieces 25 mm thick and 200 mm wide, 415 mm long (83 slices at 5 mm) along world +y.

    Top faces at world z = 50 (expected pose x = 0, z = 50), fill side +z. Then
    x_joint = n x g = (+z) x (+y) = -x world, so workpiece A (x_joint < 0) is the block at world x > 0.
    """
    T_world_section = np.array(
        [[-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 50.0], [0.0, 0.0, 0.0, 1.0]]
    )
    faces = [
        ("virtual_workpiece_a", "workpiece_a", "IfcPlate", _rect(-212.5, -25, -12.5, 0), 415.0, 0.0),
        ("virtual_workpiece_b", "workpiece_b", "IfcPlate", _rect(12.5, -25, 212.5, 0), 415.0, 0.0),
    ]
    return _sample(
        "virtual_butt_joint", "Virtual square butt joint of seed 3.6.2.1", "butt", "square",
        [(-12.5, 0), (-12.5, -25), (12.5, 0), (12.5, -25)], faces, 415.0, T_world_section,
        sensor_step_mm=5.0, notes="seed 3.6.2.1 expected joint; 83 slices at 5 mm",
    )


def door_casing_joint() -> SampleSpec:
    """A door jamb and a colonial casing with a 4 mm gap (seed 4.4.2, Figs 4.16-4.17; a designed
    equivalent: the figures carry no dimensions).

    Arrangement: a mock door frame lying on the bench (world z = -19), both boards back-down,
    450 mm long along world +x, fill side up (+z, towards the sensor). Workpiece A is the jamb, a
    19 x 115 mm board (far edges eased, r = 3 mm); workpiece B the casing, 70 mm wide and 19 mm
    thick at its square back-band edge, whose face falls through a quarter-round bead, a quirk, an
    ogee (convex then concave arc) and a flat field to a 9 mm thin edge (r = 2 mm round), with a
    back relief groove 30 x 1.5 mm. The caulked edge is the casing's square back-band edge
    against the jamb's square edge: a 4 mm wide gap, 19 mm deep down to the bench, fill side up.
    The casing's back-band edge faces the jamb (rather than the thin edge, as on a wall) so that
    both fill-side corners are level.
    """
    jamb = _rect(-117, -19, -2, 0, fillets=[((-117, 0), 3.0), ((-117, -19), 3.0)])
    casing = _face(
        (2, -19),
        ("L", (22, -19)),
        ("L", (22, -17.5)),
        ("L", (52, -17.5)),
        ("L", (52, -19)),
        ("L", (72, -19)),  # back with relief groove
        ("L", (72, -10)),  # thin edge
        ("L", (59, -10)),  # flat field
        ("A", (51, -9.4), (43, -8)),  # ogee, concave part
        ("A", (35, -6.2), (27, -6)),  # ogee, convex part
        ("L", (25, -6)),
        ("L", (25, -5)),  # quirk
        ("A", (20 + 5 * math.sqrt(0.5), -5 + 5 * math.sqrt(0.5)), (20, 0)),  # quarter-round bead
        ("L", (2, 0)),  # land at the back-band edge
        fillets=[((72, -10), 2.0)],
    )
    faces = [
        ("door_jamb", "workpiece_a", "IfcMember", jamb, 450.0, 0.0),
        ("door_casing", "workpiece_b", "IfcMember", casing, 450.0, 0.0),
    ]
    return _sample(
        "door_casing_joint", "Door jamb and colonial casing, 4 mm gap", "butt", "square",
        [(-2, 0), (-2, -19), (2, 0), (2, -19)], faces, 450.0, sensor_step_mm=4.5,
        notes="seed 4.4.2 designed equivalent; caulked edge: casing back-band edge vs jamb edge; fill side up",
    )


# Table 3.1 joint types: designed equivalents with 20 mm plates, 100 mm wide, 200 mm long,
# a 4 mm root gap and the fill side up (+v).
_T = 20.0
_W = 100.0
_L = 200.0


def butt_square() -> SampleSpec:
    """Square butt (Table 3.1, designed equivalent): two 20 mm plates, 4 mm gap through the depth."""
    faces = [
        ("plate_a", "workpiece_a", "IfcPlate", _rect(-2 - _W, -_T, -2, 0), _L, 0.0),
        ("plate_b", "workpiece_b", "IfcPlate", _rect(2, -_T, 2 + _W, 0), _L, 0.0),
    ]
    return _sample("butt_square", "Square butt joint", "butt", "square",
                   [(-2, 0), (-2, -_T), (2, 0), (2, -_T)], faces, _L)


def butt_bevel() -> SampleSpec:
    """V butt (Table 3.1 'bevel, V for double bevel', designed equivalent): both plate edges
    bevelled 1:4 (14.04 deg) from a 4 mm root to a 14 mm opening."""
    a = _face((-2 - _W, -_T), ("L", (-2, -_T)), ("L", (-7, 0)), ("L", (-2 - _W, 0)))
    b = _face((2, -_T), ("L", (2 + _W, -_T)), ("L", (2 + _W, 0)), ("L", (7, 0)))
    faces = [("plate_a", "workpiece_a", "IfcPlate", a, _L, 0.0), ("plate_b", "workpiece_b", "IfcPlate", b, _L, 0.0)]
    return _sample("butt_bevel", "V (double bevel) butt joint", "butt", "bevel",
                   [(-7, 0), (-2, -_T), (7, 0), (2, -_T)], faces, _L)


def butt_flare() -> SampleSpec:
    """Flare butt (Table 3.1, designed equivalent): 4 mm gap, both fill-side edges rounded with
    r = 8 mm. The fill-side corners p1, p3 are the tangent points where the rounds meet the top
    faces (the fill reaches the faces there); p2, p4 the bottom corners of the square end faces."""
    faces = [
        ("plate_a", "workpiece_a", "IfcPlate", _rect(-2 - _W, -_T, -2, 0, fillets=[((-2, 0), 8.0)]), _L, 0.0),
        ("plate_b", "workpiece_b", "IfcPlate", _rect(2, -_T, 2 + _W, 0, fillets=[((2, 0), 8.0)]), _L, 0.0),
    ]
    return _sample("butt_flare", "Flare butt joint", "butt", "flare",
                   [(-10, 0), (-2, -_T), (10, 0), (2, -_T)], faces, _L)


def _flange():
    """Tee flange (workpiece A): a 20 mm plate standing across the web's end, 200 mm tall."""
    return _rect(-2 - _T, -100, -2, 100)


def tee_square() -> SampleSpec:
    """Square tee (Table 3.1, designed equivalent): a 20 mm web (B) ends 4 mm short of a 20 mm
    flange (A); the fill side is the inside corner above the web. p1, p2 lie on the flange face
    level with the web's faces; p3, p4 are the web's end corners."""
    faces = [
        ("flange", "workpiece_a", "IfcPlate", _flange(), _L, 0.0),
        ("web", "workpiece_b", "IfcPlate", _rect(2, -_T, 2 + _W, 0), _L, 0.0),
    ]
    return _sample("tee_square", "Square tee joint", "tee", "square",
                   [(-2, 0), (-2, -_T), (2, 0), (2, -_T)], faces, _L)


def tee_bevel() -> SampleSpec:
    """Single-bevel tee (Table 3.1, designed equivalent): the web's end bevelled 1:4 on the fill
    side, from the 4 mm root to a 9 mm opening at the flange."""
    web = _face((2, -_T), ("L", (2 + _W, -_T)), ("L", (2 + _W, 0)), ("L", (7, 0)))
    faces = [("flange", "workpiece_a", "IfcPlate", _flange(), _L, 0.0), ("web", "workpiece_b", "IfcPlate", web, _L, 0.0)]
    return _sample("tee_bevel", "Bevel tee joint", "tee", "bevel",
                   [(-2, 0), (-2, -_T), (7, 0), (2, -_T)], faces, _L)


def tee_flare() -> SampleSpec:
    """Flare tee (Table 3.1, designed equivalent): the web's fill-side end edge rounded r = 8 mm;
    p3 is the round's tangent point on the web's top face."""
    web = _rect(2, -_T, 2 + _W, 0, fillets=[((2, 0), 8.0)])
    faces = [("flange", "workpiece_a", "IfcPlate", _flange(), _L, 0.0), ("web", "workpiece_b", "IfcPlate", web, _L, 0.0)]
    return _sample("tee_flare", "Flare tee joint", "tee", "flare",
                   [(-2, 0), (-2, -_T), (10, 0), (2, -_T)], faces, _L)


def _lap(name: str, preparation: str, upper, p3) -> SampleSpec:
    """A lap: the upper plate B (20 mm) lies on the lower plate A (20 mm); the fill is the inside
    corner between B's end and A's top face. p2 = p4 = the root (B's bottom end corner on A's
    face); p1 lies on A's face one plate thickness from the root (a 45 deg fillet leg), p3 is B's
    fill-side end corner. The gap frame is therefore tilted against the plates."""
    faces = [
        ("lower_plate", "workpiece_a", "IfcPlate", _rect(-150, -_T, 50, 0), _L, 0.0),
        ("upper_plate", "workpiece_b", "IfcPlate", upper, _L, 0.0),
    ]
    return _sample(name, f"{preparation.capitalize()} lap joint", "lap", preparation,
                   [(-_T, 0), (0, 0), p3, (0, 0)], faces, _L,
                   notes="lap: p2 = p4 = root; gap frame tilted against the plates")


def lap_square() -> SampleSpec:
    """Square lap (Table 3.1, designed equivalent); see _lap."""
    return _lap("lap_square", "square", _rect(0, 0, 200, _T), (0, _T))


def lap_bevel() -> SampleSpec:
    """Bevel lap (Table 3.1, designed equivalent): B's end bevelled 1:4, leaning away from A."""
    upper = _face((0, 0), ("L", (200, 0)), ("L", (200, _T)), ("L", (5, _T)))
    return _lap("lap_bevel", "bevel", upper, (5, _T))


def lap_flare() -> SampleSpec:
    """Flare lap (Table 3.1, designed equivalent): B's top end edge rounded r = 8 mm."""
    return _lap("lap_flare", "flare", _rect(0, 0, 200, _T, fillets=[((0, _T), 8.0)]), (8, _T))


def specimen_with_background() -> SampleSpec:
    """The straight specimen plus a background wall 51 mm behind it (seed 3.6.2.3: 'a distance of
    51 mm (2 in) was maintained from the nearest background object').

    Behind = on the side away from the sensor: the board's face is 51 mm below the blocks' bottom
    faces (world z = -66), a 19 x 300 mm board, 160 mm long, starting 30 mm before the joint.
    """
    base = specimen_butt_joint()
    wall = _rect(-150, -85, 150, -66)
    extra = Profile("background_board", "background", "IfcWall",
                    _canonical(_raw_segments(wall), np.eye(3)), 160.0, -30.0)
    return replace(
        base,
        name="specimen_with_background",
        file_stem="specimen_with_background",
        title="Straight specimen with a background wall 51 mm behind",
        profiles=base.profiles + (extra,),
        notes="seed 3.6.2.3: background board 51 mm below the blocks' bottom faces (away from the sensor)",
    )


def all_samples() -> list[SampleSpec]:
    """Every sample, in a fixed order. Built fresh on each call (deterministic)."""
    return [
        specimen_butt_joint(),
        specimen_butt_joint("specimen_butt_joint_in_metres", file_unit="m"),
        virtual_butt_joint(),
        door_casing_joint(),
        butt_square(),
        butt_bevel(),
        butt_flare(),
        tee_square(),
        tee_bevel(),
        tee_flare(),
        lap_square(),
        lap_bevel(),
        lap_flare(),
        specimen_with_background(),
    ]


def to_json(spec: SampleSpec) -> str:
    """The neutral description of ``spec`` as deterministic JSON text (number lists on one line)."""
    text = json.dumps(spec.to_dict(), indent=1, sort_keys=True)
    flat = re.sub(r"\[\s+([-0-9.e+]+(?:,\s+[-0-9.e+]+)*)\s+\]", lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]", text)
    return flat + "\n"


def write_all(out_dir: Path) -> list[Path]:
    """Write ``<file_stem>.profiles.json`` for every sample into ``out_dir`` (atomically)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for spec in all_samples():
        path = out_dir / f"{spec.file_stem}.profiles.json"
        fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{path.name}.")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(to_json(spec))
        os.replace(tmp, path)
        written.append(path)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="folder for <file_stem>.profiles.json files")
    args = ap.parse_args(argv)
    for spec in all_samples():
        areas = ", ".join(f"{p.name} {segments_area(p.segments):.3f} mm2" for p in spec.profiles)
        print(f"{spec.name}: {spec.kind}/{spec.preparation} gap {spec.gap_width_mm} x {spec.gap_depth_mm} mm; {areas}")
    if args.out:
        for p in write_all(args.out):
            print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
