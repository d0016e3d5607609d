"""Rig configuration: cameras (intrinsics and mounting), markers (ids, sizes, roles, mounting),
machine dimensions, and the bucket angle source with its mapping. JSON, validated on load.

Format ``bimadapt-rig`` version 1 (docs/localize.md has the full description)::

    {
      "format": "bimadapt-rig", "version": 1,
      "cameras": [{"name": "tripod", "camera": {"preset": "firefly_mv_6mm"} | {...intrinsics} | "camera.json",
                   "site_xyzabc": [x, y, z, rx, ry, rz],          # a tripod over a surveyed benchmark
                   "survey_sigma_mm": 0, "survey_sigma_deg": 0, "focal_sigma_pct": 0}   # optional 1-sigmas
                  | {"name": "c1", "camera": ..., "cluster_xyzabc": [...]}],   # cabin cluster member
      "markers": [{"name": "stick", "role": "stick", "id": 3, "size_mm": 584.0},
                  {"name": "s1", "role": "sentinel", "id": 40, "size_mm": 584.0, "site_xyzabc": [...]},
                  {"name": "key", "role": "key", ...}, {"name": "rotary", "role": "rotary", ...},
                  {"name": "bucket", "role": "bucket", ..., "tooth_xyzabc": [...]}],
      "machine": {"preset": "backhoe_430e", ...overrides},
      "bucket_angle": {"source": "cable_potentiometer" | "key_marker" | "rotary_marker",
                       "sigma": 0.1, "mapping": "mapping.json" | {...} | null}
    }

Poses are x, y, z in mm and fixed-axis XYZ angles in deg (the project's conventions). ``site_xyzabc`` of a camera
is T_site_camera (OpenCV camera axes); of a sentinel, T_site_marker; ``tooth_xyzabc`` of the bucket
marker is T_bucketmarker_tooth. A marker is one tag (``id``) or a board (``ids``, ``columns``,
``size_mm``, ``gap_mm``) or an explicit layout (``tags``), see tags.marker_from_dict.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..frames import pose_from_xyzabc, pose_to_xyzabc
from ..jsonio import read_json
from .camera import Camera, camera_from_dict, load_camera
from .errors import BimAdaptError, RigFileError
from .machine import BACKHOE_430E, MachineDims, machine_from_dict
from .mapping import GeneralizedMapping, RotaryInput, Turn, mapping_from_dict
from .tags import Marker, marker_from_dict

RIG_FORMAT = "bimadapt-rig"
RIG_VERSION = 1
ROLES = ("stick", "key", "rotary", "bucket", "sentinel")
SOURCES = {"cable_potentiometer": ("stroke_mm", None), "key_marker": ("key_deg", "key"), "rotary_marker": ("rotary_deg", "rotary")}


@dataclass(frozen=True)
class RigCamera:
    """A camera of the rig: intrinsics, and T_site_camera (tripod) or T_cluster_camera (cabin cluster).

    survey_sigma_mm / survey_sigma_deg: 1-sigma of the camera's surveyed (or cluster) pose, and
    focal_sigma_pct: of its calibrated focal length; all default 0 and enter the tooth covariance.
    """

    name: str
    camera: Camera
    T_site_camera: np.ndarray | None = None
    T_cluster_camera: np.ndarray | None = None
    survey_sigma_mm: float = 0.0
    survey_sigma_deg: float = 0.0
    focal_sigma_pct: float = 0.0


@dataclass(frozen=True)
class RigMarker:
    """A marker of the rig with its role; T_site_marker for sentinels, T_marker_tooth for the bucket marker."""

    marker: Marker
    role: str
    T_site_marker: np.ndarray | None = None
    T_marker_tooth: np.ndarray | None = None

    @property
    def name(self) -> str:
        return self.marker.name


@dataclass(frozen=True)
class Rig:
    """A validated rig. mapping / input_marker are None until the generalized mapping is calibrated."""

    cameras: tuple[RigCamera, ...]
    markers: tuple[RigMarker, ...]
    machine: MachineDims
    source: str
    sigma_input: float
    mapping: GeneralizedMapping | None = None
    input_marker: RotaryInput | None = None
    path: str = ""

    def marker(self, role: str) -> RigMarker | None:
        for m in self.markers:
            if m.role == role:
                return m
        return None

    def markers_with(self, role: str) -> list[RigMarker]:
        return [m for m in self.markers if m.role == role]

    @property
    def uses_cluster(self) -> bool:
        return any(c.T_cluster_camera is not None for c in self.cameras)


def _pose(v, where: str) -> np.ndarray:
    try:
        vals = [float(x) for x in v]
    except (TypeError, ValueError):
        raise RigFileError(f"{where}: expected [x, y, z, rx, ry, rz] (mm, deg)") from None
    if len(vals) != 6 or not all(np.isfinite(vals)):
        raise RigFileError(f"{where}: expected 6 finite numbers [x, y, z, rx, ry, rz] (mm, deg)")
    return pose_from_xyzabc(*vals)


def rig_from_dict(d: dict, source: str = "rig", base_dir: Path | None = None) -> Rig:
    """Validate and build a Rig; RigFileError names the field that is wrong or contradicts another."""
    if not isinstance(d, dict):
        raise RigFileError(f"{source}: a rig must be a JSON object")
    if d.get("format") != RIG_FORMAT or d.get("version") != RIG_VERSION:
        raise RigFileError(f"{source}: format/version must be {RIG_FORMAT!r}/{RIG_VERSION}, got {d.get('format')!r}/{d.get('version')!r}")
    base_dir = base_dir or Path(".")
    cams = []
    for k, c in enumerate(d.get("cameras") or []):
        where = f"{source}: cameras[{k}]"
        if not isinstance(c, dict) or "name" not in c or "camera" not in c:
            raise RigFileError(f"{where}: needs 'name' and 'camera'")
        try:
            spec = c["camera"]
            cam = load_camera(base_dir / spec) if isinstance(spec, str) else camera_from_dict(spec, where)
        except BimAdaptError as e:
            raise RigFileError(f"{where} ({c['name']}): {e}") from None
        has_site, has_cluster = "site_xyzabc" in c, "cluster_xyzabc" in c
        if has_site == has_cluster:
            raise RigFileError(f"{where} ({c['name']}): give exactly one of 'site_xyzabc' (tripod) and 'cluster_xyzabc' (cabin cluster)")
        try:
            sig = [float(c.get(k, 0.0)) for k in ("survey_sigma_mm", "survey_sigma_deg", "focal_sigma_pct")]
        except (TypeError, ValueError):
            raise RigFileError(f"{where} ({c['name']}): survey_sigma_mm, survey_sigma_deg and focal_sigma_pct must be numbers") from None
        if any(not np.isfinite(v) or v < 0 for v in sig):
            raise RigFileError(f"{where} ({c['name']}): sigmas must be finite and >= 0")
        cams.append(RigCamera(str(c["name"]), cam,
                              _pose(c["site_xyzabc"], f"{where}.site_xyzabc") if has_site else None,
                              _pose(c["cluster_xyzabc"], f"{where}.cluster_xyzabc") if has_cluster else None, *sig))
    if not cams:
        raise RigFileError(f"{source}: 'cameras' is empty")
    names = [c.name for c in cams]
    if len(set(names)) != len(names):
        raise RigFileError(f"{source}: camera names repeat ({names})")
    markers, seen_ids = [], {}
    for k, m in enumerate(d.get("markers") or []):
        where = f"{source}: markers[{k}]"
        try:
            mk = marker_from_dict(m, where)
        except BimAdaptError as e:
            raise RigFileError(str(e)) from None
        role = m.get("role")
        if role not in ROLES:
            raise RigFileError(f"{where} ({mk.name}): role must be one of {ROLES}, not {role!r}")
        for t in mk.tag_ids:
            if t in seen_ids:
                raise RigFileError(f"{where} ({mk.name}): tag id {t} is also in marker {seen_ids[t]!r}")
            seen_ids[t] = mk.name
        T_site = _pose(m["site_xyzabc"], f"{where}.site_xyzabc") if "site_xyzabc" in m else None
        T_tooth = _pose(m["tooth_xyzabc"], f"{where}.tooth_xyzabc") if "tooth_xyzabc" in m else None
        if role == "sentinel" and T_site is None:
            raise RigFileError(f"{where} ({mk.name}): a sentinel marker needs 'site_xyzabc'")
        if role != "sentinel" and T_site is not None:
            raise RigFileError(f"{where} ({mk.name}): only a sentinel marker is fixed to the site ('site_xyzabc' on a {role} marker)")
        if role == "bucket" and T_tooth is None:
            raise RigFileError(f"{where} ({mk.name}): the bucket marker needs 'tooth_xyzabc' (its surveyed offset to the teeth)")
        markers.append(RigMarker(mk, role, T_site, T_tooth))
    mnames = [m.name for m in markers]
    if len(set(mnames)) != len(mnames):
        raise RigFileError(f"{source}: marker names repeat ({mnames})")
    for role in ("stick", "key", "rotary", "bucket"):
        if sum(m.role == role for m in markers) > 1:
            raise RigFileError(f"{source}: more than one {role} marker")
    if not any(m.role == "stick" for m in markers):
        raise RigFileError(f"{source}: no marker with role 'stick'")
    if any(c.T_cluster_camera is not None for c in cams) and not any(m.role == "sentinel" for m in markers):
        raise RigFileError(f"{source}: cabin-cluster cameras need at least one sentinel marker to find the site")
    machine = machine_from_dict(d.get("machine", {"preset": "backhoe_430e"}), f"{source}: machine")
    ba = d.get("bucket_angle") or {}
    src = ba.get("source")
    if src not in SOURCES:
        raise RigFileError(f"{source}: bucket_angle.source must be one of {tuple(SOURCES)}, not {src!r}")
    input_name, needs_role = SOURCES[src]
    if needs_role and not any(m.role == needs_role for m in markers):
        raise RigFileError(f"{source}: bucket_angle.source {src!r} needs a marker with role {needs_role!r}")
    try:
        sigma = float(ba.get("sigma", 0.1 if src == "cable_potentiometer" else 0.0))
    except (TypeError, ValueError):
        raise RigFileError(f"{source}: bucket_angle.sigma must be a number") from None
    mapping, input_marker = None, None
    mp = ba.get("mapping")
    if mp is not None:
        where = f"{source}: bucket_angle.mapping"
        if isinstance(mp, str):
            said = f"{where}: cannot read {mp!r}".replace("{", "{{").replace("}", "}}")
            mp = read_json(base_dir / mp, RigFileError, missing=f"{said} (no such file)", unreadable=f"{said} ({{exc}})")
        mapping = mapping_from_dict(mp, where)
        if mapping.input_name != input_name:
            raise RigFileError(f"{where}: the mapping's input is {mapping.input_name!r} but bucket_angle.source {src!r} gives {input_name!r}")
        if needs_role:
            im = mp.get("input_marker")
            if im is None:
                raise RigFileError(f"{where}: a {src} mapping needs its 'input_marker' axis")
            input_marker = RotaryInput(Turn(np.asarray(im["axis"], float), np.asarray(im["point_mm"], float), np.asarray(im["T_ref"], float)))
    return Rig(tuple(cams), tuple(markers), machine, src, sigma, mapping, input_marker, source)


def load_rig(path) -> Rig:
    """Read and validate a rig JSON file; RigFileError on any fault."""
    path = Path(path)
    d = read_json(path, RigFileError, missing="{path}: rig file not found",
                  unreadable="{path}: not a readable JSON rig file ({exc})")
    return rig_from_dict(d, str(path), path.parent)


def rig_to_dict(rig: Rig, mapping_ref: str | dict | None = None) -> dict:
    """The file dict of a rig (cameras inline). mapping_ref: a path or dict to store as the mapping."""
    def xyz(T):
        return [round(v, 6) for v in pose_to_xyzabc(T)]

    cams = []
    for c in rig.cameras:
        e = {"name": c.name, "camera": {k: v for k, v in c.camera.to_dict().items() if k not in ("format", "version")}}
        if c.T_site_camera is not None:
            e["site_xyzabc"] = xyz(c.T_site_camera)
        else:
            e["cluster_xyzabc"] = xyz(c.T_cluster_camera)
        for k in ("survey_sigma_mm", "survey_sigma_deg", "focal_sigma_pct"):
            if getattr(c, k):
                e[k] = getattr(c, k)
        cams.append(e)
    marks = []
    for m in rig.markers:
        e = {**m.marker.to_dict(), "role": m.role}
        if m.T_site_marker is not None:
            e["site_xyzabc"] = xyz(m.T_site_marker)
        if m.T_marker_tooth is not None:
            e["tooth_xyzabc"] = xyz(m.T_marker_tooth)
        marks.append(e)
    mach = {"preset": "backhoe_430e"} if rig.machine == BACKHOE_430E else {"preset": "backhoe_430e", "name": rig.machine.name}
    return {"format": RIG_FORMAT, "version": RIG_VERSION, "cameras": cams, "markers": marks, "machine": mach,
            "bucket_angle": {"source": rig.source, "sigma": rig.sigma_input, "mapping": mapping_ref}}


def save_rig(rig: Rig, path, mapping_ref=None) -> None:
    write_text(path, json.dumps(rig_to_dict(rig, mapping_ref), indent=1) + "\n")
