"""The host protocol, core side: what a CAD host (Rhino, Grasshopper, Blender) asks of the core.

A host cannot import bimadapt: the core needs Python 3.11 and binary wheels (open3d,
ifcopenshell), Rhino 8's Python is 3.9 and Blender's has none of them. So the host's stdlib
client (plugin/client/bimadapt_client.py) writes a request as JSON, runs
``PY -m bimadapt.hostapi REQUEST.json RESPONSE.json`` and reads the response. This module answers
it; it is a translator over the public API (bimadapt/__init__.py) and the writeback helpers and
holds no algorithm. The contract is docs/host-protocol.md.

Every op is also a host-free function returning a JSON-ready dict (mm, in the scan's frame, which
is the site frame when the robot's pose estimate is identity):

- ``joints(model)``: the model's joints;
- ``preview(model, joint, station_mm)``: geometry with layers Design (body meshes), Sections (the
  designed joint section at the station, seed eqs 4.29-4.36) and Visible (what the profiler is
  expected to see from the collection plan's pose nearest the station, seed 4.3.3);
- ``simulate(model, joint, out, ...)``: a simulated scan with its ground truth;
- ``adapt(model, joint, scan, out_dir, ...)``: ``bimadapt.adapt`` and the result geometry
  (Design, AsPerceived, Toolpath; the tool frames of eq 4.39), also written to OUT_DIR/geometry.json;
- ``export_krl(out_dir, target_dir, name)``: the KRL program of an adapt output, copied (or, under
  another name, written afresh from the plan adapt saved and the same cell).

``run(request)`` dispatches one request dict and never raises: user errors (BimAdaptError, a bad
argument) become ``{"ok": false, "error": ..., "exit_code": 2}``, anything else exit code 3.

Example::

    from bimadapt import hostapi
    r = hostapi.run({"protocol": "bimadapt-host", "version": 1, "op": "joints",
                     "model": "ifc_samples/specimen_butt_joint.ifc"})
    r["joints"][0]["id"]

    # from a shell
    # python -m bimadapt.hostapi request.json response.json

``python -m bimadapt.hostapi --serve`` (``serve``) is the same protocol as one long-lived process: a
request per line on stdin, a response per line on stdout; the host client keeps one per session.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from .defaults import DEFAULT_SENSOR  # noqa: F401 (the host's defaults: defaults.py)
from .defaults import HOST_SIMULATE_CONDITION as DEFAULT_CONDITION
from .errors import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, BimAdaptError
from .jsonio import json_ready
from .tolerance import TOL

PROTOCOL = "bimadapt-host"
VERSION = 1
GEOMETRY_FORMAT = "bimadapt-geometry"
GEOMETRY_VERSION = 1
GEOMETRY_FILE = "geometry.json"


class HostRequestError(BimAdaptError):
    """A request that breaks the host protocol: wrong protocol/version, unknown op, a missing or
    ill-typed argument. The message names the argument."""


# ---------------------------------------------------------------------------------------------
# JSON-ready values
# ---------------------------------------------------------------------------------------------

def _text(v) -> str:
    """A value as a string: floats exactly (repr), lists comma-separated."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_text(x) for x in v)
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return str(v)


def _points(p) -> list:
    """(n, 3) float mm -> [[x, y, z], ...]."""
    return np.asarray(p, dtype=np.float64).reshape(-1, 3).tolist()


def mesh_item(name: str, item_id: str, vertices, faces, strings: dict) -> dict:
    """A geometry ITEM of kind mesh. vertices : (V, 3) float, mm; faces : (F, 3) int."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices: expected (V, 3), got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces: expected (F, 3), got shape {f.shape}")
    return {"kind": "mesh", "name": name, "id": item_id, "vertices": v.tolist(), "faces": f.tolist(),
            "strings": {k: _text(x) for k, x in strings.items()}}


def polyline_item(name: str, points, strings: dict) -> dict:
    """A geometry ITEM of kind polyline. points : (n, 3) float, mm."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points: expected (n, 3), got shape {p.shape}")
    return {"kind": "polyline", "name": name, "points": p.tolist(), "strings": {k: _text(x) for k, x in strings.items()}}


def frames_item(T_world_tool, stations_mm, speeds_mm_s, ok, index, strings: dict, name: str = "tool frames") -> dict:
    """A geometry ITEM of kind frames: one frame per waypoint.

    T_world_tool : (n, 4, 4) float, mm; stations_mm, speeds_mm_s : (n,) (NaN speed -> null);
    ok : (n,) bool; index : (n,) int waypoint (profile) index into the plan.
    """
    T = np.asarray(T_world_tool, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"T_world_tool: expected (n, 4, 4), got shape {T.shape}")
    n = len(T)
    for nm, a in (("stations_mm", stations_mm), ("speeds_mm_s", speeds_mm_s), ("ok", ok), ("index", index)):
        if np.shape(a) != (n,):
            raise ValueError(f"{nm}: expected ({n},), got shape {np.shape(a)}")
    frames = []
    for j in range(n):
        sp = float(speeds_mm_s[j])
        frames.append({"origin": T[j, :3, 3].tolist(), "xaxis": T[j, :3, 0].tolist(), "yaxis": T[j, :3, 1].tolist(),
                       "zaxis": T[j, :3, 2].tolist(), "s_mm": float(stations_mm[j]),
                       "speed_mm_s": sp if math.isfinite(sp) else None, "ok": bool(ok[j]), "index": int(index[j])})
    return {"kind": "frames", "name": name, "frames": frames, "strings": {k: _text(x) for k, x in strings.items()}}


def _geometry(model, joint, layers: dict, **extra) -> dict:
    return {"format": GEOMETRY_FORMAT, "version": GEOMETRY_VERSION, "units": "mm", "model": str(model),
            "joint": joint.id, "joint_name": joint.name, "layers": layers, **extra}


def _role(joint, oid: str) -> str:
    return "A" if oid == joint.workpiece_a else "B" if oid == joint.workpiece_b else "background"


def design_layer(scene, joint) -> list:
    """The Design layer: every object of ``scene`` as a mesh (world, mm), workpieces A, B first."""
    order = [joint.workpiece_a, joint.workpiece_b] + [o.id for o in scene.others(joint)]
    return [mesh_item(scene.objects[k].name, k, scene.objects[k].vertices, scene.objects[k].faces,
                      {"Id": k, "Type": scene.objects[k].type, "Role": _role(joint, k), "JointId": joint.id})
            for k in order if k in scene.objects]


# ---------------------------------------------------------------------------------------------
# the ops
# ---------------------------------------------------------------------------------------------

def _scene_joint(model, joint_id, spec):
    from .model import load_joint_scene

    return load_joint_scene(model, joint_id, spec)  # the joint's scene only, as adapt loads it


def joints(model) -> dict:
    """{"model", "joints": [{"id", "name", "kind", "preparation", "work_type", "length_mm",
    "gap_width_mm", "gap_depth_mm", "workpieces": [{"id", "name", "type", "role"}]}]}, sorted by name."""
    from . import load_model

    scene = load_model(model)
    rows = []
    for jid, j in sorted(scene.joints.items(), key=lambda kv: (kv[1].name, kv[0])):
        wps = []
        for role, wid in (("A", j.workpiece_a), ("B", j.workpiece_b)):
            name, typ = scene.label(wid) if wid in scene.objects else ("", "")  # no tessellation
            wps.append({"id": wid, "name": name, "type": typ, "role": role})
        rows.append({"id": jid, "name": j.name, "kind": j.kind, "preparation": j.preparation,
                     "work_type": j.fill.work_type, "length_mm": float(j.length_mm),
                     "gap_width_mm": float(j.gap_width_mm), "gap_depth_mm": float(j.gap_depth_mm), "workpieces": wps})
    return {"model": str(model), "joints": rows}


def _sensor(value):
    """A request's ``sensor``: a preset name, a SPEC.json path, or an object of ProfilerSpec fields."""
    from .errors import SensorSpecError
    from .sense.profiler import sensor_from

    try:
        return sensor_from(value, where="sensor")
    except SensorSpecError as exc:
        raise HostRequestError(str(exc)) from None


def preview(model, joint=None, station_mm=None, sensor: str = DEFAULT_SENSOR) -> dict:
    """Geometry of what the robot expects at one station of ``joint`` (default the model's only joint).

    station_mm : float, mm along the joint (default its middle), within [0, length].
    Layers: Design (meshes), Sections (the designed joint section at the station: one polyline per
    section outline, closed ones repeat their first point, world mm), Visible (the expected visible
    surfaces from the collection plan's sensor pose nearest the station, world mm).
    """
    from . import collection_plan, joint_section, visible_surfaces
    from .decompose.visibility import default_line_of_sight
    from .frames import transform_points

    spec = _sensor(sensor)
    scene, j = _scene_joint(model, joint, spec)
    s = 0.5 * j.length_mm if station_mm is None else float(station_mm)
    if not (math.isfinite(s) and -TOL.length_mm <= s <= j.length_mm + TOL.length_mm):
        raise HostRequestError(f"station_mm: {station_mm} is outside joint {j.id}'s 0..{j.length_mm:g} mm")
    sec = joint_section(scene.objects, j, s)
    sections = []
    for oid in sorted(sec.polylines):
        for n, (p, closed) in enumerate(zip(sec.polylines[oid], sec.closed[oid])):
            sections.append(polyline_item(f"{scene.objects[oid].name} section", sec.to_world(p),
                                          {"Id": oid, "Role": _role(j, oid), "JointId": j.id, "Station": s,
                                           "Closed": bool(closed), "Piece": n}))
    plan = collection_plan(j, spec)
    i = int(np.argmin(np.abs(plan.stations_mm - s)))
    T = plan.poses[i]
    vis = visible_surfaces(scene, T, spec, default_line_of_sight(spec))
    visible = []
    for oid in sorted(vis.polylines):
        for n, p in enumerate(vis.polylines[oid]):
            local = np.column_stack([p[:, 0], np.zeros(len(p)), p[:, 1]])
            visible.append(polyline_item(f"{scene.objects[oid].name} visible", transform_points(T, local),
                                         {"Id": oid, "Role": _role(j, oid), "JointId": j.id, "Sensor": spec.name,
                                          "Station": float(plan.stations_mm[i]), "Piece": n}))
    return json_ready(_geometry(model, j, {"Design": design_layer(scene, j), "Sections": sections, "Visible": visible},
                            station_mm=s, sensor={"name": spec.name, "station_mm": float(plan.stations_mm[i]),
                                                  "T_world_sensor": T.tolist()}, warnings=list(scene.warnings)))


def simulate(model, joint=None, out=None, sensor=DEFAULT_SENSOR, as_built: str | None = None, seed: int = 0,
             condition: str = DEFAULT_CONDITION, step_mm=None) -> dict:
    """Simulate a scan of ``joint`` over an as-built and write OUT (.npz) and its truth (.truth.json).

    sensor : a preset name, a SPEC.json path or a dict of ProfilerSpec fields. as_built : a
    generator name or a SPEC.json path; None: the first family of defaults.AS_BUILT_CHOICES that
    fits the joint (sense.scenario.default_as_built: left-right on the specimen's joint, else field).

    step_mm : profile spacing, mm (default the joint's metadata). Returns {"scan", "truth", "profiles",
    "points", "joint", "as_built", "warnings"} (as_built: the as-built simulated, by name; warnings:
    the model's loading warnings for the joint's scene).
    """
    from . import PlanOptions, simulate_joint

    if out is None:
        raise ValueError("out: the scan path (.npz) to write is required")
    from .atomic import check_output_path
    from .sense.scanfile import truth_path

    inputs = [model] + ([as_built] if as_built is not None and str(as_built).lower().endswith(".json") else [])
    check_output_path(out, inputs, (".npz",), "out")
    check_output_path(truth_path(out), inputs, (), "out (its truth file)")
    spec = _sensor(sensor)
    scene, j = _scene_joint(model, joint, spec)
    if step_mm is not None and not (math.isfinite(float(step_mm)) and float(step_mm) > 0):
        raise HostRequestError(f"step_mm: expected a positive number, got {step_mm}")
    run = simulate_joint(scene, j, as_built, spec, condition=condition, seed=int(seed),
                         plan_options=PlanOptions(step_mm=None if step_mm is None else float(step_mm)))
    scan_path, truth = run.save(Path(out), str(model))
    return {"scan": str(Path(scan_path).resolve()), "truth": str(Path(truth).resolve()),
            "profiles": int(run.sim.scan.n_profiles), "points": int(run.sim.scan.n_points), "joint": j.id,
            "as_built": run.asbuilt.name, "warnings": list(scene.warnings)}


def result_geometry(scene, joint, perceived, plan, model, refusals=(), files=None, inputs=None, meshes=None) -> dict:
    """The geometry dict of an adapt result (robot frame = site frame, mm).

    Design: the body meshes; AsPerceived: per workpiece the pieces of writeback.perceived_meshes;
    Toolpath: one polyline "toolpath" per planned segment through the tool-frame origins and one
    frames item with every toolpath waypoint's tool frame (eq 4.39). meshes : the as-perceived
    workpieces adapt wrote (AdaptResult.meshes; None: computed here).
    """
    from .execute.writeback import perceived_meshes, result_figures, toolpath_of

    figs = json_ready(result_figures(joint, perceived, plan))
    refused = bool(refusals)
    forced = refused and bool((files or {}).get("krl"))  # a program written past the refusals (force)
    verdict = "REFUSED" if refused else figs.get("PlanStatus", "")
    perceived_items = []
    for wid, pieces in (perceived_meshes(scene, joint, perceived) if meshes is None else meshes).items():
        for n, (v, tri) in enumerate(pieces):
            perceived_items.append(mesh_item(f"{scene.objects[wid].name} (as perceived)", f"{wid}:{n}", v, tri,
                                             {"Id": wid, "Role": _role(joint, wid), "JointId": joint.id, "Piece": n}))
    tp = toolpath_of(plan)
    result_strings = {f"Result:{k}": v for k, v in figs.items()}
    toolpath = []
    for k in np.unique(tp.segment):
        sel = tp.segment == k
        toolpath.append(polyline_item("toolpath", tp.positions_mm[sel],
                                      {"JointId": joint.id, "Segment": int(k), "Verdict": verdict,
                                       "Refused": refused, "Forced": forced, "WaypointIndex": tp.index[sel].tolist(),
                                       "Station": tp.stations_mm[sel].tolist(), "Speed": tp.speed_mm_s[sel].tolist(),
                                       **result_strings}))
    ok = np.asarray(plan.ok, dtype=bool)[tp.index]
    toolpath.append(frames_item(tp.T_world_tool, tp.stations_mm, tp.speed_mm_s, ok, tp.index,
                                {"JointId": joint.id, "Waypoints": tp.n}))
    layers = {"Design": design_layer(scene, joint), "AsPerceived": perceived_items, "Toolpath": toolpath}
    return json_ready(_geometry(model, joint, layers, verdict={"refused": refused, "forced": forced, "refusals": [str(r) for r in refusals],
                                                             "refusal_codes": [getattr(getattr(r, "code", None), "value", None)
                                                                               for r in refusals]},
                            figures=figs, files=files or {}, inputs=inputs or {}))


def _abs(p) -> str | None:
    return None if p is None else str(Path(p).resolve())


def adapt(model, joint=None, scan=None, out_dir=None, cell=None, force: bool = False, sensor=None) -> dict:
    """``bimadapt.adapt`` into ``out_dir``, then the result geometry written to OUT_DIR/geometry.json.

    sensor : the profiler that took the scan (as for simulate); default the scan's meta.sensor.

    Returns the geometry dict (see result_geometry) with "verdict", "figures", "files" (report,
    krl_src, krl_dat (null when refused), krl (every KRL file), model, 3dm, plan_json, joint_csv,
    geometry) and "inputs" (what export_krl needs to write the program again).
    """
    from . import adapt as run_adapt
    from . import write_text
    from .pipeline import AdaptOptions

    for nm, v in (("scan", scan), ("out_dir", out_dir)):
        if v is None:
            raise ValueError(f"{nm}: required")
    spec = None if sensor is None else _sensor(sensor)
    res = run_adapt(model, joint, scan, out_dir, cell_path=cell, options=AdaptOptions(force=bool(force), sensor=spec))
    scene, j = res.scene, res.joint
    krl = [str(Path(p).resolve()) for p in res.files.get("krl", [])]
    out = Path(out_dir)
    files = {"report": _abs(res.files["report.html"]),
             "krl_src": next((p for p in krl if p.lower().endswith(".src")), None),
             "krl_dat": next((p for p in krl if p.lower().endswith(".dat")), None), "krl": krl,
             "model": _abs(res.files["model"]), "3dm": _abs(res.files["result.3dm"]),
             "plan_json": _abs(res.files["plan.json"]), "joint_csv": _abs(res.files["joint.csv"]),
             "geometry": _abs(out / GEOMETRY_FILE)}
    from .sense.scanfile import sensor_meta

    inputs = {"model": _abs(model), "joint": j.id, "scan": _abs(scan), "cell": _abs(cell), "force": bool(force),
              "sensor": None if spec is None else sensor_meta(spec)}
    geo = result_geometry(scene, j, res.perceived, res.plan, model, res.refusals, files, inputs, res.meshes)
    geo["warnings"] = list(scene.warnings) + list(res.warnings)  # the model's loading, then the scan's
    write_text(out / GEOMETRY_FILE, json.dumps(geo, allow_nan=False) + "\n")
    return geo


def _read_json(path: Path, what: str) -> dict:
    from .jsonio import read_json

    return read_json(path, HostRequestError, missing=f"{{path}}: no {what} (is out_dir an adapt output folder?)",
                     unreadable=f"{{path}}: not a readable {what}: {{exc}}")


KRL_SUFFIXES = (".src", ".dat", "_sps.txt")  # lower case: the program set write_krl writes


def _krl_in(out: Path, listed) -> Path:
    """A KRL file that geometry.json lists, confined to the adapt output folder ``out`` it describes:
    a .src, .dat or NAME_SPS.txt directly in it. HostRequestError otherwise, so an edited
    geometry.json cannot make export copy another file."""
    p = Path(str(listed))
    p = p if p.is_absolute() else out / p
    if not p.name.lower().endswith(KRL_SUFFIXES) or p.resolve().parent != out.resolve():
        raise HostRequestError(f"{out / GEOMETRY_FILE}: KRL file {listed} is not a program file of this output folder")
    return p


def export_krl(out_dir, target_dir, name=None) -> dict:
    """The KRL program of an adapt output ``out_dir`` into ``target_dir``.

    name : the program name; None (or the name adapt gave it) copies the written files; another name
    writes the program afresh from the plan adapt saved (OUT_DIR/plan.npz, plan.store) and the same
    cell, with the plan's creation time: nothing is perceived again. Returns {"src", "dat",
    "files": [every .src/.dat written]}.
    A refused plan has no program unless adapt ran with force: HostRequestError.
    """
    from . import default_cell, load_cell, write_krl
    from .atomic import write_bytes
    from .plan.store import PLAN_FILE, load_plan

    out = Path(out_dir)
    geo = _read_json(out / GEOMETRY_FILE, GEOMETRY_FILE)
    files = geo.get("files") or {}
    krl = [_krl_in(out, p) for p in files.get("krl") or []]
    if not krl:
        why = "; ".join((geo.get("verdict") or {}).get("refusals") or []) or "no program was written"
        raise HostRequestError(f"{out}: no KRL program: the plan was refused ({why}); run adapt with force to write one")
    target = Path(target_dir)
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HostRequestError(f"target_dir: cannot create {target}: {exc}") from None
    main_name = krl[0].stem
    if name is None or name == main_name:
        written = []
        for p in krl:
            if not p.is_file():
                raise HostRequestError(f"{p}: KRL file listed in {out / GEOMETRY_FILE} is missing")
            dst = target / p.name
            if dst.resolve() != p.resolve():
                write_bytes(dst, p.read_bytes())
            written.append(dst)
    else:
        inp = geo.get("inputs") or {}
        meta = _read_json(out / "plan.json", "plan.json")
        cell = load_cell(inp["cell"]) if inp.get("cell") else default_cell()
        fp = load_plan(out / PLAN_FILE)  # OutputError (exit 2) naming it when missing
        try:
            written = write_krl(fp, cell, target, name=name, model=str(meta.get("model", inp["model"])),
                                created=str(meta.get("created", "")))
        except ValueError as exc:
            raise HostRequestError(str(exc)) from None
    written = [str(Path(p).resolve()) for p in written]
    return {"src": next(p for p in written if p.lower().endswith(".src")),
            "dat": next(p for p in written if p.lower().endswith(".dat")), "files": written}


# ---------------------------------------------------------------------------------------------
# the request dispatcher
# ---------------------------------------------------------------------------------------------

def _str(v) -> bool:
    return isinstance(v, str) and v != ""


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_OPT_STR = (lambda v: v is None or _str(v), "a string or null")
_REQ_STR = (_str, "a non-empty string")
_OPT_NUM = (lambda v: v is None or _num(v), "a number or null")
_OPT_INT = (lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)), "an integer or null")
_OPT_BOOL = (lambda v: v is None or isinstance(v, bool), "true, false or null")
_OPT_SENSOR = (lambda v: v is None or _str(v) or isinstance(v, dict),
               "a sensor name, a SPEC.json path, an object of ProfilerSpec fields or null")

OPS = {
    # op: (function, {argument: (required, check)})
    "joints": (joints, {"model": (True, _REQ_STR)}),
    "preview": (preview, {"model": (True, _REQ_STR), "joint": (False, _OPT_STR), "station_mm": (False, _OPT_NUM),
                          "sensor": (False, _OPT_SENSOR)}),
    "simulate": (simulate, {"model": (True, _REQ_STR), "joint": (False, _OPT_STR), "out": (True, _REQ_STR),
                            "sensor": (False, _OPT_SENSOR), "as_built": (False, _OPT_STR), "seed": (False, _OPT_INT),
                            "condition": (False, _OPT_STR), "step_mm": (False, _OPT_NUM)}),
    "adapt": (adapt, {"model": (True, _REQ_STR), "joint": (False, _OPT_STR), "scan": (True, _REQ_STR),
                      "out_dir": (True, _REQ_STR), "cell": (False, _OPT_STR), "force": (False, _OPT_BOOL),
                      "sensor": (False, _OPT_SENSOR)}),
    "export_krl": (export_krl, {"out_dir": (True, _REQ_STR), "target_dir": (True, _REQ_STR), "name": (False, _OPT_STR)}),
}
"""The ops and their arguments; an argument given as null takes the function's default."""


def _brief(v, limit: int = 60) -> str:
    """repr(v) cut to ``limit`` characters: an error names a value, it never echoes the request."""
    if isinstance(v, (dict, list)):
        return f"a JSON {'object' if isinstance(v, dict) else 'array'} of {len(v)} item(s)"
    r = repr(v)
    return r if len(r) <= limit else r[:limit] + f"... ({len(r):,} characters)"


def _arguments(request) -> tuple:
    if not isinstance(request, dict):
        raise HostRequestError(f"request: expected a JSON object, got {type(request).__name__}")
    if request.get("protocol") != PROTOCOL:
        raise HostRequestError(f"protocol: expected '{PROTOCOL}', got {_brief(request.get('protocol'))}")
    if request.get("version") != VERSION:
        raise HostRequestError(f"version: this core speaks version {VERSION} of {PROTOCOL}, got {_brief(request.get('version'))}")
    op = request.get("op")
    if not isinstance(op, str) or op not in OPS:
        raise HostRequestError(f"op: unknown op {_brief(op)} (known: {', '.join(OPS)})")
    fn, spec = OPS[op]
    if "id" in request and not _request_id(request["id"]):
        raise HostRequestError(f"id: expected a string or an integer, got {_brief(request['id'])}")
    args = {k: v for k, v in request.items() if k not in ENVELOPE}
    unknown = sorted(set(args) - set(spec))
    if unknown:
        shown = ", ".join(_brief(k, 40) for k in unknown[:5]) + (f" and {len(unknown) - 5} more" if len(unknown) > 5 else "")
        raise HostRequestError(f"{op}: unknown argument(s) {shown} (known: {', '.join(spec)})")
    for k, (required, (check, what)) in spec.items():
        if required and k not in args:
            raise HostRequestError(f"{op}: missing argument '{k}'")
        if k in args and not check(args[k]):
            raise HostRequestError(f"{op}: argument '{k}' must be {what}, got {_brief(args[k])}")
    return op, fn, {k: v for k, v in args.items() if v is not None}


ENVELOPE = ("protocol", "version", "op", "id")
"""A request's fields that are not the op's arguments; ``id`` (optional) is echoed in the response."""


def _request_id(v) -> bool:
    return isinstance(v, str) or (isinstance(v, int) and not isinstance(v, bool))


def _envelope(**kw) -> dict:
    return {"protocol": PROTOCOL, "version": VERSION, **kw}


MAX_ERROR_CHARS = 500
"""An error message is cut to this many characters (it may name a path from the request, never echo it)."""


def _one_line(text: str) -> str:
    line = " ".join(str(text).split()) or "error"
    return line if len(line) <= MAX_ERROR_CHARS else line[:MAX_ERROR_CHARS] + f"... ({len(line):,} characters)"


def run(request: dict) -> dict:
    """Answer one request dict; never raises (see the module docstring). A request's ``id`` (a
    string or an integer) is echoed in the response."""
    response = _answer(request)
    rid = request.get("id") if isinstance(request, dict) else None
    if _request_id(rid):
        response["id"] = rid
    return response


def _answer(request) -> dict:
    try:
        op, fn, args = _arguments(request)
        result = fn(**args)
        return _envelope(**{**result, "protocol": PROTOCOL, "version": VERSION}, ok=True, op=op)
    except BimAdaptError as exc:
        return _envelope(ok=False, error=_one_line(exc), exit_code=int(getattr(exc, "exit_code", EXIT_BAD_INPUT)))
    except ValueError as exc:  # a bad argument caught by a public entry point
        return _envelope(ok=False, error=_one_line(exc), exit_code=EXIT_BAD_INPUT)
    except Exception as exc:  # noqa: BLE001 - the protocol never returns a traceback
        return _envelope(ok=False, error=_one_line(f"internal error: {type(exc).__name__}: {exc}"),
                         exit_code=EXIT_INTERNAL)


def _depth(value) -> int:
    """Nesting depth of a parsed JSON value (a scalar 0, a flat object 1), without recursion."""
    deepest, todo = 0, [(value, 0)]
    while todo:
        v, d = todo.pop()
        if isinstance(v, (dict, list)):
            d += 1
            deepest = max(deepest, d)
            todo.extend((x, d) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def parse_request(data: bytes, where: str):
    """The request in ``data`` (UTF-8 JSON bytes) as a Python value; HostRequestError naming
    ``where`` when it is larger than LIMITS.request_bytes, not JSON, or nested deeper than
    LIMITS.request_depth. The message never holds the request itself."""
    from .limits import LIMITS

    if len(data) > LIMITS.request_bytes:
        raise HostRequestError(f"{where}: the request is more than {LIMITS.request_bytes:,} bytes "
                               "(bimadapt.limits); a request holds paths and numbers, not data")
    try:
        value = json.loads(data.decode("utf-8"))
        too_deep = _depth(value) > LIMITS.request_depth
    except RecursionError:  # deeper than the parser's stack, so deeper than the limit
        too_deep = True
    except (UnicodeDecodeError, ValueError) as exc:
        raise HostRequestError(f"{where}: not a JSON request: {_one_line(exc)[:200]}") from None
    if too_deep:
        raise HostRequestError(f"{where}: the request is nested more than {LIMITS.request_depth} levels deep "
                               "(bimadapt.limits); a request is one flat JSON object")
    return value


def _read_request(src: str):
    from .limits import LIMITS

    try:
        if src == "-":
            data = sys.stdin.buffer.read(LIMITS.request_bytes + 1)
        else:
            with open(src, "rb") as fh:
                data = fh.read(LIMITS.request_bytes + 1)
    except OSError as exc:
        return None, _envelope(ok=False, error=_one_line(f"{src}: cannot read the request: {exc}"),
                               exit_code=EXIT_BAD_INPUT)
    try:
        return parse_request(data, src), None
    except HostRequestError as exc:
        return None, _envelope(ok=False, error=_one_line(exc), exit_code=EXIT_BAD_INPUT)


# ---------------------------------------------------------------------------------------------
# serve mode: one long-lived core process per host session
# ---------------------------------------------------------------------------------------------

SERVE_FLAG = "--serve"
HELLO_OP = "hello"
"""The first line a server writes: ``{"protocol", "version", "ok": true, "op": "hello", "pid", "bimadapt"}``."""


def _line_of(response: dict) -> bytes:
    """One response as one protocol line (UTF-8 JSON, no NaN, ending in a newline)."""
    try:
        return (json.dumps(json_ready(response), allow_nan=False) + "\n").encode("utf-8")
    except (TypeError, ValueError) as exc:
        bad = _envelope(ok=False, error=_one_line(f"internal error: {type(exc).__name__}: {exc}"),
                        exit_code=EXIT_INTERNAL)
        if _request_id(response.get("id")):
            bad["id"] = response["id"]
        return (json.dumps(bad) + "\n").encode("utf-8")


def _serve_line(line: bytes, n: int) -> dict:
    """The response to request line ``n`` (1-based); never raises."""
    try:
        request = parse_request(line, f"request line {n}")
    except HostRequestError as exc:
        return _envelope(ok=False, error=_one_line(exc), exit_code=EXIT_BAD_INPUT)
    try:
        return run(request)
    except BaseException as exc:  # noqa: BLE001 - SystemExit from a library must not end the session
        if isinstance(exc, KeyboardInterrupt):
            raise
        response = _envelope(ok=False, error=_one_line(f"internal error: {type(exc).__name__}: {exc}"),
                             exit_code=EXIT_INTERNAL)
        rid = request.get("id") if isinstance(request, dict) else None
        if _request_id(rid):
            response["id"] = rid
        return response


def serve(stdin=None, cache: int = 4) -> int:
    """``python -m bimadapt.hostapi --serve``: answer requests until stdin ends (exit code 0).

    Each line on stdin is one request (the JSON object of a request file, at most
    LIMITS.request_bytes); each gets one response line on stdout, in order, with the request's
    ``id`` echoed. Blank lines are skipped. A line that is not a request is answered with an error
    (exit_code 2) and the server goes on; so does one whose op fails. Before reading, the server
    writes a ``hello`` line. stdout carries protocol lines only: file descriptor 1 is pointed at
    stderr for the session (library and C-extension output, logs), the protocol goes to a private
    copy of the original stdout.

    cache : model scenes kept loaded (bimadapt.model.cache, keyed by path, size and mtime; 0: none).
    """
    from . import __version__
    from .limits import LIMITS
    from .model import cache as scene_cache

    stdin = sys.stdin.buffer if stdin is None else stdin
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # whatever writes to fd 1 from now on lands on stderr
    scene_cache.enable(cache)

    def send(response: dict) -> bool:
        try:
            out.write(_line_of(response))
            return True
        except (BrokenPipeError, OSError):  # the host is gone
            return False

    if not send(_envelope(ok=True, op=HELLO_OP, pid=os.getpid(), bimadapt=__version__)):
        return EXIT_OK
    limit, n, warmed = LIMITS.request_bytes, 0, False
    try:
        while True:
            line = stdin.readline(limit + 2)  # the request, its newline and one byte more
            if not line:
                return EXIT_OK
            n += 1
            if len(line) >= limit + 2 and not line.endswith(b"\n"):  # parse_request refuses the rest
                while line and not line.endswith(b"\n"):  # skip the rest of the line
                    line = stdin.readline(1 << 20)
                response = _envelope(ok=False, exit_code=EXIT_BAD_INPUT, error=(
                    f"request line {n}: the request is more than {limit:,} bytes (bimadapt.limits); "
                    "a request holds paths and numbers, not data"))
            elif not line.strip():
                n -= 1
                continue
            else:
                response = _serve_line(line.rstrip(b"\r\n"), n)
            if not send(response):
                return EXIT_OK
            if not warmed:  # after the first answer, while the host is busy with it: no thread, no race
                _warm()
                warmed = True
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        scene_cache.enable(0)
        out.close()


def _warm() -> None:
    """Import what ``adapt`` needs, after the server's first answer, while the host is still
    choosing (its first adapt then costs no import); a failure is left to the request that needs
    the module."""
    import importlib

    for name in ("bimadapt.pipeline", "bimadapt.report", "bimadapt.execute.writeback", "bimadapt.execute.rhino",
                 "bimadapt.execute.krl", "bimadapt.match.refine", "bimadapt.model.ifc"):
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001
            return


def main(argv=None) -> int:
    """``python -m bimadapt.hostapi REQUEST.json [RESPONSE.json]`` ('-' or absent response: stdout;
    '-' request: stdin), or ``--serve`` (see serve). Exit code: 0 ok, 2 bad input, 3 internal error;
    the response says why."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == [SERVE_FLAG]:
        return serve()
    if len(argv) not in (1, 2) or argv[0] in ("-h", "--help"):
        print("usage: python -m bimadapt.hostapi REQUEST.json|- [RESPONSE.json|-]\n"
              "       python -m bimadapt.hostapi --serve   (one request per line on stdin)", file=sys.stderr)
        return EXIT_BAD_INPUT
    src, dst = argv[0], argv[1] if len(argv) == 2 else "-"
    to_stdout = dst == "-"
    from .atomic import same_file

    if not to_stdout and src != "-" and same_file(src, dst):
        print(f"bimadapt: error: {dst}: the response would overwrite the request", file=sys.stderr)
        return EXIT_BAD_INPUT
    saved = None
    if to_stdout:  # keep library chatter off the response stream
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
    try:
        request, response = _read_request(src)
        if response is None:
            response = run(request)
        text = json.dumps(json_ready(response), allow_nan=False) + "\n"
    except Exception as exc:  # noqa: BLE001 - whatever happens, the host gets a response
        response = _envelope(ok=False, error=_one_line(f"internal error: {type(exc).__name__}: {exc}"),
                             exit_code=EXIT_INTERNAL)
        text = json.dumps(response) + "\n"
    finally:
        if saved is not None:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
    if to_stdout:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        from .atomic import write_text

        try:
            write_text(dst, text)
        except (OSError, BimAdaptError) as exc:
            print(f"bimadapt: error: {dst}: cannot write the response: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    return EXIT_OK if response.get("ok") else int(response.get("exit_code", EXIT_BAD_INPUT))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
