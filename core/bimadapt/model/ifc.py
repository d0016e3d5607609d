"""IFC adapter: read a joint model into a Scene (any IFC2X3/IFC4/IFC4X3 file, any unit), and write
joint models with embedded metadata (the samples, or a user's model authored from data).

Reading converts lengths to mm and plane angles to degrees once, using the project's units. Reading
joints needs no geometry; the geometry of an element with a Body is tessellated by IfcOpenShell's
geometry kernel when a stage asks for it (``Scene.for_joint``: the joint's workpieces finely, the
elements that can occlude them coarsely, see LoadOptions), whatever its representation (extrusions,
B-reps, tessellations, mapped items).

Example::

    from bimadapt.model.ifc import read_ifc
    scene = read_ifc("ifc_samples/specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    print(joint.kind, joint.gap_width_mm, scene.workpieces(joint)[0].name)
"""

from __future__ import annotations

import functools
import math
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import GeometryError, MetadataError, ModelFileError
from . import schema as S
from .metadata import joint_from_metadata, joint_property_values
from .scene import Bound, Joint, Scene, Workpiece

# The arc chord error of the tessellation, mm: far below any sensor's resolution.
CHORD_ERROR_MM = 0.005

_GEOMETRY_SKIP = ("IfcOpeningElement", "IfcVirtualElement", "IfcAnnotation", "IfcSpace", "IfcSpatialElement")
# never workpieces or occluders unless asked (LoadOptions): reinforcement (bars, meshes, tendons),
# openings and other subtraction features, annotations, spaces
NEVER_LOADED = ("IfcReinforcingElement", "IfcFeatureElementSubtraction", "IfcAnnotation", "IfcVirtualElement",
                "IfcSpatialElement")


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------

def open_ifc(path):
    """Open an IFC file or raise ModelFileError naming it."""
    import ifcopenshell

    p = Path(path)
    if p.is_dir():
        raise ModelFileError(f"{path}: is a folder, not a model file")
    if not p.is_file():
        raise ModelFileError(f"{path}: no such file")
    with open(p, "rb") as fh:
        head = fh.read(64)
    if not head.lstrip().startswith(b"ISO-10303-21"):
        raise ModelFileError(f"{path}: not an IFC file (no ISO-10303-21 header)")
    with open(p, "rb") as fh:
        fh.seek(max(0, p.stat().st_size - 256))
        tail = fh.read()
    if b"END-ISO-10303-21" not in tail:
        raise ModelFileError(f"{path}: broken IFC (truncated: no END-ISO-10303-21 trailer)")
    try:
        ifcopenshell.get_log()  # clears the parser's log, whose last error locates a syntax error
    except Exception:  # noqa: BLE001 - an older ifcopenshell without the log
        pass
    try:
        return ifcopenshell.open(str(p))
    except Exception as exc:  # ifcopenshell raises several types for broken files
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFileError(f"{path}: broken IFC ({_syntax_error_line(p) or msg})") from None


def _syntax_error_line(p: Path) -> str:
    """'line N: ...' of the last parse error in ifcopenshell's log (it gives a byte offset), or ''."""
    import re

    import ifcopenshell

    try:
        log = ifcopenshell.get_log() or ""
    except Exception:  # noqa: BLE001
        return ""
    found = re.findall(r"\[error\][^\n]*?\] (.*?) at offset (\d+)(.*)", log)
    if not found:
        return ""
    what, offset, rest = found[-1]
    with open(p, "rb") as fh:
        line = fh.read(int(offset)).count(b"\n") + 1
    return f"syntax error at line {line}: {what.strip()}{rest.rstrip()}"


def length_scale_to_mm(f) -> float:
    """Millimetres per project length unit."""
    import ifcopenshell.util.unit as uu

    return float(uu.calculate_unit_scale(f)) * 1000.0


def angle_scale_to_deg(f) -> float:
    """Degrees per project plane angle unit (IFC's default is the radian)."""
    for assignment in f.by_type("IfcUnitAssignment"):
        for unit in assignment.Units:
            if getattr(unit, "UnitType", None) != "PLANEANGLEUNIT":
                continue
            if unit.is_a("IfcSIUnit"):
                return math.degrees(1.0)
            if unit.is_a("IfcConversionBasedUnit"):
                factor = unit.ConversionFactor
                value = factor.ValueComponent.wrappedValue
                base = factor.UnitComponent
                base_deg = math.degrees(1.0) if base.is_a("IfcSIUnit") else 1.0
                return float(value) * base_deg
    return math.degrees(1.0)


def _property_sets(obj):
    """The IfcPropertySets an object or task is defined by (IfcRelDefinesByProperties)."""
    for rel in getattr(obj, "IsDefinedBy", None) or ():
        if rel.is_a("IfcRelDefinesByProperties"):
            pdef = rel.RelatingPropertyDefinition
            if pdef.is_a("IfcPropertySet"):
                yield pdef


def psets_of(obj, path="") -> dict:
    """{pset name: {property name: IfcProperty entity}} for an object or task; MetadataError naming
    ``path`` and the object when a property set holds a malformed property."""
    out = {}
    for pdef in _property_sets(obj):
        props = [p for p in pdef.HasProperties or ()]
        if not all(hasattr(p, "is_a") and isinstance(getattr(p, "Name", None), str) for p in props):
            raise MetadataError(f"{path}: #{obj.id()} {obj.is_a()}: property set {pdef.Name} holds a malformed property")
        out[pdef.Name] = {p.Name: p for p in props}
    return out


def pset_values(obj, path="") -> dict:
    """{pset name: {property name: the property as a dict}} of an object or task: psets_of's content
    read in one call per property set (entity_instance.get_info, recursive, IfcOpenShell's C++ path:
    a joint's ~45 properties cost one call per set instead of several hundred attribute reads). A
    property is {"type": class, "Name": ..., its attributes}, a value {"type": ..., "wrappedValue": ...}.
    MetadataError naming ``path`` and the object when a property set holds a malformed property."""
    out = {}
    for pdef in _property_sets(obj):
        info = pdef.get_info(recursive=True)
        props = {}
        for q in info.get("HasProperties") or ():
            name = q.get("Name") if isinstance(q, dict) and "type" in q else None
            if not isinstance(name, str):
                raise MetadataError(f"{path}: #{obj.id()} {obj.is_a()}: property set {pdef.Name} holds a malformed property")
            props[name] = q
        out[info.get("Name")] = props
    return out


@functools.lru_cache(maxsize=None)
def _declared_is(schema_identifier: str, name: str, expected: str) -> bool:
    """entity_instance.is_a(expected) for a value of type ``name``: the type itself or a type declared
    from it (IfcPositiveLengthMeasure is an IfcLengthMeasure), an entity or one of its supertypes."""
    import ifcopenshell.ifcopenshell_wrapper as w

    schema = w.schema_by_name(schema_identifier)
    want = expected.lower()
    try:
        decl = schema.declaration_by_name(name)
    except Exception:  # noqa: BLE001 - not a type of this schema
        return False
    while decl is not None:
        if decl.name().lower() == want:
            return True
        if decl.as_entity() is not None:
            decl = decl.as_entity().supertype()
        elif decl.as_type_declaration() is not None:
            named = decl.as_type_declaration().declared_type().as_named_type()
            decl = None if named is None else named.declared_type()
        else:
            decl = None
    return False


class _Reader:
    """Reads the embedded metadata of one element (pset_values' dicts), converting units, naming what
    is wrong."""

    def __init__(self, path, psets, label, mm, deg, schema_identifier="IFC4"):
        self.path, self.psets, self.label, self.mm, self.deg = path, psets, label, mm, deg
        self.schema = schema_identifier
        self._scales = {"length": mm, "angle": deg}

    def _where(self, p: S.Prop) -> str:
        return f"{self.path}: {self.label}: {p.pset}.{p.name}"

    def is_a(self, v, ifc_type: str) -> bool:
        """Whether the value dict ``v`` is an ``ifc_type`` (or a type declared from it)."""
        t = v.get("type") if isinstance(v, dict) else None
        return t == ifc_type or (isinstance(t, str) and _declared_is(self.schema, t, ifc_type))

    def _value(self, p: S.Prop, v):
        # called ~45 times per joint (a building has thousands): the checks in the order of the errors,
        # without a call per check
        if v is None:
            raise MetadataError(f"{self._where(p)}: empty value")
        if not isinstance(v, dict) or "type" not in v:
            raise MetadataError(f"{self._where(p)}: expected {p.ifc_type}, got {type(v).__name__} {v!r:.40}")
        t = v["type"]
        if t != p.ifc_type and not (isinstance(t, str) and _declared_is(self.schema, t, p.ifc_type)):
            raise MetadataError(f"{self._where(p)}: expected {p.ifc_type}, got {t}")
        raw = v.get("wrappedValue")
        if p.quantity == "text":
            if not isinstance(raw, str) or not raw:
                raise MetadataError(f"{self._where(p)}: expected a non-empty label")
            if p.enum and raw not in p.enum:
                raise MetadataError(f"{self._where(p)}: '{raw}' is not one of {', '.join(p.enum)}")
            return raw
        if type(raw) is not float and (not isinstance(raw, (int, float)) or isinstance(raw, bool)):
            raise MetadataError(f"{self._where(p)}: expected a number, got {raw!r}")
        val = float(raw) * self._scales.get(p.quantity, 1.0)
        if not math.isfinite(val):
            raise MetadataError(f"{self._where(p)}: not a finite number")
        return val

    def get(self, pset: str, name: str):
        p = S.prop(pset, name)
        props = self.psets.get(pset)
        entity = None if props is None else props.get(name)
        if entity is None:
            if p.required and S.PSETS[pset].required:
                what = f"missing property set {pset}" if props is None else "missing property"
                raise MetadataError(f"{self._where(p)}: {what}")
            return p.default
        cls = entity["type"]
        if p.kind in ("single", "enum"):
            if cls != "IfcPropertySingleValue":
                raise MetadataError(f"{self._where(p)}: expected IfcPropertySingleValue, got {cls}")
            return self._value(p, entity.get("NominalValue"))
        if p.kind == "bounded":
            if cls != "IfcPropertyBoundedValue":
                raise MetadataError(f"{self._where(p)}: expected IfcPropertyBoundedValue, got {cls}")
            lo, hi = self._value(p, entity.get("LowerBoundValue")), self._value(p, entity.get("UpperBoundValue"))
            if lo > hi:
                raise MetadataError(f"{self._where(p)}: lower bound {lo:g} exceeds upper bound {hi:g}")
            return Bound(lo, hi)
        if cls != "IfcPropertyListValue":
            raise MetadataError(f"{self._where(p)}: expected IfcPropertyListValue, got {cls}")
        values = entity.get("ListValues") or ()
        if len(values) != p.size:
            raise MetadataError(f"{self._where(p)}: expected {p.size} values, got {len(values)}")
        return tuple([self._value(p, v) for v in values])


def _placement_file_units(element) -> np.ndarray:
    import ifcopenshell.util.placement as up

    if element.ObjectPlacement is None:
        return np.eye(4)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # a degenerate axis: checked as non-rigid
        return np.array(up.get_local_placement(element.ObjectPlacement), dtype=np.float64)


def _placement_mm(element, mm: float, memo: dict | None = None) -> np.ndarray:
    """(4, 4) world placement of ``element`` in mm. memo: shared by the elements of one file
    (_placement_memo: plain floats, each parent placement once); a placement it cannot compute (a
    zero axis, say) is left to ifcopenshell.util.placement, whose NaNs the checks refuse."""
    T = None
    if memo is not None:
        try:
            T = _placement_memo(element.ObjectPlacement, memo).copy()
        except (ZeroDivisionError, AttributeError, TypeError, IndexError, ValueError):
            T = None
    if T is None:
        T = _placement_file_units(element)
    T[:3, 3] *= mm
    return T


def _element_label(e) -> str:
    name = f" '{e.Name}'" if getattr(e, "Name", None) else ""
    return f"{e.is_a()} {e.GlobalId}{name}"


def tessellate_elements(f, elements, chord_error_mm: float = CHORD_ERROR_MM) -> dict:
    """{GlobalId: (vertices (V,3) float mm world, faces (F,3) int)} of ``elements`` (design Body only).

    The one tessellation of IFC bodies (read_ifc and joint discovery use it): IfcOpenShell's kernel in
    world coordinates, openings subtracted, any representation type, user-defined views (bimadapt's
    AS_PERCEIVED bodies) left out. ``chord_error_mm`` bounds the arc chord error; planar faces are
    exact whatever it is.
    """
    return _tessellate(f, None, elements, None, chord_error_mm)


def _tessellate(f, path, elements, mm, chord_error_mm: float = CHORD_ERROR_MM) -> dict:
    """{GlobalId: (vertices (V,3) mm world, faces (F,3))} for elements with a Body."""
    import multiprocessing

    import ifcopenshell.geom as geom

    if not elements:
        return {}
    settings = geom.settings()
    settings.set("use-world-coords", True)
    settings.set("mesher-linear-deflection", chord_error_mm / 1000.0)
    # the angular deflection bounds facets on small radii; coarse tessellations may use large angles
    settings.set("mesher-angular-deflection", 0.1 if chord_error_mm < 0.1 else 0.5)
    settings.set("weld-vertices", True)
    # the design body: every context but user-defined views (bimadapt's AS_PERCEIVED results, say),
    # which would otherwise replace the design shape of an element that carries both
    def is_design_body(c):
        if not c.is_a("IfcGeometricRepresentationSubContext"):
            return True  # a body put straight into the model context
        return c.ContextIdentifier in ("Body", "Facetation", None) and c.TargetView != "USERDEFINED"

    design = [c.id() for c in f.by_type("IfcGeometricRepresentationContext") if is_design_body(c)]
    settings.set("context-ids", design)
    out = {}
    it = geom.iterator(settings, f, max(1, min(2, multiprocessing.cpu_count())), include=elements)
    if it.initialize():
        while True:
            shape = it.get()
            g = shape.geometry
            v = np.asarray(g.verts, dtype=np.float64).reshape(-1, 3) * 1000.0  # kernel output is metres
            tri = np.asarray(g.faces, dtype=np.int64).reshape(-1, 3)
            out[shape.guid] = (v, tri)
            if not it.next():
                break
    return out


@dataclass(frozen=True)
class LoadOptions:
    """How an IFC model's geometry is loaded (lengths mm).

    fine_chord_mm: the chord error on a joint's workpieces (well below any profiler's resolution);
    coarse_chord_mm: on every other element (occluders: 1-5 mm is plenty to cast a shadow);
    triangle_budget: the most triangles one element may have; a workpiece over it is tessellated again
    ``simplify_factor`` times coarser until it fits (and a warning says so), any other element is
    skipped (with a warning). never_loaded: classes (and subclasses) that are never workpieces or
    occluders (reinforcement, openings, annotations, spaces), unless a joint names one as a workpiece
    or ``include`` asks for the class.
    """

    fine_chord_mm: float = CHORD_ERROR_MM
    coarse_chord_mm: float = 1.0
    triangle_budget: int = 200_000
    simplify_factor: float = 10.0
    never_loaded: tuple[str, ...] = NEVER_LOADED
    include: tuple[str, ...] = ()


def _ids_of(f, classes) -> set:
    """Step ids of the instances of ``classes`` (and their subclasses; a class the schema lacks has none):
    one by_type per class instead of an is_a per element and class."""
    out = set()
    for c in classes:
        try:
            out.update(e.id() for e in f.by_type(c))
        except RuntimeError:  # not in this schema (IfcSpatialElement in IFC2X3)
            pass
    return out


# Attribute positions that IFC2X3, IFC4 and IFC4X3 share (their inheritance fixes them): entity_instance[i]
# costs a third of an attribute read by name, and the element index reads a few per element of a building
_NAME, _REPRESENTATION = 2, 6  # IfcRoot.Name, IfcProduct.Representation (0: IfcRoot.GlobalId)
_REPRESENTATIONS = 2  # IfcProductRepresentation.Representations
_IDENTIFIER = 1  # IfcRepresentation.RepresentationIdentifier


def _body_elements(f, exclude, include=()) -> list:
    """IfcElements with a Body representation, not of an ``exclude`` class (unless in ``include``)."""
    skip = _ids_of(f, exclude) - _ids_of(f, include)
    out = []
    for e in f.by_type("IfcElement"):
        if e.id() in skip:
            continue
        rep = e[_REPRESENTATION]
        if rep is None or not any(r[_IDENTIFIER] in ("Body", None) for r in rep[_REPRESENTATIONS]):
            continue
        out.append(e)
    return out


class _IfcGeometry:
    """Tessellates elements of an open model on demand: LazyObjects' loader (see LoadOptions)."""

    def __init__(self, f, path, mm, options: LoadOptions):
        self.f, self.path, self.mm, self.opt = f, path, mm, options

    def __call__(self, ids, fine) -> tuple[dict, list]:
        """({id: Workpiece}, [(id, warning)]) of ``ids``, those in ``fine`` at the fine chord error."""
        from .scene import LOG

        opt, warnings, out = self.opt, [], {}
        by_id = {k: self.f.by_guid(k) for k in ids}
        groups = [([by_id[k] for k in ids if k in fine], opt.fine_chord_mm, True),
                  ([by_id[k] for k in ids if k not in fine], opt.coarse_chord_mm, False)]
        for elements, chord, is_fine in groups:
            while elements:
                meshes = _tessellate(self.f, self.path, elements, self.mm, chord)
                over = []
                for e in elements:
                    v, tri = meshes.get(e.GlobalId, (None, None))
                    if v is None or len(tri) == 0:
                        continue
                    if len(tri) > opt.triangle_budget:
                        over.append(e)
                        continue
                    out[e.GlobalId] = Workpiece(id=e.GlobalId, name=e.Name or e.GlobalId, type=e.is_a(), vertices=v,
                                                faces=tri, T_world_object=_placement_mm(e, self.mm))
                elements = []
                for e in over:
                    n = len(meshes[e.GlobalId][1])
                    if is_fine and chord * opt.simplify_factor <= opt.coarse_chord_mm:
                        msg = (f"{self.path}: {_element_label(e)}: {n} triangles at a {chord:g} mm chord error exceed the "
                               f"budget of {opt.triangle_budget}: simplified to {chord * opt.simplify_factor:g} mm")
                        elements.append(e)
                    else:
                        msg = (f"{self.path}: {_element_label(e)}: {n} triangles at a {chord:g} mm chord error exceed the "
                               f"budget of {opt.triangle_budget}: skipped")
                    warnings.append((e.GlobalId, msg))
                    LOG.warning(msg)
                chord *= opt.simplify_factor
        return out, warnings


def _joint_elements(f) -> list:
    """The elements carrying BIMADAPT_Joint, found from the property sets (one pass over the sets of
    that name, not an inverse lookup per element), in file order."""
    name = S.PSETS[S.PREFIX + "Joint"].name
    found = {}
    for ps in f.by_type("IfcPropertySet"):
        if ps[_NAME] != name:
            continue
        for rel in getattr(ps, "DefinesOccurrence", None) or getattr(ps, "PropertyDefinitionOf", None) or ():
            for o in rel.RelatedObjects:
                if o.is_a("IfcElement"):
                    found[o.id()] = o
    return [found[k] for k in sorted(found)]


def read_ifc(path, options: LoadOptions | None = None, joint_ids=None, ifc_file=None, file_is_path: bool = False) -> Scene:
    """Load an IFC joint model as a Scene in mm (see module docstring), without tessellating anything.

    The joints are read from their metadata alone; ``scene.objects`` is a LazyObjects whose keys are
    the elements with a Body (LoadOptions.never_loaded left out), tessellated on first access (their
    boxes estimated on first use), and ``scene.for_joint(joint, reach_mm)`` tessellates just what
    perceiving one joint needs. joint_ids: read only these joints' metadata (what ``adapt`` needs of
    a building with thousands); when one of them is not a joint, all are read, so that the error
    lists them. ifc_file: the model at ``path``, already open (validate reads it once); file_is_path:
    ``ifc_file`` is the file at ``path`` as it is on disk, unchanged (its element index and boxes are
    then cached by the file's content as when ``path`` is opened here).
    """
    from .scene import LazyObjects

    opt = options or LoadOptions()
    f = open_ifc(path) if ifc_file is None else ifc_file
    mm, deg = length_scale_to_mm(f), angle_scale_to_deg(f)
    digest = _Digest(path if ifc_file is None or file_is_path else None)
    joint_gids, rows = _element_index(f, opt, digest)
    joint_ids_all = set(joint_gids)
    if joint_ids is not None and set(joint_ids) <= joint_ids_all:
        read = sorted((f.by_guid(g) for g in set(joint_ids)), key=lambda e: e.id())
    else:
        read = [f.by_guid(g) for g in joint_gids]
    named = {w.GlobalId for e in read for r in getattr(e, "IsConnectionRealization", None) or ()
             if r.is_a("IfcRelConnectsWithRealizingElements") for w in (r.RelatingElement, r.RelatedElement)}
    info = {g: (name, cls) for g, name, cls, never in rows if g not in joint_ids_all and (not never or g in named)}
    joints = {}
    memo: dict = {}  # placements, shared by the joints
    for e in read:
        joints[e.GlobalId] = _read_joint(f, path, e, info, mm, deg, memo)
    fine = {w for j in joints.values() for w in (j.workpiece_a, j.workpiece_b)}
    objects = LazyObjects(info, _Bounds(f, list(info), mm, digest), _IfcGeometry(f, path, mm, opt), fine)
    return Scene(source=str(path), format="ifc", objects=objects, joints=joints, unit_to_mm=mm, schema=f.schema)


def _placement_memo(p, memo: dict) -> np.ndarray:
    """(4, 4) world placement of an IfcLocalPlacement, file units, its parents' computed once (``memo``)."""
    import ifcopenshell.util.placement as up

    if p is None:
        return np.eye(4)
    k = p.id()
    if k not in memo:
        if p.is_a() != "IfcLocalPlacement":
            memo[k] = np.asarray(up.get_local_placement(p), dtype=np.float64)
        else:
            parent = _placement_memo(p[0], memo)  # PlacementRelTo (every schema's position 0)
            from .bounds import axis2placement

            memo[k] = parent @ axis2placement(p[1])  # RelativePlacement
    return memo[k]


BOXES_VERSION = 1  # of bounds.element_box's results: a change to it must change this (the cache's key)
BOXES_CACHED_FROM = 1000  # elements: a smaller model's boxes take well under a second, they are not cached
INDEX_VERSION = 1  # of _element_index's rows: a change to it must change this (the cache's key)
INDEX_CACHED_FROM = 1_000_000  # bytes: a smaller file's index takes a few tens of ms, it is not cached


class _Digest:
    """The SHA-256 of the model file, computed once when a cache asks for it (None: no file, no cache)."""

    def __init__(self, path):
        self.path, self._hex = path, None

    def hex(self) -> str | None:
        if self.path is None:
            return None
        if self._hex is None:
            from ..disk_cache import file_digest

            try:
                self._hex = file_digest(self.path)
            except OSError:
                self.path = None
                return None
        return self._hex


def _element_index(f, opt: LoadOptions, digest: _Digest) -> tuple[list, list]:
    """(GlobalIds of the joint elements, [(GlobalId, name, class, never loaded)] of the elements with a
    Body), both in file order: what read_ifc lists before reading a joint (_joint_elements,
    _body_elements, the never-loaded classes of ``opt``: about half a second on a 10,000-element
    building). A file of INDEX_CACHED_FROM bytes or more keeps it in the cache folder (``boxes/``, keyed
    by the file's SHA-256, INDEX_VERSION and ``opt``'s classes), beside its elements' boxes."""
    import hashlib
    import io

    where = None
    if digest.path is not None and Path(digest.path).stat().st_size >= INDEX_CACHED_FROM and digest.hex():
        from ..disk_cache import cache_dir

        classes = hashlib.sha256(repr((_GEOMETRY_SKIP, opt.never_loaded, opt.include)).encode()).hexdigest()[:12]
        where = cache_dir("boxes") / f"{digest.hex()[:32]}-index-v{INDEX_VERSION}-{classes}.npz"
        if where.is_file():
            try:
                with np.load(where, allow_pickle=False) as z:
                    rows = list(zip(z["gids"].tolist(), z["names"].tolist(), z["classes"].tolist(),
                                    z["never"].tolist()))
                    return z["joints"].tolist(), rows
            except (OSError, ValueError, KeyError):
                pass  # damaged: made again
    joint_gids = [e.GlobalId for e in _joint_elements(f)]
    never = _ids_of(f, opt.never_loaded) - _ids_of(f, opt.include)
    rows = [(e[0], e[_NAME] or e[0], e.is_a(), e.id() in never) for e in _body_elements(f, _GEOMETRY_SKIP)]  # 0: GlobalId
    if where is not None:
        from ..atomic import write_bytes
        from ..errors import OutputError

        buf = io.BytesIO()
        np.savez(buf, joints=np.array(joint_gids, dtype=str), gids=np.array([r[0] for r in rows], dtype=str),
                 names=np.array([r[1] for r in rows], dtype=str), classes=np.array([r[2] for r in rows], dtype=str),
                 never=np.array([r[3] for r in rows], dtype=bool))
        try:
            write_bytes(where, buf.getvalue())
        except (OSError, OutputError):
            pass  # not writable: made again next time
    return joint_gids, rows


class _Bounds(dict):
    """{GlobalId: (2, 3) mm world box or None} of the elements, estimated (bounds.element_box) on first use.

    The boxes of a model file are kept in the cache folder (bimadapt.disk_cache, ``boxes/``), keyed by the
    file's SHA-256: the next load of the same file (adapt of its next joint) reads them instead of
    estimating every element's again (3 s of a 10,000-element building's 5 s); a model with fewer than
    BOXES_CACHED_FROM elements is not cached. f, ids: the model and the elements' GlobalIds; digest: the
    file's _Digest (its path None: no cache)."""

    def __init__(self, f, ids, mm, digest=None):
        super().__init__()
        self._f, self._ids, self._mm, self._done = f, ids, mm, False
        self._digest = digest if digest is not None else _Digest(None)
        self._path = self._digest.path

    def _cache_file(self):
        from ..disk_cache import cache_dir

        h = self._digest.hex()
        return None if h is None else cache_dir("boxes") / f"{h[:32]}-v{BOXES_VERSION}.npz"

    def _fill(self):
        if self._done:
            return
        self._done = True
        from .bounds import element_box

        use_cache = self._path is not None and len(self._ids) >= BOXES_CACHED_FROM
        cached, where = {}, self._cache_file() if use_cache else None
        if where is not None and where.is_file():
            try:
                with np.load(where, allow_pickle=False) as z:
                    cached = dict(zip(z["ids"].tolist(), z["boxes"]))
            except (OSError, ValueError, KeyError):
                cached = {}  # damaged: estimated again
        memo: dict = {}
        maps: dict = {}  # a type's mapped representation, bounded once
        missing = 0
        for g in self._ids:
            if g in cached:
                box = cached[g]
                box = None if np.isnan(box).any() else np.array(box, dtype=np.float64)
            else:
                missing += 1
                e = self._f.by_guid(g)
                box = element_box(e, _placement_memo(e.ObjectPlacement, memo), maps)
                box = None if box is None else box * self._mm
            dict.__setitem__(self, g, box)
        if where is not None and missing:
            ids = list(dict.keys(self))
            boxes = np.array([np.full((2, 3), np.nan) if dict.__getitem__(self, k) is None else dict.__getitem__(self, k)
                              for k in ids], dtype=np.float64).reshape(-1, 2, 3)
            import io

            from ..atomic import write_bytes
            from ..errors import OutputError

            buf = io.BytesIO()
            np.savez(buf, ids=np.array(ids, dtype=str), boxes=boxes)
            try:
                write_bytes(where, buf.getvalue())
            except (OSError, OutputError):
                pass  # not writable: estimated again next time

    def of(self, ids) -> dict:
        """{id: box or None} of ``ids`` alone: the estimates of every element once they are made (or
        read from the cache), else estimated for these elements only (validate's joint scope)."""
        if not self._done and self._path is not None and len(self._ids) >= BOXES_CACHED_FROM:
            where = self._cache_file()
            if where is not None and where.is_file():  # every element's, from an earlier load
                self._fill()
        if self._done:
            return {k: dict.get(self, k) for k in ids}
        from .bounds import element_box

        known = set(self._ids)
        memo: dict = {}
        maps: dict = {}
        out = {}
        for k in ids:
            e = self._f.by_guid(k) if k in known else None
            box = None if e is None else element_box(e, _placement_memo(e.ObjectPlacement, memo), maps)
            out[k] = None if box is None else box * self._mm
        return out

    def get(self, key, default=None):
        self._fill()
        return dict.get(self, key, default)

    def __getitem__(self, key):
        self._fill()
        return dict.__getitem__(self, key)


class _Label:
    """``prefix`` + _element_label(e) + ``suffix``, made only when an error message formats it (a
    building's thousands of joints read without one)."""

    __slots__ = ("prefix", "e", "suffix")

    def __init__(self, prefix, e, suffix=""):
        self.prefix, self.e, self.suffix = prefix, e, suffix

    def __str__(self) -> str:
        return f"{self.prefix}{_element_label(self.e)}{self.suffix}"

    def __format__(self, spec) -> str:
        return format(str(self), spec)


def _read_joint(f, path, e, objects, mm, deg, memo=None) -> Joint:
    label = _Label("", e)
    rd = _Reader(path, pset_values(e, path), _Label("joint ", e), mm, deg, f.schema_identifier)
    J, P, C, U, F = (S.PREFIX + n for n in ("Joint", "ProcessTolerances", "ConstructionTolerances", "Uncertainty", "FillTask"))

    rels = [r for r in getattr(e, "IsConnectionRealization", None) or () if r.is_a("IfcRelConnectsWithRealizingElements")]
    if len(rels) != 1:
        raise MetadataError(
            f"{path}: joint {label}: expected one IfcRelConnectsWithRealizingElements naming its two workpieces, found {len(rels)}"
        )
    a, b = rels[0].RelatingElement, rels[0].RelatedElement
    for role, w in (("A", a), ("B", b)):
        if w.GlobalId not in objects:  # no Body representation (its tessellation is checked on loading)
            raise GeometryError(f"{path}: workpiece {role} {_element_label(w)} of joint {e.GlobalId} has no Body geometry")

    tasks = [
        o for rel in getattr(e, "ReferencedBy", None) or () if rel.is_a("IfcRelAssignsToProduct")
        for o in rel.RelatedObjects if o.is_a("IfcTask")
    ]
    task_psets = [(t, pset_values(t, path)) for t in tasks]
    fill_tasks = [(t, ps) for t, ps in task_psets if S.PREFIX + "FillTask" in ps]
    if not fill_tasks:
        raise MetadataError(f"{path}: joint {label}: no IfcTask with {F} assigned to it (IfcRelAssignsToProduct)")
    task, task_values = fill_tasks[0]
    tr = _Reader(path, task_values, _Label("task ", task, f" of joint {e.GlobalId}"), mm, deg, f.schema_identifier)

    joint = joint_from_metadata(
        _with_standard(rd), tr.get, id=e.GlobalId, name=e.Name or e.GlobalId, workpiece_a=a.GlobalId,
        workpiece_b=b.GlobalId, T_world_joint=_placement_mm(e, mm, memo), task_id=task.GlobalId, task_name=task.Name or "",
        where=_Label(f"{path}: joint ", e),
    )
    ctype = rels[0].ConnectionType
    if ctype in S.CONNECTION_TYPES:
        from dataclasses import replace

        joint = replace(joint, connection_type=ctype)
    return joint


def _with_standard(rd: "_Reader"):
    """rd.get, reading the standard's property (schema.STANDARD_PROPERTIES) where ours is absent, and
    refusing a standard value that disagrees with ours."""

    def get(pset, name):
        sp = S.standard_for(pset, name)
        std = None if sp is None else (rd.psets.get(sp.pset) or {}).get(sp.name)
        if std is None:
            return rd.get(pset, name)
        where = f"{rd.path}: {rd.label}: {sp.pset}.{sp.name}"
        v = std.get("NominalValue") if std.get("type") == "IfcPropertySingleValue" else None
        if v is None or not rd.is_a(v, sp.ifc_type) or not isinstance(v.get("wrappedValue"), (int, float)):
            raise MetadataError(f"{where}: expected IfcPropertySingleValue of {sp.ifc_type}")
        width = float(v["wrappedValue"]) * {"length": rd.mm, "angle": rd.deg}[sp.quantity]
        if not (math.isfinite(width) and width >= 0.0):
            raise MetadataError(f"{where}: not a finite, non-negative range width")
        standard = Bound(-0.5 * width, 0.5 * width)
        if name not in (rd.psets.get(pset) or {}):
            return standard
        ours = rd.get(pset, name)
        if abs(ours.lower + ours.upper) <= 1e-9 * max(1.0, abs(ours.upper)) and abs(ours.upper - standard.upper) > 1e-6 * max(1.0, width):
            raise MetadataError(f"{where}: {width:g} disagrees with {pset}.{name} "
                                f"[{ours.lower:g}, {ours.upper:g}] (a range width of {ours.upper - ours.lower:g})")
        return ours

    return get


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ElementDesign:
    """An element to write: a closed profile extruded along the local +z of ``T_world_object``.

    profile: ordered closed boundary as ("line", p0, p1) and ("arc", p0, pmid, p1) tuples of (x, y) mm
    in the element's local x-y plane. Or give ``mesh`` = (vertices (V,3) mm local, faces (F,3)) for a
    tessellated body.
    """

    key: str
    name: str
    ifc_class: str
    T_world_object: np.ndarray
    profile: tuple = ()
    extrusion_mm: float = 0.0
    mesh: tuple | None = None
    predefined_type: str | None = None
    object_type: str | None = None


@dataclass(frozen=True, eq=False)
class JointDesign:
    """A joint to write: its Joint data (T_world_joint, corners, metadata) and the keys of A and B."""

    key: str
    joint: Joint
    workpiece_a: str
    workpiece_b: str
    ifc_class: str = "IfcBuildingElementProxy"


def deterministic_guid(namespace: str, key: str) -> str:
    """A stable IFC GlobalId for ``key`` (uuid5), so that regeneration is byte-identical."""
    import ifcopenshell.guid

    return ifcopenshell.guid.compress(uuid.uuid5(uuid.NAMESPACE_URL, f"bimadapt:{namespace}:{key}").hex)


class _Writer:
    def __init__(self, name, schema, length_unit, stamp):
        import ifcopenshell
        import ifcopenshell.api.context
        import ifcopenshell.api.project
        import ifcopenshell.api.root
        import ifcopenshell.api.unit

        self.api = ifcopenshell.api
        self.name = name
        self.f = f = ifcopenshell.api.project.create_file(version=schema)
        self.counter = 0
        self.assigned = set()
        self.before = set()  # ids of the entities the model had before (none: a new file)
        self.scale = {"MILLIMETRE": 1.0, "METRE": 1000.0}[length_unit]  # mm per unit
        self.deg = 1.0  # degrees per plane angle unit
        self.owner_history = None
        self.project = self.create("IfcProject", name)
        length = self.api.unit.add_si_unit(f, unit_type="LENGTHUNIT", prefix="MILLI" if length_unit == "MILLIMETRE" else None)
        area = self.api.unit.add_si_unit(f, unit_type="AREAUNIT", prefix="MILLI" if length_unit == "MILLIMETRE" else None)
        volume = self.api.unit.add_si_unit(f, unit_type="VOLUMEUNIT", prefix="MILLI" if length_unit == "MILLIMETRE" else None)
        angle = self.api.unit.add_conversion_based_unit(f, name="degree")
        assignment = self.api.unit.assign_unit(f, units=[length, area, volume, angle])
        assignment.Units = [length, area, volume, angle]  # the api keeps a set: fix the order
        model = self.api.context.add_context(f, context_type="Model")
        self.body = self.api.context.add_context(
            f, context_type="Model", context_identifier="Body", target_view="MODEL_VIEW", parent=model
        )
        self.axis = self.api.context.add_context(
            f, context_type="Model", context_identifier="Axis", target_view="GRAPH_VIEW", parent=model
        )
        site = self.create("IfcSite", "Site")
        building = self.create("IfcBuilding", "Building")
        self.storey = self.create("IfcBuildingStorey", "Level 0")
        import ifcopenshell.api.aggregate

        self.api.aggregate.assign_object(f, products=[site], relating_object=self.project)
        self.api.aggregate.assign_object(f, products=[building], relating_object=site)
        self.api.aggregate.assign_object(f, products=[self.storey], relating_object=building)
        for s in (site, building, self.storey):
            self.place(s, np.eye(4))
        f.header.file_name.name = f"{name}.ifc"
        f.header.file_name.time_stamp = stamp
        f.header.file_name.author = ("bimadapt",)
        f.header.file_name.organization = ("bimadapt",)

    def guid(self, key):
        g = deterministic_guid(self.name, key)
        self.assigned.add(g)
        return g

    def fix_guids(self):
        """Give the entities that ifcopenshell.api created (with random GlobalIds) stable ones; the
        model's own entities keep theirs."""
        for e in self.f.by_type("IfcRoot"):
            if e.id() not in self.before and e.GlobalId not in self.assigned:
                e.GlobalId = self.guid(f"{e.is_a()}#{e.id()}")

    def create(self, ifc_class, name, key=None, predefined_type=None):
        self.counter += 1
        e = self.api.root.create_entity(self.f, ifc_class=ifc_class, name=name, predefined_type=predefined_type)
        e.GlobalId = self.guid(key or f"{ifc_class}:{name}:{self.counter}")
        return e

    def place(self, product, T_mm):
        T = np.array(T_mm, dtype=np.float64)
        T[:3, 3] /= self.scale
        self.api.geometry.edit_object_placement(self.f, product=product, matrix=T, is_si=False)

    def u(self, mm):
        return float(mm) / self.scale

    def profile_solid(self, profile, depth_mm):
        f = self.f
        points, segments = [], []

        def index(p):
            q = (round(self.u(p[0]), 9), round(self.u(p[1]), 9))
            if points and points[-1] == q:
                return len(points)
            points.append(q)
            return len(points)

        first = None
        for seg in profile:
            kind, *pts = seg
            ids = []
            for k, p in enumerate(pts):
                if k == 0 and points:
                    ids.append(len(points))  # shares the previous end point
                    continue
                ids.append(index(p))
            if first is None:
                first = ids[0]
            if kind == "line":
                segments.append(("line", ids))
            elif kind == "arc":
                segments.append(("arc", ids))
            else:
                raise ValueError(f"profile segment kind must be 'line' or 'arc', not {kind!r}")
        # close: the last point equals the first
        if points[-1] == points[0]:
            points.pop()
            last_kind, last_ids = segments[-1]
            segments[-1] = (last_kind, last_ids[:-1] + [1])
        segs = [
            f.createIfcLineIndex(ids) if k == "line" else f.createIfcArcIndex(ids) for k, ids in segments
        ]
        plist = f.createIfcCartesianPointList2D([list(p) for p in points])
        curve = f.createIfcIndexedPolyCurve(plist, segs, False)
        prof = f.createIfcArbitraryClosedProfileDef("AREA", None, curve)
        pos = f.createIfcAxis2Placement3D(f.createIfcCartesianPoint((0.0, 0.0, 0.0)), None, None)
        solid = f.createIfcExtrudedAreaSolid(prof, pos, f.createIfcDirection((0.0, 0.0, 1.0)), self.u(depth_mm))
        return f.createIfcShapeRepresentation(self.body, "Body", "SweptSolid", [solid])

    def mesh_rep(self, vertices, faces):
        f = self.f
        pts = f.createIfcCartesianPointList3D([[self.u(c) for c in v] for v in np.asarray(vertices)])
        idx = [[int(i) + 1 for i in tri] for tri in np.asarray(faces)]
        fs = f.createIfcTriangulatedFaceSet(pts, None, True, idx, None)
        return f.createIfcShapeRepresentation(self.body, "Body", "Tessellation", [fs])

    def assign_rep(self, product, rep):
        self.api.geometry.assign_representation(self.f, product=product, representation=rep)

    def axis_rep(self, length_mm):
        f = self.f
        line = f.createIfcPolyline(
            [f.createIfcCartesianPoint((0.0, 0.0, 0.0)), f.createIfcCartesianPoint((0.0, 0.0, self.u(length_mm)))]
        )
        return f.createIfcShapeRepresentation(self.axis, "Axis", "Curve3D", [line])

    def measure(self, p: S.Prop, value):
        if p.quantity == "length":
            value = self.u(value)
        elif p.quantity == "angle":
            value = float(value) / self.deg
        if p.quantity == "text":
            return self.f.create_entity(p.ifc_type, str(value))
        if p.quantity == "int":
            return self.f.create_entity(p.ifc_type, int(value))
        return self.f.create_entity(p.ifc_type, float(value))

    def prop_entity(self, p: S.Prop, value):
        f = self.f
        if p.kind in ("single", "enum"):
            return f.createIfcPropertySingleValue(p.name, None, self.measure(p, value), None)
        if p.kind == "bounded":
            # by keyword: IFC2X3's IfcPropertyBoundedValue has no SetPointValue
            return f.create_entity("IfcPropertyBoundedValue", Name=p.name, UpperBoundValue=self.measure(p, value.upper),
                                   LowerBoundValue=self.measure(p, value.lower))
        return f.createIfcPropertyListValue(p.name, None, [self.measure(p, v) for v in value], None)

    def pset(self, obj, pset_name, values: dict, key):
        props = [self.prop_entity(S.prop(pset_name, n), v) for n, v in values.items()]
        oh = self.owner_history
        ps = self.f.createIfcPropertySet(self.guid(f"pset:{key}:{pset_name}"), oh, pset_name, None, props)
        self.f.createIfcRelDefinesByProperties(self.guid(f"rel:{key}:{pset_name}"), oh, None, None, [obj], ps)


def _add_joint(w, key, jt: Joint, a, b, ifc_class):
    """Write one joint into ``w.f``: element, placement, axis, psets, connection, fill task; (joint, task)."""
    f = w.f
    e = w.create(ifc_class, jt.name, key=f"joint:{key}", predefined_type="USERDEFINED")
    e.ObjectType = "SEALANT_JOINT" if jt.fill.work_type == "caulking" else jt.fill.work_type.upper() + "_JOINT"
    w.place(e, jt.T_world_joint)
    axis = w.axis_rep(jt.length_mm)
    if axis is not None:
        w.assign_rep(e, axis)
    values = joint_property_values(jt)
    for pset_name, vals in values.items():
        if S.PSETS[pset_name].on == "joint":
            w.pset(e, pset_name, vals, f"joint:{key}")
    f.createIfcRelConnectsWithRealizingElements(
        w.guid(f"connects:{key}"), w.owner_history, f"{jt.name} connection", None, None, a, b, [e],
        jt.connection_type or jt.kind.upper(),
    )
    _standard_tolerances(w, e, jt, key)
    task = w.create("IfcTask", f"Fill {jt.name}", key=f"task:{key}", predefined_type="USERDEFINED")
    task.ObjectType = S.TASK_OBJECT_TYPE
    task.IsMilestone = False
    task.Description = f"{jt.fill.work_type} of joint {jt.name}"
    w.pset(task, S.PREFIX + "FillTask", values[S.PREFIX + "FillTask"], f"task:{key}")
    f.createIfcRelAssignsToProduct(w.guid(f"assigns:{key}"), w.owner_history, None, None, [task], None, e)
    return e, task


def _standard_tolerances(w, e, jt: Joint, key) -> None:
    """Pset_Tolerance beside ours on an IFC 4.3 joint (schema.STANDARD_PROPERTIES): the construction
    tolerances of position and direction as range widths, where ours are symmetric about 0."""
    f = w.f
    props = []
    for sp in S.STANDARD_PROPERTIES:
        if not any(f.schema.startswith(x) for x in sp.schemas):
            continue
        b = {(S.PREFIX + "ConstructionTolerances", "Position"): jt.construction.position_mm,
             (S.PREFIX + "ConstructionTolerances", "Angle"): jt.construction.angle_deg}[sp.ours]
        if abs(b.lower + b.upper) > 1e-12 or b.upper <= 0.0:
            continue
        width = (b.upper - b.lower) / (w.scale if sp.quantity == "length" else w.deg)
        props.append(f.createIfcPropertySingleValue(sp.name, None, f.create_entity(sp.ifc_type, float(width)), None))
    if not props:
        return
    props.append(f.createIfcPropertySingleValue("ToleranceBasis", None, f.create_entity("IfcLabel", S.STANDARD_TOLERANCE_BASIS),
                                                None))
    ps = f.createIfcPropertySet(w.guid(f"pset:joint:{key}:{S.STANDARD_TOLERANCE_PSET}"), w.owner_history,
                                S.STANDARD_TOLERANCE_PSET, None, props)
    f.createIfcRelDefinesByProperties(w.guid(f"rel:joint:{key}:{S.STANDARD_TOLERANCE_PSET}"), w.owner_history, None, None,
                                      [e], ps)


class ModelEditor(_Writer):
    """Adds bimadapt entities to an existing model (any schema, its own units), touching nothing in it:
    the one editor of discovery (add_joint) and the write-back (execute/writeback.py).

    Entities are created directly (no ifcopenshell.api owner-history prompts) with deterministic
    GlobalIds in ``namespace``, reusing the model's first IfcOwnerHistory (mandatory in IFC2X3), or
    none when ``owner_history`` is False. Property values are written in the model's units from the
    schema's Props (``pset``), so design and result psets share one code path.
    """

    def __init__(self, f, namespace: str, owner_history: bool = True):
        import ifcopenshell.api

        self.api, self.f, self.name = ifcopenshell.api, f, namespace
        self.counter = 0
        self.assigned = set()
        self.before = {e.id() for e in f.by_type("IfcRoot")}
        self.scale, self.deg = length_scale_to_mm(f), angle_scale_to_deg(f)
        self.owner_history = next(iter(f.by_type("IfcOwnerHistory")), None) if owner_history else None
        self.axis = self._axis_context()

    def _axis_context(self):
        f = self.f
        subs = [c for c in f.by_type("IfcGeometricRepresentationSubContext")
                if c.ContextIdentifier == "Axis" and c.ContextType == "Model"]
        if subs:
            return subs[0]
        model = [c for c in f.by_type("IfcGeometricRepresentationContext", include_subtypes=False) if c.ContextType == "Model"]
        if not model:
            return None
        return f.create_entity("IfcGeometricRepresentationSubContext", ContextIdentifier="Axis", ContextType="Model",
                               ParentContext=model[0], TargetView="GRAPH_VIEW")

    def create(self, ifc_class, name, key=None, predefined_type=None):
        self.counter += 1
        e = self.f.create_entity(ifc_class, GlobalId=self.guid(key or f"{ifc_class}:{name}:{self.counter}"),
                                 OwnerHistory=self.owner_history, Name=name)
        if predefined_type and hasattr(e, "PredefinedType"):
            e.PredefinedType = predefined_type
        if hasattr(e, "TaskId"):  # IFC2X3: mandatory
            e.TaskId = (key or name)[:255]
        return e

    def place(self, product, T_mm):
        f = self.f
        T = np.asarray(T_mm, dtype=np.float64)
        loc = f.createIfcCartesianPoint([float(v) / self.scale for v in T[:3, 3]])
        axes = f.createIfcAxis2Placement3D(loc, f.createIfcDirection([float(v) for v in T[:3, 2]]),
                                           f.createIfcDirection([float(v) for v in T[:3, 0]]))
        product.ObjectPlacement = f.createIfcLocalPlacement(None, axes)

    def assign_rep(self, product, rep):
        product.Representation = self.f.createIfcProductDefinitionShape(None, None, [rep])

    def axis_rep(self, length_mm):
        return None if self.axis is None else super().axis_rep(length_mm)


def add_joint(f, joint: Joint, element_a, element_b, *, key: str, namespace: str,
              ifc_class: str = "IfcBuildingElementProxy", editor: ModelEditor | None = None):
    """Add ``joint`` between two elements of an open model ``f`` (any schema, its own units).

    The same entities write_ifc writes (docs/metadata.md): the joint element with its placement
    (the joint frame ``joint.T_world_joint``, mm, world), an Axis curve, the joint property sets, the
    IfcRelConnectsWithRealizingElements (A = ``element_a``) and the IfcTask with BIMADAPT_FillTask.
    GlobalIds are deterministic in (``namespace``, ``key``). Returns (joint element, task); the caller
    places the joint in a spatial container and writes the file. editor: a ModelEditor(f, namespace) to
    reuse when adding many joints (making one reads every IfcRoot of the model once).
    """
    if editor is None:
        editor = ModelEditor(f, namespace)
    elif editor.f is not f or editor.name != namespace:
        raise ValueError("editor: made for another model or namespace")
    return _add_joint(editor, key, joint, element_a, element_b, ifc_class)


def write_ifc(path, name: str, elements: list[ElementDesign], joints: list[JointDesign],
              schema: str = "IFC4", length_unit: str = "MILLIMETRE", stamp: str = "2026-01-01T00:00:00") -> None:
    """Write a joint model with embedded metadata, deterministically (fixed GUIDs and time stamp)."""
    w = _Writer(name, schema, length_unit, stamp)
    f = w.f
    made = {}
    for el in elements:
        e = w.create(el.ifc_class, el.name, key=f"element:{el.key}", predefined_type=el.predefined_type)
        if el.object_type:
            e.ObjectType = el.object_type
        w.place(e, el.T_world_object)
        rep = w.profile_solid(el.profile, el.extrusion_mm) if el.profile else w.mesh_rep(*el.mesh)
        w.api.geometry.assign_representation(f, product=e, representation=rep)
        made[el.key] = e
    for jd in joints:
        made[f"joint:{jd.key}"], _ = _add_joint(w, jd.key, jd.joint, made[jd.workpiece_a], made[jd.workpiece_b], jd.ifc_class)
    products = [made[k] for k in made]
    f.createIfcRelContainedInSpatialStructure(w.guid("contained"), None, None, None, products, w.storey)
    w.fix_guids()
    with atomic_path(path) as tmp:
        f.write(str(tmp))


def validate_ifc_file(path, f=None) -> list[str]:
    """Express-rule validation with ifcopenshell.validate; returns the issues as lines (empty = valid).

    f: the model, already open (else ``path`` is opened). The rules are compiled once per ifcopenshell
    version and schema and cached on disk (model.express)."""
    import logging

    import ifcopenshell.validate as iv

    from .express import rules_cached

    f = open_ifc(path) if f is None else f
    logger = logging.getLogger(f"bimadapt.validate.{id(f)}")
    logger.propagate = False
    handler = iv.json_logger()
    try:
        with rules_cached(f.schema_identifier):
            iv.validate(f, handler, express_rules=True)
    except Exception as exc:  # noqa: BLE001 - the validator itself fails on some malformed files
        return [f"ifcopenshell.validate could not check the file ({type(exc).__name__}: {exc})"]
    return [f"{s.get('instance', '')}: {s.get('message', s)}".strip(": ") for s in handler.statements]


def ids_report(path, ids_path, f=None) -> tuple[bool, list[str]]:
    """Check the model against an IDS file with ifctester; (passed, failure lines). f: the model, already open."""
    from ifctester import ids as I

    f = open_ifc(path) if f is None else f
    spec = I.open(str(ids_path))
    try:
        spec.validate(f)
    except Exception as exc:  # noqa: BLE001 - ifctester fails on some malformed property sets
        return False, [f"ifctester could not check the file ({type(exc).__name__}: {exc})"]
    failures = []
    for sp in spec.specifications:
        if sp.status is False:
            for req in sp.requirements:
                for fail in getattr(req, "failures", []) or []:
                    el = fail.get("element") if isinstance(fail, dict) else getattr(fail, "element", None)
                    reason = fail.get("reason") if isinstance(fail, dict) else getattr(fail, "reason", fail)
                    label = _element_label(el) if el is not None and hasattr(el, "GlobalId") else str(el)
                    failures.append(f"{sp.name}: {label}: {reason}")
            if not failures:
                failures.append(f"{sp.name}: failed")
    return all(sp.status is not False for sp in spec.specifications), failures
