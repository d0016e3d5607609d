"""The field family: as-built joints that combine, in one joint, every deviation the field has.

The other generators (bimadapt.sense.asbuilt) each show one deviation on our own specimens; a
joint on site shows them all at once, on a joint of any kind, scanned along a path that is not
quite where the design says. :func:`field_joint` takes a model's designed section (any kind:
butt, tee, lap, square or bevel, the door casing) and deviates it, seeded:

- lateral wander: three sines of wavelengths 20-40, 40-150 and 150-600 mm and amplitudes
  0.1-0.4, 0.1-0.8 and 0.3-1.5 mm, moving both workpieces across the joint;
- width change: workpiece B moves across the joint against A by a linear trend and a sine, at most
  about 15 % of the designed gap each (a lap's upper plate slides along the lower one);
- dip: two sines (0.1-1.0 mm, 40-400 mm) moving both along the opening normal;
- roll: the whole section turns about the designed gap centre by r0 + r1 sin(...), |r0| + r1 <= 8 deg;
- twist: B turns against A linearly along the joint, up to +-2.5 deg end to end, about its fill-side
  corner p3 (on a lap about the root p4, lifting its far edge off the lower plate);
- edges: each convex fill-side corner (p1, p3; a corner lying on a flat face, as a tee's or a lap's
  p1, is not an edge) is rounded (radius) or chamfered (leg) by 0.2-1.0 mm;
- surface waviness: the faces within 40 mm of the gap undulate along their normal by 0.01-0.04 mm
  (wavelengths 8-30 mm across, 15-80 mm along), fading to nothing within 1.5 mm of a corner;
- the site is not where the robot believes it: the as-built is moved by a rigid error of 0.5-3 mm
  and 0.2-1.0 deg about the joint's middle (the robot's believed frame is off);
- the scan path is off the design: the recorded sensor poses are the collection plan's moved by a
  rigid error of 0.3-2 mm and 0.3-1.5 deg about the joint's middle, so the path is NOT parallel to
  the designed joint (``extra['path_error']``, applied by sense.scenario);
- spurious returns and short dropouts (``extra['scan_artifacts']``, :func:`with_scan_artifacts`,
  applied by sense.scenario on every condition but 'ideal', which stays sensor noise only).

Ground truth: the corners p1..p4 are the designed corners carried by the same deviation. A rounded
or chamfered edge is a deviation of the workpiece's shape that the design does not have (unlike
the samples' designed flares, whose p1 is the round's tangent point): its p1 stays the designed,
sharp corner where the adjacent faces meet, carried by the workpiece's true placement, which is
what registering the designed section estimates (on a bevel, whose two faces are both seen, the
fit finds exactly their intersection). Where the round meets the face is in ``extra``
('edges_applied' and the drawn sizes); a perceiver that sees only the face's end finds the edge
between the two. The truth is cut on the scan planes the sensor really recorded
(AsBuilt.truth_on_poses). The random world pose of a joint is the model's: the bench moves the
design with :func:`moved_scene`.

Seeds: DEV_SEEDS may be tuned on; HELDOUT_SEEDS are for the bench only and are never tuned on.

Example::

    from bimadapt.model import load_model
    from bimadapt.sense.scenario import simulate_joint
    scene = load_model("ifc_samples/lap_square.ifc")
    run = simulate_joint(scene, scene.only_joint(), "field", "gocator2350", "realistic", seed=1001)
    run.truth.width_mm[:3]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import GeometryError
from ..frames import make_pose, transform_points
from ..geometry.inplane import rot2_batch_rad
from ..geometry.mesh import signed_area
from ..tolerance import TOL

DEV_SEEDS = tuple(range(1000, 1012))
"""Seeds of the development set: perception may be tuned on these."""
HELDOUT_SEEDS = (9201, 9202, 9203, 9204, 9205)
"""Seeds of the held-out set: `bimadapt bench` reports these; nothing is ever tuned on them. Drawn
fresh for issue 13's second round (the earlier 9101-9103 were looked at under two truth definitions
and are retired: neither set)."""
FIELD_MODELS = ("butt_square", "butt_bevel", "tee_square", "tee_bevel", "lap_square", "lap_bevel", "door_casing_joint")
"""The sample models (ifc_samples/NAME.ifc) whose designed sections the family deviates."""

SCAN_ARTIFACTS = {"spurious_per_profile": 0.4, "spurious_mm": (1.0, 12.0), "dropout_probability": 0.08,
                  "dropout_mm": (0.3, 1.5)}
"""Realistic artifacts: spurious returns (Poisson mean per profile, a ghost 1-12 mm in front of or
behind a real return, multipath or dust) and short dropouts (the share of profiles with one gap of
0.3-1.5 mm in the laser line, a dark or specular spot)."""


@dataclass(frozen=True)
class FieldDeviations:
    """The seeded deviation of one field joint; lengths mm, angles deg.

    wander, width, dip : ((amplitude, wavelength, phase rad), ...) sines; width_trend_mm : B's change
    of lateral offset from s = 0 to the end (linear); roll0_deg, roll1_deg, roll_wavelength_mm,
    roll_phase : the roll; twist_deg : B's turn against A from s = 0 to the end (centred, except a
    lap: 0 at s = 0); edges : ((kind 'round' | 'chamfer', size), (...)) for p1, p3; waviness :
    (amplitude, wavelength across, wavelength along, phase across, phase along) per workpiece;
    believed_error, path_error : (x, y, z, rx, ry, rz) mm / deg rotation vector in the joint frame
    about the joint's middle.
    """

    wander: tuple
    width: tuple
    width_trend_mm: float
    dip: tuple
    roll0_deg: float
    roll1_deg: float
    roll_wavelength_mm: float
    roll_phase: float
    twist_deg: float
    edges: tuple
    waviness: tuple
    believed_error: tuple
    path_error: tuple

    def to_json(self) -> dict:
        return {k: _plain(getattr(self, k)) for k in self.__dataclass_fields__}


def _plain(v):
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return round(float(v), 9)
    return v


def _rigid(rng, mm, deg):
    """(x, y, z, rotation vector deg): a random direction and a magnitude drawn in the ranges."""
    t = rng.normal(size=3)
    t *= rng.uniform(*mm) / np.linalg.norm(t)
    w = rng.normal(size=3)
    w *= rng.uniform(*deg) / np.linalg.norm(w)
    return tuple(float(v) for v in np.concatenate([t, w]))


def draw_deviations(seed: int, gap_mm: float, length_mm: float) -> FieldDeviations:
    """The deviations of seed ``seed`` for a joint of designed ``gap_mm`` and ``length_mm``."""
    rng = np.random.default_rng([int(seed), 20261221])
    u = rng.uniform
    wander = ((u(0.1, 0.4), u(20.0, 40.0), u(0, 2 * math.pi)), (u(0.1, 0.8), u(40.0, 150.0), u(0, 2 * math.pi)),
              (u(0.3, 1.5), u(150.0, 600.0), u(0, 2 * math.pi)))
    width = ((u(0.03, 0.15) * gap_mm, u(60.0, 300.0), u(0, 2 * math.pi)),)
    trend = u(-0.15, 0.15) * gap_mm
    dip = ((u(0.1, 1.0), u(40.0, 400.0), u(0, 2 * math.pi)), (u(0.1, 1.0), u(40.0, 400.0), u(0, 2 * math.pi)))
    r0 = u(-5.0, 5.0)
    r1 = u(0.0, 8.0 - abs(r0))
    edges = tuple((("round", "chamfer")[int(rng.integers(2))], u(0.2, 1.0)) for _ in range(2))
    wav = tuple((u(0.01, 0.04), u(8.0, 30.0), u(15.0, 80.0), u(0, 2 * math.pi), u(0, 2 * math.pi)) for _ in range(2))
    believed = _rigid(rng, (0.5, 3.0), (0.2, 1.0))
    path = _rigid(rng, (0.3, 2.0), (0.3, 1.5))
    return FieldDeviations(wander, width, float(trend), dip, float(r0), float(r1), u(100.0, 1000.0),
                           u(0, 2 * math.pi), u(-2.5, 2.5), edges, wav, believed, path)


def _sines(terms, s):
    out = np.zeros_like(s)
    for a, lam, ph in terms:
        out = out + a * np.sin(2.0 * math.pi * s / lam + ph)
    return out


def rigid_about(params, centre) -> np.ndarray:
    """(4, 4) the rigid error (x, y, z mm, rotation vector deg) applied about ``centre`` (3,)."""
    from .simulate import _rotvec_to_matrix

    p = np.asarray(params, dtype=np.float64)
    R = _rotvec_to_matrix(np.radians(p[3:])[None])[0]
    c = np.asarray(centre, dtype=np.float64)
    return make_pose(R, c - R @ c + p[:3])


def _edge_corner(poly, point, wall_point, kind, size, arc_segments=6):
    """``poly`` with its convex vertex at ``point`` rounded (radius ``size``) or chamfered (leg
    ``size``); unchanged when ``point`` is not a vertex or not a convex edge (a corner on a flat
    face, or an inside corner). Returns (poly, the fill-side corner (2,)): where the round or the
    chamfer meets the face that does not run towards ``wall_point`` (the inner corner below it), or
    ``point`` when unchanged."""
    d = np.linalg.norm(poly - point, axis=1)
    i = int(np.argmin(d))
    if d[i] > TOL.merge_mm or size <= TOL.merge_mm:
        return poly, point
    c, a, b = poly[i], poly[i - 1], poly[(i + 1) % len(poly)]
    e1, e2 = a - c, b - c
    l1, l2 = np.linalg.norm(e1), np.linalg.norm(e2)
    e1, e2 = e1 / l1, e2 / l2
    phi = math.acos(float(np.clip(e1 @ e2, -1.0, 1.0)))
    turn = e1[0] * e2[1] - e1[1] * e2[0]  # a convex vertex of a CCW polygon turns clockwise from e1 to e2
    convex = (turn < 0) == (signed_area(poly) > 0)
    if not convex or phi > math.radians(170.0):
        return poly, point
    w = np.asarray(wall_point, dtype=np.float64) - c
    face = e2 if (e1 @ w) * np.linalg.norm(w) ** -1 > (e2 @ w) * np.linalg.norm(w) ** -1 else e1
    if kind == "chamfer":
        new = [c + size * e1, c + size * e2]
        t = size
    else:
        t = size / math.tan(0.5 * phi)
        if t >= 0.45 * min(l1, l2):
            return poly, point
        bis = e1 + e2
        bis /= np.linalg.norm(bis)
        centre = c + size / math.sin(0.5 * phi) * bis
        t1, t2 = c + t * e1, c + t * e2
        a1 = math.atan2(t1[1] - centre[1], t1[0] - centre[0])
        a2 = math.atan2(t2[1] - centre[1], t2[0] - centre[0])
        da = (a2 - a1 + math.pi) % (2 * math.pi) - math.pi
        ang = a1 + da * np.linspace(0.0, 1.0, arc_segments + 1)
        new = list(np.column_stack([centre[0] + size * np.cos(ang), centre[1] + size * np.sin(ang)]))
    return np.concatenate([poly[:i], np.array(new), poly[i + 1:]]), c + t * face


def _subdivide(poly, centre, radius_mm=40.0, piece_mm=1.0):
    """Split the edges of the closed ``poly`` near ``centre`` (within radius) into pieces <= piece_mm."""
    out = []
    k = len(poly)
    for j in range(k):
        a, b = poly[j], poly[(j + 1) % k]
        out.append(a)
        L = float(np.linalg.norm(b - a))
        near = min(np.linalg.norm(a - centre), np.linalg.norm(b - centre)) <= radius_mm + L
        if near and L > piece_mm:
            n = int(math.ceil(L / piece_mm))
            for f in np.arange(1, n) / n:
                q = a + f * (b - a)
                if np.linalg.norm(q - centre) <= radius_mm:
                    out.append(q)
    return np.array(out)


def _vertex_normals(poly):
    """(k, 2) outward unit normals at the vertices of a closed polygon (mean of the edge normals)."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.column_stack([e[:, 1], -e[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    if signed_area(poly) < 0:
        n = -n
    v = n + np.roll(n, 1, axis=0)
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)


def field_joint(
    sections: dict,
    T_world_joint,
    design_corners,
    a_id: str,
    b_id: str,
    length_mm: float,
    kind: str = "butt",
    seed: int = DEV_SEEDS[0],
    step_mm: float = 1.0,
    n_profiles: int = 101,
    artifacts: bool = True,
) -> "AsBuilt":  # noqa: F821
    """A field joint: the designed sections of A and B with every deviation of the family (module
    docstring), seeded by ``seed``.

    sections : {a_id: (k, 2), b_id: (j, 2)} closed designed sections, mm, in the joint frame's section
        plane (x_joint, y_joint), as for asbuilt.door_frame; T_world_joint (4, 4) the designed gap
        frame at s = 0; design_corners (4, 2) p1..p4; kind : the joint's kind ('lap' pivots B's twist
        on the root). step_mm : spacing of the mesh's sections along the joint. artifacts : False
        leaves the scan without spurious returns and dropouts.
    """
    from ..geometry.mesh import loft
    from .asbuilt.base import AsBuilt, _round_list  # the modules, not the package: its registry imports this one
    from .asbuilt.corners import _PolylineCorners

    from ..frames import check_pose

    T_joint = check_pose(T_world_joint, "T_world_joint")
    dc = np.asarray(design_corners, dtype=np.float64).reshape(4, 2)
    if a_id not in sections or b_id not in sections:
        raise GeometryError(f"field joint: sections must hold the workpieces '{a_id}' and '{b_id}'")
    if not (length_mm > 0 and step_mm > 0):
        raise ValueError("length_mm, step_mm: must be > 0")
    gap = float(np.linalg.norm(dc[2] - dc[0]))
    dev = draw_deviations(seed, gap, float(length_mm))
    centre0 = 0.5 * (dc[0] + dc[2])
    polys, applied = {}, []
    tc = dc.copy()  # the true corners: the designed (sharp) corners, carried by the workpieces' deviation
    for w, (oid, ci) in enumerate(((a_id, 0), (b_id, 2))):
        p = np.asarray(sections[oid], dtype=np.float64)
        if np.linalg.norm(p[0] - p[-1]) <= TOL.merge_mm:
            p = p[:-1]
        kind_e, size = dev.edges[w]
        p, face_end = _edge_corner(p, dc[ci], dc[ci + 1], kind_e, size)
        applied.append(bool(np.linalg.norm(face_end - dc[ci]) > 0))
        polys[oid] = _subdivide(p, centre0)
    n = int(math.ceil(length_mm / step_mm - 1e-9)) + 1
    s = np.linspace(0.0, float(length_mm), n)
    f = s / float(length_mm)
    lateral = _sines(dev.wander, s)
    dip = _sines(dev.dip, s)
    roll = np.radians(dev.roll0_deg + dev.roll1_deg * np.sin(2 * math.pi * s / dev.roll_wavelength_mm + dev.roll_phase))
    widen = dev.width_trend_mm * (f - 0.5) + _sines(dev.width, s)
    if kind == "lap":  # the upper plate lifts its far edge off the lower one, never into it
        twist = np.radians(abs(dev.twist_deg) * f)
        pivot = dc[3]
    else:
        twist = np.radians(dev.twist_deg * (f - 0.5))
        pivot = dc[2]
    R_roll, R_twist = rot2_batch_rad(roll), rot2_batch_rad(twist)

    def deviate(q, is_b):  # q (k, 2) design section coordinates -> (n, k, 2) as built
        q = np.broadcast_to(q, (n,) + q.shape)
        if is_b:
            q = np.einsum("nij,nkj->nki", R_twist, q - pivot) + pivot
            q = q + np.stack([widen, np.zeros(n)], -1)[:, None, :]
        q = np.einsum("nij,nkj->nki", R_roll, q - centre0) + centre0
        return q + np.stack([lateral, dip], -1)[:, None, :]

    # the believed-frame error, about the joint's middle, in the joint frame
    mid = np.array([centre0[0], centre0[1], 0.5 * float(length_mm)])
    E = rigid_about(dev.believed_error, mid)
    T = T_joint @ E
    meshes, world = {}, {}
    corners_local = []
    for w, oid in enumerate((a_id, b_id)):
        poly = polys[oid]
        amp, lu, ls, pu, ps = dev.waviness[w]
        # waviness along the normal, fading near every designed corner (they stay exact)
        dist = np.min(np.linalg.norm(poly[:, None, :] - dc[None], axis=2), axis=1)
        fade = np.clip((dist - 1.5) / 3.0, 0.0, 1.0) * (np.linalg.norm(poly - centre0, axis=1) <= 40.0)
        arclen = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
        wave = amp * fade[None, :] * np.sin(2 * math.pi * arclen[None, :] / lu + pu) * np.sin(2 * math.pi * s[:, None] / ls + ps)
        sec = deviate(poly, w == 1) + wave[..., None] * np.einsum("nij,kj->nki", R_roll, _vertex_normals(poly))
        local = np.concatenate([sec, np.broadcast_to(s[:, None, None], sec.shape[:2] + (1,))], axis=-1)
        world[oid] = transform_points(T, local.reshape(-1, 3)).reshape(local.shape)
        meshes[oid] = loft(world[oid])
        cl = deviate(tc[2 * w:2 * w + 2], w == 1)
        corners_local.append(np.concatenate([cl, np.broadcast_to(s[:, None, None], (n, 2, 1))], axis=-1))
    cl = np.concatenate(corners_local, axis=1)  # (n, 4, 3)
    if kind == "lap":  # p1 from the seam (joint.perceive.lap_seam_corners): on A's face, from B's edge
        cl = lap_seam_truth(cl)
    corners = transform_points(T, cl.reshape(-1, 3)).reshape(cl.shape)
    if kind != "lap" and np.any(np.einsum("nj,j->n", cl[:, 2, :2] - cl[:, 0, :2], dc[2] - dc[0]) <= 0):
        raise GeometryError(f"field joint seed {seed}: the workpieces close the gap; pick another seed")
    T_path = rigid_about(dev.path_error, mid)
    extra = {"deviations": dev.to_json(), "edges_applied": applied,
             "path_error": _round_list(T_path), "believed_error": _round_list(E)}
    if artifacts:
        extra["scan_artifacts"] = {k: list(v) if isinstance(v, tuple) else v for k, v in SCAN_ARTIFACTS.items()}
    return AsBuilt(
        name="field",
        generator="field",
        params={"sections": {k: _round_list(v) for k, v in sections.items()}, "T_world_joint": _round_list(T_joint),
                "design_corners": _round_list(dc), "a_id": a_id, "b_id": b_id, "length_mm": float(length_mm),
                "kind": kind, "seed": int(seed), "step_mm": float(step_mm), "n_profiles": int(n_profiles),
                "artifacts": bool(artifacts)},
        meshes=meshes,
        roles={a_id: "workpiece", b_id: "workpiece"},
        T_world_joint=T_joint,
        length_mm=float(length_mm),
        design_corners=dc,
        stations_mm=np.linspace(0.0, float(length_mm), int(n_profiles)),
        object_poses={a_id: T_joint @ E @ np.linalg.inv(T_joint)},
        extra=extra,
        _curves=_PolylineCorners(corners),
    )


def lap_seam_truth(corners) -> np.ndarray:
    """(n, 4, k) true lap corners with p2 = B's edge (p4) on A's face and p1 at the original
    |p1 - p2| from it along A's face (the lap definition of docs/metadata.md); k = 2 or 3, the face
    direction taken from the given p1 - p2 (both on A's face)."""
    c = np.array(corners, dtype=np.float64, copy=True)
    u = c[:, 0] - c[:, 1]
    d = np.linalg.norm(u, axis=1, keepdims=True)
    u = u / d
    rel = c[:, 3] - c[:, 1]
    root = c[:, 1] + np.einsum("ni,ni->n", rel, u)[:, None] * u  # p4 projected on A's face line
    c[:, 1] = root
    c[:, 0] = root + d * u
    return c


def path_off_design(plan, ab):
    """The collection plan ``plan`` with its poses moved by the as-built's path error (extra
    'path_error', a (4, 4) in the designed joint frame): the recorded path is no longer parallel to
    the designed joint; the sensor is where it records it is (poses_true moves alike)."""
    T = np.asarray(ab.extra["path_error"], dtype=np.float64)
    Tj = ab.T_world_joint
    W = Tj @ T @ np.linalg.inv(Tj)
    return replace(plan, poses=np.einsum("ij,pjk->pik", W, plan.poses), poses_true=np.einsum("ij,pjk->pik", W, plan.poses_true))


def with_scan_artifacts(sim, params: dict, seed: int):
    """``sim`` (a SimulatedScan) with spurious returns and short dropouts (SCAN_ARTIFACTS' keys).

    A spurious return is a ghost on the beam of a real return, ``spurious_mm`` in front of or behind
    it (label -1, kind OUTLIER); a dropout removes the points of one profile within a stretch of
    ``dropout_mm`` of the laser line. Seeded by ``seed`` (its own stream, after the simulation's).
    """
    from .simulate import OUTLIER

    rng = np.random.default_rng([int(seed), 77])
    scan = sim.scan
    P = scan.n_profiles
    pts_out, lab_out, kind_out, counts = [], [], [], []
    lab_all = scan.labels if scan.labels is not None else np.zeros(scan.n_points, np.int64)
    n_spur = n_drop = 0
    for i in range(P):
        a, b = int(scan.offsets[i]), int(scan.offsets[i + 1])
        p, lab, kd = scan.points[a:b], lab_all[a:b], sim.kinds[a:b]
        keep = np.ones(len(p), dtype=bool)
        if len(p) and rng.random() < params["dropout_probability"]:
            xc = p[int(rng.integers(len(p))), 0]
            half = 0.5 * rng.uniform(*params["dropout_mm"])
            keep = np.abs(p[:, 0] - xc) > half
            n_drop += 1
        p, lab, kd = p[keep], lab[keep], kd[keep]
        k = int(rng.poisson(params["spurious_per_profile"])) if len(p) else 0
        if k:
            j = rng.integers(len(p), size=k)
            r = np.hypot(p[j, 0], p[j, 1])
            dr = rng.uniform(*params["spurious_mm"], size=k) * rng.choice([-1.0, 1.0], size=k)
            ghost = p[j] * ((r + dr) / r)[:, None]
            p = np.vstack([p, ghost])
            lab = np.concatenate([lab, np.full(k, -1, np.int64)])
            kd = np.concatenate([kd, np.full(k, OUTLIER, np.int8)])
            order = np.argsort(np.arctan2(p[:, 0], p[:, 1]), kind="stable")
            p, lab, kd = p[order], lab[order], kd[order]
            n_spur += k
        pts_out.append(p)
        lab_out.append(lab)
        kind_out.append(kd)
        counts.append(len(p))
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    meta = dict(scan.meta)
    meta["simulation"] = {**(meta.get("simulation") or {}), "artifacts": {**params, "spurious": n_spur, "dropouts": n_drop}}
    new = replace(scan, points=np.vstack(pts_out) if pts_out else np.zeros((0, 2)), offsets=offsets, meta=meta,
                  labels=np.concatenate(lab_out) if lab_out else np.zeros(0, np.int64))
    return replace(sim, scan=new, kinds=np.concatenate(kind_out) if kind_out else np.zeros(0, np.int8))


def random_world_pose(seed: int, span_mm: float = 5000.0) -> np.ndarray:
    """(4, 4) a seeded random pose: a uniformly random rotation and a translation within +-span_mm."""
    rng = np.random.default_rng([int(seed), 4242])
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return make_pose(R, rng.uniform(-span_mm, span_mm, size=3))


def moved_scene(scene, T):
    """A copy of the design ``scene`` moved rigidly by ``T`` (4, 4): every object and joint."""
    T = np.asarray(T, dtype=np.float64)
    objects = {k: replace(o, vertices=transform_points(T, o.vertices), T_world_object=T @ o.T_world_object)
               for k, o in scene.objects.items()}
    joints = {k: replace(j, T_world_joint=T @ j.T_world_joint) for k, j in scene.joints.items()}
    return replace(scene, objects=objects, joints=joints)


def stretched_scene(scene, length_mm: float):
    """A copy of a one-joint design ``scene`` whose objects and joint are stretched along the joint
    to ``length_mm`` (a long joint of the same section, for the scale figure)."""
    joint = scene.only_joint()
    Tj = joint.T_world_joint
    k = float(length_mm) / float(joint.length_mm)
    S = Tj @ np.diag([1.0, 1.0, k, 1.0]) @ np.linalg.inv(Tj)
    objects = {key: replace(o, vertices=transform_points(S, o.vertices)) for key, o in scene.objects.items()}
    return replace(scene, objects=objects, joints={joint.id: replace(joint, length_mm=float(length_mm))})
