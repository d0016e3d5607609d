"""The localize commands that read and write files: marker poses to CSV, a track from frames to
CSV and PNG, the mapping calibration from a sweep to JSON.

The estimators they call (pose.py, track.py, mapping.py) take and return data only; this module
is the one place that turns paths into inputs and results into files (all written atomically).

Example::

    from bimadapt.localize.commands import track
    results = track("rig.json", "ifc_samples/sites/trench_site.ifc", ["frames.csv"], "out/")
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..frames import matrix_to_euler_xyz
from .camera import Camera, load_camera, read_gray
from .errors import CameraFileError, ImageError, MarkerSpecError, RigFileError
from .pose import PoseOptions, estimate_marker_pose, pose_row
from .rig import Rig, load_rig
from .site import load_site
from .tags import DetectorOptions, Marker, detect_tags, parse_marker_spec
from .track import FrameInput, FrameResult, Tracker, TrackOptions, mapping_from_frames

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v")


POSE_CSV_COLUMNS = ("image", "marker", "status", "tags", "x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg",
                    "sx_mm", "sy_mm", "sz_mm", "srx_deg", "sry_deg", "srz_deg", "rms_px", "ambiguous", "resolved_by")


def marker_pose(camera, markers, images, out_csv, options: PoseOptions = PoseOptions(), detector=None, sequence: bool = True) -> list[dict]:
    """CLI entry ``bimadapt localize marker-pose --camera camera.json --marker SPEC [--marker SPEC] IMAGE... -o poses.csv``.

    camera : path or Camera; markers : Marker, SPEC string, or a list of them (names unique); images :
    paths, in sequence order (sequence=True uses each marker's previous pose to resolve flips;
    False for unrelated stills). Writes one row
    per image and marker (POSE_CSV_COLUMNS; pose in the camera frame, mm and fixed-axis XYZ deg, with
    1-sigma). An unreadable image, or one not of the camera's size, gets status 'unreadable_image'; an
    unseen marker 'not_detected'.
    """
    cam = camera if isinstance(camera, Camera) else load_camera(camera)
    if not cam.calibrated:
        raise CameraFileError(f"camera {cam.name!r}: not calibrated")
    ms = markers if isinstance(markers, (list, tuple)) else [markers]
    ms = [m if isinstance(m, Marker) else parse_marker_spec(m) for m in ms]
    if not ms:
        raise ValueError("markers: need at least one marker")
    names = [m.name for m in ms]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise MarkerSpecError(f"--marker: the name {twice[0]!r} is given to two markers; name each marker once")
    det = detector or DetectorOptions()
    rows, prior = [], {}
    for path in images:
        try:
            img = read_gray(path)
            if img.shape != (cam.height, cam.width):
                raise ImageError(f"{path}: {img.shape[1]}x{img.shape[0]} is not the camera's {cam.width}x{cam.height}")
        except ImageError:
            for m in ms:
                rows.append({**{k: "" for k in POSE_CSV_COLUMNS}, "image": str(path), "marker": m.name, "status": "unreadable_image"})
            continue
        dets = detect_tags(img, det)
        for m in ms:
            mp = estimate_marker_pose(dets, m, cam, options, prior=prior.get(m.name) if sequence else None)
            if mp.ok:
                prior[m.name] = mp.T_camera_marker
            rows.append({"image": str(path), **pose_row(mp)})
    write_csv(out_csv, rows, POSE_CSV_COLUMNS)
    return rows


def _read_sensors(path) -> dict:
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as e:
        raise ImageError(f"{path}: cannot read the sensor file ({e})") from None
    try:
        return {int(r["frame"]): float(r["stroke_mm"]) for r in rows if r.get("stroke_mm") not in (None, "")}
    except (KeyError, ValueError) as e:
        raise ImageError(f"{path}: sensor file needs columns frame, stroke_mm ({e!r})") from None


def read_frames(rig: Rig, inputs, sensors=None):
    """Frames from a frames.csv manifest (frame, camera, image[, stroke_mm]), a video, or image files.

    A video or plain images need a one-camera rig; sensors: optional CSV (frame, stroke_mm).
    Yields FrameInput in frame order.
    """
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise ValueError("inputs: need a manifest, a video or images")
    strokes = _read_sensors(sensors) if sensors else {}
    if len(inputs) == 1 and inputs[0].suffix.lower() == ".csv":
        man = inputs[0]
        try:
            with open(man, newline="") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as e:
            raise ImageError(f"{man}: cannot read the frame manifest ({e})") from None
        frames: dict = {}
        known = {c.name for c in rig.cameras}
        for r in rows:
            try:
                k = int(r["frame"])
                if r["camera"] not in known:
                    raise RigFileError(f"{man}: camera {r['camera']!r} of frame {k} is not in the rig ({sorted(known)})")
                img, st = frames.setdefault(k, ({}, None))
                img[r["camera"]] = man.parent / r["image"]
                if r.get("stroke_mm") not in (None, ""):
                    frames[k] = (img, float(r["stroke_mm"]))
            except (KeyError, ValueError) as e:
                raise ImageError(f"{man}: manifest needs columns frame, camera, image[, stroke_mm] ({e!r})") from None
        for k in sorted(frames):
            img, st = frames[k]
            yield FrameInput(k, img, strokes.get(k, st))
        return
    if len(rig.cameras) != 1:
        raise RigFileError(f"{rig.path}: the rig has {len(rig.cameras)} cameras; give a frames.csv manifest naming each image's camera")
    cam = rig.cameras[0].name
    if len(inputs) == 1 and inputs[0].suffix.lower() in VIDEO_SUFFIXES:
        import cv2

        cap = cv2.VideoCapture(str(inputs[0]))
        if not cap.isOpened():
            raise ImageError(f"{inputs[0]}: not a readable video")
        k = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            yield FrameInput(k, {cam: gray}, strokes.get(k))
            k += 1
        cap.release()
        if k == 0:
            raise ImageError(f"{inputs[0]}: the video has no readable frame")
        return
    for k, p in enumerate(inputs):
        yield FrameInput(k, {cam: p}, strokes.get(k))


CSV_COLUMNS = ("frame", "status", "camera", "x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg", "sx_mm", "sy_mm", "sz_mm",
               "input", "grade_z_mm", "grade_deviation_mm", "cut_fill", "utility", "utility_distance_mm", "warning",
               "ambiguous", "markers")


def result_row(r: FrameResult) -> dict:
    row = {k: "" for k in CSV_COLUMNS}
    row.update(frame=r.frame, status=r.status, camera=r.camera, markers="+".join(r.markers_seen))
    if math.isfinite(r.input):
        row["input"] = f"{r.input:.3f}"
    if r.ok:
        T = r.T_site_tooth
        rx, ry, rz = matrix_to_euler_xyz(T[:3, :3])
        s = np.sqrt(np.diag(r.cov_mm2))
        row.update(x_mm=f"{T[0, 3]:.2f}", y_mm=f"{T[1, 3]:.2f}", z_mm=f"{T[2, 3]:.2f}", rx_deg=f"{rx:.3f}", ry_deg=f"{ry:.3f}",
                   rz_deg=f"{rz:.3f}", sx_mm=f"{s[0]:.2f}", sy_mm=f"{s[1]:.2f}", sz_mm=f"{s[2]:.2f}", ambiguous=int(r.ambiguous))
        if r.site is not None:
            q = r.site
            row.update(grade_z_mm=f"{q.grade_z_mm:.2f}" if math.isfinite(q.grade_z_mm) else "",
                       grade_deviation_mm=f"{q.grade_deviation_mm:.2f}" if math.isfinite(q.grade_deviation_mm) else "",
                       cut_fill=q.cut_fill, utility=q.utility_name, utility_distance_mm=f"{q.utility_distance_mm:.1f}", warning=int(q.warning))
    return row


def write_csv(path, rows, columns) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns))
    w.writeheader()
    for r in rows:
        w.writerow(r)
    write_text(path, buf.getvalue())


def plot_track(results, path, zone_mm: float = 450.0) -> None:
    """Tooth height against design grade, and utility distance with the warning zone, per frame (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in results if r.ok]
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    f = [r.frame for r in ok]
    ax[0].plot(f, [r.T_site_tooth[2, 3] for r in ok], "o-", label="tooth z")
    if ok and ok[0].site is not None:
        ax[0].plot(f, [r.site.grade_z_mm for r in ok], "s--", label="design grade z")
        ax[1].plot(f, [r.site.utility_distance_mm for r in ok], "o-", label="nearest utility")
        warn = [r for r in ok if r.site.warning]
        ax[1].plot([r.frame for r in warn], [r.site.utility_distance_mm for r in warn], "rx", ms=10, label="warning")
        ax[1].axhline(zone_mm, color="r", lw=0.8, label=f"zone {zone_mm:.0f} mm")
    bad = [r.frame for r in results if not r.ok]
    for b in bad:
        ax[0].axvline(b, color="0.8", lw=0.8)
    ax[0].set_ylabel("z (mm, site)")
    ax[1].set_ylabel("distance (mm)")
    ax[1].set_xlabel("frame")
    for a in ax:
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="best", fontsize=8)
    ax[0].set_title("tooth height vs design grade (grey lines: frames without a pose)")
    fig.tight_layout()
    from ..atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def track(rig, site, inputs, out_dir, sensors=None, options: TrackOptions = TrackOptions()) -> list[FrameResult]:
    """CLI entry ``bimadapt localize track --rig rig.json --site site.ifc IMAGES_OR_VIDEO [-o OUT]``.

    rig, site: paths (site may be None); inputs: a frames.csv manifest, a video, or images. Writes
    OUT/track.csv (CSV_COLUMNS, one row per frame) and OUT/track.png. Returns the FrameResults.
    """
    rig = load_rig(rig) if not isinstance(rig, Rig) else rig
    site_model = load_site(site) if isinstance(site, (str, Path)) else site
    tracker = Tracker(rig, site_model, options)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = [tracker.step(fi) for fi in read_frames(rig, inputs, sensors)]
    write_csv(out / "track.csv", [result_row(r) for r in results], CSV_COLUMNS)
    plot_track(results, out / "track.png", options.site.zone_margin_mm)
    return results
def calibrate_mapping(rig, inputs, out, sensors=None, options: TrackOptions = TrackOptions(), knots: int | None = None):
    """CLI entry ``bimadapt localize calibrate-mapping --rig rig.json FRAMES... [--sensors s.csv] -o mapping.json``.

    FRAMES (a frames.csv manifest, a video or images) are a sweep of the bucket through its range
    with the temporary bucket marker in view (see mapping_from_frames). Writes the mapping JSON
    (with the key / rotary marker's fitted axis when that is the source) and returns
    (GeneralizedMapping, RotaryInput or None, number of frames used).
    """
    from .mapping import save_mapping

    rig = load_rig(rig) if not isinstance(rig, Rig) else rig
    m, rot, n = mapping_from_frames(rig, read_frames(rig, inputs, sensors), options, knots)
    save_mapping(m, out, rot)
    return m, rot, n
