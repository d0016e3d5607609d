"""Validation of a joint model: the file's own rules, the shipped IDS, and bimadapt's semantics.

What is checked is the verdict's ``scope`` (docs/loading.md, "What validate checks"):

- ``full``: the whole file: ifcopenshell.validate with express rules (every instance's attributes,
  inverses, WHERE and global rules), then ifctester against ``bimadapt.ids`` (its CLI exits 0 even
  on failure, so the report is read here), then bimadapt's joint contract, with every element's
  coordinates. Its time grows with the file (about 66 s and 23 s of CPU on a 24 MB building).
- ``joints``: bimadapt's joint contract alone, which grows with the joints, not the file: every
  joint's IfcRelConnectsWithRealizingElements, its property sets (every property of model/schema.py,
  the table the IDS is generated from: its IFC type, enumeration, required or not, bounds, list
  size, units), its fill task and its psets, both workpieces (two different elements with a Body),
  the semantic checks of metadata.check_joint, and the coordinates of the joints and workpieces.
  The whole-file EXPRESS rules, the IDS run by ifctester and the coordinates of the other elements
  are not checked, and the verdict lists them as not run.
- ``auto`` (the default): ``full`` for a file of at most FULL_CHECK_MAX_BYTES, else ``joints``.

USD: UsdValidation's registered validators, then loading the Scene (whatever the scope).

An IFC model without joints that is a site model (a design grade and buried utilities that
bimadapt.localize reads, such as ifc_samples/sites/trench_site.ifc) is not a joint model: it passes
as a site model when localize can read it, and its verdict says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BimAdaptError
from . import model_format

IDS_PATH = Path(__file__).resolve().parents[3] / "ifc_samples" / "bimadapt.ids"


SCOPES = ("auto", "full", "joints")
FULL_CHECK_MAX_BYTES = 500_000
"""Largest IFC file (bytes) that ``auto`` checks in full: the whole-file checks cost about 3 s of CPU per
MB (express rules 2.2 s, the IDS 0.9 s, measured on a loaded machine) on top of about 1 s, so at this size
validate takes about 2-2.5 s (1.6 s at 0.12 MB); a larger file gets the joint contract (scope ``joints``)."""

EXPRESS = "ifcopenshell.validate (express rules, whole file)"
IDS = "IDS bimadapt.ids (ifctester, whole file)"
JOINTS = "bimadapt joints"


@dataclass
class Check:
    """One check of a verdict. ran: False for a check the scope left out (``note`` says why, and how
    to run it); seconds, cpu_seconds: its wall and CPU time (this process)."""

    name: str
    passed: bool
    issues: list[str] = field(default_factory=list)
    ran: bool = True
    note: str = ""
    seconds: float = 0.0
    cpu_seconds: float = 0.0


@dataclass
class Verdict:
    """scope: 'full' or 'joints' (the module docstring); checks: what was checked, and what was not
    (``Check.ran`` False)."""

    path: str
    format: str
    checks: list[Check]
    joints: int = 0
    kind: str = "joint model"
    scope: str = "full"

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def checked(self) -> list[str]:
        """Names of the checks that ran."""
        return [c.name for c in self.checks if c.ran]

    @property
    def not_checked(self) -> list[str]:
        """Names of the checks the scope left out."""
        return [c.name for c in self.checks if not c.ran]

    def lines(self) -> list[str]:
        what = f"{self.joints} joint(s)" if self.kind == "joint model" else f"a {self.kind}, no joints"
        scope = {"full": "the whole file", "joints": "the joint contract only"}.get(self.scope, self.scope)
        out = [f"{self.path}: {'VALID' if self.passed else 'INVALID'} ({self.format}, {what}), checked: {scope}"]
        for c in self.checks:
            if not c.ran:
                out.append(f"  [not run] {c.name}" + (f": {c.note}" if c.note else ""))
                continue
            out.append(f"  [{'ok' if c.passed else 'FAIL'}] {c.name}" + (f": {len(c.issues)} issue(s)" if c.issues else "")
                       + (f" ({c.seconds:.1f} s)" if c.seconds >= 0.05 else "") + (f"; {c.note}" if c.note else ""))
            out.extend(f"      - {i}" for i in c.issues[:20])
            if len(c.issues) > 20:
                out.append(f"      ... {len(c.issues) - 20} more")
        return out


def ids_file() -> Path:
    """The shipped IDS: beside the package in a checkout, or regenerated into a temp folder."""
    if IDS_PATH.is_file():
        return IDS_PATH
    import tempfile

    from .schema import ids_xml

    tmp = Path(tempfile.gettempdir()) / "bimadapt.ids"
    tmp.write_text(ids_xml(), encoding="utf-8")
    return tmp


def resolve_scope(path, scope: str = "auto") -> str:
    """'full' or 'joints' for ``scope`` ('auto': by the file's size, FULL_CHECK_MAX_BYTES); ValueError
    naming the scope otherwise."""
    if scope not in SCOPES:
        raise ValueError(f"scope: expected one of {', '.join(SCOPES)}, got {scope!r}")
    if scope != "auto":
        return scope
    try:
        size = Path(path).stat().st_size
    except OSError:
        return "full"  # the checks below name the file
    return "full" if size <= FULL_CHECK_MAX_BYTES else "joints"


def validate_model(path, ids_path=None, progress=None, scope: str = "auto") -> Verdict:
    """Validate ``path``; never raises for a bad model (problems become failed checks).

    scope: 'auto', 'full' or 'joints' (the module docstring); the verdict names what was and was not
    checked. progress : optional callable(stage name) called as each check starts (for a large model)."""
    import time

    from . import load_model

    step = progress or (lambda name: None)
    fmt = model_format(path)
    asked = scope
    scope = resolve_scope(path, scope) if fmt == "ifc" else "full"
    checks = []
    f = None
    if fmt == "ifc":
        from .ifc import ids_report, open_ifc, validate_ifc_file

        try:
            f = open_ifc(path)  # opened once for every check below
        except BimAdaptError as exc:
            return Verdict(str(path), fmt, [Check(EXPRESS, False, [str(exc)])], scope=scope)
        size = Path(path).stat().st_size / 1e6
        why = (f"the file is {size:.1f} MB, over the {FULL_CHECK_MAX_BYTES / 1e6:g} MB that validate checks whole by "
               "default (--schema full runs it)") if asked == "auto" else "--schema joints (--schema full runs it)"
        if scope == "full":
            step("express rules (ifcopenshell.validate)")
            t0 = (time.perf_counter(), time.process_time())
            issues = validate_ifc_file(path, f)
            checks.append(Check(EXPRESS, not issues, issues, **_took(t0)))
        else:
            checks.append(Check(EXPRESS, True, ran=False, note=why))
        if f.schema == "IFC2X3":
            # the IDS's applicability names IFC4 and IFC4X3 (ifctester 0.9 cannot check IFC2X3 bounded
            # values); an IFC2X3 model is checked by the express rules and bimadapt's own reading below
            checks.append(Check(IDS, True, ran=False, note="not applicable to IFC2X3"))
        elif scope == "full":
            step("IDS bimadapt.ids (ifctester)")
            t0 = (time.perf_counter(), time.process_time())
            ok, fails = ids_report(path, ids_path or ids_file(), f)
            checks.append(Check(IDS, ok, fails, **_took(t0)))
        else:
            checks.append(Check(IDS, True, ran=False, note=why + "; bimadapt joints checks the same properties "
                                "(types, enumerations, required) on every joint and its fill task"))
    else:
        from .usd import validate_usd_file

        step("UsdValidation")
        t0 = (time.perf_counter(), time.process_time())
        issues = validate_usd_file(path)
        checks.append(Check("UsdValidation", not issues, issues, **_took(t0)))
    n = 0
    step("bimadapt joints (loading the scene)")
    t0 = (time.perf_counter(), time.process_time())
    whole = scope == "full"
    note = ("every joint's relation, property sets, fill task, workpieces and coordinates, and every element's "
            "coordinates") if whole else ("every joint's relation, property sets, fill task, workpieces, and the "
                                          "coordinates of the joints and their workpieces (not the other elements')")
    try:
        if f is not None:
            from .ifc import read_ifc

            scene = read_ifc(path, ifc_file=f, file_is_path=True)
        else:
            scene = load_model(path)
        n = len(scene.joints)
        issues = []
        for joint in scene.joints.values():
            try:
                check_joint_in_scene(scene, joint, coordinates=False, semantic=False)  # the reader ran check_joint
            except BimAdaptError as exc:
                issues.append(str(exc))
        try:
            # once for the model, from the elements' boxes (no tessellation); the joints' workpieces
            # alone in the joint scope
            only = None if whole else sorted({w for j in scene.joints.values() for w in (j.workpiece_a, j.workpiece_b)})
            check_coordinates(scene, only)
        except BimAdaptError as exc:
            issues.append(str(exc))
        if n == 0:
            site = _site_check(path, step, f) if fmt == "ifc" else None
            if site is not None:
                checks.append(site)
                return Verdict(str(path), fmt, checks, 0, kind="site model", scope=scope)
            issues.append("no joint carries BIMADAPT_Joint metadata")
        checks.append(Check(JOINTS, not issues, issues, note=note, **_took(t0)))
    except BimAdaptError as exc:
        checks.append(Check(JOINTS, False, [str(exc)], note=note, **_took(t0)))
    return Verdict(str(path), fmt, checks, n, scope=scope)


def _took(t0) -> dict:
    """Check's seconds and cpu_seconds since ``t0`` = (perf_counter, process_time)."""
    import time

    return {"seconds": time.perf_counter() - t0[0], "cpu_seconds": time.process_time() - t0[1]}


def check_joint_in_scene(scene, joint, coordinates: bool = True, semantic: bool = True) -> None:
    """The checks of one joint against its model that ``validate`` and ``adapt`` share (the reader
    has already run model.metadata.check_joint on its values): both workpieces exist with geometry
    and are two different elements. Raises MetadataError naming the model and the joint.
    coordinates: also check_coordinates(scene) (validate checks them once for the whole model);
    semantic: also metadata.check_joint (again: validate's joints come straight from the reader)."""
    from ..errors import MetadataError
    from .metadata import check_joint

    where = f"{scene.source}: joint {joint.id}"
    for role, wid in (("A", joint.workpiece_a), ("B", joint.workpiece_b)):
        if wid not in scene.objects:
            raise MetadataError(f"{where}: workpiece {role} {wid} is not an element with geometry in the model")
    if semantic:
        check_joint(joint, where)
    if coordinates:
        check_coordinates(scene)


def check_coordinates(scene, only=None) -> None:
    """Every element is finite and within +-MAX_COORDINATE_MM (what the ray caster meets must be within
    reach of arithmetic): the vertices of a loaded scene (a joint's), the boxes estimated from the
    representation of a lazily loaded IFC model (model.bounds; only an element without one is
    tessellated). only: the ids of the elements to check (default: every element). Raises
    GeometryError naming the element."""
    import numpy as np

    from ..errors import GeometryError
    from .scene import LazyObjects

    if isinstance(scene.objects, LazyObjects):  # an element without a box estimate is tessellated
        keys = list(scene.objects.info) if only is None else [k for k in only if k in scene.objects.info]
        boxes = scene.objects.bounds
        if only is not None and hasattr(boxes, "of"):
            boxes = boxes.of(keys)  # estimated for these elements alone
        unknown = scene.objects.load([k for k in keys if boxes.get(k) is None], fine=())
        pts = ((k, scene.objects.info[k][0], unknown[k].vertices if k in unknown else boxes.get(k)) for k in keys)
    else:
        pts = ((k, o.name, o.vertices) for k, o in scene.objects.items() if only is None or k in only)
    for k, name, v in pts:
        v = None if v is None else np.asarray(v, dtype=np.float64)
        if v is not None and v.size and not np.all(np.abs(v) <= MAX_COORDINATE_MM):
            raise GeometryError(f"{scene.source}: element {name} ({k}) has a vertex beyond "
                                f"+-{MAX_COORDINATE_MM:g} mm or not finite")


MAX_COORDINATE_MM = 1e9
"""Largest vertex coordinate (mm) of a model's elements, 1000 km."""


def _site_check(path, step, f=None) -> Check | None:
    """The site model check of a model without joints: a Check when it has a site's own content
    (a design grade or utilities, as bimadapt.localize reads them), else None (not a site model)."""
    from ..localize.site import GRADE_CLASSES, UTILITY_CLASSES, by_type, is_grade, load_site
    from .ifc import open_ifc

    f = open_ifc(path) if f is None else f
    grades = [e for c in GRADE_CLASSES for e in by_type(f, c) if is_grade(e)]
    utilities = [e for c in UTILITY_CLASSES for e in by_type(f, c)]
    if not grades and not utilities:
        return None
    step("site model (design grade, utilities)")
    try:
        site = load_site(path)
    except BimAdaptError as exc:
        return Check("site model (bimadapt.localize: design grade, utilities)", False, [str(exc)])
    return Check(f"site model (bimadapt.localize): {len(site.grades)} design grade surface(s), "
                 f"{len(site.utilities)} utilit{'y' if len(site.utilities) == 1 else 'ies'}; "
                 "not a joint model (no joints to adapt)", True)
