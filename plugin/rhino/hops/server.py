"""bimadapt as Hops components: a Grasshopper Hops server that runs in the core's own venv.

Rhino 7 and 8 users need nothing installed into Rhino: a Hops component pointed at
``http://127.0.0.1:5000/bimadapt/<name>`` calls the core over HTTP, in the Hops JSON protocol (GET
returns the component's description, POST with inputs returns the outputs; geometry travels
rhino3dm-encoded). The server is ghhops_server's built-in HTTP server; each component calls
``bimadapt.hostapi.run`` (the host protocol, docs/rhino.md) and converts the geometry dict with
bimadapt_rhino.convert (rhino3dm here). Components (all under category ``bimadapt``):

- ``/bimadapt/joints``   Model -> Joints, Names, Info
- ``/bimadapt/preview``  Model, Joint, Station -> Design, Sections, Visible
- ``/bimadapt/simulate`` Model, Joint, Out, Sensor, AsBuilt, Seed, Step -> Scan, Truth, Profiles
- ``/bimadapt/adapt``    Model, Joint, Scan, OutDir, Cell, Force -> Design, AsPerceived, Toolpath,
  ToolPlanes, Speeds, Ok, Verdicts, Report, Result, Refused
- ``/bimadapt/export_krl`` Result, TargetDir, Name -> Src, Dat

Inputs are paths, text and numbers; an empty text means "not given" and a negative Station the core's
default. A core error (a bad file, an unknown joint...) comes back as the response's one-line
``errors`` entry, which Hops shows on the component; it never returns a traceback. Requests are
answered one at a time by the core (a lock), so parallel Hops solves queue up.

Run::

    .venv/bin/python plugin/rhino/hops/server.py --port 5000
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys
import threading
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # plugin/rhino: bimadapt_rhino

import ghhops_server as hs  # noqa: E402
from ghhops_server import params as hparams  # noqa: E402
from ghhops_server.middlewares.hopsdefault import HopsDefault  # noqa: E402

CATEGORY = "bimadapt"
SUBCATEGORY = "Hops"
LIST = hs.HopsParamAccess.LIST
_CORE = threading.Lock()  # the HTTP server is threaded; the core runs one request at a time


class HostError(Exception):
    """The core answered ok=false: its one-line message."""


class BimAdaptHops(HopsDefault):
    """ghhops_server's built-in server, answering errors in one line (and optional inputs by default)."""

    def _prepare_inputs(self, comp, payload):
        data = json.loads(payload)
        given = {item["ParamName"]: item for item in data.get("values", [])}
        inputs = []
        for p in comp.inputs:
            if p.name in given:
                inputs.append(p.from_input(given[p.name]))
            elif p.default is not inspect.Parameter.empty:
                inputs.append(p.default)
            else:
                return False, "missing input %s" % p.name
        return True, inputs

    def _process_solve_request(self, comp, payload):
        try:
            ok, inputs = self._prepare_inputs(comp, payload)
        except (ValueError, KeyError, TypeError) as exc:
            ok, inputs = False, "malformed request (%s)" % exc
        if not ok:
            return True, self._return_with_err("%s: %s" % (comp.name, inputs))
        try:
            return self._prepare_outputs(comp, comp.handler(*inputs))
        except (HostError, ValueError) as exc:
            return True, self._return_with_err(str(exc))
        except Exception as exc:  # a bug: one line to Hops, the traceback to the server's log
            traceback.print_exc()
            return True, self._return_with_err("%s: internal error %s: %s" % (comp.name, type(exc).__name__, exc))


def call(op, **args):
    """Run one host-protocol op in this process; None and "" arguments are left out. Returns the
    response dict, raising HostError with the core's message when it is not ok."""
    from bimadapt.hostapi import run

    req = {"protocol": "bimadapt-host", "version": 1, "op": op}
    req.update({k: v for k, v in args.items() if v is not None and v != ""})
    with _CORE:
        resp = run(req)
    if not resp.get("ok"):
        raise HostError(resp.get("error") or "bimadapt: %s failed" % op)
    return resp


def build_app():
    """The Hops app with bimadapt's components registered."""
    from bimadapt_rhino.components import joint_lines
    from bimadapt_rhino.convert import convert, geometries, tool_frames, verdict_lines

    hparams._init_rhino3dm()  # what hs.Hops(app=None) does before returning HopsDefault
    hops = BimAdaptHops()

    def text(name, nick, desc, access=hs.HopsParamAccess.ITEM):
        return hs.HopsString(name, nick, desc, access=access)

    model_in = text("Model", "M", "Path of the IFC or USD model with bimadapt metadata.")
    joint_in = text("Joint", "J", "Joint id (from Joints).")

    @hops.component("/bimadapt/joints", name="BimAdapt Joints", nickname="Joints",
                    description="The joints of a bimadapt model.", category=CATEGORY, subcategory=SUBCATEGORY,
                    inputs=[model_in],
                    outputs=[text("Joints", "J", "Joint ids.", LIST), text("Names", "N", "Joint names.", LIST),
                             text("Info", "I", "id | name | kind | work type | length mm, per joint.", LIST)])
    def joints(model):
        js = call("joints", model=model)["joints"]
        return [j["id"] for j in js], [str(j.get("name")) for j in js], joint_lines(js)

    @hops.component("/bimadapt/preview", name="BimAdapt Joint Preview", nickname="Preview",
                    description="Design geometry, sections at a station and expected visible surfaces of a joint.",
                    category=CATEGORY, subcategory=SUBCATEGORY,
                    inputs=[model_in, joint_in,
                            hs.HopsNumber("Station", "S", "Station along the joint, mm (negative: the core's default).")],
                    outputs=[hs.HopsMesh("Design", "D", "Workpiece meshes.", access=LIST),
                             hs.HopsCurve("Sections", "S", "Joint section polylines at the station.", access=LIST),
                             hs.HopsCurve("Visible", "V", "Expected visible surfaces, 3D polylines.", access=LIST)])
    def preview(model, joint, station=-1.0):
        g = call("preview", model=model, joint=joint, station_mm=None if station < 0 else float(station))
        objs = convert(g)
        return geometries(objs, "Design"), geometries(objs, "Sections"), geometries(objs, "Visible")

    @hops.component("/bimadapt/simulate", name="BimAdapt Simulate Scan", nickname="Simulate",
                    description="Simulate a seeded laser-profiler scan of a joint into a scan .npz.",
                    category=CATEGORY, subcategory=SUBCATEGORY,
                    inputs=[model_in, joint_in, text("Out", "O", "Path of the scan .npz to write."),
                            text("Sensor", "P", "Profiler preset (empty: the default)."),
                            text("AsBuilt", "A", "As-built SPEC.json or generator (empty: as designed)."),
                            hs.HopsInteger("Seed", "R", "Random seed (negative: the core's default)."),
                            hs.HopsNumber("Step", "D", "Profile spacing, mm (0 or negative: the joint's metadata).")],
                    outputs=[text("Scan", "S", "Path of the scan .npz."), text("Truth", "T", "Path of its ground truth."),
                             hs.HopsInteger("Profiles", "N", "Profiles in the scan.")])
    def simulate(model, joint, out, sensor="", as_built="", seed=-1, step=0.0):
        r = call("simulate", model=model, joint=joint, out=out, sensor=sensor, as_built=as_built,
                 seed=None if seed < 0 else int(seed), step_mm=float(step) if step > 0 else None)
        return r["scan"], r.get("truth") or "", int(r["profiles"])

    @hops.component("/bimadapt/adapt", name="BimAdapt Adapt", nickname="Adapt",
                    description="Register the design to the scan and adapt the fill plan.",
                    category=CATEGORY, subcategory=SUBCATEGORY,
                    inputs=[model_in, joint_in, text("Scan", "S", "Path of the scan .npz."),
                            text("OutDir", "O", "Folder for the results."),
                            text("Cell", "C", "Robot cell TOML (empty: the shipped cell)."),
                            hs.HopsBoolean("Force", "F", "Write KRL even when refused.")],
                    outputs=[hs.HopsMesh("Design", "D", "Workpiece design meshes.", access=LIST),
                             hs.HopsMesh("AsPerceived", "P", "As-perceived workpiece meshes.", access=LIST),
                             hs.HopsCurve("Toolpath", "T", "Toolpath polyline(s).", access=LIST),
                             hs.HopsPlane("ToolPlanes", "F", "Tool frame per planned waypoint.", access=LIST),
                             hs.HopsNumber("Speeds", "V", "Path speed mm/s per tool plane (0 where unplanned).", access=LIST),
                             hs.HopsBoolean("Ok", "K", "Whether each tool plane's waypoint is planned.", access=LIST),
                             text("Verdicts", "R", "PLANNED or REFUSED lines, then the figures.", LIST),
                             text("Report", "H", "Path of the HTML report."),
                             text("Result", "O", "The results folder, for Export KRL."),
                             hs.HopsBoolean("Refused", "X", "True when the plan was refused.")])
    def adapt(model, joint, scan, out_dir, cell="", force=False):
        g = call("adapt", model=model, joint=joint, scan=scan, out_dir=out_dir, cell=cell, force=bool(force))
        objs = convert(g, layers=("Design", "AsPerceived", "Toolpath"))
        planes, _, speeds, ok = tool_frames(g)
        return (geometries(objs, "Design"), geometries(objs, "AsPerceived"), geometries(objs, "Toolpath", "polyline"),
                planes, [0.0 if v is None else v for v in speeds], ok, verdict_lines(g),
                (g.get("files") or {}).get("report") or "", out_dir, bool((g.get("verdict") or {}).get("refused")))

    @hops.component("/bimadapt/export_krl", name="BimAdapt Export KRL", nickname="KRL",
                    description="Write the adapted plan of an Adapt result as KUKA KRL (.src, .dat).",
                    category=CATEGORY, subcategory=SUBCATEGORY,
                    inputs=[text("Result", "O", "The results folder of Adapt."),
                            text("TargetDir", "D", "Folder to write the KRL pair into."),
                            text("Name", "N", "Program name (empty: the core's default).")],
                    outputs=[text("Src", "S", "Path of the .src."), text("Dat", "D", "Path of the .dat.")])
    def export_krl(result, target_dir, name=""):
        r = call("export_krl", out_dir=result, target_dir=target_dir, name=name)
        return r["src"], r["dat"]

    return hops


def main(argv=None):
    p = argparse.ArgumentParser(description="bimadapt Hops server (runs in the core's venv)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, loopback only)")
    p.add_argument("--port", type=int, default=5000, help="port (default 5000, Hops' usual)")
    p.add_argument("--debug", action="store_true", help="log every request")
    a = p.parse_args(argv)
    build_app().start(address=a.host, port=a.port, debug=a.debug)


if __name__ == "__main__":
    main()
