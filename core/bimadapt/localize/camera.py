"""Pinhole camera with OpenCV lens distortion, its preset, file format, and checkerboard calibration.

Camera frame (OpenCV): origin at the projection centre, +z along the optical axis, +x to the right
of the image, +y down. A camera point X = (x, y, z) in mm projects to the ideal pixel
u = fx x/z + cx, v = fy y/z + cy after the Brown-Conrady distortion (k1, k2, p1, p2, k3) of the
normalised coordinates. Pixel centres are at integer coordinates.

The dissertation's camera (section 2.3) is a 1.3 MP Point Grey Firefly MV (1280 x 1024, 5.3 um
pixels) with a Fujinon DF6HA-1B 6 mm lens: fx = fy = 6 mm / 5.3 um = 1132 px.

Example::

    from bimadapt.localize.camera import FIREFLY_MV_6MM
    uv = FIREFLY_MV_6MM.project([[0.0, 0.0, 5000.0]])   # -> [[639.5, 511.5]]
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..jsonio import read_json
from .errors import CalibrationError, CameraFileError, ImageError

CAMERA_FORMAT = "bimadapt-camera"
CAMERA_VERSION = 1


@dataclass(frozen=True)
class Camera:
    """Intrinsics of one camera. Pixels for fx, fy, cx, cy; distortion is OpenCV's (k1, k2, p1, p2, k3).

    ``calibrated`` is False for a camera whose intrinsics are nominal or unknown; pose estimation
    refuses such a camera. ``rms_px`` is the calibration's reprojection RMS when known.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    name: str = ""
    calibrated: bool = True
    rms_px: float | None = None

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera {self.name!r}: width and height must be positive")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera {self.name!r}: fx and fy must be positive")
        if len(self.distortion) != 5:
            raise ValueError(f"camera {self.name!r}: distortion must be (k1, k2, p1, p2, k3)")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """(5,) float64 distortion coefficients."""
        return np.asarray(self.distortion, dtype=np.float64)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in px."""
        return (self.width, self.height)

    def project(self, points) -> np.ndarray:
        """Project camera-frame points.

        points : (n, 3) float, mm, camera frame, z > 0.  Returns (n, 2) float64 px (distorted).
        """
        import cv2

        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"points: expected (n, 3), got {P.shape}")
        uv, _ = cv2.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
        return uv.reshape(-1, 2)

    def undistort_pixels(self, pixels) -> np.ndarray:
        """Ideal (undistorted) pixel coordinates of measured pixels.

        pixels : (n, 2) float, px.  Returns (n, 2) float64 px of a distortion-free camera with the same K.
        """
        import cv2

        uv = np.asarray(pixels, dtype=np.float64)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise ValueError(f"pixels: expected (n, 2), got {uv.shape}")
        if not np.any(self.dist):
            return uv.copy()
        out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist, P=self.K)
        return out.reshape(-1, 2)

    def to_dict(self) -> dict:
        return {
            "format": CAMERA_FORMAT,
            "version": CAMERA_VERSION,
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion": list(self.distortion),
            "calibrated": self.calibrated,
            "rms_px": self.rms_px,
        }


FIREFLY_MV_6MM = Camera(
    width=1280,
    height=1024,
    fx=6.0 / 0.0053,
    fy=6.0 / 0.0053,
    cx=639.5,
    cy=511.5,
    name="Point Grey Firefly MV 1.3 MP, Fujinon DF6HA-1B 6 mm",
)
"""The dissertation's camera (section 2.3): 1280 x 1024, 5.3 um pixels, 6 mm lens, fx = fy = 1132 px."""

CAMERA_PRESETS = {"firefly_mv_6mm": FIREFLY_MV_6MM}


def camera_from_dict(d: dict, source: str = "camera") -> Camera:
    """Camera from its file dict; raises CameraFileError naming ``source`` and the field."""
    if not isinstance(d, dict):
        raise CameraFileError(f"{source}: a camera must be a JSON object")
    if d.get("preset"):
        if d["preset"] not in CAMERA_PRESETS:
            raise CameraFileError(f"{source}: unknown camera preset {d['preset']!r} (known: {sorted(CAMERA_PRESETS)})")
        return CAMERA_PRESETS[d["preset"]]
    if d.get("calibrated") is False:
        raise CameraFileError(f"{source}: camera {d.get('name', '')!r} is not calibrated; run 'bimadapt localize calibrate-camera'")
    missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in d]
    if missing:
        raise CameraFileError(f"{source}: camera is not calibrated, missing intrinsics {missing}")
    try:
        dist = tuple(float(v) for v in d.get("distortion", [0.0] * 5))
        cam = Camera(
            width=int(d["width"]),
            height=int(d["height"]),
            fx=float(d["fx"]),
            fy=float(d["fy"]),
            cx=float(d["cx"]),
            cy=float(d["cy"]),
            distortion=dist,
            name=str(d.get("name", "")),
            calibrated=True,
            rms_px=None if d.get("rms_px") is None else float(d["rms_px"]),
        )
    except (TypeError, ValueError) as e:
        raise CameraFileError(f"{source}: {e}") from None
    if not all(math.isfinite(v) for v in (cam.fx, cam.fy, cam.cx, cam.cy, *cam.distortion)):
        raise CameraFileError(f"{source}: non-finite intrinsics")
    return cam


def load_camera(path) -> Camera:
    """Read a camera JSON file (format ``bimadapt-camera`` v1); CameraFileError on any fault."""
    path = Path(path)
    d = read_json(path, CameraFileError, missing="{path}: camera file not found",
                  unreadable="{path}: not a readable JSON camera file ({exc})")
    if isinstance(d, dict) and d.get("format", CAMERA_FORMAT) != CAMERA_FORMAT:
        raise CameraFileError(f"{path}: format is {d.get('format')!r}, expected {CAMERA_FORMAT!r}")
    return camera_from_dict(d, str(path))


def save_camera(camera: Camera, path) -> None:
    """Write ``camera`` as JSON to ``path`` (atomic)."""
    write_text(path, json.dumps(camera.to_dict(), indent=2) + "\n")


def read_gray(path) -> np.ndarray:
    """Read an image file as (h, w) uint8 grey; ImageError naming the file if unreadable."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ImageError(f"{path}: not a readable image")
    return img


@dataclass(frozen=True)
class CheckerboardOptions:
    """Checkerboard geometry and calibration settings.

    inner_corners: (columns, rows) of inner corners (default 9 x 6);
    square_mm: square side (default 30 mm); min_views: fewest images with a found board (default 4);
    fix_k3: keep k3 = 0, as is usual for a 6 mm lens (default True).
    """

    inner_corners: tuple[int, int] = (9, 6)
    square_mm: float = 30.0
    min_views: int = 4
    fix_k3: bool = True


@dataclass(frozen=True)
class CalibrationResult:
    """A calibrated camera, its RMS reprojection error (px), and which images contributed."""

    camera: Camera
    rms_px: float
    used: tuple[str, ...]
    rejected: tuple[str, ...]
    per_view_rms_px: tuple[float, ...] = field(default=())


def checkerboard_points(options: CheckerboardOptions = CheckerboardOptions()) -> np.ndarray:
    """(n, 3) float32 inner-corner positions in mm in the board plane, OpenCV's row-major order."""
    c, r = options.inner_corners
    g = np.zeros((r * c, 3), np.float32)
    g[:, :2] = np.mgrid[0:c, 0:r].T.reshape(-1, 2) * options.square_mm
    return g


def calibrate_from_images(images, options: CheckerboardOptions = CheckerboardOptions(), name: str = "") -> CalibrationResult:
    """Intrinsic calibration (Zhang's method, OpenCV) from checkerboard views.

    images : sequence of (h, w) uint8 arrays, or of paths. All must share one size.
    Raises ImageError for an unreadable image and CalibrationError with too few usable views.
    """
    import cv2

    obj = checkerboard_points(options)
    objpoints, imgpoints, used, rejected = [], [], [], []
    size = None
    for k, im in enumerate(images):
        label = str(im) if isinstance(im, (str, os.PathLike)) else f"image {k}"
        img = read_gray(im) if isinstance(im, (str, os.PathLike)) else np.asarray(im)
        if img.ndim != 2:
            raise ImageError(f"{label}: expected a grey (h, w) image, got shape {img.shape}")
        if size is None:
            size = (img.shape[1], img.shape[0])
        elif size != (img.shape[1], img.shape[0]):
            raise ImageError(f"{label}: size {img.shape[1]}x{img.shape[0]} differs from the first image's {size[0]}x{size[1]}")
        ok, corners = cv2.findChessboardCornersSB(img, options.inner_corners, flags=cv2.CALIB_CB_ACCURACY)
        if not ok:
            rejected.append(label)
            continue
        objpoints.append(obj)
        imgpoints.append(corners.astype(np.float32))
        used.append(label)
    if len(used) < options.min_views:
        raise CalibrationError(
            f"calibration: a {options.inner_corners[0]}x{options.inner_corners[1]} checkerboard was found in "
            f"{len(used)} images, need at least {options.min_views}"
        )
    flags = cv2.CALIB_FIX_K3 if options.fix_k3 else 0
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objpoints, imgpoints, size, None, None, flags=flags)
    per_view = []
    for o, i, rv, tv in zip(objpoints, imgpoints, rvecs, tvecs):
        p, _ = cv2.projectPoints(o, rv, tv, K, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((p.reshape(-1, 2) - i.reshape(-1, 2)) ** 2, axis=1)))))
    d = dist.ravel()
    cam = Camera(
        width=size[0],
        height=size[1],
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=tuple(float(v) for v in (list(d[:5]) + [0.0] * 5)[:5]),
        name=name,
        calibrated=True,
        rms_px=float(rms),
    )
    return CalibrationResult(cam, float(rms), tuple(used), tuple(rejected), tuple(per_view))


def calibrate_camera(images, out, options: CheckerboardOptions = CheckerboardOptions(), name: str = "") -> CalibrationResult:
    """CLI entry ``bimadapt localize calibrate-camera IMAGES... -o camera.json``.

    images : sequence of image paths (or arrays); out : path of the camera JSON to write.
    """
    images = list(images)
    if not images:
        raise ValueError("images: need at least one image")
    res = calibrate_from_images(images, options, name=name)
    save_camera(res.camera, out)
    return res


def with_intrinsics(camera: Camera, **changes) -> Camera:
    """A copy of ``camera`` with some fields replaced (e.g. a perturbed calibration)."""
    return replace(camera, **changes)
