"""Inside real Blender: install and enable the add-on, run it on the shipped specimen, check the result.

    blender -b --factory-startup --python-exit-code 1 --python tests/plugin/blender_adapt_check.py -- \
        --python CORE_PY --out DIR [--step 5] [--model MODEL] [--install zip|path]

--install zip (default when BLENDER_USER_SCRIPTS is set, so the user's own add-ons folder stays
untouched) builds the add-on zip and installs it with bpy.ops.preferences.addon_install; path adds
plugin/blender to sys.path. The scan is simulated with the add-on's "Simulate scan" operator (the
client's simulate op), then "Adapt joint" runs and the imported objects are compared with
geometry.json and the core's plan.csv / joint.csv: meshes per workpiece, one toolpath curve, one
empty per planned waypoint at its tool frame. Exits 0 and prints BLENDER CHECK OK, else exits 1.
"""

import argparse
import csv
import json
import os
import sys
import traceback

import bpy

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


def _args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="blender_adapt_check.py")
    p.add_argument("--python", required=True, help="the core's interpreter")
    p.add_argument("--out", required=True, help="working folder")
    p.add_argument("--model", default=os.path.join(ROOT, "ifc_samples", "specimen_butt_joint.ifc"))
    p.add_argument("--step", type=float, default=5.0, help="profile spacing of the simulated scan, mm")
    p.add_argument("--install", choices=("zip", "path"), default="zip" if os.environ.get("BLENDER_USER_SCRIPTS") else "path")
    return p.parse_args(argv)


class CheckFailed(Exception):
    pass


def check(cond, what):
    if not cond:
        raise CheckFailed(what)


def close(a, b, tol):
    return len(a) == len(b) and all(abs(float(x) - float(y)) <= tol for x, y in zip(a, b))


def install(mode, out):
    if mode == "zip":
        import importlib.util

        spec = importlib.util.spec_from_file_location("make_zip", os.path.join(ROOT, "plugin", "blender", "make_zip.py"))
        make_zip = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(make_zip)
        z = make_zip.build(os.path.join(out, "bimadapt_blender.zip"))
        bpy.ops.preferences.addon_install(filepath=z, overwrite=True)
    else:
        sys.path.insert(0, os.path.join(ROOT, "plugin", "blender"))
    bpy.ops.preferences.addon_enable(module="bimadapt_blender")
    import bimadapt_blender

    check(hasattr(bpy.types.Scene, "bimadapt"), "the add-on registered its scene properties")
    check(hasattr(bpy.ops.bimadapt, "adapt_joint"), "the operator bimadapt.adapt_joint exists")
    where = os.path.dirname(bimadapt_blender.__file__)
    if mode == "zip":
        check(os.path.realpath(where).startswith(os.path.realpath(os.environ["BLENDER_USER_SCRIPTS"])),
              "the add-on runs from the installed copy, not the repo: %s" % where)
    return bimadapt_blender


def run_op(name):
    """bpy.ops.bimadapt.NAME(); an ERROR report (bpy.ops raises it) becomes a failed check."""
    try:
        return getattr(bpy.ops.bimadapt, name)()
    except RuntimeError as exc:
        raise CheckFailed("%s reported: %s" % (name, " ".join(str(exc).split())))


def rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def objects_of(name):
    coll = bpy.data.collections.get(name)
    check(coll is not None, "collection %s exists" % name)
    return list(coll.objects)


def check_result(geo, scale):
    """The imported objects against geometry.json and plan.csv / joint.csv, coordinates x scale."""
    tol = 1e-3 * scale  # Blender stores float32: 1 um on a few hundred mm
    layers = geo["layers"]
    design = [o for o in objects_of("Design") if o.type == "MESH"]
    check(len(design) == len(layers["Design"]) == 2, "one Design mesh per model object (%d)" % len(design))
    by_id = {o["bimadapt:Id"]: o for o in design}
    for item in layers["Design"]:
        ob = by_id.get(item["id"])
        check(ob is not None, "Design mesh of %s" % item["id"])
        check(len(ob.data.vertices) == len(item["vertices"]) and len(ob.data.polygons) == len(item["faces"]),
              "Design mesh %s keeps its vertices and faces" % item["name"])
        check(all(close(v.co, [c * scale for c in w], tol) for v, w in zip(ob.data.vertices, item["vertices"])),
              "Design mesh %s vertex positions" % item["name"])
    perceived = [o for o in objects_of("AsPerceived") if o.type == "MESH"]
    want = {}
    for item in layers["AsPerceived"]:
        want.setdefault(item["strings"]["Id"], []).append(item)
    got = {}
    for o in perceived:
        got.setdefault(o["bimadapt:Id"], []).append(o)
    check(sorted(want) == sorted(got) == sorted(by_id), "as-perceived meshes for both workpieces")
    for wid, items in want.items():
        check(len(got[wid]) == len(items), "as-perceived pieces of %s: %d" % (wid, len(items)))
        for item, ob in zip(items, sorted(got[wid], key=lambda o: int(o["bimadapt:Piece"]))):
            check(len(ob.data.vertices) == len(item["vertices"]), "as-perceived vertex count of %s" % wid)
            check(all(close(v.co, [c * scale for c in w], tol) for v, w in zip(ob.data.vertices, item["vertices"])),
                  "as-perceived vertex positions of %s" % wid)
    tool = objects_of("Toolpath")
    curves = [o for o in tool if o.type == "CURVE"]
    empties = [o for o in tool if o.type == "EMPTY"]
    polylines = [i for i in layers["Toolpath"] if i["kind"] == "polyline"]
    (frames,) = [i["frames"] for i in layers["Toolpath"] if i["kind"] == "frames"]
    check(len(curves) == 1, "one toolpath curve (got %d)" % len(curves))
    cu = curves[0]
    check(len(cu.data.splines) == len(polylines), "one spline per planned segment")
    pts = [p.co for sp in cu.data.splines for p in sp.points]
    want_pts = [q for pl in polylines for q in pl["points"]]
    check(len(pts) == len(want_pts) and all(close(p[:3], [c * scale for c in q], tol) for p, q in zip(pts, want_pts)),
          "toolpath curve points = geometry.json polyline points")
    check(cu["bimadapt:JointId"] == geo["joint"], "toolpath custom property JointId")
    check(float(cu["bimadapt:Result:FillVolume"]) == geo["figures"]["FillVolume"], "toolpath carries the figures")

    out_dir = os.path.dirname(geo["files"]["geometry"])
    planned = [r for r in rows(os.path.join(out_dir, "plan.csv")) if r["x_mm"]]
    joint_rows = {int(r["profile"]): r for r in rows(geo["files"]["joint_csv"])}
    check(len(empties) == len(frames) == len(planned), "one empty per planned waypoint: %d empties, %d frames, %d "
          "planned waypoints in plan.csv" % (len(empties), len(frames), len(planned)))
    by_name = {o.name: o for o in empties}
    for fr, r in zip(frames, planned):
        ob = by_name.get("W_%04d" % fr["index"])
        check(ob is not None, "empty W_%04d" % fr["index"])
        check(int(r["waypoint"]) == fr["index"], "waypoint order of plan.csv")
        M = ob.matrix_world
        t = [M[i][3] for i in range(3)]
        check(close(t, [c * scale for c in fr["origin"]], tol), "%s at its tool frame origin" % ob.name)
        check(close(t, [float(r[c]) * scale for c in ("x_mm", "y_mm", "z_mm")], tol + 1e-5 * scale),
              "%s at plan.csv's x, y, z" % ob.name)
        for col, key in enumerate(("xaxis", "yaxis", "zaxis")):
            check(close([M[i][col] for i in range(3)], fr[key], 1e-5), "%s %s" % (ob.name, key))
        jr = joint_rows[fr["index"]]
        check(abs(float(ob["bimadapt:Station"]) - float(jr["s_mm"])) < 1e-5 and jr["ok"] == "1",
              "%s station and ok as in joint.csv" % ob.name)
    return len(design), sum(len(v) for v in got.values()), len(empties)


def main():
    args = _args()
    os.makedirs(args.out, exist_ok=True)
    addon = install(args.install, args.out)
    scene = bpy.context.scene
    p = scene.bimadapt
    p.model = args.model
    p.python = args.python
    p.out_dir = os.path.join(args.out, "adapt")
    p.step_mm = args.step
    p.seed = 1
    check(run_op("load_joints") == {"FINISHED"}, "Refresh joints")
    check(p.joint, "a joint is chosen")
    check(run_op("simulate_scan") == {"FINISHED"} and os.path.isfile(p.scan), "Simulate scan wrote %s" % p.scan)
    check(run_op("adapt_joint") == {"FINISHED"}, "Adapt joint finished")
    us = scene.unit_settings
    check(abs(us.scale_length - 0.001) < 1e-9 and us.length_unit == "MILLIMETERS", "the scene is in millimetres")
    with open(os.path.join(p.out_dir, "geometry.json"), encoding="utf-8") as fh:
        geo = json.load(fh)
    n = check_result(geo, 1.0)
    print("checked (mm): %d design meshes, %d as-perceived meshes, %d waypoint empties" % n)

    # importing again, in metres: the joint's objects are replaced, coordinates x 0.001
    addon.import_geometry(bpy.context, geo, "METERS", 5.0, addon.logic.LAYERS)
    n2 = check_result(geo, 0.001)
    check(n2 == n, "a re-import replaces the joint's objects (%s, %s)" % (n, n2))
    print("checked (m): re-import replaced the objects")

    # the preview: section and visible surfaces at the joint's middle as curves, in the scene's units
    check(run_op("preview_joint") == {"FINISHED"}, "Preview joint finished")
    for layer in ("Sections", "Visible"):
        curves = [o for o in objects_of(layer) if o.type == "CURVE"]
        check(len(curves) == 2, "%s: one curve per workpiece (got %d)" % (layer, len(curves)))
        for cu in curves:
            check(cu["bimadapt:JointId"] == geo["joint"], "%s curve tagged with the joint" % layer)
    # the same preview straight from the client: the curves hold its points, in mm
    client = addon.logic.load_client(addon.PACKAGE_DIR)
    want = client.preview(p.model, p.joint, python=p.python)
    for layer in ("Sections", "Visible"):
        items = {}
        for it in want["layers"][layer]:
            items.setdefault(it["name"], []).append(it["points"])
        for cu in [o for o in objects_of(layer) if o.type == "CURVE"]:
            got = [list(q.co[:3]) for sp in cu.data.splines for q in sp.points]
            exp = [q for pl in items.get(cu.name, []) for q in pl]
            check(len(got) == len(exp) and all(close(u, v, 1e-3) for u, v in zip(got, exp)),
                  "%s curve %s at the preview's points" % (layer, cu.name))
    sec = [o for o in objects_of("Sections") if o.type == "CURVE"][0]
    station = float(sec["bimadapt:Station"])
    pts = [q.co for sp in sec.data.splines for q in sp.points]
    print("checked: preview with %d section points at s = %g mm" % (len(pts), station))

    # an error is a report and a cancelled operator, never a traceback
    p.scan = os.path.join(args.out, "no_such_scan.npz")
    try:
        result = bpy.ops.bimadapt.adapt_joint()
        raise CheckFailed("adapt with a missing scan should report an error, got %s" % result)
    except RuntimeError as exc:  # bpy.ops raises the operator's ERROR report
        msg = str(exc)
        check("no_such_scan.npz" in msg and "Traceback" not in msg, "the error names the scan: %s" % msg)
    print("checked: a missing scan is reported: %s" % msg.strip())


if __name__ == "__main__":
    try:
        main()
    except CheckFailed as exc:
        print("BLENDER CHECK FAILED: %s" % exc)
        sys.stdout.flush()
        os._exit(1)
    except Exception:
        traceback.print_exc()
        print("BLENDER CHECK FAILED: unexpected error")
        sys.stdout.flush()
        os._exit(1)
    print("BLENDER CHECK OK")
    sys.stdout.flush()
