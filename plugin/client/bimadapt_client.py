"""bimadapt host client: the one module a CAD host (Rhino 8, Grasshopper, Blender) imports.

Standard library only, importable by Python 3.9 (Rhino 8's CPython) and Blender's Python. The host
never imports bimadapt: the core needs Python 3.11 and binary wheels (open3d, ifcopenshell). This
client talks to one long-lived core process per interpreter and host session,
``PY -m bimadapt.hostapi --serve`` (a JSON request per line on its stdin, a response per line on its
stdout), started on the first request and started again when it has died; its loaded models and
compiled kernels stay warm between clicks. When that process cannot start (a core without serve
mode), or with ``BIMADAPT_SERVE=0``, each request runs ``PY -m bimadapt.hostapi REQUEST RESPONSE``
as a process of its own (docs/host-protocol.md).

The core's interpreter is, in this order: the ``python`` argument, the environment variable
``BIMADAPT_PYTHON``, or the interpreter of the ``bimadapt`` command found on PATH.

Every op returns the response dict (``"ok": True`` and the op's fields, lengths in mm) and raises
``BimAdaptClientError`` when the core answers ``ok: false`` (the one-line message names the file,
element or property) or when the process fails.

Example::

    import bimadapt_client as bc
    joints = bc.joints("specimen_butt_joint.ifc")["joints"]
    scan = bc.simulate("specimen_butt_joint.ifc", joints[0]["id"], "scan.npz")["scan"]
    geo = bc.adapt("specimen_butt_joint.ifc", joints[0]["id"], scan, "out")
    geo["layers"]["Toolpath"]        # polyline(s) and the tool frames, mm
    bc.load_geometry("out/geometry.json")["verdict"]
"""

import atexit
import collections
import itertools
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading

PROTOCOL = "bimadapt-host"
VERSION = 1
GEOMETRY_FORMAT = "bimadapt-geometry"
GEOMETRY_VERSION = 1
ENV_PYTHON = "BIMADAPT_PYTHON"
ENV_SERVE = "BIMADAPT_SERVE"
"""Set to 0 to run every request as a process of its own (no long-lived core)."""
START_TIMEOUT_S = 120.0
"""How long a starting core process may take to say hello (imports under load)."""

__all__ = ["BimAdaptClientError", "find_python", "request", "joints", "preview", "simulate", "adapt",
           "export_krl", "load_geometry", "shutdown", "PROTOCOL", "VERSION"]


class BimAdaptClientError(Exception):
    """The core refused a request (``exit_code`` 2: bad input, 3: internal error) or could not run.

    message : the one-line reason; exit_code : the core's exit code (None if it never ran);
    response : the response dict when there was one.
    """

    def __init__(self, message, exit_code=None, response=None):
        Exception.__init__(self, message)
        self.message = message
        self.exit_code = exit_code
        self.response = response


def _python_of_script(script):
    """The interpreter of a console script: a python beside it (venv/bin, Scripts), else its shebang."""
    folder = os.path.dirname(os.path.abspath(script))
    for name in ("python.exe", "python3", "python"):
        cand = os.path.join(folder, name)
        if os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    try:
        with open(script, "rb") as fh:
            first = fh.readline(4096).decode("utf-8", "replace").strip()
    except OSError:
        return None
    if first.startswith("#!"):
        parts = first[2:].split()
        if parts and os.path.basename(parts[0]) == "env" and len(parts) > 1:
            return shutil.which(parts[1])
        if parts and os.path.isfile(parts[0]):
            return parts[0]
    return None


def find_python(python=None):
    """The core's interpreter: ``python``, else $BIMADAPT_PYTHON, else ``bimadapt``'s on PATH."""
    for source, value in (("python argument", python), (ENV_PYTHON, os.environ.get(ENV_PYTHON))):
        if value:
            path = shutil.which(value) or value
            if not os.path.isfile(path):
                raise BimAdaptClientError("%s: no Python interpreter at '%s'" % (source, value))
            return path
    script = shutil.which("bimadapt")
    if script:
        py = _python_of_script(script)
        if py:
            return py
    raise BimAdaptClientError("cannot find the bimadapt core's Python: pass python=..., set %s to the "
                              "interpreter that has bimadapt installed, or put the bimadapt command on PATH" % ENV_PYTHON)


def _child_env():
    env = dict(os.environ)
    # a host's own Python settings must not leak into the core's interpreter
    for k in ("PYTHONHOME", "PYTHONPATH", "PYTHONSTARTUP", "PYTHONNOUSERSITE", "PYTHONEXECUTABLE"):
        env.pop(k, None)
    env["PYTHONIOENCODING"] = "utf-8"
    return env


def _last_lines(text, n=3):
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return " | ".join(lines[-n:])


def _popen_kwargs():
    if sys.platform == "win32":  # no console window flashing up over the CAD host
        return {"creationflags": getattr(subprocess, "CREATE_NO_WINDOW", 0)}
    return {}


class _ServerUnavailable(Exception):
    """The long-lived core process could not be started: use a process per request."""


class _Server(object):
    """One ``PY -m bimadapt.hostapi --serve`` process: requests one at a time, answers matched by id."""

    def __init__(self, python):
        self.python = python
        self.proc = None
        self.lock = threading.Lock()
        self.lines = None
        self.stderr = collections.deque(maxlen=20)
        self.ids = itertools.count(1)

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def start(self):
        try:
            proc = subprocess.Popen([self.python, "-m", "bimadapt.hostapi", "--serve"], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_child_env(),
                                    **_popen_kwargs())
        except OSError as exc:
            raise _ServerUnavailable(str(exc))
        lines, tail = queue.Queue(), collections.deque(maxlen=20)
        threading.Thread(target=_pump, args=(proc.stdout, lines.put), daemon=True).start()
        threading.Thread(target=_pump, args=(proc.stderr, _keep_tail(tail)), daemon=True).start()
        self.proc, self.lines, self.stderr = proc, lines, tail
        hello = self._read(START_TIMEOUT_S)
        if not (isinstance(hello, dict) and hello.get("op") == "hello" and hello.get("ok")):
            self.stop()
            raise _ServerUnavailable("no hello from the core")

    def stop(self):
        proc, self.proc = self.proc, None
        if proc is None:
            return
        try:
            proc.stdin.close()  # the server ends at the end of its input
        except OSError:
            pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def _read(self, timeout):
        """The next response dict; None when the process ended; raises queue.Empty on timeout."""
        line = self.lines.get(timeout=timeout)
        if line is None:
            return None
        try:
            return json.loads(line.decode("utf-8"))
        except ValueError:
            return {"protocol": None}

    def ask(self, req, timeout):
        """The response to ``req``, from the running process, or from a new one when it has died
        (also while answering: it is sent once more). Raises _ServerUnavailable when no process
        starts, BimAdaptClientError on a timeout or when the new process dies too."""
        with self.lock:
            for attempt in (1, 2):
                if not self.alive():
                    self.start()
                rid = next(self.ids)
                line = (json.dumps(dict(req, id=rid)) + "\n").encode("utf-8")
                try:
                    self.proc.stdin.write(line)
                    self.proc.stdin.flush()
                    response = self._read(timeout)
                except queue.Empty:
                    self.kill()
                    raise BimAdaptClientError("%s: the core did not answer within %s s" % (req["op"], timeout))
                except OSError:  # broken pipe: it died before reading
                    response = None
                if response is not None and response.get("id") == rid:
                    response.pop("id", None)
                    return response
                code = self.kill()
                if attempt == 2:
                    why = _last_lines("\n".join(self.stderr)) or "no output"
                    raise BimAdaptClientError("%s: the core (%s) exited with code %s without a response: %s"
                                              % (req["op"], self.python, code, why), exit_code=code)

    def kill(self):
        """Stop the process at once (it hangs or answered out of turn); its exit code."""
        proc, self.proc = self.proc, None
        if proc is None:
            return None
        if proc.poll() is None:
            proc.kill()
        return proc.wait()


def _pump(stream, put):
    """Forward every line (bytes) of ``stream`` to ``put``, then None at its end."""
    try:
        for line in iter(stream.readline, b""):
            put(line)
    except (OSError, ValueError):
        pass
    put(None)


def _keep_tail(tail):
    """A ``put`` for _pump that keeps the last lines of a stream as text in ``tail`` (a deque)."""
    def put(line):
        if line is not None:
            tail.append(line.decode("utf-8", "replace").rstrip())
    return put


_SERVERS = {}
_NO_SERVER = set()
_SERVERS_LOCK = threading.Lock()


def _server(python):
    """The session's core process for interpreter ``python`` (not started yet), None if disabled."""
    if os.environ.get(ENV_SERVE, "1").strip().lower() in ("0", "no", "false", "off"):
        return None
    with _SERVERS_LOCK:
        if python in _NO_SERVER:
            return None
        if python not in _SERVERS:
            _SERVERS[python] = _Server(python)
        return _SERVERS[python]


def shutdown():
    """End the session's core processes (also done when the host's Python exits)."""
    with _SERVERS_LOCK:
        servers = list(_SERVERS.values())
        _SERVERS.clear()
    for s in servers:
        s.stop()


atexit.register(shutdown)


PATH_ARGUMENTS = ("model", "scan", "out", "out_dir", "cell", "target_dir")
"""Request arguments that are paths: sent absolute, resolved against the caller's working folder."""
SPEC_ARGUMENTS = ("sensor", "as_built")
"""Request arguments that are a path when they end in .json (else a preset or generator name, or an object)."""


def _absolute_paths(arguments):
    """``arguments`` with every path made absolute against this process's working folder (the core's
    long-lived process keeps the folder it started in, so a relative path would mean another file)."""
    out = {}
    for k, v in arguments.items():
        if isinstance(v, os.PathLike):
            v = os.fspath(v)
            v = v if isinstance(v, str) else os.fsdecode(v)
            v = os.path.abspath(v)
        elif isinstance(v, str) and v and (k in PATH_ARGUMENTS or (k in SPEC_ARGUMENTS and v.lower().endswith(".json"))):
            v = os.path.abspath(v)
        out[k] = v
    return out


def request(op, python=None, timeout=None, **arguments):
    """Send one request ``op`` with ``arguments`` (None values are left out) and return the response.

    timeout : seconds before the core is stopped (None: wait). Raises BimAdaptClientError.
    The session's long-lived core process answers it (started now if needed); when that process
    cannot start, a process of its own does. Relative paths (PATH_ARGUMENTS, a SPEC_ARGUMENTS value
    ending in .json, any os.PathLike) are made absolute here, against the caller's working folder,
    before the request is sent.
    """
    py = find_python(python)
    req = {"protocol": PROTOCOL, "version": VERSION, "op": op}
    req.update(_absolute_paths({k: v for k, v in arguments.items() if v is not None}))
    server = _server(py)
    response = None
    if server is not None:
        try:
            response = server.ask(req, timeout)
        except _ServerUnavailable:
            with _SERVERS_LOCK:
                _NO_SERVER.add(py)
    if response is None:
        response = _request_once(py, req, timeout)
    return _checked(op, response)


def _request_once(py, req, timeout):
    """The response to ``req`` from a process of its own (``PY -m bimadapt.hostapi REQ RESP``)."""
    op = req["op"]
    tmp = tempfile.mkdtemp(prefix="bimadapt-host-")
    req_path = os.path.join(tmp, "request.json")
    resp_path = os.path.join(tmp, "response.json")
    try:
        with open(req_path, "w", encoding="utf-8") as fh:
            json.dump(req, fh)
        try:
            proc = subprocess.run([py, "-m", "bimadapt.hostapi", req_path, resp_path], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_child_env(), timeout=timeout,
                                  **_popen_kwargs())
        except subprocess.TimeoutExpired:
            raise BimAdaptClientError("%s: the core did not answer within %s s" % (op, timeout))
        except OSError as exc:
            raise BimAdaptClientError("cannot run the core's Python '%s': %s" % (py, exc))
        stderr = proc.stderr.decode("utf-8", "replace")
        try:
            with open(resp_path, "r", encoding="utf-8") as fh:
                response = json.load(fh)
        except (OSError, ValueError):
            why = _last_lines(stderr) or "no output"
            raise BimAdaptClientError("%s: the core (%s) exited with code %d without a response: %s"
                                      % (op, py, proc.returncode, why), exit_code=proc.returncode)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if not isinstance(response, dict) or response.get("protocol") != PROTOCOL:
        raise BimAdaptClientError("%s: the core's answer is not a %s response" % (op, PROTOCOL), exit_code=proc.returncode)
    return response


def _checked(op, response):
    """``response`` when ok, else BimAdaptClientError with the core's one-line message."""
    if not isinstance(response, dict) or response.get("protocol") != PROTOCOL:
        raise BimAdaptClientError("%s: the core's answer is not a %s response" % (op, PROTOCOL))
    if not response.get("ok"):
        raise BimAdaptClientError(response.get("error") or "%s failed" % op, exit_code=response.get("exit_code"),
                                  response=response)
    return response


def _path(p):
    return None if p is None else os.path.abspath(os.fspath(p))


def joints(model, python=None, timeout=None):
    """The model's joints: response["joints"] = [{"id", "name", "kind", "work_type", "length_mm",
    "workpieces": [{"id", "name", "type", "role"}], ...}]."""
    return request("joints", python=python, timeout=timeout, model=_path(model))


def preview(model, joint=None, station_mm=None, sensor=None, python=None, timeout=None):
    """Geometry (layers Design, Sections, Visible) of ``joint`` at ``station_mm`` (default: its middle)."""
    return request("preview", python=python, timeout=timeout, model=_path(model), joint=joint,
                   station_mm=None if station_mm is None else float(station_mm), sensor=sensor)


def simulate(model, joint, out, sensor=None, as_built=None, seed=None, condition=None, step_mm=None, python=None,
             timeout=None):
    """Simulate a scan into ``out`` (.npz, with .truth.json): response {"scan", "truth", "profiles", "points",
    "as_built"}; as_built None: the core's default, the first of left-right, field that fits the joint."""
    return request("simulate", python=python, timeout=timeout, model=_path(model), joint=joint, out=_path(out),
                   sensor=sensor, as_built=as_built, seed=None if seed is None else int(seed), condition=condition,
                   step_mm=None if step_mm is None else float(step_mm))


def adapt(model, joint, scan, out_dir, cell=None, force=False, python=None, timeout=None):
    """Adapt ``joint`` to ``scan`` into ``out_dir``: the geometry dict (also OUT_DIR/geometry.json)."""
    return request("adapt", python=python, timeout=timeout, model=_path(model), joint=joint, scan=_path(scan),
                   out_dir=_path(out_dir), cell=_path(cell), force=bool(force))


def export_krl(out_dir, target_dir, name=None, python=None, timeout=None):
    """Write the KRL program of an adapt output into ``target_dir``: response {"src", "dat", "files"}."""
    return request("export_krl", python=python, timeout=timeout, out_dir=_path(out_dir),
                   target_dir=_path(target_dir), name=name)


def load_geometry(path):
    """A geometry dict from a geometry.json file (format bimadapt-geometry, version 1)."""
    try:
        with open(os.fspath(path), "r", encoding="utf-8") as fh:
            geo = json.load(fh)
    except OSError as exc:
        raise BimAdaptClientError("%s: cannot read the geometry file: %s" % (path, exc))
    except ValueError as exc:
        raise BimAdaptClientError("%s: not a JSON geometry file: %s" % (path, exc))
    if not isinstance(geo, dict) or geo.get("format") != GEOMETRY_FORMAT:
        raise BimAdaptClientError("%s: format: expected '%s'" % (path, GEOMETRY_FORMAT))
    if geo.get("version") != GEOMETRY_VERSION:
        raise BimAdaptClientError("%s: version: expected %d, got %r" % (path, GEOMETRY_VERSION, geo.get("version")))
    if not isinstance(geo.get("layers"), dict):
        raise BimAdaptClientError("%s: layers: missing" % path)
    return geo
