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
``errors`` entry, which Hops shows on the component; it never returns a traceback. The HTTP server
is threaded (``ThreadingHTTPServer``: a thread per connection, as ghhops_server's own server), but
requests are answered one at a time by the core (``_CORE``, a lock around ``hostapi.run``), so
parallel Hops solves queue up. That lock makes the model cache safe: the server keeps the last
``SCENE_CACHE`` models loaded (bimadapt.model.cache, never stale: keyed by path, size, mtime and
inode), and a kept Scene (an IFC scene tessellates lazily, so it changes as it is used) is only
ever used by the one request holding the lock. The guard, the inputs' decoding and the rhino3dm
conversion of an answer run outside the lock, on the request's own data.

Any web page the user visits can send requests to a server on 127.0.0.1 through the browser, so
every request passes a guard before ghhops_server sees it (``GuardedHandler``, docs/rhino.md):
the ``Host`` header must name the bound address (127.0.0.1 or localhost and the port: no DNS
rebinding); a request with a browser ``Origin`` is refused unless that origin is allowed (none by
default; ``--allow-origin``); a POST must be ``Content-Type: application/json`` and declare a
``Content-Length`` of at most LIMITS.http_body_bytes, checked before the body is read. Every path a
component is given (Model, Scan, Out, OutDir, Cell, AsBuilt, Result, TargetDir) must lie in a folder
the user allows: ``--allow DIR`` (repeatable) or ``BIMADAPT_HOPS_ALLOW`` (``os.pathsep``-separated),
by default the folder the server was started in and the system temp folder.

Run::

    .venv/bin/python plugin/rhino/hops/server.py --port 5000 [--allow DIR ...] [--allow-origin URL ...]
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import re
import sys
import tempfile
import threading
import traceback
from dataclasses import dataclass
from http.server import ThreadingHTTPServer

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # plugin/rhino: bimadapt_rhino

import ghhops_server as hs  # noqa: E402
from ghhops_server import params as hparams  # noqa: E402
from ghhops_server.logger import hlogger, logging  # noqa: E402
from ghhops_server.middlewares.hopsdefault import HopsDefault, _HopsHTTPHandler  # noqa: E402

CATEGORY = "bimadapt"
SUBCATEGORY = "Hops"
LIST = hs.HopsParamAccess.LIST
_CORE = threading.Lock()  # the HTTP server is threaded; the core runs one request at a time
SCENE_CACHE = 4
"""Models the server keeps loaded (bimadapt.model.cache); safe because of ``_CORE`` (module docstring)."""


ALLOW_ENV = "BIMADAPT_HOPS_ALLOW"
"""Folders the components may read and write, ``os.pathsep``-separated (added to ``--allow``)."""
ORIGINS_ENV = "BIMADAPT_HOPS_ORIGINS"
"""Browser origins allowed to call the server, comma-separated (added to ``--allow-origin``)."""
PATH_INPUTS = {"model": "Model", "scan": "Scan", "out": "Out", "out_dir": "OutDir", "cell": "Cell",
               "as_built": "AsBuilt", "target_dir": "TargetDir"}
"""Host-protocol arguments that are paths, and the component input each comes from."""


class HostError(Exception):
    """The core answered ok=false (its one-line message), or a request broke the server's policy."""


@dataclass(frozen=True)
class Policy:
    """What the server accepts. roots : resolved folders every path input must lie in;
    origins : allowed browser Origin values (exact, lower case); hosts : allowed Host header
    values (lower case, host:port); max_body : the largest POST body, bytes."""

    roots: tuple
    origins: frozenset = frozenset()
    hosts: frozenset = frozenset()
    max_body: int = 64 << 20

    def check_path(self, name: str, value: str) -> None:
        """HostError naming the input ``name`` unless the path ``value`` resolves into one of
        ``roots`` (symlinks followed)."""
        from pathlib import Path

        real = Path(value).expanduser().resolve()
        if not any(real == r or r in real.parents for r in self.roots):
            raise HostError("%s: %s is outside the folders this server may use (%s); start the server with "
                            "--allow FOLDER or set %s" % (name, value,
                                                          ", ".join(str(r) for r in self.roots), ALLOW_ENV))


def make_policy(allow=(), origins=(), address="127.0.0.1", port=5000, hosts=()) -> Policy:
    """The Policy of a server bound to ``address``:``port``: folders ``allow`` + $BIMADAPT_HOPS_ALLOW
    (none given: the current folder and the system temp folder), origins ``origins`` +
    $BIMADAPT_HOPS_ORIGINS, Host names 127.0.0.1, localhost, the bound address and ``hosts``."""
    from pathlib import Path

    from bimadapt.limits import LIMITS

    folders = list(allow) + [d for d in os.environ.get(ALLOW_ENV, "").split(os.pathsep) if d.strip()]
    if not folders:
        folders = [os.getcwd(), tempfile.gettempdir()]
    roots = tuple(dict.fromkeys(Path(d).expanduser().resolve() for d in folders))
    extra = [o.strip() for o in os.environ.get(ORIGINS_ENV, "").split(",") if o.strip()]
    names = {"127.0.0.1", "localhost", str(address)} - {"", "0.0.0.0", "::"} | set(hosts)
    allowed = set()
    for n in names:
        n = n.lower()
        allowed.add("%s:%d" % ("[%s]" % n if ":" in n and not n.startswith("[") else n, port))
        if port == 80:
            allowed.add(n)
    return Policy(roots=roots, origins=frozenset(o.lower().rstrip("/") for o in list(origins) + extra),
                  hosts=frozenset(allowed), max_body=LIMITS.http_body_bytes)


_POLICY = [None]  # the running server's Policy (default: make_policy() on first use)


def policy() -> Policy:
    if _POLICY[0] is None:
        _POLICY[0] = make_policy()
    return _POLICY[0]


_JSON = re.compile(r"application/json\s*(;.*)?", re.IGNORECASE)


class GuardedHandler(_HopsHTTPHandler):
    """ghhops_server's request handler behind the guard of the module docstring (Host, Origin,
    Content-Type, Content-Length); a refused request gets a 4xx status and a Hops-style
    ``{"values": [], "errors": [one line]}`` body, and its body is never read."""

    timeout = 120  # s without a byte from the client: drop the connection

    def _refuse(self, status: int, why: str) -> None:
        body = json.dumps({"values": [], "errors": [why]}).encode("utf-8")
        self.close_connection = True
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Connection", "close")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _guard(self, post: bool):
        """None when the request may pass, else (status, one-line reason)."""
        pol = policy()
        host = (self.headers.get("Host") or "").strip().lower()
        if host not in pol.hosts:
            return 403, "Host %r is not this server's address (%s)" % (host[:100], ", ".join(sorted(pol.hosts)))
        origin = self.headers.get("Origin")
        if origin is not None and origin.strip().lower().rstrip("/") not in pol.origins:
            return 403, ("Origin %r may not call this server (allow it with --allow-origin or %s)"
                         % (origin[:100], ORIGINS_ENV))
        if not post:
            return None
        ctype = (self.headers.get("Content-Type") or "").strip()
        if not _JSON.fullmatch(ctype):
            return 415, "Content-Type must be application/json, got %r" % ctype[:100]
        if self.headers.get("Transfer-Encoding"):
            return 411, "a chunked body is not accepted: send Content-Length"
        length = (self.headers.get("Content-Length") or "").strip()
        if not length.isdigit():
            return 411, "Content-Length must be a whole number of bytes, got %r" % length[:100]
        if int(length) > pol.max_body:
            return 413, "the body of %s bytes is more than the limit of %d bytes" % (length[:30], pol.max_body)
        return None

    def do_HEAD(self):
        refused = self._guard(False)
        return self._refuse(*refused) if refused else super().do_HEAD()

    def do_GET(self):
        refused = self._guard(False)
        return self._refuse(*refused) if refused else super().do_GET()

    def do_POST(self):
        refused = self._guard(True)
        if refused:
            return self._refuse(*refused)
        try:
            return super().do_POST()
        except (ValueError, KeyError, TypeError, AttributeError) as exc:  # a malformed legacy /solve body
            return self._refuse(400, "malformed request (%s: %s)" % (type(exc).__name__, str(exc)[:200]))


class BimAdaptHops(HopsDefault):
    """ghhops_server's built-in server, answering errors in one line (and optional inputs by default),
    each request through GuardedHandler."""

    def server(self, address="127.0.0.1", port=5000, debug=False, policy_=None) -> ThreadingHTTPServer:
        """The threaded HTTP server on ``address``:``port`` under ``policy_`` (default: make_policy for
        that address), not serving yet; the model cache on (SCENE_CACHE)."""
        from bimadapt.model import cache

        hlogger.setLevel(logging.DEBUG if debug else logging.INFO)
        _POLICY[0] = policy_ or make_policy(address=address, port=port)
        GuardedHandler.hops = self
        cache.enable(SCENE_CACHE)
        return ThreadingHTTPServer((address, port), GuardedHandler)

    def start(self, address="127.0.0.1", port=5000, debug=False, policy_=None):
        """Serve on ``address``:``port`` under ``policy_`` until interrupted (see ``server``)."""
        httpd = self.server(address, port, debug, policy_)
        hlogger.info("Starting the bimadapt Hops server on %s:%s (folders: %s)", address, port,
                     ", ".join(str(r) for r in _POLICY[0].roots))
        httpd.serve_forever()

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
    for k in PATH_INPUTS:
        v = req.get(k)
        if isinstance(v, str) and (k != "as_built" or v.lower().endswith(".json") or os.sep in v or "/" in v):
            policy().check_path("Result" if (op, k) == ("export_krl", "out_dir") else PATH_INPUTS[k], v)
    with _CORE:
        resp = run(req)
    if not resp.get("ok"):
        raise HostError(resp.get("error") or "bimadapt: %s failed" % op)
    return resp


def build_app():
    """The Hops app with bimadapt's components registered."""
    from bimadapt.defaults import DEFAULT_SENSOR, as_built_default_text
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
                            text("Sensor", "P", "Profiler preset (empty: %s)." % DEFAULT_SENSOR),
                            text("AsBuilt", "A", "As-built SPEC.json or generator (empty: %s)." % as_built_default_text()),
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
    p.add_argument("--allow", action="append", default=[], metavar="FOLDER",
                   help="a folder the components may read and write (repeatable; also $%s; "
                        "default: the current folder and the system temp folder)" % ALLOW_ENV)
    p.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                   help="a browser origin allowed to call the server, e.g. http://localhost:8080 "
                        "(repeatable; also $%s; default: none)" % ORIGINS_ENV)
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="another name the Host header may give for this machine (default: 127.0.0.1, "
                        "localhost and --host)")
    p.add_argument("--debug", action="store_true", help="log every request")
    a = p.parse_args(argv)
    pol = make_policy(a.allow, a.allow_origin, a.host, a.port, a.allow_host)
    build_app().start(address=a.host, port=a.port, debug=a.debug, policy_=pol)


if __name__ == "__main__":
    main()
