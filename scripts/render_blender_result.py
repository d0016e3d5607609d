"""Render the Blender add-on's result on the shipped specimen: docs/img/blender_result.png.

    .venv/bin/python scripts/render_blender_result.py [--out docs/img/blender_result.png] [--work out/blender_render]

Run with the core's Python, the script simulates the demo's scan (left-right specimen, realistic,
seed 1, the joint's 2 mm step) and adapts it through the host client (plugin/client), then runs
itself inside ``blender -b --factory-startup``: the add-on (plugin/blender) imports geometry.json
in millimetres and a Workbench render (CPU, no samples to wait for) is written, 960 x 540 by default.
Design bodies are drawn as wireframes, the as-perceived workpieces solid (orange), the toolpath as
a blue tube and every fourth tool frame as a small axis triad (x red, y green, z blue; triads are
render-only curves: empties do not render). The camera looks at the joint from its fill side.
"""

import argparse
import json
import math
import os
import subprocess
import sys

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def _outside_blender(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "img", "blender_result.png"))
    p.add_argument("--work", default=os.path.join(ROOT, "out", "blender_render"))
    p.add_argument("--model", default=os.path.join(ROOT, "ifc_samples", "specimen_butt_joint.ifc"))
    p.add_argument("--size", default="960x540", help="WIDTHxHEIGHT pixels")
    p.add_argument("--blender", default="blender")
    a = p.parse_args(argv)
    sys.path.insert(0, os.path.join(ROOT, "plugin", "client"))
    import bimadapt_client as bc

    os.makedirs(a.work, exist_ok=True)
    sim = bc.simulate(a.model, None, os.path.join(a.work, "left-right.npz"), as_built="left-right",
                      condition="realistic", seed=1, python=sys.executable)
    geo = bc.adapt(a.model, None, sim["scan"], os.path.join(a.work, "adapt"), python=sys.executable)
    print("adapted: %s, %s waypoints" % (geo["figures"].get("PlanStatus"), geo["figures"].get("WaypointsPlanned")))
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    cmd = [a.blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", os.path.abspath(__file__),
           "--", "--geometry", geo["files"]["geometry"], "--png", os.path.abspath(a.out), "--size", a.size]
    r = subprocess.run(cmd, env=env)
    if r.returncode:
        sys.exit(r.returncode)
    print(a.out)


def _feature_wireframe(ob, thickness_mm=0.5):
    """Draw a design body as thin tubes along its feature edges (coplanar triangles merged)."""
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(ob.data)
    bmesh.ops.dissolve_limit(bm, angle_limit=math.radians(1.0), verts=bm.verts, edges=bm.edges)
    bm.to_mesh(ob.data)
    bm.free()
    mod = ob.modifiers.new("wire", "WIREFRAME")
    mod.thickness = thickness_mm
    mod.use_replace = True
    ob.color = (0.25, 0.25, 0.25, 1.0)



def _inside_blender(argv):
    import bpy
    from mathutils import Vector

    p = argparse.ArgumentParser()
    p.add_argument("--geometry", required=True)
    p.add_argument("--png", required=True)
    p.add_argument("--size", default="960x540")
    a = p.parse_args(argv)
    sys.path.insert(0, os.path.join(ROOT, "plugin", "blender"))
    bpy.ops.preferences.addon_enable(module="bimadapt_blender")
    import bimadapt_blender as addon

    for ob in list(bpy.data.objects):  # the factory cube, camera and light
        bpy.data.objects.remove(ob, do_unlink=True)
    with open(a.geometry, encoding="utf-8") as fh:
        geo = json.load(fh)
    scene = bpy.context.scene
    made = addon.import_geometry(bpy.context, geo, "MILLIMETERS", 5.0, addon.logic.LAYERS)
    for ob in made["Design"]:
        _feature_wireframe(ob)
    frames = [f for it in geo["layers"]["Toolpath"] if it["kind"] == "frames" for f in it["frames"]]
    colors = {"x": (0.86, 0.0, 0.0, 1.0), "y": (0.0, 0.67, 0.0, 1.0), "z": (0.0, 0.0, 0.86, 1.0)}
    coll = bpy.data.collections["Toolpath"]
    for axis, key in (("x", "xaxis"), ("y", "yaxis"), ("z", "zaxis")):
        cu = bpy.data.curves.new("triads " + axis, "CURVE")
        cu.dimensions = "3D"
        cu.bevel_depth = 0.25
        for f in frames[::4]:
            sp = cu.splines.new("POLY")
            sp.points.add(1)
            o = Vector(f["origin"])
            sp.points[0].co = (*o, 1.0)
            sp.points[1].co = (*(o + 6.0 * Vector(f[key])), 1.0)
        mat = bpy.data.materials.new("triad " + axis)
        mat.diffuse_color = colors[axis]
        cu.materials.append(mat)
        ob = bpy.data.objects.new("triads " + axis, cu)
        ob.color = colors[axis]
        coll.objects.link(ob)

    # the camera: from the fill side (mean tool y), across and along the joint
    n = sum((Vector(f["yaxis"]) for f in frames), Vector()).normalized()
    g = sum((Vector(f["zaxis"]) for f in frames), Vector()).normalized()
    x = n.cross(g).normalized()
    # framed on the joint: the toolpath with a margin across it
    lo, hi = addon.logic.bounds(geo, ["Toolpath"])
    centre = (Vector(lo) + Vector(hi)) / 2
    radius = 0.5 * (Vector(hi) - Vector(lo)).length + 35.0
    cam_data = bpy.data.cameras.new("camera")
    cam_data.lens = 50.0
    w, h = (int(v) for v in a.size.lower().split("x"))
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens)) * min(1.0, h / w)
    dist = 0.95 * radius / math.sin(fov / 2)
    view = (0.78 * n - 0.45 * g + 0.45 * x).normalized()
    cam = bpy.data.objects.new("camera", cam_data)
    cam.location = centre + dist * view
    cam.rotation_euler = (-view).to_track_quat("-Z", "Y").to_euler()
    cam_data.clip_start = 1.0
    cam_data.clip_end = 20 * dist
    scene.collection.objects.link(cam)
    scene.camera = cam

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.display.render_aa = "8"
    sh = scene.display.shading
    sh.light = "STUDIO"
    sh.color_type = "OBJECT"
    sh.show_object_outline = True
    sh.show_cavity = True
    scene.world.color = (0.92, 0.93, 0.95)
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.filepath = a.png
    os.makedirs(os.path.dirname(a.png), exist_ok=True)
    bpy.ops.render.render(write_still=True)
    print("rendered %s (%dx%d)" % (a.png, w, h))


if __name__ == "__main__":
    try:
        import bpy  # noqa: F401
    except ImportError:
        _outside_blender(sys.argv[1:])
    else:
        _inside_blender(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
