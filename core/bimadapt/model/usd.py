"""USD adapter: joint models as USD stages, through bimadapt's codeless API schemas.

The joint is an Xform prim whose transform is the designed joint frame, with the API schemas of
``schema.py`` applied (BimAdaptJointAPI, ...); its relationships ``bimadapt:joint:workpieceA`` /
``workpieceB`` target the workpieces' UsdGeomMesh prims. Every other UsdGeomMesh is a scene object
(background). Lengths follow the stage's metersPerUnit; angles are degrees. A joint's id is its
prim path.

Example::

    from bimadapt.model.usd import read_usd
    scene = read_usd("usd_scenes/specimen_butt_joint.usda")
    print(list(scene.joints))            # ['/World/Joints/Joint_1']
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import GeometryError, MetadataError, ModelFileError
from ..frames import invert
from . import schema as S
from .metadata import joint_from_metadata
from .scene import Bound, Joint, Scene, Workpiece

SCHEMA_DIR = Path(__file__).resolve().parent / "usdschema"
_registered = False


def register_schema() -> None:
    """Register the codeless bimadapt API schemas with USD (idempotent; before opening stages)."""
    global _registered
    if _registered:
        return
    from pxr import Plug

    Plug.Registry().RegisterPlugins(str(SCHEMA_DIR))
    _registered = True


def _usd_value(p: S.Prop, value, scale: float):
    """Python value of a property -> USD attribute value, lengths divided by ``scale`` (mm per unit)."""
    from pxr import Gf

    k = 1.0 / scale if p.quantity == "length" else 1.0
    if p.kind == "enum" or p.quantity == "text":
        return str(value)
    if p.kind == "bounded":
        return Gf.Vec2d(value.lower * k, value.upper * k)
    if p.kind == "list":
        return (Gf.Vec2d if p.size == 2 else Gf.Vec3d)(*[float(v) * k for v in value])
    return float(value) * k


def usd_matrix(T) -> "object":
    """The Gf.Matrix4d of a (4, 4) pose T (in stage units). USD matrices are row-major with row
    vectors: the transpose of our column convention."""
    from pxr import Gf

    return Gf.Matrix4d(np.asarray(T, dtype=np.float64).T.tolist())


def matrix_from_usd(m, scale: float) -> np.ndarray:
    """(4, 4) pose in mm of a Gf.Matrix4d ``m`` in stage units; ``scale``: mm per stage unit."""
    T = np.array(m, dtype=np.float64).T
    T[:3, 3] *= scale
    return T


def safe_name(name: str) -> str:
    """A valid USD prim name from any label."""
    n = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return n if n and not n[0].isdigit() else "_" + n


def write_usd(path, scene: Scene, meters_per_unit: float = 0.001, up_axis: str = "Z") -> dict:
    """Write a Scene (e.g. read from IFC) as a USD stage; returns {object id: prim path}.

    Meshes keep the scene's tessellation, stored in each element's local frame under an Xform whose
    transform is the element's placement. Deterministic for a given scene.
    """
    register_schema()
    from pxr import Sdf, Usd, UsdGeom, Vt

    scale = meters_per_unit * 1000.0  # mm per stage unit
    with atomic_path(path, suffix=".usda") as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        UsdGeom.Scope.Define(stage, "/World/Workpieces")
        UsdGeom.Scope.Define(stage, "/World/Joints")
        paths, used = {}, set()
        for oid, obj in sorted(scene.objects.items(), key=lambda kv: kv[1].name):
            name = safe_name(obj.name)
            while name in used:
                name += "_"
            used.add(name)
            xf = UsdGeom.Xform.Define(stage, f"/World/Workpieces/{name}")
            xf.AddTransformOp().Set(usd_matrix(_scaled(obj.T_world_object, scale)))
            mesh = UsdGeom.Mesh.Define(stage, f"/World/Workpieces/{name}/Body")
            local = (invert(obj.T_world_object) @ np.column_stack([obj.vertices, np.ones(len(obj.vertices))]).T).T[:, :3]
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((local / scale).astype(np.float32)))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(obj.faces), 3, dtype=np.int32)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(obj.faces.astype(np.int32).ravel()))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            lo, hi = local.min(axis=0) / scale, local.max(axis=0) / scale
            mesh.CreateExtentAttr([tuple(map(float, lo)), tuple(map(float, hi))])
            prim = xf.GetPrim()
            prim.SetCustomDataByKey("bimadapt:sourceId", oid)
            prim.SetCustomDataByKey("bimadapt:sourceType", obj.type)
            paths[oid] = mesh.GetPath()
        from .metadata import joint_property_values

        for jid, joint in sorted(scene.joints.items(), key=lambda kv: kv[1].name):
            name = safe_name(joint.name)
            xf = UsdGeom.Xform.Define(stage, f"/World/Joints/{name}")
            xf.AddTransformOp().Set(usd_matrix(_scaled(joint.T_world_joint, scale)))
            prim = xf.GetPrim()
            prim.SetCustomDataByKey("bimadapt:sourceId", jid)
            values = joint_property_values(joint)
            for pset_name, vals in values.items():
                pset = S.PSETS[pset_name]
                prim.ApplyAPI(pset.usd_api)
                for pname, v in vals.items():
                    p = S.prop(pset_name, pname)
                    attr = prim.GetAttribute(p.usd_name)
                    if not attr:
                        attr = prim.CreateAttribute(p.usd_name, Sdf.ValueTypeNames.Find(p.usd_type), custom=False)
                    attr.Set(_usd_value(p, v, scale))
            prim.CreateRelationship(f"{S.USD_NAMESPACE}:joint:{S.REL_WORKPIECE_A}", custom=False).SetTargets(
                [paths[joint.workpiece_a]])
            prim.CreateRelationship(f"{S.USD_NAMESPACE}:joint:{S.REL_WORKPIECE_B}", custom=False).SetTargets(
                [paths[joint.workpiece_b]])
            prim.SetCustomDataByKey("bimadapt:taskId", joint.fill.task_id)
            prim.SetCustomDataByKey("bimadapt:taskName", joint.fill.task_name)
        stage.GetRootLayer().Save()
    return paths


def _scaled(T, scale):
    T = np.array(T, dtype=np.float64)
    T[:3, 3] /= scale
    return T


def _usd_error(exc) -> str:
    """The first of a Tf error's messages, without USD's C++ function and source location; a parse
    error as 'line L, column C: ...'."""
    import re

    try:
        text = str(exc)
    except UnicodeDecodeError:  # USD quotes the broken bytes of a corrupt file in its message
        return "cannot parse it: it holds bytes that are not UTF-8 text"
    msgs = [m.strip().rstrip("'").strip() for m in re.split(r"Error in '[^']*' at line \d+ in file \S+ : '", text)[1:]]
    msg = (msgs[0] if msgs else (str(exc).strip().splitlines() or [type(exc).__name__])[-1]).strip()
    msg = " ".join(msg.split())
    msg = re.sub(r"pxrInternal_v\w*?__pxrReserved__(::|_)*(pegtl::internal::)?", "", msg)
    m = re.match(r".*?:(\d+):(\d+): (.*)$", msg)
    return f"line {m[1]}, column {m[2]}: {m[3]}" if m else msg


def open_stage(path):
    """Open a USD stage or raise ModelFileError naming the file."""
    register_schema()
    from pxr import Usd

    p = Path(path)
    if p.is_dir():
        raise ModelFileError(f"{path}: is a folder, not a model file")
    if not p.is_file():
        raise ModelFileError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(str(p))
    except Exception as exc:
        raise ModelFileError(f"{path}: broken USD ({_usd_error(exc)})") from None
    if stage is None:
        raise ModelFileError(f"{path}: broken USD (cannot open stage)")
    return stage


def _read_attr(path, prim, p: S.Prop, scale: float):
    where = f"{path}: joint {prim.GetPath()}: {p.usd_name}"
    attr = prim.GetAttribute(p.usd_name)
    if not attr or not attr.HasAuthoredValue():
        required = p.required and S.PSETS[p.pset].required
        if attr and attr.Get() is not None and not required:
            value = attr.Get()
        elif required:
            raise MetadataError(f"{where}: missing attribute")
        else:
            return p.default
    else:
        value = attr.Get()
    # The schema fixes the composed type; what another tool authored sits in the property stack.
    authored = [str(spec.typeName) for spec in attr.GetPropertyStack()] if attr else []
    tname = authored[0] if authored else str(attr.GetTypeName())
    if tname != p.usd_type:
        raise MetadataError(f"{where}: expected {p.usd_type}, got {tname}")
    k = scale if p.quantity == "length" else 1.0
    if p.kind == "enum" or p.quantity == "text":
        value = str(value)
        if p.enum and value not in p.enum:
            raise MetadataError(f"{where}: '{value}' is not one of {', '.join(p.enum)}")
        if not value:
            raise MetadataError(f"{where}: empty value")
        return value
    if p.kind == "bounded":
        lo, hi = float(value[0]) * k, float(value[1]) * k
        if lo > hi:
            raise MetadataError(f"{where}: lower bound {lo:g} exceeds upper bound {hi:g}")
        return Bound(lo, hi)
    if p.kind == "list":
        vals = tuple(float(v) * k for v in value)
    else:
        vals = float(value) * k
    if not np.all(np.isfinite(vals)):
        raise MetadataError(f"{where}: not a finite number")
    return vals


def _mesh_world(path, prim, cache, scale) -> tuple[np.ndarray, np.ndarray]:
    from pxr import UsdGeom

    mesh = UsdGeom.Mesh(prim)
    pts = mesh.GetPointsAttr().Get()
    counts = mesh.GetFaceVertexCountsAttr().Get()
    idx = mesh.GetFaceVertexIndicesAttr().Get()
    if not pts or not counts or not idx:
        raise GeometryError(f"{path}: mesh {prim.GetPath()} has no geometry (points/faces empty)")
    pts = np.asarray(pts, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    idx = np.asarray(idx, dtype=np.int64)
    if counts.sum() != len(idx) or idx.max() >= len(pts) or idx.min() < 0:
        raise GeometryError(f"{path}: mesh {prim.GetPath()} has inconsistent faces")
    tris = []
    start = 0
    for c in counts:  # fan-triangulate polygons
        f = idx[start:start + c]
        tris.extend((f[0], f[i], f[i + 1]) for i in range(1, c - 1))
        start += c
    M = matrix_from_usd(cache.GetLocalToWorldTransform(prim), scale)
    M[:3, :3] *= 1.0  # rotation unchanged; points scale below
    v = pts * scale
    v = v @ M[:3, :3].T + M[:3, 3]
    return v, np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def read_usd(path) -> Scene:
    """Load a USD joint model as a Scene in mm."""
    stage = open_stage(path)
    from pxr import Usd, UsdGeom

    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    if not (np.isfinite(mpu) and 0 < mpu <= 1e3):
        raise ModelFileError(f"{path}: metersPerUnit {mpu:g} is not a positive length unit (e.g. 0.001 for mm)")
    scale = mpu * 1000.0
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    objects, joints_prims = {}, []
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            if UsdGeom.Imageable(prim).ComputePurpose() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
                continue
            v, f = _mesh_world(path, prim, cache, scale)
            pid = str(prim.GetPath())
            parent = prim.GetParent()
            name = parent.GetName() if prim.GetName() == "Body" else prim.GetName()
            T = matrix_from_usd(cache.GetLocalToWorldTransform(parent if prim.GetName() == "Body" else prim), scale)
            objects[pid] = Workpiece(id=pid, name=name, type="UsdGeomMesh", vertices=v, faces=f, T_world_object=T)
        if prim.HasAPI("BimAdaptJointAPI") or any(a == "BimAdaptJointAPI" for a in prim.GetAppliedSchemas()):
            joints_prims.append(prim)
    joints = {}
    for prim in joints_prims:
        j = _read_joint(path, prim, cache, scale, objects)
        joints[j.id] = j
    return Scene(source=str(path), format="usd", objects=objects, joints=joints, unit_to_mm=scale, schema="USD")


def _read_joint(path, prim, cache, scale, objects) -> Joint:
    g = lambda pset, name: _read_attr(path, prim, S.prop(pset, name), scale)  # noqa: E731
    applied = set(prim.GetAppliedSchemas())
    for pset in S.PSETS.values():
        if pset.required and pset.usd_api not in applied:
            raise MetadataError(f"{path}: joint {prim.GetPath()}: API schema {pset.usd_api} not applied")
    wp = []
    for rel_name in (S.REL_WORKPIECE_A, S.REL_WORKPIECE_B):
        rel = prim.GetRelationship(f"{S.USD_NAMESPACE}:joint:{rel_name}")
        targets = rel.GetTargets() if rel else []
        if len(targets) != 1:
            raise MetadataError(f"{path}: joint {prim.GetPath()}: {S.USD_NAMESPACE}:joint:{rel_name} must target one mesh prim")
        t = str(targets[0])
        if t not in objects:
            raise GeometryError(f"{path}: joint {prim.GetPath()}: {rel_name} {t} is not a mesh with geometry")
        wp.append(t)
    cd = prim.GetCustomData()
    return joint_from_metadata(
        g, g, id=str(prim.GetPath()), name=prim.GetName(), workpiece_a=wp[0], workpiece_b=wp[1],
        T_world_joint=matrix_from_usd(cache.GetLocalToWorldTransform(prim), scale),
        task_id=str(cd.get("bimadapt:taskId", "")), task_name=str(cd.get("bimadapt:taskName", "")),
        where=f"{path}: joint {prim.GetPath()}",
    )


def validate_usd_file(path) -> list[str]:
    """Run every registered UsdValidation validator on the stage; returns error lines (empty = valid)."""
    stage = open_stage(path)
    from pxr import UsdValidation

    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    out = []
    for err in ctx.Validate(stage):
        if err.GetType() == UsdValidation.ValidationErrorType.Error:
            out.append(err.GetErrorAsString())
    return out
