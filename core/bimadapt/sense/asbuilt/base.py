"""The as-built: meshes by object id with their roles, the truth, and its JSON record.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import GeometryError
from ...frames import check_pose, invert, make_pose, pose_from_xyzabc
from .truth import JointTruth, _joint_truth


ROLES = ("workpiece", "background", "unexpected")


@dataclass(frozen=True, eq=False)
class AsBuilt:
    """An as-built scene and its ground truth, in the robot's frame (mm).

    name : the as-built's name (NAME.truth.json). generator : the generator that made it; params :
        its JSON-serialisable parameters (with drawn defaults filled in).
    meshes : id -> (vertices (V, 3) float mm, faces (F, 3) int), closed and watertight.
    roles : id -> 'workpiece' | 'background' | 'unexpected' (not in the design model).
    T_world_joint : (4, 4) the *designed* gap frame at s = 0 (stations run along its +z), or None
        for a scene without a joint. length_mm, design_corners (4, 2) (x, y) in that frame.
    stations_mm : (n,) the default stations of the truth table (the seed's profile spacing).
    object_poses : id -> (4, 4) true T_world_object where an object has a meaningful pose (a
        specimen's mount, the arbitrary object). T_world_sensor : (4, 4) the sensor pose of a
        single-scan scene (the arbitrary object), else None. extra : JSON-serialisable details.
    """

    name: str
    generator: str
    params: dict
    meshes: dict
    roles: dict
    T_world_joint: np.ndarray | None
    length_mm: float
    design_corners: np.ndarray | None
    stations_mm: np.ndarray
    object_poses: dict = field(default_factory=dict)
    T_world_sensor: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    modifiers: tuple = ()
    depth_to_width: float = 0.5
    _curves: object = None

    @property
    def has_joint(self) -> bool:
        return self._curves is not None and self.T_world_joint is not None

    def truth_at(self, stations_mm, depth_to_width: float | None = None) -> JointTruth:
        """The true joint at ``stations_mm`` (n,) mm along the designed joint (see JointTruth)."""
        if not self.has_joint:
            raise GeometryError(f"as-built '{self.name}': has no joint, so no joint truth")
        s = np.asarray(stations_mm, dtype=np.float64)
        if s.ndim != 1 or not np.all(np.isfinite(s)):
            raise ValueError(f"stations_mm: expected a finite (n,) array, got shape {s.shape}")
        return _joint_truth(self._curves, self.T_world_joint, s, depth_to_width or self.depth_to_width)

    def truth_on_poses(self, poses, depth_to_width: float | None = None) -> JointTruth:
        """The true joint cut by the scan planes (sensor x-z planes) of ``poses`` (P, 4, 4)
        T_world_sensor: for a path that is not normal to the designed joint. Stations are the
        emitters' projections on the designed joint's axis."""
        if not self.has_joint:
            raise GeometryError(f"as-built '{self.name}': has no joint, so no joint truth")
        T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        s = (T[:, :3, 3] - self.T_world_joint[:3, 3]) @ self.T_world_joint[:3, 2]
        return _joint_truth(self._curves, self.T_world_joint, s, depth_to_width or self.depth_to_width,
                            origins=T[:, :3, 3].copy(), normals=T[:, :3, 1].copy())

    @property
    def truth(self) -> JointTruth:
        """The true joint at the default stations."""
        return self.truth_at(self.stations_mm)

    def object_in_sensor_plane(self, object_id: str) -> dict:
        """In-plane pose (x, z mm, theta deg) of ``object_id`` in the sensor frame (docs/architecture.md).

        Also returns ``out_of_plane_deg``: how far the object's plane normal is from the sensor's +y
        (non-zero once a believed-pose error tilts the scene).
        """
        if self.T_world_sensor is None or object_id not in self.object_poses:
            raise GeometryError(f"as-built '{self.name}': no sensor pose or no pose of object '{object_id}'")
        T = invert(self.T_world_sensor) @ self.object_poses[object_id]
        x_axis = T[:3, 0]
        tilt = math.degrees(math.acos(float(np.clip(T[1, 1], -1.0, 1.0))))
        return {
            "x_mm": float(T[0, 3]),
            "z_mm": float(T[2, 3]),
            "theta_deg": math.degrees(math.atan2(x_axis[2], x_axis[0])),
            "out_of_plane_deg": tilt,
            "T_sensor_object": T.tolist(),
        }

    def trimesh(self, object_id: str):
        """The mesh of ``object_id`` as a trimesh.Trimesh (not re-processed)."""
        import trimesh

        v, f = self.meshes[object_id]
        return trimesh.Trimesh(vertices=v, faces=f, process=False)

    def to_json(self) -> dict:
        """The ground truth as a JSON-serialisable dict (NAME.truth.json)."""
        out = {
            "format": "bimadapt-truth",
            "version": 1,
            "units": "mm",
            "frame": "robot (the world as the robot believes it)",
            "name": self.name,
            "generator": self.generator,
            "params": self.params,
            "modifiers": list(self.modifiers),
            "objects": {
                k: {"role": self.roles[k], **({"T_world_object": self.object_poses[k].tolist()} if k in self.object_poses else {})}
                for k in sorted(self.meshes)
            },
            "extra": self.extra,
        }
        if self.T_world_joint is not None:
            out["design"] = {
                "T_world_joint": self.T_world_joint.tolist(),
                "length_mm": self.length_mm,
                "corners": None if self.design_corners is None else self.design_corners.tolist(),
            }
        if self.has_joint:
            out["joint"] = self.truth.to_json()
        if self.T_world_sensor is not None:
            out["T_world_sensor"] = self.T_world_sensor.tolist()
            out["object_in_sensor_plane"] = {k: self.object_in_sensor_plane(k) for k in sorted(self.object_poses)}
        return out

    def save(self, folder, name: str | None = None) -> tuple[Path, Path]:
        """Write NAME.truth.json and NAME.meshes.npz (vertices/<id>, faces/<id>) into ``folder``."""
        from ...atomic import atomic_path, write_text

        name = name or self.name
        folder = Path(folder)
        truth_path = folder / f"{name}.truth.json"
        mesh_path = folder / f"{name}.meshes.npz"
        arrays = {}
        for k, (v, f) in self.meshes.items():
            arrays[f"vertices/{k}"] = v
            arrays[f"faces/{k}"] = f
        arrays["meta"] = np.array(json.dumps({"format": "bimadapt-asbuilt-meshes", "version": 1, "units": "mm", "roles": self.roles}))
        with atomic_path(mesh_path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
        write_text(truth_path, json.dumps(self.to_json(), indent=1) + "\n")
        return truth_path, mesh_path


def _pose_param(mount, name: str) -> np.ndarray:
    """A pose given as (4, 4) or as (x, y, z, rx, ry, rz) mm / deg (fixed-axis XYZ)."""
    a = np.asarray(mount, dtype=np.float64)
    if a.shape == (6,):
        return pose_from_xyzabc(*a)
    if a.shape == (4, 4):
        return check_pose(a, name)
    raise ValueError(f"{name}: expected a (4, 4) pose or (x, y, z, rx, ry, rz), got shape {a.shape}")


def random_rigid_error(seed: int, position_mm: float, orientation_deg: float) -> np.ndarray:
    """A (4, 4) rigid error of exactly ``position_mm`` and ``orientation_deg``, seeded random directions."""
    rng = np.random.default_rng(seed)
    t = rng.normal(size=3)
    axis = rng.normal(size=3)
    t *= position_mm / np.linalg.norm(t)
    axis /= np.linalg.norm(axis)
    a = math.radians(orientation_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K
    return make_pose(R, t)


def _round_list(a, nd=9):
    return np.round(np.asarray(a, dtype=np.float64), nd).tolist()
