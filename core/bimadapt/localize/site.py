"""IFC site model for grade control and utility avoidance (section 2.1.1, Fig 2.2).

What is read (any IFC schema ifcopenshell opens; lengths converted to mm on load):
- design grade: every IfcGeographicElement (IFC4) or IfcEarthworksElement / IfcGeographicElement
  (IFC4X3) whose ObjectType or Name contains 'DesignGrade' (case- and space-insensitive), its body
  tessellated; a sloped surface, a trench profile, or both;
- buried utilities: IfcPipeSegment, IfcCableSegment, IfcCableCarrierSegment, IfcDuctSegment with a
  body. Their width is the IfcSweptDiskSolid diameter when the body is one, else the mesh's
  smallest bounding-box extent.

Per tooth position (site frame, mm, z up):
- grade deviation = z_tooth - z_grade(x, y): positive means material remains above grade (cut),
  negative means the tooth is below grade (over-dug, fill);
- distance to the nearest utility's surface, and a warning inside the tolerance zone: the utility's
  width plus ``zone_margin_mm`` (450 mm) each side, the dissertation's 0.9 m band around a thin line
  marking (section 2.1.1, [38]), i.e. a surface distance below 450 mm.

Example::

    site = load_site("ifc_samples/sites/trench_site.ifc")
    q = query_site(site, [12000.0, 0.0, -1200.0])
    q.grade_deviation_mm, q.utility_name, q.utility_distance_mm, q.warning
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SiteModelError

UTILITY_CLASSES = ("IfcPipeSegment", "IfcCableSegment", "IfcCableCarrierSegment", "IfcDuctSegment")
GRADE_CLASSES = ("IfcGeographicElement", "IfcEarthworksElement", "IfcEarthworksFill", "IfcEarthworksCut")


@dataclass(frozen=True)
class SiteOptions:
    """zone_margin_mm: the tolerance zone's margin beyond each side of a utility (default 450 mm)."""

    zone_margin_mm: float = 450.0


@dataclass(frozen=True)
class Surface:
    """A tessellated element: vertices (n, 3) mm site frame, faces (m, 3) int."""

    guid: str
    name: str
    ifc_class: str
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True)
class Utility:
    """A buried utility: its surface and its width (diameter) in mm."""

    surface: Surface
    width_mm: float


@dataclass(frozen=True)
class SiteModel:
    """Design grade surfaces and utilities of one site model."""

    path: str
    grades: tuple[Surface, ...]
    utilities: tuple[Utility, ...]


@dataclass(frozen=True)
class SiteQuery:
    """Grade and utility figures for one point. NaN where there is no grade below the point."""

    grade_z_mm: float
    grade_deviation_mm: float
    utility_name: str
    utility_guid: str
    utility_distance_mm: float
    utility_width_mm: float
    warning: bool

    @property
    def cut_fill(self) -> str:
        if not np.isfinite(self.grade_deviation_mm):
            return "off_grade"
        return "cut" if self.grade_deviation_mm > 0 else "fill"


def is_grade(e) -> bool:
    """Whether the IFC element ``e`` is a design grade (its ObjectType or Name says DesignGrade)."""
    label = " ".join(str(x) for x in (getattr(e, "ObjectType", None), getattr(e, "Name", None)) if x)
    return "designgrade" in label.replace(" ", "").replace("_", "").lower()


def _swept_disk_radius(e, mm: float) -> float | None:
    rep = getattr(e, "Representation", None)
    if rep is None:
        return None
    for r in rep.Representations:
        for item in r.Items:
            if item.is_a("IfcSweptDiskSolid"):
                return float(item.Radius) * mm
    return None


def load_site(path) -> SiteModel:
    """Read the design grade and the utilities of an IFC site model (mm, site frame = IFC world)."""
    import ifcopenshell.geom as geom

    from ..model.ifc import length_scale_to_mm, open_ifc

    f = open_ifc(path)
    mm = length_scale_to_mm(f)
    grades_el = [e for c in GRADE_CLASSES for e in by_type(f, c) if is_grade(e)]
    util_el = [e for c in UTILITY_CLASSES for e in by_type(f, c) if getattr(e, "Representation", None)]
    grades_el = list({e.id(): e for e in grades_el}.values())
    if not grades_el:
        raise SiteModelError(f"{path}: no design grade (an IfcGeographicElement with ObjectType 'DesignGrade')")
    settings = geom.settings()
    settings.set("use-world-coords", True)
    meshes = {}
    for e in grades_el + util_el:
        try:
            shape = geom.create_shape(settings, e)
        except Exception as exc:  # the kernel raises several types
            raise SiteModelError(f"{path}: {e.is_a()} {e.GlobalId} '{e.Name}': no usable body geometry ({exc})") from None
        v = np.asarray(shape.geometry.verts, float).reshape(-1, 3) * 1000.0  # kernel output is metres
        t = np.asarray(shape.geometry.faces, int).reshape(-1, 3)
        if len(t) == 0:
            raise SiteModelError(f"{path}: {e.is_a()} {e.GlobalId} '{e.Name}': empty body")
        meshes[e.id()] = Surface(e.GlobalId, str(e.Name or ""), e.is_a(), v, t)
    utilities = []
    for e in util_el:
        s = meshes[e.id()]
        r = _swept_disk_radius(e, mm)
        width = 2.0 * r if r is not None else float(np.min(np.ptp(s.vertices, axis=0)))
        utilities.append(Utility(s, width))
    return SiteModel(str(path), tuple(meshes[e.id()] for e in grades_el), tuple(utilities))


def by_type(f, cls) -> list:
    """The elements of IFC class ``cls`` in the file ``f``; none when the schema lacks the class."""
    try:
        return f.by_type(cls)
    except RuntimeError:  # class not in this schema
        return []


def grade_z_mm(site: SiteModel, xy) -> float:
    """Height (mm) of the design grade at plan position xy (2,) mm; the highest surface if several, NaN if none."""
    x, y = float(xy[0]), float(xy[1])
    best = np.nan
    for s in site.grades:
        V = s.vertices[s.faces]  # (m, 3, 3)
        a, b, c = V[:, 0, :2], V[:, 1, :2], V[:, 2, :2]
        v0, v1, v2 = b - a, c - a, np.array([x, y]) - a
        den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
        ok = np.abs(den) > 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
            l2 = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
        inside = ok & (l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9)
        if np.any(inside):
            z = (1 - l1 - l2) * V[:, 0, 2] + l1 * V[:, 1, 2] + l2 * V[:, 2, 2]
            zi = float(np.max(z[inside]))
            best = zi if not np.isfinite(best) else max(best, zi)
    return best


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def surface_distance_mm(surface: Surface, p) -> float:
    """Distance (mm) from point p (3,) mm to the triangles of a surface (0 on it)."""
    p = np.asarray(p, float)
    V = surface.vertices[surface.faces]
    a, b, c = V[:, 0], V[:, 1], V[:, 2]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    good = nn > 1e-12
    a, b, c, n, nn = a[good], b[good], c[good], n[good], nn[good]
    n = n / nn[:, None]
    d = np.einsum("ij,ij->i", p - a, n)
    q = p - d[:, None] * n
    # barycentric inside test of the projection
    e0, e1, e2 = b - a, c - a, q - a
    d00, d01, d11 = np.einsum("ij,ij->i", e0, e0), np.einsum("ij,ij->i", e0, e1), np.einsum("ij,ij->i", e1, e1)
    d20, d21 = np.einsum("ij,ij->i", e2, e0), np.einsum("ij,ij->i", e2, e1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    P = np.broadcast_to(p, a.shape)
    edge = np.minimum(np.minimum(_segment_distance(P, a, b), _segment_distance(P, b, c)), _segment_distance(P, c, a))
    dist = np.where(inside, np.abs(d), edge)
    return float(dist.min()) if len(dist) else float("inf")


def _inside_closed(surface: Surface, p) -> bool:
    """Parity of +z ray crossings: True when p is inside a closed mesh."""
    V = surface.vertices[surface.faces]
    x, y = p[0] + 1.234e-3, p[1] + 2.345e-3  # off any shared edge or vertex of the mesh
    a, b, c = V[:, 0], V[:, 1], V[:, 2]
    v0, v1 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    v2 = np.array([x, y]) - a[:, :2]
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    ok = np.abs(den) > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
        l2 = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
        hit = ok & (l1 >= 0) & (l2 >= 0) & (l1 + l2 <= 1)
        z = (1 - l1 - l2) * a[:, 2] + l1 * b[:, 2] + l2 * c[:, 2]
    return bool(np.count_nonzero(hit & (z > p[2])) % 2)


def query_site(site: SiteModel, p, options: SiteOptions = SiteOptions()) -> SiteQuery:
    """Grade deviation and nearest utility for a tooth position p (3,) mm in the site frame."""
    p = np.asarray(p, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p: expected a finite (3,) point in mm, got {p}")
    gz = grade_z_mm(site, p[:2])
    best = (np.inf, None)
    for u in site.utilities:
        d = 0.0 if _inside_closed(u.surface, p) else surface_distance_mm(u.surface, p)
        if d < best[0]:
            best = (d, u)
    d, u = best
    return SiteQuery(
        gz, float(p[2] - gz) if np.isfinite(gz) else float("nan"),
        u.surface.name if u else "", u.surface.guid if u else "", float(d), u.width_mm if u else float("nan"),
        bool(u is not None and d <= options.zone_margin_mm),
    )
