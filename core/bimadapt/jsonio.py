"""JSON in and out: reading a JSON file whose faults are the user's (the one home of the try/except
every reader needs), and the values ``json.dumps(..., allow_nan=False)`` can write (:func:`json_ready`).

A missing file (or a folder where a file should be), one that cannot be read, bytes that are not
UTF-8 and text that is not JSON each become the caller's own BimAdaptError subclass, with the
caller's one-line message naming the file; so does a value that must be a JSON object and is not.
Messages are templates in which ``{path}`` stands for the file and ``{exc}`` for the fault.

Example::

    from bimadapt.jsonio import read_json
    spec = read_json(path, AsBuiltSpecError, missing="{path}: no such file",
                     unreadable="{path}: not a readable JSON spec ({exc})",
                     not_object="{path}: the spec must be a JSON object")
"""

from __future__ import annotations

import json
import re
from pathlib import Path


def _say(template: str, path, exc=None) -> str:
    return re.sub(r"\{(path|exc)\}", lambda m: str(path) if m.group(1) == "path" else str(exc), template)


def read_json(path, error: type[Exception], *, missing: str = "{path}: no such file",
              unreadable: str = "{path}: not valid JSON ({exc})", not_object: str | None = None):
    """The JSON value of the UTF-8 file ``path``; ``error(message)`` on any fault of the file.

    missing: the message when there is no file at ``path`` (nothing, or a folder); unreadable: when
    it cannot be read, is not UTF-8 or not JSON; not_object: when given, the message when the value
    is not a JSON object (dict).
    """
    path = Path(path)
    try:
        value = json.loads(path.read_bytes().decode("utf-8"))
    except (FileNotFoundError, IsADirectoryError):
        raise error(_say(missing, path)) from None
    except (OSError, ValueError, RecursionError) as exc:  # ValueError: JSONDecodeError, UnicodeDecodeError
        raise error(_say(unreadable, path, exc)) from None
    if not_object is not None and not isinstance(value, dict):
        raise error(_say(not_object, path))
    return value


def json_ready(v):
    """``v`` with NaN and inf as None, numpy floats, integers, booleans and arrays as plain Python
    values, tuples as lists, paths as strings and mapping keys as strings (recursively through dicts,
    lists and tuples); anything else unchanged (plan.json, the batch summary, ``--json`` output, the
    host protocol's responses).

    >>> import numpy as np
    >>> json_ready({"w": [np.float64(2.5), float("nan")], "n": np.int64(3), "a": np.array([1, 2])})
    {'w': [2.5, None], 'n': 3, 'a': [1, 2]}
    """
    import math

    import numpy as np

    if isinstance(v, dict):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    if isinstance(v, np.ndarray):
        return json_ready(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, Path):
        return str(v)
    return v
