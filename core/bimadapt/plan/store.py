"""The adapted plan saved beside adapt's other outputs (``plan.npz``), so that a program can be
written again from plan + cell without perceiving the scan again (hostapi ``export_krl``).

The file is a zip of ``.npy`` members (``np.load`` reads it, no pickle): every array field of the
FillPlan under its own name, and ``meta.json`` (reasons, segments, totals, refused, notes,
reason codes by value). The members carry a fixed time stamp, so the same plan gives the same
bytes (adapt's ``reproducible`` outputs).

Example::

    save_plan(fill_plan, "out/plan.npz")
    fp = load_plan("out/plan.npz")      # equal field by field
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from ..errors import OutputError
from .planner import FillPlan
from .refusal import RefusalCode

PLAN_FILE = "plan.npz"
PLAN_FORMAT, PLAN_VERSION = "bimadapt-fill-plan", 1
_STAMP = (1980, 1, 1, 0, 0, 0)  # the zip members' fixed time


def _fields():
    return [f.name for f in dataclasses.fields(FillPlan)]


def save_plan(plan: FillPlan, path) -> Path:
    """Write ``plan`` to ``path`` (atomically); returns the path."""
    from ..atomic import write_bytes

    arrays, meta = {}, {"format": PLAN_FORMAT, "version": PLAN_VERSION}
    for name in _fields():
        v = getattr(plan, name)
        if isinstance(v, (np.ndarray, list)):
            arrays[name] = np.asarray(v)
        elif name == "reason_codes":
            meta[name] = [[c.value for c in codes] for codes in v]
        elif name == "segments":
            meta[name] = [[int(a), int(b)] for a, b in v]
        elif isinstance(v, tuple):
            meta[name] = list(v)
        elif v is None:
            meta[name] = None
        else:
            meta[name] = float(v) if isinstance(v, (float, np.floating)) else v
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, a in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(a), allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=_STAMP), member.getvalue())
        z.writestr(zipfile.ZipInfo("meta.json", date_time=_STAMP), json.dumps(meta, allow_nan=True, sort_keys=True))
    return write_bytes(path, buf.getvalue())


def load_plan(path) -> FillPlan:
    """The FillPlan saved at ``path``; OutputError (naming the file) when it is missing or not one."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            meta = json.loads(z.read("meta.json"))
            if meta.get("format") != PLAN_FORMAT or meta.get("version") != PLAN_VERSION:
                raise ValueError(f"not a {PLAN_FORMAT} version {PLAN_VERSION} file")
            arrays = {n[:-4]: np.lib.format.read_array(io.BytesIO(z.read(n)), allow_pickle=False)
                      for n in z.namelist() if n.endswith(".npy")}
    except FileNotFoundError:
        raise OutputError(f"{path}: no saved plan (run adapt again to write one)") from None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise OutputError(f"{path}: not a readable saved plan: {exc}") from None
    kw = {}
    for name in _fields():
        if name in arrays:
            kw[name] = arrays[name]
        elif name not in meta:
            continue
        elif name == "reason_codes":
            kw[name] = tuple(tuple(RefusalCode(c) for c in codes) for codes in meta[name])
        elif name == "segments":
            kw[name] = tuple((int(a), int(b)) for a, b in meta[name])
        elif isinstance(meta[name], list):
            kw[name] = tuple(meta[name])
        else:
            kw[name] = meta[name]
    return FillPlan(**kw)
