"""bimadapt for Blender: adapt a BIM joint's work plan to a scan and import the result.

A thin host: the sidebar panel (3D viewport, tab "bimadapt") collects the model, joint, scan, robot
cell, output folder and the core's Python; the operators call the stdlib host client
(bimadapt_client, docs/host-protocol.md), which runs the bimadapt core as a subprocess, and turn
the geometry dict it answers into Blender objects:

- collections Design / AsPerceived / Toolpath (Sections / Visible for a preview);
- meshes for the design and as-perceived workpieces, the toolpath as one poly curve (a spline per
  planned segment), one empty (arrows) per planned waypoint oriented by its tool frame;
- ids and figures as custom properties ``bimadapt:<Name>`` (the Rhino user strings).

Units: by default coordinates are imported in millimetres (1 Blender unit = 1 mm) and the scene is
set to millimetres (unit_settings scale_length 0.001, length_unit MILLIMETERS), so values read in
Blender equal the core's files. "Metres" imports 1 unit = 1 m (coordinates x 0.001) and leaves the
scene units alone: use it beside Bonsai, which works in metres. With Bonsai (BlenderBIM) holding an
IFC file, an empty model field means that file, and the units default to metres.

Logic that needs no bpy is in ``logic.py`` (tested without Blender).
"""

bl_info = {
    "name": "bimadapt",
    "author": "bimadapt",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > bimadapt",
    "description": "Adapt a BIM joint's work plan to a laser scan; import as-perceived geometry and toolpath",
    "doc_url": "https://github.com/bimadapt/bimadapt/blob/main/docs/blender.md",
    "category": "Import-Export",
}

import os
import tempfile

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from . import logic

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_JOINT_ITEMS = {"items": [("", "(refresh the joints)", "press the refresh button to list the model's joints")]}
"""EnumProperty items must stay referenced while Blender shows them."""


def _client():
    return logic.load_client(PACKAGE_DIR)


def _path(p):
    return bpy.path.abspath(p) if p else ""


def _joint_items(self, context):
    return _JOINT_ITEMS["items"]


class BIMADAPT_Properties(bpy.types.PropertyGroup):
    model: StringProperty(name="Model", subtype="FILE_PATH",
                          description="IFC or USD model with bimadapt joints (empty: the file Bonsai has loaded)")
    joint: EnumProperty(name="Joint", items=_joint_items, description="The joint to adapt (refresh to list)")
    scan: StringProperty(name="Scan", subtype="FILE_PATH", description="Scan file (.npz)")
    cell: StringProperty(name="Cell", subtype="FILE_PATH", description="Robot cell (.toml); empty: the default cell")
    out_dir: StringProperty(name="Output", subtype="DIR_PATH",
                            description="Output folder of the adapt run (empty: bimadapt_<joint> beside the .blend)")
    python: StringProperty(name="Core Python", subtype="FILE_PATH",
                           description="Interpreter with bimadapt installed (empty: $BIMADAPT_PYTHON, else bimadapt on PATH)")
    units: EnumProperty(name="Units", items=[("MILLIMETERS", "Millimetres", "1 unit = 1 mm; the scene is set to mm"),
                                             ("METERS", "Metres", "1 unit = 1 m (Bonsai); scene units unchanged")],
                        default="MILLIMETERS")
    force: BoolProperty(name="Force KRL", default=False, description="Write the KRL even when the checks refuse it")
    as_built: StringProperty(name="As-built", default="",
                              description="Simulated as-built, a generator or SPEC.json (simulate only; empty: the core's "
                                          "default, the first of left-right, field that fits the joint)")
    seed: IntProperty(name="Seed", default=1, description="Seed of the simulated scan")
    step_mm: FloatProperty(name="Step", default=0.0, min=0.0, description="Profile spacing (mm); 0: the joint's")
    empty_size_mm: FloatProperty(name="Frame size", default=5.0, min=0.01, description="Waypoint empties' size (mm)")


def _props(context):
    return context.scene.bimadapt


def _model(p):
    return logic.resolve_model(_path(p.model), logic.bonsai_ifc_path())


def _python(p):
    return _path(p.python) or None


def _out_dir(p, joint_id):
    return _path(p.out_dir) or logic.default_out_dir(bpy.data.filepath, joint_id, tempfile.gettempdir())


def _errors(op, fn):
    """Run fn(client); client and add-on errors go to the report, never as a traceback."""
    try:
        client = _client()
    except (logic.AddonError, ImportError, OSError) as exc:
        op.report({"ERROR"}, " ".join(str(exc).split()))
        return None
    try:
        return fn(client)
    except (client.BimAdaptClientError, logic.AddonError, ValueError, OSError) as exc:
        op.report({"ERROR"}, " ".join(str(exc).split()) or type(exc).__name__)
        return None


# ---------------------------------------------------------------------------------------------
# geometry dict -> Blender objects
# ---------------------------------------------------------------------------------------------

def set_scene_millimetres(scene):
    us = scene.unit_settings
    us.system = "METRIC"
    us.scale_length = 0.001
    us.length_unit = "MILLIMETERS"


def _collection(scene, name):
    coll = bpy.data.collections.get(name)
    if coll is None:
        coll = bpy.data.collections.new(name)
    if coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


def _material(layer):
    name = "bimadapt " + layer
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
        mat.diffuse_color = logic.COLORS.get(layer, (0.8, 0.8, 0.8, 1.0))
    return mat


def _clear_joint(coll, joint_id):
    """Remove the objects of an earlier import of the same joint from ``coll``."""
    for obj in list(coll.objects):
        if obj.get(logic.PREFIX + "JointId") == joint_id:
            data = obj.data
            bpy.data.objects.remove(obj, do_unlink=True)
            if data is not None and data.users == 0:
                if isinstance(data, bpy.types.Mesh):
                    bpy.data.meshes.remove(data)
                elif isinstance(data, bpy.types.Curve):
                    bpy.data.curves.remove(data)


def _tag(obj, props, joint_id, layer):
    for k, v in props.items():
        obj[k] = v
    obj[logic.PREFIX + "JointId"] = joint_id
    obj[logic.PREFIX + "Layer"] = layer
    obj.color = logic.COLORS.get(layer, (0.8, 0.8, 0.8, 1.0))


def import_geometry(context, geometry, units="MILLIMETERS", empty_size_mm=5.0, layers=None):
    """Objects from a geometry dict; returns {layer: [objects]}. Re-importing a joint replaces it."""
    scene = context.scene
    scale = logic.scale_of(units)
    if units == "MILLIMETERS":
        set_scene_millimetres(scene)
    joint_id = geometry.get("joint", "")
    created = {}
    for layer, groups in logic.items_by_layer(geometry, layers).items():
        coll = _collection(scene, layer)
        _clear_joint(coll, joint_id)
        objs = []
        mat = _material(layer)
        for item in groups["meshes"]:
            verts, faces = logic.mesh_data(item, scale)
            me = bpy.data.meshes.new(item["name"])
            me.from_pydata(verts, [], faces)
            me.validate()
            me.update()
            me.materials.append(mat)
            ob = bpy.data.objects.new(item["name"], me)
            _tag(ob, logic.properties(item.get("strings")), joint_id, layer)
            ob[logic.PREFIX + "ItemId"] = item.get("id", "")
            coll.objects.link(ob)
            objs.append(ob)
        if groups["polylines"]:
            by_name = {}
            for item in groups["polylines"]:
                by_name.setdefault(item["name"], []).append(item)
            for name, items in by_name.items():
                cu = bpy.data.curves.new(name, "CURVE")
                cu.dimensions = "3D"
                cu.bevel_depth = (0.4 if layer == "Toolpath" else 0.15) * scale
                for item in items:
                    pts = logic.scaled(item["points"], scale)
                    sp = cu.splines.new("POLY")
                    sp.points.add(len(pts) - 1)
                    for p, q in zip(sp.points, pts):
                        p.co = (q[0], q[1], q[2], 1.0)
                    sp.use_cyclic_u = False
                cu.materials.append(mat)
                ob = bpy.data.objects.new(name, cu)
                _tag(ob, logic.properties(logic.merged_strings(items)), joint_id, layer)
                coll.objects.link(ob)
                objs.append(ob)
        for item in groups["frames"]:
            from mathutils import Matrix

            for fr in item["frames"]:
                ob = bpy.data.objects.new(logic.waypoint_name(fr), None)
                ob.empty_display_type = "ARROWS"
                ob.empty_display_size = empty_size_mm * scale
                ob.matrix_world = Matrix(logic.frame_matrix(fr, scale))
                _tag(ob, logic.frame_properties(fr, joint_id), joint_id, layer)
                coll.objects.link(ob)
                objs.append(ob)
        created[layer] = objs
    if "figures" in geometry or "verdict" in geometry:
        scene[logic.PREFIX + "LastJoint"] = joint_id
        scene[logic.PREFIX + "Verdict"] = "REFUSED" if (geometry.get("verdict") or {}).get("refused") else \
            str((geometry.get("figures") or {}).get("PlanStatus", ""))
        geo_path = (geometry.get("files") or {}).get("geometry")
        if geo_path:
            scene[logic.PREFIX + "Geometry"] = geo_path
    return created


# ---------------------------------------------------------------------------------------------
# operators and panel
# ---------------------------------------------------------------------------------------------

class BIMADAPT_OT_load_joints(bpy.types.Operator):
    """List the model's joints (the "joints" op)"""

    bl_idname = "bimadapt.load_joints"
    bl_label = "Refresh joints"

    def execute(self, context):
        p = _props(context)
        if not p.model and logic.bonsai_ifc_path():
            p.units = "METERS"  # Bonsai works in metres
        resp = _errors(self, lambda c: c.joints(_model(p), python=_python(p)))
        if resp is None:
            return {"CANCELLED"}
        items = logic.joint_enum_items(resp)
        if not items:
            self.report({"ERROR"}, "%s: holds no bimadapt joints" % resp.get("model", "model"))
            return {"CANCELLED"}
        _JOINT_ITEMS["items"] = items
        p.joint = items[0][0]
        self.report({"INFO"}, "%d joint(s)" % len(items))
        return {"FINISHED"}


def _joint_id(op, p):
    jid = p.joint
    if not jid:
        op.report({"ERROR"}, "joint: press Refresh joints and choose a joint")
    return jid or None


class BIMADAPT_OT_simulate_scan(bpy.types.Operator):
    """Simulate a scan of the joint over an as-built (the "simulate" op) and use it as the scan"""

    bl_idname = "bimadapt.simulate_scan"
    bl_label = "Simulate scan"

    def execute(self, context):
        p = _props(context)
        jid = _joint_id(self, p)
        if jid is None:
            return {"CANCELLED"}

        def go(c):
            out = os.path.join(_out_dir(p, jid), "scan.npz")
            os.makedirs(os.path.dirname(out), exist_ok=True)
            return c.simulate(_model(p), jid, out, as_built=p.as_built or None, seed=p.seed,
                              step_mm=p.step_mm or None, python=_python(p))

        resp = _errors(self, go)
        if resp is None:
            return {"CANCELLED"}
        p.scan = resp["scan"]
        self.report({"INFO"}, "%s: %d profiles of %s" % (resp["scan"], resp["profiles"], resp.get("as_built", "?")))
        return {"FINISHED"}


class BIMADAPT_OT_preview_joint(bpy.types.Operator):
    """Import the designed section and the expected visible surfaces at the joint's middle"""

    bl_idname = "bimadapt.preview_joint"
    bl_label = "Preview joint"

    def execute(self, context):
        p = _props(context)
        jid = _joint_id(self, p)
        if jid is None:
            return {"CANCELLED"}
        geo = _errors(self, lambda c: c.preview(_model(p), jid, python=_python(p)))
        if geo is None:
            return {"CANCELLED"}
        try:
            import_geometry(context, geo, p.units, p.empty_size_mm, logic.PREVIEW_LAYERS)
        except (ValueError, KeyError, TypeError) as exc:
            self.report({"ERROR"}, "preview geometry: %s" % exc)
            return {"CANCELLED"}
        return {"FINISHED"}


class BIMADAPT_OT_adapt_joint(bpy.types.Operator):
    """Adapt the joint's plan to the scan (the "adapt" op) and import geometry.json"""

    bl_idname = "bimadapt.adapt_joint"
    bl_label = "Adapt joint"

    def execute(self, context):
        p = _props(context)
        jid = _joint_id(self, p)
        if jid is None:
            return {"CANCELLED"}
        if not p.scan:
            self.report({"ERROR"}, "scan: choose a scan file (.npz) or press Simulate scan")
            return {"CANCELLED"}

        def go(c):
            out = _out_dir(p, jid)
            c.adapt(_model(p), jid, _path(p.scan), out, cell=_path(p.cell) or None, force=p.force,
                    python=_python(p))
            return c.load_geometry(os.path.join(out, "geometry.json"))

        geo = _errors(self, go)
        if geo is None:
            return {"CANCELLED"}
        try:
            import_geometry(context, geo, p.units, p.empty_size_mm, logic.LAYERS)
        except (ValueError, KeyError, TypeError) as exc:
            self.report({"ERROR"}, "geometry.json: %s" % exc)
            return {"CANCELLED"}
        v = geo.get("verdict") or {}
        if v.get("refused"):
            self.report({"WARNING"}, "refused: " + "; ".join(v.get("refusals") or []))
        else:
            self.report({"INFO"}, "joint %s: %s, %s waypoints" % (jid, geo["figures"].get("PlanStatus", ""),
                                                                 geo["figures"].get("WaypointsPlanned", 0)))
        return {"FINISHED"}


class BIMADAPT_PT_panel(bpy.types.Panel):
    bl_label = "bimadapt"
    bl_idname = "BIMADAPT_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "bimadapt"

    def draw(self, context):
        p = _props(context)
        col = self.layout.column()
        col.prop(p, "model")
        if not p.model:
            bonsai = logic.bonsai_ifc_path()
            if bonsai:
                col.label(text="Bonsai: " + os.path.basename(bonsai), icon="FILE")
        row = col.row(align=True)
        row.prop(p, "joint")
        row.operator(BIMADAPT_OT_load_joints.bl_idname, text="", icon="FILE_REFRESH")
        col.prop(p, "scan")
        col.prop(p, "cell")
        col.prop(p, "out_dir")
        col.prop(p, "python")
        col.prop(p, "units")
        col.prop(p, "force")
        col.operator(BIMADAPT_OT_adapt_joint.bl_idname, icon="PLAY")
        col.operator(BIMADAPT_OT_preview_joint.bl_idname)
        box = col.box()
        box.label(text="Simulated scan")
        box.prop(p, "as_built")
        box.prop(p, "seed")
        box.prop(p, "step_mm")
        box.operator(BIMADAPT_OT_simulate_scan.bl_idname)
        verdict = context.scene.get(logic.PREFIX + "Verdict")
        if verdict:
            col.label(text="Last result: " + str(verdict))


CLASSES = (BIMADAPT_Properties, BIMADAPT_OT_load_joints, BIMADAPT_OT_simulate_scan, BIMADAPT_OT_preview_joint,
           BIMADAPT_OT_adapt_joint, BIMADAPT_PT_panel)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.bimadapt = PointerProperty(type=BIMADAPT_Properties)


def unregister():
    del bpy.types.Scene.bimadapt
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
