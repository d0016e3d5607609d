"""Per-frame kinematic chain: site <- camera <- stick marker <- bucket angle source -> teeth.

Per frame (one image per camera of the rig, plus the cable potentiometer's stroke when that is the
bucket angle source):
1. detect tags in every camera image and estimate every rig marker's pose (PnP on all corners,
   ambiguity resolved with the previous frame's pose of the same marker in the same camera);
2. site pose of each camera: surveyed (tripod, ``site_xyzabc``), or for a cabin cluster
   T_site_cluster = T_site_sentinel inv(T_camera_sentinel) inv(T_cluster_camera) from the
   best-seen sentinel (section 2.4.1, Fig 2.10);
3. the stick marker's pose from the camera that sees it with the smallest rotation uncertainty;
4. the bucket input u: the stroke (cable potentiometer), or the key / rotary marker's turn
   relative to the stick marker seen by the same camera;
5. T_site_tooth = T_site_camera T_camera_stickmarker M(u), M the generalized mapping;
6. tooth position covariance (3, 3) mm^2 from the stick marker's pose covariance, the input's
   sigma, and the camera's survey and focal-length sigmas (first order); grade deviation and
   nearest utility from the site model.

Frame statuses (never a wrong pose): ok; unreadable_image (no camera image could be read);
no_site_reference (cluster cameras and no sentinel in view); no_stick_marker (out of view or
occluded); no_bucket_input (no stroke reading, or key/rotary marker not seen); input_out_of_range
(outside the calibrated sweep). The rig must have a calibrated mapping (RigFileError otherwise).

Example::

    tracker = Tracker(load_rig("rig.json"), load_site("ifc_samples/sites/trench_site.ifc"))
    results = [tracker.step(fi) for fi in frames]   # the track command: localize/commands.py
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..frames import invert
from .camera import read_gray
from .errors import ImageError, RigFileError
from .pose import PoseOptions, estimate_marker_pose, point_covariance
from .rig import Rig
from .site import SiteModel, SiteOptions, query_site
from .tags import DetectorOptions, detect_tags


@dataclass(frozen=True)
class TrackOptions:
    """Detector, PnP and site settings of the per-frame chain (each with its own documented defaults).

    stills: the frames are unrelated still images, not a sequence: no marker pose is resolved by the
    previous frame's (default False: frames in order, as from a video).
    """

    detector: DetectorOptions = DetectorOptions()
    pose: PoseOptions = PoseOptions()
    site: SiteOptions = SiteOptions()
    stills: bool = False


@dataclass(frozen=True)
class FrameInput:
    """One frame: images per camera name (path or (h, w) uint8 array) and the stroke reading (mm) if any."""

    frame: int
    images: dict
    stroke_mm: float | None = None


@dataclass(frozen=True)
class FrameResult:
    """Result of one frame. T_site_tooth (4, 4) mm and cov_mm2 (3, 3) only when status is 'ok'."""

    frame: int
    status: str
    T_site_tooth: np.ndarray | None = None
    cov_mm2: np.ndarray | None = None
    camera: str = ""
    input: float = float("nan")
    site: object = None
    ambiguous: bool = False
    markers_seen: tuple = ()
    marker_poses: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Tracker:
    """Runs the chain frame after frame, keeping each marker's last pose per camera as the prior."""

    def __init__(self, rig: Rig, site: SiteModel | None = None, options: TrackOptions = TrackOptions(), require_mapping: bool = True):
        if require_mapping and rig.mapping is None:
            raise RigFileError(f"{rig.path}: bucket_angle.mapping is missing; calibrate the generalized mapping first")
        self.rig, self.site, self.options = rig, site, options
        self.prior: dict = {}

    def observe(self, fi: FrameInput) -> tuple[dict, int]:
        """Marker poses of one frame: {(camera, marker): MarkerPose ok} and how many images were readable."""
        obs, readable = {}, 0
        for c in self.rig.cameras:
            img = fi.images.get(c.name)
            if img is None:
                continue
            try:
                gray = read_gray(img) if isinstance(img, (str, Path)) else np.asarray(img)
                if gray.shape != (c.camera.height, c.camera.width):
                    raise ImageError(f"frame {fi.frame}, camera {c.name}: image is {gray.shape[1]}x{gray.shape[0]}, the camera {c.camera.width}x{c.camera.height}")
            except ImageError:
                continue
            readable += 1
            dets = detect_tags(gray, self.options.detector)
            for rm in self.rig.markers:
                key = (c.name, rm.name)
                prior = None if self.options.stills else self.prior.get(key)
                mp = estimate_marker_pose(dets, rm.marker, c.camera, self.options.pose, prior=prior)
                if mp.ok:
                    obs[key] = mp
                    self.prior[key] = mp.T_camera_marker
                else:
                    self.prior.pop(key, None)
        return obs, readable

    def camera_site_poses(self, obs) -> dict:
        """{camera name: T_site_camera} for tripod cameras, and cluster cameras when a sentinel is seen."""
        T = {c.name: c.T_site_camera for c in self.rig.cameras if c.T_site_camera is not None}
        if self.rig.uses_cluster:
            best = None
            for c in self.rig.cameras:
                if c.T_cluster_camera is None:
                    continue
                for s in self.rig.markers_with("sentinel"):
                    mp = obs.get((c.name, s.name))
                    if mp is None:
                        continue
                    score = float(np.trace(mp.covariance[:3, :3]))
                    if best is None or score < best[0]:
                        best = (score, s.T_site_marker @ invert(mp.T_camera_marker) @ invert(c.T_cluster_camera))
            if best is not None:
                for c in self.rig.cameras:
                    if c.T_cluster_camera is not None:
                        T[c.name] = best[1] @ c.T_cluster_camera
        return T

    def step(self, fi: FrameInput) -> FrameResult:
        rig = self.rig
        obs, readable = self.observe(fi)
        seen = tuple(sorted({m for _, m in obs}))
        if readable == 0:
            return FrameResult(fi.frame, "unreadable_image")
        site_T = self.camera_site_poses(obs)
        stick = rig.marker("stick")
        cands = [(c, obs[(c, stick.name)]) for c in site_T if (c, stick.name) in obs]
        if not cands:
            in_view = any(m == stick.name for _, m in obs)
            return FrameResult(fi.frame, "no_site_reference" if in_view else "no_stick_marker", markers_seen=seen)
        cam, mp = min(cands, key=lambda cm: float(np.trace(cm[1].covariance[3:, 3:])))
        if rig.mapping is None:
            return FrameResult(fi.frame, "no_mapping", markers_seen=seen)
        R_cs = mp.T_camera_marker[:3, :3]
        if rig.source == "cable_potentiometer":
            u = fi.stroke_mm
            if u is None or not math.isfinite(u):
                return FrameResult(fi.frame, "no_bucket_input", camera=cam, markers_seen=seen)
            var_u = rig.sigma_input**2
        else:
            im = rig.marker("key" if rig.source == "key_marker" else "rotary")
            mk = obs.get((cam, im.name))
            if mk is None:
                return FrameResult(fi.frame, "no_bucket_input", camera=cam, markers_seen=seen)
            u = rig.input_marker.read(invert(mp.T_camera_marker) @ mk.T_camera_marker)
            a = R_cs @ rig.input_marker.turn.axis
            var_u = rig.sigma_input**2 + float(a @ mp.covariance[3:, 3:] @ a + a @ mk.covariance[3:, 3:] @ a)
        if not rig.mapping.in_range(u):
            return FrameResult(fi.frame, "input_out_of_range", camera=cam, input=float(u), markers_seen=seen)
        T_st = rig.mapping.T_at(u)
        T_site_tooth = site_T[cam] @ mp.T_camera_marker @ T_st
        h = 1e-3 * max(1.0, abs(rig.mapping.u_range[1] - rig.mapping.u_range[0]))
        dpdu = (rig.mapping.T_at(u + h)[:3, 3] - rig.mapping.T_at(u - h)[:3, 3]) / (2 * h)
        C_cam = point_covariance(mp, T_st[:3, 3]) + var_u * np.outer(R_cs @ dpdu, R_cs @ dpdu)
        rc = next(c for c in rig.cameras if c.name == cam)
        q_cam = mp.T_camera_marker[:3, :3] @ T_st[:3, 3] + mp.T_camera_marker[:3, 3]
        if rc.focal_sigma_pct:
            # a focal-length error scales the estimated depth (and distance) of everything seen
            C_cam = C_cam + (rc.focal_sigma_pct / 100.0) ** 2 * np.outer(q_cam, q_cam)
        R_sc = site_T[cam][:3, :3]
        C_site = R_sc @ C_cam @ R_sc.T
        if rc.survey_sigma_mm or rc.survey_sigma_deg:
            lever = R_sc @ q_cam
            S = np.array([[0.0, -lever[2], lever[1]], [lever[2], 0.0, -lever[0]], [-lever[1], lever[0], 0.0]])
            C_site = C_site + rc.survey_sigma_mm**2 * np.eye(3) + np.radians(rc.survey_sigma_deg) ** 2 * (S @ S.T)
        q = query_site(self.site, T_site_tooth[:3, 3], self.options.site) if self.site is not None else None
        return FrameResult(fi.frame, "ok", T_site_tooth, C_site, cam, float(u), q, mp.ambiguous, seen,
                           {k: v.T_camera_marker for k, v in obs.items()})


def mapping_from_frames(rig: Rig, frames, options: TrackOptions = TrackOptions(), knots: int | None = None):
    """Fit the generalized mapping from a bucket sweep (an iterable of FrameInput in sweep order).

    Per frame: T_stickmarker_tooth = inv(T_cam_stick) T_cam_bucket T_bucketmarker_tooth (one camera
    seeing both), and the input: the stroke, or the key / rotary marker's pose relative to the stick
    marker. Frames where a needed marker or reading is missing (or a tag is occluded) are skipped.
    knots: interior knots of the spline; None picks min(10, frames used // 2 - 4). Returns
    (GeneralizedMapping, RotaryInput or None, number of frames used).
    """
    from .errors import CalibrationError
    from .mapping import fit_mapping, fit_rotary_input

    bucket = rig.marker("bucket")
    if bucket is None:
        raise RigFileError(f"{rig.path}: calibrating the mapping needs a marker with role 'bucket' (and its tooth_xyzabc)")
    stick = rig.marker("stick")
    inp = None if rig.source == "cable_potentiometer" else rig.marker("key" if rig.source == "key_marker" else "rotary")
    tr = Tracker(rig, None, options, require_mapping=False)
    us, Ts, Tin = [], [], []
    for fi in frames:
        obs, _ = tr.observe(fi)
        for c in rig.cameras:
            s, b = obs.get((c.name, stick.name)), obs.get((c.name, bucket.name))
            if s is None or b is None:
                continue
            T_s = invert(s.T_camera_marker)
            if inp is None:
                if fi.stroke_mm is None or not math.isfinite(fi.stroke_mm):
                    continue
                us.append(fi.stroke_mm)
            else:
                k = obs.get((c.name, inp.name))
                if k is None:
                    continue
                Tin.append(T_s @ k.T_camera_marker)
                us.append(0.0)  # read from the fitted input axis below
            Ts.append(T_s @ b.T_camera_marker @ bucket.T_marker_tooth)
            break
    if len(Ts) < 8:
        raise CalibrationError(f"mapping calibration: stick and bucket markers seen together in {len(Ts)} frames, need at least 8")
    rot = None
    if inp is not None:
        rot, us = fit_rotary_input(np.array(Tin))
    name = {"cable_potentiometer": "stroke_mm", "key_marker": "key_deg", "rotary_marker": "rotary_deg"}[rig.source]
    if knots is None:
        knots = max(1, min(10, len(Ts) // 2 - 4))
    m = fit_mapping(np.asarray(us, float), np.array(Ts), knots=knots, input_name=name)
    return m, rot, len(Ts)
