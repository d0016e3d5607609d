"""The arbitrary object of seed 3.6.1.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import math

import numpy as np

from ...frames import check_pose, frame_from_axes, make_pose, rot_y, transform_points
from ...geometry.mesh import loft
from .base import AsBuilt, _round_list
from .mesh import _box


def _arc(centre, radius, a0_deg, a1_deg, chord_tol_mm):
    """Points on a circular arc from angle a0 to a1 (deg, CCW if a1 > a0), end points excluded."""
    sweep = abs(math.radians(a1_deg - a0_deg))
    dmax = 2.0 * math.acos(max(-1.0, 1.0 - chord_tol_mm / radius))
    n = max(2, int(math.ceil(sweep / dmax)))
    a = np.radians(np.linspace(a0_deg, a1_deg, n + 1)[1:-1])
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])


def arbitrary_object_profile(chord_tol_mm: float = 0.05) -> np.ndarray:
    """The cross-section of the arbitrary object, (k, 2) mm, CCW, in the object's (x, z) plane.

    Fig 3.9 is not in the text; this is an equivalent: 300 x 200 mm bounding rectangle, centred on
    the origin, with a V notch in the bottom edge (convex-concave corners), a semicircular R40
    bulge on the right side (convex curve), a R60 semicircular bite out of the top edge (concave
    curve) and a 40 x 60 mm rectangular step cut from the left side. Nothing is symmetric, so the
    object's pose is unique. Arcs are sampled to ``chord_tol_mm``.
    """
    pts = [[-150.0, -100.0], [-40.0, -100.0], [0.0, -60.0], [40.0, -100.0], [150.0, -100.0], [150.0, 0.0]]
    pts += _arc((150.0, 40.0), 40.0, -90.0, 90.0, chord_tol_mm).tolist()  # bulge outwards (+x)
    pts += [[150.0, 80.0], [150.0, 100.0], [60.0, 100.0]]
    pts += _arc((0.0, 100.0), 60.0, 0.0, -180.0, chord_tol_mm).tolist()  # bite into the top (clockwise)
    pts += [[-60.0, 100.0], [-150.0, 100.0], [-150.0, 40.0], [-110.0, 40.0], [-110.0, -20.0], [-150.0, -20.0]]
    return np.array(pts)


ARBITRARY_OBJECT_POSES = ((0.0, 700.0, 0.0), (-150.0, 750.0, 30.0), (120.0, 620.0, -50.0), (40.0, 850.0, 110.0))
"""Four in-plane poses (x mm, z mm, theta deg) of the arbitrary object in the sensor frame: all
inside a Hokuyo's +-45 deg window and in front of the background board (our choice)."""


def arbitrary_object(
    pose=0,
    T_world_sensor=None,
    thickness_mm: float = 25.0,
    board_distance_mm: float = 1100.0,
    object_id: str = "object",
    background_id: str = "background",
    table_id: str = "table",
) -> AsBuilt:
    """The arbitrary single object of seed 3.6.1 at one of four poses (or any pose).

    pose : index into ARBITRARY_OBJECT_POSES or (x, z, theta) mm / deg in the sensor's scan plane.
    T_world_sensor : (4, 4) default: the sensor on the table at world z = thickness / 2, beam along
        world +y, laser line along world +x (so the scan plane is horizontal, mid-thickness).
    The object (25 mm foam board cut to :func:`arbitrary_object_profile`) lies flat on a table
    (top at world z = 0); a 19 mm wooden board stands behind it, its front face
    ``board_distance_mm`` from the sensor. Truth: the object's pose (T_world_object and the
    in-plane x, z, theta); there is no joint.
    """
    if isinstance(pose, (int, np.integer)):
        if not 0 <= pose < len(ARBITRARY_OBJECT_POSES):
            raise ValueError(f"pose: index must be 0..{len(ARBITRARY_OBJECT_POSES) - 1}, got {pose}")
        pose = ARBITRARY_OBJECT_POSES[pose]
    x, z, theta = (float(v) for v in pose)
    if T_world_sensor is None:
        T_ws = frame_from_axes([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5 * thickness_mm])
    else:
        T_ws = check_pose(T_world_sensor, "T_world_sensor")
    T_so = make_pose(rot_y(-theta), [x, 0.0, z])
    T_wo = T_ws @ T_so
    prof = arbitrary_object_profile()
    h = 0.5 * thickness_mm
    secs = np.stack([np.column_stack([prof[:, 0], np.full(len(prof), y), prof[:, 1]]) for y in (-h, h)])
    v, f = loft(secs)
    meshes = {object_id: (transform_points(T_wo, v), f)}
    # the background board: 19 mm thick, 1600 wide, 300 high standing on the table (sensor +y is
    # down, the table top at y = +h), its front face at sensor z = board_distance_mm
    T_board = T_ws @ make_pose(t=[0.0, h - 150.0, board_distance_mm + 9.5])
    meshes[background_id] = _box(T_board, [1600.0, 300.0, 19.0])
    # the table under the object: in the sensor frame +y is down, the table top is at y = +h
    T_table = T_ws @ make_pose(t=[0.0, h + 15.0, 0.5 * board_distance_mm])
    meshes[table_id] = _box(T_table, [1800.0, 30.0, board_distance_mm + 400.0])
    return AsBuilt(
        name="arbitrary-object",
        generator="arbitrary-object",
        params={
            "pose": [x, z, theta],
            "T_world_sensor": _round_list(T_ws),
            "thickness_mm": thickness_mm,
            "board_distance_mm": board_distance_mm,
            "object_id": object_id,
            "background_id": background_id,
            "table_id": table_id,
        },
        meshes=meshes,
        roles={object_id: "workpiece", background_id: "background", table_id: "background"},
        T_world_joint=None,
        length_mm=0.0,
        design_corners=None,
        stations_mm=np.zeros(0),
        object_poses={object_id: T_wo},
        T_world_sensor=T_ws,
    )
