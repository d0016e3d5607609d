"""The logic behind each Grasshopper component, host-neutral: inputs -> client call -> outputs.

A component's ``code.py`` is three lines: it calls one function below through ``guarded``, which turns a
core error (``BimAdaptClientError``: the core's one-line message naming the file, element or property)
or a bad input (ValueError) into the component's error message instead of a crash, and returns the
outputs by name. Outputs are RhinoCommon geometry inside Rhino (rhino3dm outside, for tests).

Inputs left unconnected arrive as None. Components that write files or take seconds (Simulate Scan,
Adapt, Export KRL) only run while their ``run`` input is True, the Grasshopper habit for side effects.
Every function takes ``python``: the core's interpreter (see settings.core_python).

Example (outside Rhino, with rhino3dm and the core's venv)::

    from bimadapt_rhino import components as C
    out = C.load_model("ifc_samples/specimen_butt_joint.ifc", python=".venv/bin/python")
    out.joints, out.names
"""

from __future__ import annotations

from .settings import core_python


class Outputs:
    """A component's outputs by name; a name that was not set (after an error) reads None."""

    def __init__(self, **values):
        self.__dict__.update(values)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return None

    def __repr__(self):
        return "Outputs(%s)" % ", ".join(sorted(self.__dict__))


def client():
    """The host-protocol client module (bimadapt_client, shipped in the same wheel)."""
    import bimadapt_client

    return bimadapt_client


def _error_level(kind):
    try:
        import Grasshopper  # type: ignore

        return getattr(Grasshopper.Kernel.GH_RuntimeMessageLevel, kind)
    except ImportError:  # outside Grasshopper (tests): the level's name
        return kind


def _user_errors():
    return (client().BimAdaptClientError, ValueError, OSError)


def one_line(exc):
    """An exception's message on one line (its type name when it has none)."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def guarded(component, fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, or on a user error an empty Outputs and the error's one-line message as
    the component's Error runtime message. ``component``: ghenv.Component (anything with
    AddRuntimeMessage(level, text)). ``fn``'s Outputs.warning (a refused plan) becomes a Warning and
    Outputs.remark (waiting for run) a Remark. Any other exception is a bug and propagates (Grasshopper
    shows it on the component with its traceback)."""
    try:
        out = fn(*args, **kwargs)
    except _user_errors() as exc:
        component.AddRuntimeMessage(_error_level("Error"), one_line(exc))
        return Outputs()
    if out.warning:
        component.AddRuntimeMessage(_error_level("Warning"), out.warning)
    if out.remark:
        component.AddRuntimeMessage(_error_level("Remark"), out.remark)
    return out


def _required(value, name, what):
    if value is None or (isinstance(value, str) and not value.strip()):
        raise ValueError("%s: connect %s" % (name, what))
    return str(value).strip() if isinstance(value, str) else value


def _optional_text(value):
    return str(value).strip() if value is not None and str(value).strip() else None


def _idle(name):
    return Outputs(remark="%s: set run to True to start" % name)


def joint_lines(joints):
    """One text line per joint of a 'joints' answer: 'id | name | kind | work type | length mm'."""
    return ["%s | %s | %s | %s | %.1f mm" % (j.get("id"), j.get("name"), j.get("kind"), j.get("work_type"),
                                             float(j.get("length_mm") or 0.0)) for j in joints]


def load_model(model, python=None):
    """Load Model: model (str, an IFC or USD path) -> joints (ids), names, info (one line per joint)."""
    model = _required(model, "model", "the path of an IFC or USD model")
    joints = client().joints(model, python=core_python(python))["joints"]
    return Outputs(joints=[j["id"] for j in joints], names=[j.get("name") for j in joints], info=joint_lines(joints))


def joint_preview(model, joint, station_mm=None, python=None):
    """Joint Preview: model, joint (id), station_mm (mm along the joint; None: the core's default) ->
    design (meshes), sections (polylines at the station), visible (expected visible surfaces)."""
    from .convert import convert, geometries

    model = _required(model, "model", "the path of an IFC or USD model")
    joint = _required(joint, "joint", "a joint id (from Load Model)")
    station = None if station_mm is None else float(station_mm)
    g = client().preview(model, joint, station_mm=station, python=core_python(python))
    objs = convert(g)
    return Outputs(design=geometries(objs, "Design"), sections=geometries(objs, "Sections"),
                   visible=geometries(objs, "Visible"), geometry=g)


def simulate_scan(model, joint, out, sensor=None, as_built=None, seed=None, step_mm=None, run=False, python=None):
    """Simulate Scan: model, joint, out (the scan .npz to write), sensor (preset name; None: the
    default), as_built (SPEC.json or generator name; None: the core's default,
    the first of left-right, field that fits the joint), seed (int), step_mm
    (profile spacing, mm > 0; None: the joint's metadata) -> scan, truth (paths), profiles (count).
    Runs only while ``run``."""
    if not run:
        return _idle("Simulate Scan")
    model = _required(model, "model", "the path of an IFC or USD model")
    joint = _required(joint, "joint", "a joint id (from Load Model)")
    out = _required(out, "out", "the path of the scan .npz to write")
    r = client().simulate(model, joint, out, sensor=_optional_text(sensor), as_built=_optional_text(as_built),
                          seed=None if seed is None else int(seed),
                          step_mm=None if step_mm is None else float(step_mm), python=core_python(python))
    return Outputs(scan=r["scan"], truth=r.get("truth"), profiles=int(r["profiles"]))


def adapt(model, joint, scan, out_dir, cell=None, force=False, run=False, python=None):
    """Adapt: model, joint, scan (.npz), out_dir (folder for the results), cell (robot cell TOML;
    None: the shipped cell), force (write KRL although refused) -> design, as_perceived (meshes),
    toolpath (polyline), tool_planes (planes), speeds (mm/s per plane, None where unplanned),
    verdicts (text lines), report (report.html path), result (out_dir, for Export KRL). Runs only while
    ``run``."""
    from .convert import convert, geometries, tool_frames, verdict_lines

    if not run:
        return _idle("Adapt")
    model = _required(model, "model", "the path of an IFC or USD model")
    joint = _required(joint, "joint", "a joint id (from Load Model)")
    scan = _required(scan, "scan", "the path of a scan .npz (from Simulate Scan or the robot)")
    out_dir = _required(out_dir, "out_dir", "a folder for the results")
    g = client().adapt(model, joint, scan, out_dir, cell=_optional_text(cell), force=bool(force),
                       python=core_python(python))
    objs = convert(g, layers=("Design", "AsPerceived", "Toolpath"))
    planes, _, speeds, _ = tool_frames(g)
    toolpath = geometries(objs, "Toolpath", "polyline")
    refused = bool((g.get("verdict") or {}).get("refused"))
    return Outputs(design=geometries(objs, "Design"), as_perceived=geometries(objs, "AsPerceived"),
                   toolpath=toolpath[0] if len(toolpath) == 1 else toolpath, tool_planes=planes, speeds=speeds,
                   verdicts=verdict_lines(g), report=(g.get("files") or {}).get("report"), result=out_dir,
                   refused=refused, geometry=g,
                   warning="refused, no KRL written: " + "; ".join((g.get("verdict") or {}).get("refusals") or [])
                   if refused else None)


def export_krl(result, target_dir, name=None, run=False, python=None):
    """Export KRL: result (an Adapt output folder), target_dir, name (program name; None: the core's)
    -> src, dat (paths of the written KRL pair). Runs only while ``run``."""
    if not run:
        return _idle("Export KRL")
    result = _required(result, "result", "the result folder of Adapt")
    target_dir = _required(target_dir, "target_dir", "the folder to write the KRL program into")
    r = client().export_krl(result, target_dir, name=_optional_text(name), python=core_python(python))
    return Outputs(src=r["src"], dat=r["dat"])
