"""The Blender add-on's logic that needs no bpy: tested by pytest without Blender.

- loading the host client (bimadapt_client.py, stdlib only) wherever it sits;
- units: the add-on imports geometry in millimetres (1 Blender unit = 1 mm, the scene set to mm:
  unit_settings scale_length 0.001, length_unit MILLIMETERS) by default, or in metres
  (1 unit = 1 m, coordinates x 0.001: Bonsai's convention) when asked;
- turning geometry items into plain data for bpy: scaled vertices, frame dicts as 4x4 matrices,
  items per layer, strings as custom properties;
- Bonsai (BlenderBIM): the path of the IFC file it has loaded, if any (guarded import).

Everything here takes and returns plain Python (lists, dicts, floats); lengths in the geometry dict
are mm.
"""

import importlib.util
import math
import os
import sys

LAYERS = ("Design", "AsPerceived", "Toolpath")
"""The collections of an adapt result, in the order they are created."""
PREVIEW_LAYERS = ("Design", "Sections", "Visible")
PREFIX = "bimadapt:"
"""Custom property prefix, as the Rhino user strings (bimadapt:<Name>)."""
UNITS = {"MILLIMETERS": 1.0, "METERS": 0.001}
"""Blender units per mm of each import mode."""
COLORS = {"Design": (0.62, 0.62, 0.62, 1.0), "AsPerceived": (0.90, 0.55, 0.12, 1.0),
          "Toolpath": (0.12, 0.35, 0.86, 1.0), "Sections": (0.10, 0.60, 0.20, 1.0),
          "Visible": (0.85, 0.10, 0.10, 1.0)}
"""RGBA per layer, the .3dm layer colours."""
CLIENT_ENV = "BIMADAPT_CLIENT"
"""Environment variable naming bimadapt_client.py (or its folder) when it is not found otherwise."""


class AddonError(Exception):
    """A user-facing problem of the add-on (an empty field, a missing client); one line."""


# ---------------------------------------------------------------------------------------------
# the client
# ---------------------------------------------------------------------------------------------

def client_candidates(package_dir, environ=None):
    """Where bimadapt_client.py may be, in order: $BIMADAPT_CLIENT (file or folder), a copy bundled
    in the add-on package (the zip built by make_zip.py), the repo's plugin/client beside
    plugin/blender."""
    environ = os.environ if environ is None else environ
    out = []
    env = environ.get(CLIENT_ENV)
    if env:
        out.append(env if env.endswith(".py") else os.path.join(env, "bimadapt_client.py"))
    out.append(os.path.join(package_dir, "bimadapt_client.py"))
    out.append(os.path.normpath(os.path.join(package_dir, "..", "..", "client", "bimadapt_client.py")))
    return out


def load_client(package_dir, environ=None):
    """The bimadapt_client module: already imported / importable, else from the first candidate file."""
    mod = sys.modules.get("bimadapt_client")
    if mod is not None:
        return mod
    for path in client_candidates(package_dir, environ):
        if os.path.isfile(path):
            spec = importlib.util.spec_from_file_location("bimadapt_client", path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules["bimadapt_client"] = mod
            try:
                spec.loader.exec_module(mod)
            except Exception:
                del sys.modules["bimadapt_client"]
                raise
            return mod
    try:
        return importlib.import_module("bimadapt_client")  # on sys.path
    except ImportError:
        pass
    raise AddonError("bimadapt_client.py not found: install the add-on zip built by plugin/blender/make_zip.py, "
                     "or set %s to plugin/client" % CLIENT_ENV)


# ---------------------------------------------------------------------------------------------
# geometry -> plain data for bpy
# ---------------------------------------------------------------------------------------------

def scale_of(units):
    """Blender units per mm for ``units`` ('MILLIMETERS' or 'METERS')."""
    try:
        return UNITS[units]
    except KeyError:
        raise ValueError("units: expected one of %s, got %r" % (", ".join(UNITS), units))


def scaled(points, scale):
    """(n, 3) points, mm -> list of (x, y, z) tuples in Blender units."""
    out = []
    for p in points:
        if len(p) != 3:
            raise ValueError("points: expected [x, y, z] items, got %r" % (p,))
        out.append((float(p[0]) * scale, float(p[1]) * scale, float(p[2]) * scale))
    return out


def frame_matrix(frame, scale=1.0):
    """4x4 row-major list of a frame dict {"origin", "xaxis", "yaxis", "zaxis"} (mm): the axes are
    the rotation's columns, the origin scaled to Blender units. Raises ValueError for axes that are
    not orthonormal and right-handed (within 1e-6)."""
    try:
        o, x, y, z = (list(map(float, frame[k])) for k in ("origin", "xaxis", "yaxis", "zaxis"))
    except (KeyError, TypeError, ValueError):
        raise ValueError("frame: expected origin, xaxis, yaxis, zaxis as [x, y, z]")
    if not all(len(v) == 3 for v in (o, x, y, z)):
        raise ValueError("frame: expected origin, xaxis, yaxis, zaxis as [x, y, z]")
    dot = lambda a, b: sum(p * q for p, q in zip(a, b))  # noqa: E731
    cross = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
    tol = 1e-6
    if (abs(dot(x, x) - 1) > tol or abs(dot(y, y) - 1) > tol or abs(dot(z, z) - 1) > tol or abs(dot(x, y)) > tol
            or any(abs(c - d) > tol for c, d in zip(cross, z))):
        raise ValueError("frame: axes are not orthonormal and right-handed")
    return [[x[0], y[0], z[0], o[0] * scale], [x[1], y[1], z[1], o[1] * scale],
            [x[2], y[2], z[2], o[2] * scale], [0.0, 0.0, 0.0, 1.0]]


def items_by_layer(geometry, layers=None):
    """{layer: {"meshes": [...], "polylines": [...], "frames": [...]}} for ``layers`` (default every
    layer of the dict), items kept in file order; unknown kinds raise ValueError."""
    out = {}
    src = geometry.get("layers") or {}
    for layer in (layers or list(src)):
        groups = {"meshes": [], "polylines": [], "frames": []}
        for item in src.get(layer, []):
            kind = item.get("kind")
            key = {"mesh": "meshes", "polyline": "polylines", "frames": "frames"}.get(kind)
            if key is None:
                raise ValueError("layers.%s: unknown item kind %r" % (layer, kind))
            groups[key].append(item)
        out[layer] = groups
    return out


def mesh_data(item, scale):
    """(vertices [(x, y, z)] in Blender units, faces [(i, j, k)]) of a mesh item; faces checked."""
    verts = scaled(item["vertices"], scale)
    faces = [tuple(int(i) for i in f) for f in item["faces"]]
    n = len(verts)
    for f in faces:
        if len(f) != 3 or min(f) < 0 or max(f) >= n:
            raise ValueError("%s: face %r does not index its %d vertices" % (item.get("name", "mesh"), f, n))
    return verts, faces


def properties(strings, prefix=PREFIX):
    """Custom properties {prefix + key: text} of an item's strings."""
    return {prefix + str(k): str(v) for k, v in (strings or {}).items()}


def merged_strings(items):
    """One strings dict for several polylines drawn as one curve: a key whose text is the same in
    every item keeps its name, one that differs becomes ``Segment<k>:<key>`` per item."""
    if not items:
        return {}
    keys = []
    for it in items:
        keys.extend(k for k in it.get("strings", {}) if k not in keys)
    out = {}
    for k in keys:
        vals = [it.get("strings", {}).get(k) for it in items]
        if all(v == vals[0] for v in vals):
            out[k] = vals[0]
        else:
            for n, v in enumerate(vals):
                if v is not None:
                    out["Segment%d:%s" % (n, k)] = v
    return out


def waypoint_name(frame):
    """The empty's name of a tool frame: W_<waypoint index, 4 digits>."""
    return "W_%04d" % int(frame["index"])


def frame_properties(frame, joint_id, prefix=PREFIX):
    """Custom properties of a waypoint's empty: station, speed, ok, index as text, like strings."""
    sp = frame.get("speed_mm_s")
    return {prefix + "JointId": str(joint_id), prefix + "WaypointIndex": str(int(frame["index"])),
            prefix + "Station": repr(float(frame["s_mm"])),
            prefix + "Speed": "" if sp is None or not math.isfinite(float(sp)) else repr(float(sp)),
            prefix + "Ok": "true" if frame.get("ok") else "false"}


def bounds(geometry, layers=None, scale=1.0):
    """((xmin, ymin, zmin), (xmax, ymax, zmax)) in Blender units of every point of ``layers``."""
    lo = [math.inf] * 3
    hi = [-math.inf] * 3
    for layer, g in items_by_layer(geometry, layers).items():
        pts = [p for m in g["meshes"] for p in m["vertices"]] + [p for pl in g["polylines"] for p in pl["points"]]
        pts += [f["origin"] for fr in g["frames"] for f in fr["frames"]]
        for p in pts:
            for i in range(3):
                lo[i] = min(lo[i], float(p[i]) * scale)
                hi[i] = max(hi[i], float(p[i]) * scale)
    if lo[0] == math.inf:
        raise ValueError("geometry: no points in layers %s" % (layers,))
    return tuple(lo), tuple(hi)


# ---------------------------------------------------------------------------------------------
# fields of the panel
# ---------------------------------------------------------------------------------------------

def bonsai_ifc_path():
    """The IFC file Bonsai (BlenderBIM) has loaded, or '' (Bonsai absent, nothing loaded, or an API
    that moved: any failure means no default)."""
    for module in ("bonsai.bim.ifc", "blenderbim.bim.ifc"):
        try:
            store = importlib.import_module(module).IfcStore
            path = getattr(store, "path", "") or ""
            if path:
                return str(path)
        except Exception:  # noqa: BLE001 - a guarded, optional integration
            continue
    return ""


def resolve_model(field, bonsai_path=""):
    """The model path to use: the panel's field, else Bonsai's loaded IFC; AddonError if neither."""
    path = (field or "").strip() or (bonsai_path or "").strip()
    if not path:
        raise AddonError("model: choose an IFC or USD model (or load one in Bonsai)")
    return path


def joint_enum_items(joints_response):
    """EnumProperty items (identifier, name, description) of a "joints" response."""
    items = []
    for j in joints_response.get("joints", []):
        wp = " + ".join(w.get("name") or w.get("id", "") for w in j.get("workpieces", []))
        items.append((str(j["id"]), "%s (%s)" % (j.get("name") or j["id"], j.get("kind", "")),
                      "%s, %s, %g mm: %s" % (j["id"], j.get("work_type", ""), float(j.get("length_mm", 0.0)), wp)))
    return items


def default_out_dir(blend_path, joint_id, tempdir):
    """OUT_DIR when the field is empty: bimadapt_<joint> beside the saved .blend, else in ``tempdir``."""
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in (joint_id or "joint"))
    base = os.path.dirname(blend_path) if blend_path else tempdir
    return os.path.join(base, "bimadapt_" + safe)
