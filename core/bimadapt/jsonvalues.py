"""JSON-ready values: what ``json.dumps(..., allow_nan=False)`` can write.

Example::

    >>> import numpy as np
    >>> json_ready({"w": [np.float64(2.5), float("nan")], "n": np.int64(3)})
    {'w': [2.5, None], 'n': 3}
"""

from __future__ import annotations

import math

import numpy as np


def json_ready(v):
    """``v`` with NaN and inf as None, numpy floats and integers as plain numbers, tuples as lists
    (recursively through dicts, lists and tuples); anything else unchanged."""
    if isinstance(v, dict):
        return {k: json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v
