"""Render fiducial markers and checkerboards into camera images, with their ground truth.

Image formation (the default model is fixed so that results can be compared):
1. each planar target (a marker's print or a checkerboard) is mapped into a supersampled ideal
   image by its plane-to-image homography H = S K [r1 r2 t] A (perspective foreshortening exact;
   A maps texels to the plane in mm, S scales to the supersampled grid), painted far to near;
2. area-averaged down to the sensor grid (anti-aliasing), lens distortion applied by remapping;
3. optical blur: Gaussian, sigma ``blur_sigma_px`` (0.8 px); optional linear motion blur;
4. exposure scales radiance; sensor noise: Gaussian read noise ``noise_sigma`` (2 grey levels) plus
   optional shot noise; quantised to 8 bit.

Grey levels at exposure 1: white print 220, black print 20, background 110, plate backs 70.

Example::

    from bimadapt.localize.camera import FIREFLY_MV_6MM
    from bimadapt.localize.tags import single_tag
    from bimadapt.localize.render import render_markers, ImageModel
    from bimadapt.frames import make_pose, rot_y
    m = single_tag("stick", 3, 584.0)
    T = make_pose(rot_y(180.0), [0.0, 0.0, 5000.0])       # facing the camera, 5 m ahead
    shot = render_markers(FIREFLY_MV_6MM, [(m, T)], ImageModel(), seed=1)
    shot.image.shape                                       # (1024, 1280) uint8
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..frames import check_pose, transform_points
from .camera import Camera, CheckerboardOptions
from .tags import QUIET_CELLS, TAG_CELLS, Marker, tag_bitmap


@dataclass(frozen=True)
class ImageModel:
    """How an image is formed. Defaults are THE default image model (blur 0.8 px, noise 2 grey levels).

    exposure: radiance scale (1.0 nominal; 0.1 is dusk-like low light); shot_noise: variance in grey
    levels^2 per grey level of signal (0 = off); motion_blur_px: length of a linear motion blur
    (0 = off) at motion_blur_deg from the image x axis; supersample: anti-aliasing factor.
    """

    blur_sigma_px: float = 0.8
    noise_sigma: float = 2.0
    exposure: float = 1.0
    shot_noise: float = 0.0
    motion_blur_px: float = 0.0
    motion_blur_deg: float = 0.0
    white: float = 220.0
    black: float = 20.0
    background: float = 110.0
    back_face: float = 70.0
    supersample: int = 2


DEFAULT_IMAGE_MODEL = ImageModel()
LOW_LIGHT = ImageModel(exposure=0.12, shot_noise=1.0)
"""Dusk: an eighth of the light, with shot noise."""
MOTION_BLUR = ImageModel(motion_blur_px=5.0, motion_blur_deg=20.0)
"""The stick swinging during the exposure: 5 px of linear blur."""


@dataclass(frozen=True)
class Plane:
    """A planar target: texture (h, w) float32 grey levels; extent (xmin, xmax, ymin, ymax) mm in its
    own frame (x right, y up, z out of the face); T_camera_plane (4, 4) mm; alpha (h, w) float32
    coverage in [0, 1] (None: opaque). Texels are sampled bilinearly, so a plane's outline is
    blurred over one texel: give textures at least the image's resolution."""

    texture: np.ndarray
    extent_mm: tuple[float, float, float, float]
    T_camera_plane: np.ndarray
    alpha: np.ndarray | None = None


@dataclass(frozen=True)
class Shot:
    """A rendered image with its ground truth.

    image: (h, w) uint8; poses: marker name -> T_camera_marker (4, 4) mm; corners: tag id -> (4, 2)
    true projected corners px (detector order); visible: tag id -> True when in front of the
    camera, facing it and fully inside the image.
    """

    image: np.ndarray
    poses: dict = field(default_factory=dict)
    corners: dict = field(default_factory=dict)
    visible: dict = field(default_factory=dict)


def _overlap(edges0: np.ndarray, step: float, cells0: float, cell: float, n: int) -> np.ndarray:
    """(len(edges0), n) fraction of each texel [e, e + step] covered by cell j [c0 + j cell, c0 + (j+1) cell]."""
    lo = np.maximum(edges0[:, None], cells0 + cell * np.arange(n)[None, :])
    hi = np.minimum(edges0[:, None] + step, cells0 + cell * (np.arange(n)[None, :] + 1))
    return np.clip(hi - lo, 0.0, None) / step


def _grid_into(tex: np.ndarray, alpha: np.ndarray, extent, levels: np.ndarray, x_left: float, y_top: float, cell: float) -> None:
    """Paint a grid of cells (levels (r, c), first row on top) with exact texel coverage (anti-aliased)."""
    x0, x1, y0, y1 = extent
    h, w = tex.shape
    dx, dy = (x1 - x0) / w, (y1 - y0) / h
    r, c = levels.shape
    ox = _overlap(x0 + dx * np.arange(w), dx, x_left, cell, c)  # (w, c)
    # rows run downwards: distance below the top edge
    oy = _overlap(dy * np.arange(h), dy, y1 - y_top, cell, r)  # (h, r)
    cover = np.outer(oy.sum(axis=1), ox.sum(axis=1))
    tex *= 1.0 - cover
    tex += oy @ levels @ ox.T
    np.maximum(alpha, cover, out=alpha)


def marker_texture(marker: Marker, px_per_mm: float, model: ImageModel = DEFAULT_IMAGE_MODEL):
    """Grey-level texture of a marker's print at ``px_per_mm``, with exact texel coverage.

    Returns (levels (h, w) float32, alpha (h, w) float32 coverage, extent (xmin, xmax, ymin, ymax) mm).
    """
    x0, x1, y0, y1 = marker.extent_mm()
    w = max(2, int(np.ceil((x1 - x0) * px_per_mm)))
    h = max(2, int(np.ceil((y1 - y0) * px_per_mm)))
    ext = (x0, x0 + w / px_per_mm, y1 - h / px_per_mm, y1)
    if marker.plate_mm is not None:
        tex, alpha = np.full((h, w), model.white, np.float64), np.zeros((h, w))
        pw, ph = marker.plate_mm
        ox = _overlap(ext[0] + (ext[1] - ext[0]) / w * np.arange(w), (ext[1] - ext[0]) / w, -pw / 2, pw, 1)
        oy = _overlap((ext[3] - ext[2]) / h * np.arange(h), (ext[3] - ext[2]) / h, ext[3] - ph / 2, ph, 1)
        alpha = np.outer(oy[:, 0], ox[:, 0])
        tex = alpha * model.white
    else:
        tex, alpha = np.zeros((h, w)), np.zeros((h, w))
    for t in marker.tags:
        cell = t.size_mm / TAG_CELLS
        n = TAG_CELLS + 2 * QUIET_CELLS
        bits = np.pad(tag_bitmap(t.tag_id), QUIET_CELLS, constant_values=1)
        levels = np.where(bits > 0, model.white, model.black).astype(np.float64)
        q = cell * n / 2.0
        _grid_into(tex, alpha, ext, levels, t.centre_mm[0] - q, t.centre_mm[1] + q, cell)
    # tex holds alpha-weighted levels; return straight levels
    lv = np.where(alpha > 1e-9, tex / np.maximum(alpha, 1e-9), 0.0)
    return lv.astype(np.float32), alpha.astype(np.float32), ext


def checkerboard_texture(options: CheckerboardOptions = CheckerboardOptions(), px_per_mm: float = 4.0,
                         model: ImageModel = DEFAULT_IMAGE_MODEL):
    """Texture of a checkerboard with ``options.inner_corners`` inner corners and a one-square white margin.

    Its frame has the first inner corner at the origin, x along the corner columns, y along the
    rows (as OpenCV's object points), z = x cross y. Returns (levels, alpha, extent mm) as marker_texture.
    """
    c, r = options.inner_corners
    s = options.square_mm
    x0, x1, y0, y1 = -2 * s, (c + 1) * s, -2 * s, (r + 1) * s
    w, h = int(np.ceil((x1 - x0) * px_per_mm)), int(np.ceil((y1 - y0) * px_per_mm))
    ext = (x0, x0 + w / px_per_mm, y1 - h / px_per_mm, y1)
    # squares indexed from the top (y = (r + 1) s) downwards and from x = -2 s rightwards
    nr, nc = r + 3, c + 3
    jj, ii = np.mgrid[0:nr, 0:nc]
    qi, qj = ii - 2, (r + 1) - jj - 1  # square (qi, qj) spans [qi s, (qi+1) s] x [qj s, (qj+1) s]
    inside = (qi >= -1) & (qi <= c - 1) & (qj >= -1) & (qj <= r - 1)
    dark = ((qi + qj) % 2 == 0) & inside
    levels = np.where(dark, model.black, model.white).astype(np.float64)
    tex, alpha = np.zeros((h, w)), np.zeros((h, w))
    _grid_into(tex, alpha, ext, levels, x0, y1, s)
    lv = np.where(alpha > 1e-9, tex / np.maximum(alpha, 1e-9), 0.0)
    return lv.astype(np.float32), alpha.astype(np.float32), ext


@lru_cache(maxsize=4)
def _distortion_maps(camera: Camera):
    """For each distorted sensor pixel, the ideal pixel it sees: two (h, w) float32 maps."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    ideal = camera.undistort_pixels(np.stack([u.ravel(), v.ravel()], axis=1))
    return (ideal[:, 0].reshape(u.shape).astype(np.float32), ideal[:, 1].reshape(u.shape).astype(np.float32))


def render_planes(camera: Camera, planes, model: ImageModel = DEFAULT_IMAGE_MODEL, seed: int | None = 0,
                  rng: np.random.Generator | None = None) -> np.ndarray:
    """Render planar targets into one (h, w) uint8 image with the image model.

    planes : sequence of Plane. rng (or seed) drives the sensor noise.
    """
    import cv2

    ss = int(model.supersample)
    W, Hh = camera.width * ss, camera.height * ss
    ideal = np.full((Hh, W), model.background, np.float32)
    S = np.array([[ss, 0.0, 0.5 * ss - 0.5], [0.0, ss, 0.5 * ss - 0.5], [0.0, 0.0, 1.0]])
    order = sorted(planes, key=lambda p: -float(np.asarray(p.T_camera_plane)[2, 3]))
    for p in order:
        T = check_pose(p.T_camera_plane, "T_camera_plane")
        x0, x1, y0, y1 = p.extent_mm
        quad = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        if np.any(transform_points(T, quad)[:, 2] < 50.0):
            continue  # behind or too close to the camera
        tex = np.asarray(p.texture, np.float32)
        th, tw = tex.shape
        dx, dy = (x1 - x0) / tw, (y1 - y0) / th
        A = np.array([[dx, 0.0, x0 + 0.5 * dx], [0.0, -dy, y1 - 0.5 * dy], [0.0, 0.0, 1.0]])
        Rt = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
        H = S @ camera.K @ Rt @ A
        facing = float(T[:3, 2] @ T[:3, 3]) < 0.0
        alpha_src = np.ones_like(tex) if p.alpha is None else np.asarray(p.alpha, np.float32)
        src = (tex if facing else np.full_like(tex, model.back_face)) * alpha_src
        warped = cv2.warpPerspective(src, H, (W, Hh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        alpha = cv2.warpPerspective(alpha_src, H, (W, Hh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        m = alpha > 1e-3
        # premultiplied: warped = alpha * level
        ideal[m] = warped[m] + (1.0 - alpha[m]) * ideal[m]
    img = cv2.resize(ideal, (camera.width, camera.height), interpolation=cv2.INTER_AREA) if ss > 1 else ideal
    if np.any(camera.dist):
        mx, my = _distortion_maps(camera)
        img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if model.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), model.blur_sigma_px)
    if model.motion_blur_px > 0:
        n = int(np.ceil(model.motion_blur_px)) * 2 + 1
        k = np.zeros((n, n), np.float32)
        a = np.radians(model.motion_blur_deg)
        for s in np.linspace(-model.motion_blur_px / 2, model.motion_blur_px / 2, 4 * n):
            k[int(round(n // 2 + s * np.sin(a))), int(round(n // 2 + s * np.cos(a)))] += 1.0
        img = cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REPLICATE)
    img = img * model.exposure
    rng = rng if rng is not None else np.random.default_rng(seed)
    var = model.noise_sigma**2 + model.shot_noise * np.maximum(img, 0.0)
    img = img + rng.standard_normal(img.shape).astype(np.float32) * np.sqrt(var).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _px_per_mm(camera: Camera, T, model: ImageModel) -> float:
    z = max(float(np.asarray(T)[2, 3]), 100.0)
    return float(np.clip(1.5 * model.supersample * camera.fx / z, 0.25, 8.0))


def render_markers(camera: Camera, placements, model: ImageModel = DEFAULT_IMAGE_MODEL, seed: int | None = 0,
                   rng: np.random.Generator | None = None, extra_planes=()) -> Shot:
    """Render markers at given poses. placements : sequence of (Marker, T_camera_marker (4, 4) mm).

    Returns a Shot with the image and its ground truth (poses, true corner pixels, visibility).
    """
    planes, poses, corners, visible = list(extra_planes), {}, {}, {}
    for marker, T in placements:
        T = check_pose(T, f"T_camera_marker of {marker.name}")
        tex, alpha, ext = marker_texture(marker, _px_per_mm(camera, T, model), model)
        planes.append(Plane(tex, ext, T, alpha))
        poses[marker.name] = T
        facing = float(T[:3, 2] @ T[:3, 3]) < 0.0
        for t in marker.tags:
            P = transform_points(T, t.corners())
            if np.all(P[:, 2] > 0):
                uv = camera.project(P)
                corners[t.tag_id] = uv
                inside = np.all((uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1))
                visible[t.tag_id] = bool(facing and inside)
            else:
                visible[t.tag_id] = False
    img = render_planes(camera, planes, model, seed=seed, rng=rng)
    return Shot(img, poses, corners, visible)


def render_checkerboard(camera: Camera, T_camera_board, options: CheckerboardOptions = CheckerboardOptions(),
                        model: ImageModel = DEFAULT_IMAGE_MODEL, seed: int | None = 0) -> np.ndarray:
    """(h, w) uint8 image of a checkerboard at T_camera_board (4, 4) mm (frame of checkerboard_texture)."""
    T = check_pose(T_camera_board, "T_camera_board")
    tex, alpha, ext = checkerboard_texture(options, _px_per_mm(camera, T, model), model)
    return render_planes(camera, [Plane(tex, ext, T, alpha)], model, seed=seed)
