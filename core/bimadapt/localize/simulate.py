"""Simulated sites for tests, benchmarks and the ``simulate`` command: a backhoe in random poses seen
by a tripod camera, rendered with the default image model, with ground truth for every frame.

Scene (site frame, mm, z up; the sample site's trench runs along x): the machine stands at
``machine_site_xyzabc`` facing +x along the trench; the camera sits on a tripod 1.5 m above the ground
beside the cabin (section 2.4.5), aimed at the working area, its pose surveyed (known exactly).
Random poses: swing, boom, stick and stroke drawn uniformly in their ranges and kept when the
camera-to-teeth horizontal distance is within ``distance_mm`` (the dissertation's 3.7-6.1 m,
section 2.4.3), the stick marker (and the key / rotary marker) is whole in the image and faces the
camera at less than ``max_yaw_deg``. The calibration sweep moves only the bucket, at a fixed
boom/stick pose, with the temporary bucket marker mounted.

Example::

    sc = Scenario(SimulationOptions(marker="board", frames=5))
    rig = sc.rig(mapping=None)
    frame = sc.frame(0)        # SimFrame: image, stroke reading, truth
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..frames import invert, make_pose, pose_from_xyzabc, transform_points
from .camera import FIREFLY_MV_6MM, Camera, save_camera
from .machine import BACKHOE_430E, MachineDims, MachinePose, forward
from .render import DEFAULT_IMAGE_MODEL, LOW_LIGHT, MOTION_BLUR, ImageModel, render_markers
from .rig import Rig, RigCamera, RigMarker, save_rig
from .tags import MARKER_SIZES_MM, single_tag, stick_board

IMAGE_MODELS = {"default": DEFAULT_IMAGE_MODEL, "low_light": LOW_LIGHT, "motion_blur": MOTION_BLUR}


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_site_camera (4, 4) of an OpenCV camera at eye (3,) mm looking at target (3,) mm, image y down."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass(frozen=True)
class SimulationOptions:
    """A simulated sequence.

    marker: 'tag' (one 58.4 cm tag on the stick, as in the dissertation) or 'board' (tags.stick_board);
    source: bucket angle source; frames / calibration_frames: counts; image_model: name in
    IMAGE_MODELS; distance_mm: camera-to-teeth horizontal range; max_yaw_deg: stick marker yaw limit;
    sigma_stroke_mm: potentiometer noise (1-sigma); mapping_knots: interior knots of the fitted
    mapping (None: chosen from the frames used, see track.mapping_from_frames); checkerboards:
    views of a 9 x 6 / 30 mm checkerboard for calibrate-camera; machine_site_xyzabc: machine
    placement; camera_machine_mm: tripod camera position in the machine frame; aim_machine_mm: its aim point.
    """

    marker: str = "tag"
    source: str = "cable_potentiometer"
    frames: int = 20
    calibration_frames: int = 60
    image_model: str = "default"
    distance_mm: tuple[float, float] = (3700.0, 6100.0)
    max_yaw_deg: float = 70.0
    sigma_stroke_mm: float = 0.1
    seed: int = 0
    machine_site_xyzabc: tuple = (6000.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    camera_machine_mm: tuple = (2500.0, -4000.0, 1500.0)
    aim_machine_mm: tuple = (5200.0, 0.0, 800.0)
    swing_deg: tuple = (-25.0, 25.0)
    boom_deg: tuple = (-10.0, 45.0)
    stick_deg: tuple = (-140.0, -60.0)
    stroke_mm: tuple = (30.0, 680.0)
    mapping_knots: int | None = None
    checkerboards: int = 8


@dataclass(frozen=True)
class SimFrame:
    """One rendered frame: image (h, w) uint8, stroke reading (mm, noisy), and truth."""

    frame: int
    image: np.ndarray
    stroke_mm: float
    pose: MachinePose
    T_site_tooth: np.ndarray
    T_camera_markers: dict
    distance_mm: float
    yaw_deg: float


class Scenario:
    """Deterministic (seeded) generator of calibration sweeps and random-pose frames."""

    def __init__(self, options: SimulationOptions = SimulationOptions(), camera: Camera = FIREFLY_MV_6MM,
                 machine: MachineDims = BACKHOE_430E):
        if options.marker not in ("tag", "board"):
            raise ValueError(f"marker: 'tag' or 'board', not {options.marker!r}")
        if options.image_model not in IMAGE_MODELS:
            raise ValueError(f"image_model: one of {sorted(IMAGE_MODELS)}, not {options.image_model!r}")
        self.o, self.camera, self.machine = options, camera, machine
        self.model: ImageModel = IMAGE_MODELS[options.image_model]
        self.T_site_machine = pose_from_xyzabc(*options.machine_site_xyzabc)
        eye = transform_points(self.T_site_machine, [options.camera_machine_mm])[0]
        aim = transform_points(self.T_site_machine, [options.aim_machine_mm])[0]
        self.T_site_camera = look_at(eye, aim)
        big = MARKER_SIZES_MM["mapping_2_4_4"]
        self.markers = {
            "stick": single_tag("stick", 3, big) if options.marker == "tag" else stick_board("stick", 10),
            "key": single_tag("key", 4, 300.0),
            "rotary": single_tag("rotary", 5, 300.0),
            "bucket": single_tag("bucket", 6, MARKER_SIZES_MM["belt_2_4_3"]),
        }
        self.T_bucketmarker_tooth = invert(machine.mount("bucket").T) @ make_pose(t=[machine.tooth_mm, 0.0, 0.0])

    def used_markers(self, calibration: bool) -> list[str]:
        names = ["stick"]
        if self.o.source == "key_marker":
            names.append("key")
        if self.o.source == "rotary_marker":
            names.append("rotary")
        if calibration:
            names.append("bucket")
        return names

    def rig(self, mapping=None, input_marker=None) -> Rig:
        """The rig of this scenario (tripod camera with its surveyed pose)."""
        roles = {"stick": "stick", "key": "key", "rotary": "rotary", "bucket": "bucket"}
        ms = []
        for n in self.used_markers(calibration=True):
            ms.append(RigMarker(self.markers[n], roles[n], None, self.T_bucketmarker_tooth if n == "bucket" else None))
        sigma = self.o.sigma_stroke_mm if self.o.source == "cable_potentiometer" else 0.0
        return Rig((RigCamera("tripod", self.camera, self.T_site_camera),), tuple(ms), self.machine, self.o.source, sigma,
                   mapping, input_marker, "simulated rig")

    def _render(self, state, names, seed) -> tuple:
        T_cam_site = invert(self.T_site_camera)
        placements, poses = [], {}
        for n in names:
            T = T_cam_site @ self.T_site_machine @ state.T_machine[f"{n}_marker"]
            placements.append((self.markers[n], T))
            poses[n] = T
        shot = render_markers(self.camera, placements, self.model, rng=np.random.default_rng(seed))
        return shot, poses

    def _view_ok(self, state, names) -> tuple[bool, float, float]:
        T_cam_site = invert(self.T_site_camera)
        T_site_tooth = self.T_site_machine @ state.T_machine["tooth"]
        cam = self.T_site_camera[:3, 3]
        dist = float(np.hypot(*(T_site_tooth[:2, 3] - cam[:2])))
        yaw = 0.0
        for n in names:
            T = T_cam_site @ self.T_site_machine @ state.T_machine[f"{n}_marker"]
            view = -T[:3, 3] / np.linalg.norm(T[:3, 3])
            cosang = float(T[:3, 2] @ view)
            ang = float(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
            if n == "stick":
                yaw = ang
            if ang > self.o.max_yaw_deg:
                return False, dist, ang
            for t in self.markers[n].tags:
                P = transform_points(T, t.corners())
                if np.any(P[:, 2] < 500):
                    return False, dist, ang
                uv = self.camera.project(P)
                if np.any(uv < 8) or np.any(uv[:, 0] > self.camera.width - 9) or np.any(uv[:, 1] > self.camera.height - 9):
                    return False, dist, ang
        return True, dist, yaw

    def calibration_frames(self) -> list[SimFrame]:
        """The bucket sweep at a fixed boom/stick pose (bucket marker mounted), strokes evenly spread."""
        rng = np.random.default_rng(self.o.seed + 1000)
        out = []
        lo, hi = 5.0, self.machine.linkage.stroke_mm - 5.0
        for k, s in enumerate(np.linspace(lo, hi, self.o.calibration_frames)):
            pose = MachinePose(0.0, 25.0, -95.0, float(s))
            st = forward(self.machine, pose)
            shot, poses = self._render(st, self.used_markers(True), self.o.seed * 7919 + 100000 + k)
            reading = float(s + rng.normal(0.0, self.o.sigma_stroke_mm))
            out.append(SimFrame(k, shot.image, reading, pose, self.T_site_machine @ st.T_machine["tooth"], poses, float("nan"), float("nan")))
        return out

    def random_poses(self) -> list[tuple[MachinePose, float, float]]:
        """(pose, distance mm, stick marker yaw deg) for each frame, seeded."""
        rng = np.random.default_rng(self.o.seed)
        o, out = self.o, []
        names = self.used_markers(False)
        tries = 0
        while len(out) < o.frames:
            tries += 1
            if tries > 2000 * max(o.frames, 1):
                raise RuntimeError("simulation: no valid machine pose found; widen the ranges")
            pose = MachinePose(rng.uniform(*o.swing_deg), rng.uniform(*o.boom_deg), rng.uniform(*o.stick_deg), rng.uniform(*o.stroke_mm))
            st = forward(self.machine, pose)
            ok, dist, yaw = self._view_ok(st, names)
            if ok and o.distance_mm[0] <= dist <= o.distance_mm[1]:
                out.append((pose, dist, yaw))
        return out

    def frames(self):
        """Yield SimFrame for each random pose (rendered lazily)."""
        rng = np.random.default_rng(self.o.seed + 2000)
        for k, (pose, dist, yaw) in enumerate(self.random_poses()):
            st = forward(self.machine, pose)
            shot, poses = self._render(st, self.used_markers(False), self.o.seed * 7919 + k)
            reading = float(pose.stroke_mm + rng.normal(0.0, self.o.sigma_stroke_mm))
            yield SimFrame(k, shot.image, reading, pose, self.T_site_machine @ st.T_machine["tooth"], poses, dist, yaw)


TRUTH_COLUMNS = ("frame", "x_mm", "y_mm", "z_mm", "stroke_mm", "swing_deg", "boom_deg", "stick_deg", "distance_mm", "yaw_deg")


def checkerboard_views(camera: Camera, n: int, seed: int = 0, model: ImageModel = DEFAULT_IMAGE_MODEL) -> list[np.ndarray]:
    """n rendered views (h, w) uint8 of the default 9 x 6, 30 mm checkerboard, 0.55-0.85 m away,
    tilted up to 30 deg, for camera calibration."""
    from ..frames import rot_x, rot_y
    from .camera import CheckerboardOptions
    from .render import render_checkerboard

    opts = CheckerboardOptions()
    rng = np.random.default_rng(seed)
    c, r = opts.inner_corners
    centre = np.array([(c - 1) / 2 * opts.square_mm, (r - 1) / 2 * opts.square_mm, 0.0])
    out = []
    for k in range(n):
        R = rot_x(180.0 + rng.uniform(-30, 30)) @ rot_y(rng.uniform(-30, 30))
        t = np.array([rng.uniform(-80, 80), rng.uniform(-60, 60), rng.uniform(550, 850)]) - R @ centre
        out.append(render_checkerboard(camera, make_pose(R, t), opts, model, seed=seed * 1000 + k))
    return out


def _write_frames(frames, folder: Path, prefix: str, manifest: Path, truth: Path | None):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    man, tru = [], []
    for f in frames:
        name = f"{prefix}_{f.frame:05d}.png"
        cv2.imwrite(str(folder / name), f.image)
        man.append({"frame": f.frame, "camera": "tripod", "image": f"{folder.name}/{name}", "stroke_mm": f"{f.stroke_mm:.3f}"})
        T = f.T_site_tooth
        tru.append({"frame": f.frame, "x_mm": f"{T[0, 3]:.3f}", "y_mm": f"{T[1, 3]:.3f}", "z_mm": f"{T[2, 3]:.3f}",
                    "stroke_mm": f"{f.pose.stroke_mm:.3f}", "swing_deg": f"{f.pose.swing_deg:.3f}", "boom_deg": f"{f.pose.boom_deg:.3f}",
                    "stick_deg": f"{f.pose.stick_deg:.3f}", "distance_mm": f"{f.distance_mm:.1f}", "yaw_deg": f"{f.yaw_deg:.2f}"})
    from .commands import write_csv

    write_csv(manifest, man, ("frame", "camera", "image", "stroke_mm"))
    if truth is not None:
        write_csv(truth, tru, TRUTH_COLUMNS)


def simulate(out_dir, options: SimulationOptions = SimulationOptions()) -> dict:
    """CLI entry ``bimadapt localize simulate -o OUT [--frames N] [--calibration-frames N]
    [--checkerboards N] [--marker tag|board] [--source cable_potentiometer|key_marker|rotary_marker]
    [--image-model default|low_light|motion_blur] [--seed S]``.

    Writes OUT/camera.json (the true intrinsics), OUT/checkerboards/*.png (views for
    calibrate-camera), OUT/calibration/ + OUT/calibration.csv (the bucket sweep, with stroke
    readings), OUT/rig.json (its mapping calibrated from that sweep: OUT/mapping.json),
    OUT/frames/ + OUT/frames.csv (random poses) and OUT/truth.csv (tooth position per frame, site
    frame). Returns the paths and the mapping's calibration residual.
    """
    from .commands import calibrate_mapping

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = Scenario(options)
    save_camera(sc.camera, out / "camera.json")
    if options.checkerboards:
        import cv2

        (out / "checkerboards").mkdir(exist_ok=True)
        for k, img in enumerate(checkerboard_views(sc.camera, options.checkerboards, options.seed, sc.model)):
            cv2.imwrite(str(out / "checkerboards" / f"board_{k:02d}.png"), img)
    _write_frames(sc.calibration_frames(), out / "calibration", "cal", out / "calibration.csv", None)
    rig0 = sc.rig()
    save_rig(rig0, out / "rig.json")
    m, rot, n = calibrate_mapping(out / "rig.json", [out / "calibration.csv"], out / "mapping.json", knots=options.mapping_knots)
    save_rig(rig0, out / "rig.json", mapping_ref="mapping.json")
    _write_frames(sc.frames(), out / "frames", "img", out / "frames.csv", out / "truth.csv")
    return {"rig": out / "rig.json", "frames": out / "frames.csv", "truth": out / "truth.csv",
            "mapping": out / "mapping.json", "calibration_residual_mm": m.residual_mm, "calibration_frames_used": n}
