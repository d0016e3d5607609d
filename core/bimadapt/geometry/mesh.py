"""Triangle meshes: ear-clipping triangulation of a section polygon, lofting closed sections into
a watertight solid, and the signed area and volume that orient them. The one home of these (the
as-built generators, the write-back of the perceived workpieces and the report's meshes use them).

Degenerate rings: a section polygon with no area, or one no ear can be clipped from
(self-intersecting), raises GeometryError naming the section polygon; it is never fanned.

Example::

    from bimadapt.geometry.mesh import loft, signed_volume
    ring = np.array([[0, 0], [10, 0], [10, 5], [0, 5]], float)
    v, f = loft(np.stack([np.column_stack([ring, np.full(4, z)]) for z in (0.0, 100.0)]))
    signed_volume(v, f)   # 5000.0 mm^3
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..tolerance import TOL


def signed_area(ring) -> float:
    """Shoelace area (mm^2) of a closed ring (k, 2), positive when counter-clockwise."""
    p = np.asarray(ring, dtype=np.float64)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def triangulate_polygon(poly) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon.

    poly : (k, 2) float, mm, vertices in order (either orientation), no repeated closing vertex.
    Returns (k - 2, 3) int vertex indices, counter-clockwise in the polygon's plane. A degenerate
    ring (no area, or self-intersecting so that no ear is left) raises GeometryError: it is never
    fanned into triangles that do not cover it.
    """
    poly = np.asarray(poly, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise ValueError(f"poly: expected (k >= 3, 2) vertices, got shape {poly.shape}")
    k = len(poly)
    area2 = 2.0 * signed_area(poly)
    idx = list(range(k)) if area2 > 0 else list(range(k))[::-1]
    eps = TOL.length_mm * max(1.0, float(np.ptp(poly)))
    if abs(area2) <= eps * eps:
        raise GeometryError("section polygon: cannot be triangulated (it has no area)")
    tris = []
    while len(idx) > 3:
        m = len(idx)
        for i in range(m):
            a, b, c = idx[i - 1], idx[i], idx[(i + 1) % m]
            pa, pb, pc = poly[a], poly[b], poly[c]
            cross = (pb[0] - pa[0]) * (pc[1] - pb[1]) - (pb[1] - pa[1]) * (pc[0] - pb[0])
            if cross <= eps * eps:
                continue  # reflex or collinear: not an ear
            others = np.array([j for j in idx if j not in (a, b, c)])
            q = poly[others]
            # no remaining vertex inside or on the candidate ear (that would leave a T-junction)
            d1 = (pb[0] - pa[0]) * (q[:, 1] - pa[1]) - (pb[1] - pa[1]) * (q[:, 0] - pa[0])
            d2 = (pc[0] - pb[0]) * (q[:, 1] - pb[1]) - (pc[1] - pb[1]) * (q[:, 0] - pb[0])
            d3 = (pa[0] - pc[0]) * (q[:, 1] - pc[1]) - (pa[1] - pc[1]) * (q[:, 0] - pc[0])
            if np.any((d1 >= -eps) & (d2 >= -eps) & (d3 >= -eps)):
                continue
            tris.append((a, b, c))
            idx.pop(i)
            break
        else:
            raise GeometryError("section polygon: cannot be triangulated (self-intersecting or degenerate)")
    tris.append(tuple(idx))
    return np.array(tris, dtype=np.int64)


def plane_coords(points) -> np.ndarray:
    """(k, 3) points of a near-planar polygon -> (k, 2) coordinates in its plane (Newell normal)."""
    p = np.asarray(points, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    normal = np.array(
        [
            np.sum((p[:, 1] - q[:, 1]) * (p[:, 2] + q[:, 2])),
            np.sum((p[:, 2] - q[:, 2]) * (p[:, 0] + q[:, 0])),
            np.sum((p[:, 0] - q[:, 0]) * (p[:, 1] + q[:, 1])),
        ]
    )
    normal /= np.linalg.norm(normal)
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rel = p - p.mean(axis=0)
    return np.column_stack([rel @ e1, rel @ e2])


def loft(sections, quads_together: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A closed, watertight, outward-facing triangle mesh through a sequence of closed sections.

    sections : (m, k, 3) float, mm; m >= 2 sections of the same k-vertex simple polygon (same
        vertex order in every section), e.g. a workpiece's cross-section at m stations.
    Returns vertices (m * k, 3) float and faces (F, 3) int; side quads are split into two triangles
    and both ends are capped. quads_together: list each side quad's two triangles one after the
    other (the write-back's order) rather than every quad's first triangle, then every second; the
    same mesh either way, in another face order.
    """
    s = np.asarray(sections, dtype=np.float64)
    if s.ndim != 3 or s.shape[0] < 2 or s.shape[1] < 3 or s.shape[2] != 3:
        raise ValueError(f"sections: expected (m >= 2, k >= 3, 3), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("sections: non-finite coordinates")
    m, k, _ = s.shape
    vid = np.arange(m * k).reshape(m, k)
    a = vid[:-1, :]
    b = np.roll(vid[:-1, :], -1, axis=1)
    c = np.roll(vid[1:, :], -1, axis=1)
    d = vid[1:, :]
    first, second = np.stack([a, b, c], -1), np.stack([a, c, d], -1)  # (m - 1, k, 3) each
    if quads_together:
        sides = np.stack([first, second], -2).reshape(-1, 3)
    else:
        sides = np.concatenate([first.reshape(-1, 3), second.reshape(-1, 3)])
    cap0 = triangulate_polygon(plane_coords(s[0]))
    cap1 = triangulate_polygon(plane_coords(s[-1]))
    # orient both caps like the side walls: a cap's boundary edges must run opposite to the side's
    start = vid[0][cap0]
    end = vid[-1][cap1]
    faces = np.concatenate([sides, _orient_cap(start, vid[0], reverse=True), _orient_cap(end, vid[-1], reverse=False)])
    vertices = s.reshape(-1, 3)
    if signed_volume(vertices, faces) < 0:
        faces = faces[:, ::-1]
    return vertices, np.ascontiguousarray(faces)


def _orient_cap(cap, ring, reverse: bool):
    """Flip a cap's triangles so their ring edges run (reverse=True) against or with the ring order."""
    # the side faces use edge ring[i] -> ring[i+1] on the first ring; the start cap needs the opposite
    pos = {int(v): i for i, v in enumerate(ring)}
    k = len(ring)
    for tri in cap:
        for e in range(3):
            u, v = int(tri[e]), int(tri[(e + 1) % 3])
            if (pos[v] - pos[u]) % k == 1:
                forward = True
                break
            if (pos[u] - pos[v]) % k == 1:
                forward = False
                break
        else:
            continue
        return cap[:, ::-1] if forward == reverse else cap
    return cap


def signed_volume(vertices, faces) -> float:
    """Signed volume (mm^3) enclosed by a closed triangle mesh, positive when its faces point outwards."""
    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.sum(np.einsum("ij,ij->i", v0, np.cross(v1, v2))) / 6.0)
