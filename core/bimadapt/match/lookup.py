"""Lookup tables of the expected model: rasterised, Gaussian-blurred score tables and their pyramids.

Two kinds, both over the same kind of grid (cell (i, j) covers [ox + i hx, ox + (i + 1) hx) x
[oz + j hz, oz + (j + 1) hz), mm, sensor plane):

- ``SeedPyramid`` (seed 3.5.4.2): the model's edges rasterised onto a table of c = s^L cells per DOF
  (eq 3.6) of scale q = w / c (eq 3.7), with margins in multiples of s^(L-1) cells, blurred with a
  radial Gaussian of the sensor's sigma, and lower levels by max-pooling non-overlapping s x s blocks
  (Olson). Not admissible: a block is aligned to the table, not to the region a test pose covers.
- ``PrecomputedTable`` (Cartographer's precomputation grids): a uint16 likelihood field
  exp(-d^2 / 2 s^2) of the distance d from each cell centre to the model, and for each height k the
  sliding-window maximum over the 2^k x 2^k cells starting at each cell. Looking up a point at
  grid k gives the largest value the point can reach for any of the 2^k x 2^k translations of a
  branch: an admissible bound.

A value outside the table is 0. Memory: ``nbytes``; a Gocator scene at 1 mm cells takes well under
1 MB, a seed pyramid at the chapter-4 settings a few MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter

from .types import check_model, model_segments

SCORE_MAX = 65535
"""Full-scale table value (uint16): a point exactly on the model scores this."""


@dataclass(frozen=True)
class Grid:
    """Cell geometry: origin (2,) mm of cell (0, 0)'s low corner, cell (2,) mm, shape (nx, nz)."""

    origin: np.ndarray
    cell: np.ndarray
    shape: tuple

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates: (nx,) x and (nz,) z in mm."""
        cx = self.origin[0] + (np.arange(self.shape[0]) + 0.5) * self.cell[0]
        cz = self.origin[1] + (np.arange(self.shape[1]) + 0.5) * self.cell[1]
        return cx, cz

    def index(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (n,) int64 of (n, 2) points (mm); may be out of range."""
        p = np.asarray(points, dtype=np.float64)
        ix = np.floor((p[:, 0] - self.origin[0]) / self.cell[0]).astype(np.int64)
        iz = np.floor((p[:, 1] - self.origin[1]) / self.cell[1]).astype(np.int64)
        return ix, iz


def lookup(values: np.ndarray, grid: Grid, points) -> np.ndarray:
    """Table value (n,) of each of the (n, 2) points (mm); 0 outside the table."""
    ix, iz = grid.index(points)
    ok = (ix >= 0) & (ix < values.shape[0]) & (iz >= 0) & (iz < values.shape[1])
    out = np.zeros(len(ix), dtype=values.dtype)
    out[ok] = values[ix[ok], iz[ok]]
    return out


def _segments_bbox(segs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.minimum(segs[:, :2], segs[:, 2:]).min(axis=0)
    hi = np.maximum(segs[:, :2], segs[:, 2:]).max(axis=0)
    return lo, hi


def distance_field(segs: np.ndarray, grid: Grid, max_mm: float) -> np.ndarray:
    """(nx, nz) float64 distance (mm) from each cell centre to the nearest segment, capped at max_mm.

    segs : (m, 4) [ax, az, bx, bz] mm.
    """
    cx, cz = grid.centres()
    d = np.full(grid.shape, max_mm)
    for ax, az, bx, bz in segs:
        # only the cells within max_mm of the segment's box
        i0 = max(int(np.searchsorted(cx, min(ax, bx) - max_mm)), 0)
        i1 = int(np.searchsorted(cx, max(ax, bx) + max_mm))
        j0 = max(int(np.searchsorted(cz, min(az, bz) - max_mm)), 0)
        j1 = int(np.searchsorted(cz, max(az, bz) + max_mm))
        if i1 <= i0 or j1 <= j0:
            continue
        X, Z = np.meshgrid(cx[i0:i1], cz[j0:j1], indexing="ij")
        vx, vz = bx - ax, bz - az
        L2 = vx * vx + vz * vz
        u = np.clip(((X - ax) * vx + (Z - az) * vz) / L2, 0.0, 1.0)
        dd = np.hypot(X - (ax + u * vx), Z - (az + u * vz))
        np.minimum(d[i0:i1, j0:j1], dd, out=d[i0:i1, j0:j1])
    return d


def free_space_mask(segs: np.ndarray, grid: Grid, clearance_mm: float, origin=(0.0, 0.0)) -> np.ndarray:
    """(nx, nz) bool: cells the model says a beam from ``origin`` (mm) crosses without a return.

    A cell is free when its bearing lies between the model's outermost bearings, it lies nearer to
    the origin than the first model edge along its bearing (no edge along the bearing, as in a gap,
    counts as infinitely far) and at least ``clearance_mm`` from every edge.
    segs : (m, 4) [ax, az, bx, bz] mm.
    """
    cx, cz = grid.centres()
    X, Z = np.meshgrid(cx - origin[0], cz - origin[1], indexing="ij")
    r = np.hypot(X, Z)
    dx, dz = X / np.where(r > 0, r, 1.0), Z / np.where(r > 0, r, 1.0)
    first = np.full(grid.shape, np.inf)
    for ax, az, bx, bz in segs:
        ax, az, bx, bz = ax - origin[0], az - origin[1], bx - origin[0], bz - origin[1]
        sx, sz = bx - ax, bz - az
        den = dx * sz - dz * sx
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax * sz - az * sx) / den
            u = (ax * dz - az * dx) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        np.minimum(first, np.where(hit, t, np.inf), out=first)
    d = distance_field(segs, grid, clearance_mm + 1.0)
    # only between the model's outermost bearings: beyond its ends the world goes on unmodelled
    bv = np.arctan2(np.concatenate([segs[:, 0], segs[:, 2]]) - origin[0], np.concatenate([segs[:, 1], segs[:, 3]]) - origin[1])
    bc = np.arctan2(X, Z)
    inside = (bc > bv.min()) & (bc < bv.max())
    return (r < first) & (d >= clearance_mm) & inside


def sliding_max_pyramid(values: np.ndarray, levels: int) -> list[np.ndarray]:
    """[M_0 .. M_levels]: M_k[i, j] = max of values[i:i + 2^k, j:j + 2^k] (clipped at the far edges)."""
    out = [values]
    cur = values
    for k in range(1, levels + 1):
        half = 1 << (k - 1)
        nxt = cur.copy()
        if half < cur.shape[0]:
            np.maximum(nxt[:-half], cur[half:], out=nxt[:-half])
        tmp = nxt.copy()
        if half < cur.shape[1]:
            np.maximum(tmp[:, :-half], nxt[:, half:], out=tmp[:, :-half])
        out.append(tmp)
        cur = tmp
    return out


@dataclass(frozen=True)
class PrecomputedTable:
    """Likelihood field of one model and its precomputation grids (admissible bounds).

    grid : the cells (isotropic, cell_mm); grids : [M_0 .. M_K] (nx, nz) uint16, M_0 the table.
    blur_mm : the Gaussian sigma of the field; pivot : (2,) mm, centre of the model's box.
    """

    grid: Grid
    grids: list
    blur_mm: float
    pivot: np.ndarray
    extent_mm: float
    cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def values(self) -> np.ndarray:
        return self.grids[0]

    @property
    def cell_mm(self) -> float:
        return float(self.grid.cell[0])

    @property
    def nbytes(self) -> int:
        """Bytes of the uint16 grids and of the cached int64 search copies."""
        return int(sum(g.nbytes for g in self.grids)) + int(sum(sum(a.nbytes for a in v) for v in self.cache.values()))

    def flat_grids(self, levels: int) -> tuple[np.ndarray, np.ndarray]:
        """Grids M_0..M_levels as one flat int64 array and their (levels + 1,) offsets (cached).

        Computed on first use and kept, so that a scene's tables are built once and every profile
        only looks them up."""
        key = ("flat", levels)
        if key not in self.cache:
            grids = self.grids if levels + 1 <= len(self.grids) else sliding_max_pyramid(self.grids[0], levels)
            grids = grids[: levels + 1]
            flat = np.concatenate([g.ravel() for g in grids]).astype(np.int64)
            offs = np.cumsum([0] + [g.size for g in grids[:-1]]).astype(np.int64)
            self.cache[key] = (flat, offs)
        return self.cache[key]


def build_precomputed(lines, cell_mm: float, blur_mm: float, levels: int = 0, pivot=None) -> PrecomputedTable:
    """Likelihood table of polylines (list of (k, 2) mm) at ``cell_mm`` with Gaussian sigma ``blur_mm``.

    The table covers the model's box plus 5 blur sigmas; values are round(65535 exp(-d^2 / 2 blur^2)).
    """
    if not (cell_mm > 0 and blur_mm > 0):
        raise ValueError("cell_mm and blur_mm must be > 0")
    segs = model_segments(lines)
    if len(segs) == 0:
        raise ValueError("lines: no segment of non-zero length")
    lo, hi = _segments_bbox(segs)
    margin = 5.0 * blur_mm + cell_mm
    origin = np.floor((lo - margin) / cell_mm) * cell_mm
    shape = tuple(int(v) for v in np.ceil((hi + margin - origin) / cell_mm))
    grid = Grid(origin, np.array([cell_mm, cell_mm]), shape)
    d = distance_field(segs, grid, margin + cell_mm)
    vals = np.rint(SCORE_MAX * np.exp(-0.5 * (d / blur_mm) ** 2)).astype(np.uint16)
    pv = 0.5 * (lo + hi) if pivot is None else np.asarray(pivot, dtype=np.float64)
    return PrecomputedTable(grid, sliding_max_pyramid(vals, levels), float(blur_mm), pv, float(np.max(hi - lo)))


@dataclass(frozen=True)
class SceneTables:
    """Per-object likelihood tables on one grid and their maximum, the scene table.

    objects : dict object_id -> (nx, nz) uint16 table (level 0 only; for association).
    scene : PrecomputedTable of the elementwise maximum with its precomputation grids.
    """

    scene: PrecomputedTable
    objects: dict

    @property
    def nbytes(self) -> int:
        return self.scene.nbytes + int(sum(v.nbytes for v in self.objects.values()))


def build_scene_tables(model, cell_mm: float, blur_mm: float, levels: int = 0, free_space: float = 0.0,
                       origin=(0.0, 0.0)) -> SceneTables:
    """Tables of a scene: model = dict object_id -> list of (k, 2) polylines (mm, sensor plane).

    free_space : in (0, 1], the scene table scores -free_space x 65535 (int32) in the cells a beam
    from ``origin`` (the sensor, mm) crosses without a return by the model (``free_space_mask``,
    clearance 1.5 blur sigmas): a point there is evidence against the pose, so that a gap, which
    returns nothing, locates the scene laterally. 0 = the plain likelihood field (uint16).
    """
    model = check_model(model)
    all_lines = [pl for lines in model.values() for pl in lines]
    base = build_precomputed(all_lines, cell_mm, blur_mm, 0)
    margin = 5.0 * blur_mm + 2 * cell_mm
    objects = {}
    for oid, lines in model.items():
        segs = model_segments(lines)
        if len(segs) == 0:
            raise ValueError(f"model[{oid!r}]: no segment of non-zero length")
        d = distance_field(segs, base.grid, margin)
        objects[oid] = np.rint(SCORE_MAX * np.exp(-0.5 * (d / blur_mm) ** 2)).astype(np.uint16)
    values = base.values
    if free_space > 0:
        all_segs = model_segments(all_lines)
        free = free_space_mask(all_segs, base.grid, 1.5 * blur_mm, origin)
        values = values.astype(np.int32)
        values[free] = -int(round(free_space * SCORE_MAX))
    scene = PrecomputedTable(base.grid, sliding_max_pyramid(values, levels), base.blur_mm, base.pivot,
                             base.extent_mm)
    return SceneTables(scene, objects)


def grcsm_levels(window_half: float, tol_half: float, s: int) -> int:
    """Seed eqs 3.4-3.5: L = ceil(ln(w / t) / ln(s)) for one DOF (half-widths; the ratio is the same)."""
    if tol_half <= 0 or window_half <= 0:
        raise ValueError("window and tolerance must be > 0")
    r = window_half / tol_half
    if r <= 1:
        return 1
    return max(1, int(math.ceil(math.log(r) / math.log(s) - 1e-12)))


@dataclass(frozen=True)
class SeedPyramid:
    """The seed's lookup tables, level 1 (high resolution) .. L.

    grid : level-1 cells, q = w / c per axis (eq 3.7), w the full window 2 x half-width;
    tables : [level 1 .. level L] float32, level v max-pools s^(v-1) x s^(v-1) blocks of level 1;
    s, L, c : tests per level, levels, cells per DOF of the window (eq 3.6); pivot (2,) mm;
    q_theta_deg : the angular scale w_theta / c.
    """

    grid: Grid
    tables: list
    s: int
    L: int
    c: int
    pivot: np.ndarray
    q_theta_deg: float

    @property
    def nbytes(self) -> int:
        return int(sum(t.nbytes for t in self.tables))

    def level_grid(self, v: int) -> Grid:
        f = self.s ** (v - 1)
        return Grid(self.grid.origin, self.grid.cell * f, self.tables[v - 1].shape)


def build_seed_pyramid(lines, window, tol, s: int, sigma_mm: float, max_levels=None, pivot=None) -> SeedPyramid:
    """Seed 3.5.4.2 tables of polylines (list of (k, 2) mm).

    window : SearchWindow (half-widths), tol : (tx mm, tz mm, ttheta deg) half-widths.
    L = max over DOF of eq 3.5 (capped at ``max_levels`` for MRCSM), c = s^L, q = 2 w / c.
    The table spans the window's c cells centred on the pivot plus margins of whole s^(L-1) blocks
    so that it covers the model and 4 sigma of blur.
    """
    segs = model_segments(lines)
    if len(segs) == 0:
        raise ValueError("lines: no segment of non-zero length")
    if s < 2:
        raise ValueError("tests_per_level: must be >= 2")
    L = max(grcsm_levels(window.x_mm, tol[0], s), grcsm_levels(window.z_mm, tol[1], s),
            grcsm_levels(window.theta_deg, tol[2], s))
    if max_levels is not None:
        L = min(L, int(max_levels))
    c = s ** L
    q = np.array([2 * window.x_mm / c, 2 * window.z_mm / c])
    if np.any(q <= 0):
        raise ValueError("window: translation half-widths must be > 0")
    lo, hi = _segments_bbox(segs)
    pv = 0.5 * (lo + hi) if pivot is None else np.asarray(pivot, dtype=np.float64)
    block = s ** (L - 1)
    need = np.maximum(pv - lo, hi - pv) + 4 * sigma_mm + q  # half-extent the table must cover
    half_cells = np.maximum(np.ceil(need / q), c / 2.0)
    margin_blocks = np.ceil(np.maximum(half_cells - c / 2.0, 0) / block).astype(int)
    n = c + 2 * margin_blocks * block
    origin = pv - q * (n / 2.0)
    grid = Grid(origin, q, (int(n[0]), int(n[1])))
    # rasterise: mark every cell a segment passes through (dense sampling, as Bresenham would)
    raster = np.zeros(grid.shape, dtype=np.float32)
    for ax, az, bx, bz in segs:
        length = math.hypot(bx - ax, bz - az)
        k = max(2, int(math.ceil(length / (0.25 * float(q.min())))) + 1)
        u = np.linspace(0.0, 1.0, k)
        pts = np.column_stack([ax + u * (bx - ax), az + u * (bz - az)])
        ix, iz = grid.index(pts)
        ok = (ix >= 0) & (ix < grid.shape[0]) & (iz >= 0) & (iz < grid.shape[1])
        raster[ix[ok], iz[ok]] = 1.0
    sig = sigma_mm / q
    blurred = gaussian_filter(raster, sigma=(float(sig[0]), float(sig[1])), mode="constant", truncate=4.0)
    top = blurred.max()
    if top <= 0:
        raise ValueError("lines: the model does not fall on the table")
    tables = [(blurred / top).astype(np.float32)]
    for _ in range(2, L + 1):
        t = tables[-1]
        nx, nz = t.shape[0] // s, t.shape[1] // s
        tables.append(t[: nx * s, : nz * s].reshape(nx, s, nz, s).max(axis=(1, 3)))
    return SeedPyramid(grid, tables, s, L, c, pv, 2 * window.theta_deg / c)
