"""Validation of a joint model: the file's own rules, the shipped IDS, and bimadapt's semantics.

IFC: ifcopenshell.validate with express rules, then ifctester against ``bimadapt.ids`` (its CLI exits
0 even on failure, so the report is read here), then loading the Scene. USD: UsdValidation's
registered validators, then loading the Scene.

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


@dataclass
class Check:
    name: str
    passed: bool
    issues: list[str] = field(default_factory=list)


@dataclass
class Verdict:
    path: str
    format: str
    checks: list[Check]
    joints: int = 0
    kind: str = "joint model"

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def lines(self) -> list[str]:
        what = f"{self.joints} joint(s)" if self.kind == "joint model" else f"a {self.kind}, no joints"
        out = [f"{self.path}: {'VALID' if self.passed else 'INVALID'} ({self.format}, {what})"]
        for c in self.checks:
            out.append(f"  [{'ok' if c.passed else 'FAIL'}] {c.name}" + (f": {len(c.issues)} issue(s)" if c.issues else ""))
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


def validate_model(path, ids_path=None, progress=None) -> Verdict:
    """Validate ``path``; never raises for a bad model (problems become failed checks).

    progress : optional callable(stage name) called as each check starts (for a large model)."""
    from . import load_model

    step = progress or (lambda name: None)
    fmt = model_format(path)
    checks = []
    f = None
    if fmt == "ifc":
        from .ifc import ids_report, open_ifc, validate_ifc_file

        try:
            f = open_ifc(path)  # opened once for every check below
        except BimAdaptError as exc:
            return Verdict(str(path), fmt, [Check("ifcopenshell.validate (express rules)", False, [str(exc)])])
        step("express rules (ifcopenshell.validate)")
        issues = validate_ifc_file(path, f)
        checks.append(Check("ifcopenshell.validate (express rules)", not issues, issues))
        if f.schema == "IFC2X3":
            # the IDS's applicability names IFC4 and IFC4X3 (ifctester 0.9 cannot check IFC2X3 bounded
            # values); an IFC2X3 model is checked by the express rules and bimadapt's own reading below
            checks.append(Check("IDS bimadapt.ids (ifctester): not applicable to IFC2X3", True))
        else:
            step("IDS bimadapt.ids (ifctester)")
            ok, fails = ids_report(path, ids_path or ids_file(), f)
            checks.append(Check("IDS bimadapt.ids (ifctester)", ok, fails))
    else:
        from .usd import validate_usd_file

        step("UsdValidation")
        issues = validate_usd_file(path)
        checks.append(Check("UsdValidation", not issues, issues))
    n = 0
    step("bimadapt joints (loading the scene)")
    try:
        if f is not None:
            from .ifc import read_ifc

            scene = read_ifc(path, ifc_file=f)
        else:
            scene = load_model(path)
        n = len(scene.joints)
        issues = []
        for joint in scene.joints.values():
            try:
                check_joint_in_scene(scene, joint, coordinates=False)
            except BimAdaptError as exc:
                issues.append(str(exc))
        try:
            check_coordinates(scene)  # once for the model, from the elements' boxes (no tessellation)
        except BimAdaptError as exc:
            issues.append(str(exc))
        if n == 0:
            site = _site_check(path, step, f) if fmt == "ifc" else None
            if site is not None:
                checks.append(site)
                return Verdict(str(path), fmt, checks, 0, kind="site model")
            issues.append("no joint carries BIMADAPT_Joint metadata")
        checks.append(Check("bimadapt joints", not issues, issues))
    except BimAdaptError as exc:
        checks.append(Check("bimadapt joints", False, [str(exc)]))
    return Verdict(str(path), fmt, checks, n)


def check_joint_in_scene(scene, joint, coordinates: bool = True) -> None:
    """The checks of one joint against its model that ``validate`` and ``adapt`` share (the reader
    has already run model.metadata.check_joint on its values): both workpieces exist with geometry
    and are two different elements. Raises MetadataError naming the model and the joint.
    coordinates: also check_coordinates(scene) (validate checks them once for the whole model)."""
    from ..errors import MetadataError
    from .metadata import check_joint

    where = f"{scene.source}: joint {joint.id}"
    for role, wid in (("A", joint.workpiece_a), ("B", joint.workpiece_b)):
        if wid not in scene.objects:
            raise MetadataError(f"{where}: workpiece {role} {wid} is not an element with geometry in the model")
    check_joint(joint, where)
    if coordinates:
        check_coordinates(scene)


def check_coordinates(scene) -> None:
    """Every element is finite and within +-MAX_COORDINATE_MM (what the ray caster meets must be within
    reach of arithmetic): the vertices of a loaded scene (a joint's), the boxes estimated from the
    representation of a lazily loaded IFC model (model.bounds; only an element without one is
    tessellated). Raises
    GeometryError naming the element."""
    import numpy as np

    from ..errors import GeometryError
    from .scene import LazyObjects

    if isinstance(scene.objects, LazyObjects):  # an element without a box estimate is tessellated
        boxes = scene.objects.bounds
        unknown = scene.objects.load([k for k in scene.objects.info if boxes.get(k) is None], fine=())
        pts = ((k, scene.objects.info[k][0], unknown[k].vertices if k in unknown else boxes.get(k))
               for k in scene.objects.info)
    else:
        pts = ((k, o.name, o.vertices) for k, o in scene.objects.items())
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
    from ..localize.site import GRADE_CLASSES, UTILITY_CLASSES, _by_type, _is_grade, load_site
    from .ifc import open_ifc

    f = open_ifc(path) if f is None else f
    grades = [e for c in GRADE_CLASSES for e in _by_type(f, c) if _is_grade(e)]
    utilities = [e for c in UTILITY_CLASSES for e in _by_type(f, c)]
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
