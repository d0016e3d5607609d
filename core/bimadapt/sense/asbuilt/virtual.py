"""The randomized virtual joint of seed 3.6.2.1.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import GeometryError
from ...frames import frame_from_axes
from ...geometry.inplane import rot2_batch
from ...geometry.mesh import loft
from .base import AsBuilt
from .corners import _PolylineCorners
from .specimens import _square_design_corners


@dataclass(frozen=True)
class VirtualJointOptions:
    """The virtual square butt joint of seed 3.6.2.1; lengths mm, angles deg, sigmas 1-sigma.

    Designed: gap 25 (top corner to top corner), workpieces 25 thick and 200 wide, top faces at world
    z = height_mm, the joint along world +y; 83 slices 5 mm apart (at 2.5, 7.5, ... so the joint
    spans 0..415 mm); transition slices every 8 slices, 12 of them (nominal slice indices 0, 8, ...,
    88; those beyond the last slice only shape the interpolation). Deviations at each transition
    slice (seed's list): its slice index N(0, 1 slice) (rounded), the gap centre's lateral world-x
    N(0, 10) and vertical world-z N(0, 3) ("x-" and "y-position" in the slice plane), the b rotation
    about the joint axis N(0, 1), the gap width N(0, 25/3) (clipped at min_gap_mm: narrower gaps let
    the leaning inner walls of the two boards interpenetrate), the upper corner angle N(0, 3) (our
    reading: the opening line p1 -> p3 tilts about the gap centre relative to the workpieces, so
    one upper corner stands proud of the other), and per workpiece: the workpiece angle N(0, 1)
    (the workpiece tilts about its upper corner), the thickness N(0, 0.5) and the preparation
    angle N(0, 1) (the inner wall leans from square; positive leans away from the gap). The seed
    does not define these angles further; the readings are ours. Between transition slices every
    parameter is interpolated linearly over the slice index; the mesh is lofted through the slices.
    """

    gap_mm: float = 25.0
    thickness_mm: float = 25.0
    width_mm: float = 200.0
    height_mm: float = 50.0
    slice_spacing_mm: float = 5.0
    n_slices: int = 83
    transition_spacing: int = 8
    n_transitions: int = 12
    sigma_transition_slices: float = 1.0
    sigma_x_mm: float = 10.0
    sigma_z_mm: float = 3.0
    sigma_b_deg: float = 1.0
    sigma_gap_mm: float = 25.0 / 3.0
    sigma_corner_deg: float = 3.0
    sigma_workpiece_deg: float = 1.0
    sigma_thickness_mm: float = 0.5
    sigma_preparation_deg: float = 1.0
    min_gap_mm: float = 3.0

    @property
    def length_mm(self) -> float:
        return self.n_slices * self.slice_spacing_mm


def virtual_joint_deviations(seed: int = 0, options: VirtualJointOptions | None = None) -> dict:
    """The seeded deviations at the transition slices (seed 3.6.2.1), arrays of (n_transitions,).

    Keys: index (slice index, int), x_mm, z_mm, b_deg, gap_mm (absolute, clipped), corner_deg,
    workpiece_deg (n_transitions, 2) for A, B, thickness_mm (n_transitions, 2) absolute,
    preparation_deg (n_transitions, 2).
    """
    o = options or VirtualJointOptions()
    rng = np.random.default_rng(seed)
    m = o.n_transitions
    nominal = o.transition_spacing * np.arange(m)
    index = nominal + np.rint(rng.normal(0.0, o.sigma_transition_slices, m)).astype(int)
    index = np.maximum.accumulate(index)  # keep them ordered ...
    for i in range(1, m):  # ... and distinct
        index[i] = max(index[i], index[i - 1] + 1)
    return {
        "index": index,
        "x_mm": rng.normal(0.0, o.sigma_x_mm, m),
        "z_mm": rng.normal(0.0, o.sigma_z_mm, m),
        "b_deg": rng.normal(0.0, o.sigma_b_deg, m),
        "gap_mm": np.maximum(o.gap_mm + rng.normal(0.0, o.sigma_gap_mm, m), o.min_gap_mm),
        "corner_deg": rng.normal(0.0, o.sigma_corner_deg, m),
        "workpiece_deg": rng.normal(0.0, o.sigma_workpiece_deg, (m, 2)),
        "thickness_mm": o.thickness_mm + rng.normal(0.0, o.sigma_thickness_mm, (m, 2)),
        "preparation_deg": rng.normal(0.0, o.sigma_preparation_deg, (m, 2)),
    }


def _virtual_sections(p: dict, o: VirtualJointOptions):
    """Per-slice polygons of A and B, (n, 4, 2) each, in the section plane (x_joint, y_joint)."""
    centre = np.column_stack([-p["x_mm"], p["z_mm"]])  # x_joint = -x world, y_joint = z world - height
    half = 0.5 * p["gap_mm"]
    opening = (rot2_batch(p["b_deg"] + p["corner_deg"]) @ np.array([1.0, 0.0]))
    p1 = centre - half[:, None] * opening
    p3 = centre + half[:, None] * opening
    polys = []
    for w, (corner, outward, lean) in enumerate(((p1, -1.0, -1.0), (p3, 1.0, 1.0))):
        R = rot2_batch(p["b_deg"] + p["workpiece_deg"][:, w])
        along = R @ np.array([outward, 0.0])  # top face, away from the gap
        down = R @ np.array([0.0, -1.0])
        wall = (R @ rot2_batch(lean * p["preparation_deg"][:, w])) @ np.array([0.0, -1.0])
        t = p["thickness_mm"][:, w]
        inner_bottom = corner + wall * (t / np.cos(np.radians(p["preparation_deg"][:, w])))[:, None]
        outer_top = corner + o.width_mm * along
        outer_bottom = outer_top + t[:, None] * down
        polys.append(np.stack([corner, inner_bottom, outer_bottom, outer_top], axis=1))
    return polys[0], polys[1]


def virtual_joint(seed: int = 0, options: VirtualJointOptions | None = None, a_id: str = "A", b_id: str = "B") -> AsBuilt:
    """The randomized virtual square butt joint of seed 3.6.2.1 (see VirtualJointOptions).

    Workpiece A is the block at world x > 0 (x_joint < 0, since x_joint = n x g = -x world).
    Truth stations: the 83 slices. The corner edges of the mesh are the truth (exact).
    """
    o = options or VirtualJointOptions()
    dev = virtual_joint_deviations(seed, o)
    idx = np.arange(o.n_slices, dtype=np.float64)
    ti = dev["index"].astype(np.float64)
    per_slice = {}
    for k, v in dev.items():
        if k == "index":
            continue
        if v.ndim == 1:
            per_slice[k] = np.interp(idx, ti, v)
        else:
            per_slice[k] = np.column_stack([np.interp(idx, ti, v[:, j]) for j in range(v.shape[1])])
    stations = (idx + 0.5) * o.slice_spacing_mm
    # the end sections repeat the first and last slice so the mesh spans 0..length
    ext = np.concatenate([[0], np.arange(o.n_slices), [o.n_slices - 1]])
    ys = np.concatenate([[0.0], stations, [o.length_mm]])
    sec_a, sec_b = _virtual_sections({k: v[ext] for k, v in per_slice.items()}, o)

    def world(sec):  # (m, k, 2) section coords -> (m, k, 3) world
        return np.stack([-sec[..., 0], np.broadcast_to(ys[:, None], sec.shape[:2]), o.height_mm + sec[..., 1]], axis=-1)

    wa, wb = world(sec_a), world(sec_b)
    # the inner walls must not cross (x_joint = -x world: A's inner edge must stay left of B's)
    if np.any(-wa[:, :2, 0] >= -wb[:, :2, 0]):
        raise GeometryError(f"virtual joint seed {seed}: the workpieces interpenetrate; raise min_gap_mm or pick another seed")
    meshes = {a_id: loft(wa), b_id: loft(wb)}
    corners = np.stack([wa[:, 0], wa[:, 1], wb[:, 0], wb[:, 1]], axis=1)
    T_joint = frame_from_axes([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, o.height_mm])
    return AsBuilt(
        name="virtual-joint",
        generator="virtual-joint",
        params={"seed": seed, "a_id": a_id, "b_id": b_id, "options": {k: getattr(o, k) for k in o.__dataclass_fields__}},
        meshes=meshes,
        roles={a_id: "workpiece", b_id: "workpiece"},
        T_world_joint=T_joint,
        length_mm=o.length_mm,
        design_corners=_square_design_corners(o.gap_mm, o.thickness_mm),
        stations_mm=stations,
        extra={"transition_slices": {k: np.asarray(v).tolist() for k, v in dev.items()}},
        _curves=_PolylineCorners(corners),
    )
