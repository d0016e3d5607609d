"""The on-disk cache of derived data that costs seconds to recompute and depends only on its inputs
(the compiled EXPRESS rules of model/express.py, the element boxes of a model file in model/ifc.py).

Folder: ``$BIMADAPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/bimadapt``, else ``~/.cache/bimadapt``. Every
entry is keyed by what it derives from (versions, a content hash), written atomically, and a damaged
or unreadable entry is recomputed; a folder that cannot be written only costs the time saved.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def cache_dir(kind: str) -> Path:
    """The cache subfolder ``kind`` (not created)."""
    root = os.environ.get("BIMADAPT_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "bimadapt") if xdg else str(Path.home() / ".cache" / "bimadapt")
    return Path(root) / kind


def file_digest(path, chunk: int = 1 << 22) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
