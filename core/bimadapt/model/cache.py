"""Loaded model scenes kept for a long-lived core process (``hostapi --serve``), never stale.

Off by default: a one-shot process loads every model afresh. ``enable(n)`` keeps the ``n`` scenes
loaded last; ``load_model`` then answers a request for the same file again from memory. A scene
is keyed by the model file's resolved path, size and modification time (ns) and by the joints it
was asked for (``joint_ids``, which decides what an IFC scene reads and tessellates finely): a file
that changed, was replaced or touched is loaded again. A USD model is keyed by every layer file
its stage composed (sublayers, references), checked the same way, so an edited reference is seen.

A cached Scene is shared by the requests that get it; no stage changes a Scene (an IFC scene's
lazy objects only add the meshes they tessellate, the same ones a fresh load would give).
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from pathlib import Path

_LOCK = threading.Lock()
_SCENES: OrderedDict = OrderedDict()  # key -> (stamps, Scene)
_SIZE = 0


def enable(n: int) -> None:
    """Keep the last ``n`` scenes loaded (0: none, and forget those kept)."""
    global _SIZE
    with _LOCK:
        _SIZE = max(0, int(n))
        while len(_SCENES) > _SIZE:
            _SCENES.popitem(last=False)


def enabled() -> bool:
    return _SIZE > 0


def _stamp(path) -> tuple | None:
    """(size, mtime_ns, inode) of a file, None when it cannot be read."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ino)


def _usd_layers(path) -> list[str]:
    """The layer files a USD stage at ``path`` composes."""
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    files = []
    for layer in stage.GetUsedLayers():
        real = layer.realPath
        if real and not layer.anonymous and real not in files:
            files.append(real)
    return files


def cached_load(path, joint_ids, fmt: str, load):
    """``load()`` (a Scene of the model at ``path``), or the scene kept from an earlier call whose
    files are unchanged. fmt : 'ifc' or 'usd'."""
    if not enabled():
        return load()
    real = str(Path(path).resolve())
    key = (real, None if joint_ids is None else tuple(joint_ids))
    with _LOCK:
        hit = _SCENES.get(key)
    if hit is not None:
        stamps, scene = hit
        if all(_stamp(f) == s for f, s in stamps):
            with _LOCK:
                if key in _SCENES:
                    _SCENES.move_to_end(key)
            return scene
    before = _stamp(real)
    scene = load()
    files = [real] + ([f for f in _usd_layers(real) if f != real] if fmt == "usd" else [])
    stamps = tuple((f, _stamp(f)) for f in files)
    if stamps[0][1] != before or any(s is None for _, s in stamps):
        return scene  # changed while it was read: not kept
    with _LOCK:
        _SCENES[key] = (stamps, scene)
        _SCENES.move_to_end(key)
        while len(_SCENES) > _SIZE:
            _SCENES.popitem(last=False)
    return scene
