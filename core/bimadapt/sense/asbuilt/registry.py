"""Registry and the JSON spec: building an as-built by generator name or from a spec file.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import inspect
from dataclasses import replace
from pathlib import Path

from ...errors import AsBuiltSpecError
from .arbitrary import arbitrary_object
from .base import AsBuilt
from .door import door_frame
from .foam import random_joint
from .modifiers import with_background, with_believed_error, with_cable, with_occluder
from .specimens import SPECIMENS, specimen
from .virtual import VirtualJointOptions, virtual_joint


def _field_joint(sections: dict, T_world_joint, design_corners, a_id: str, b_id: str, length_mm: float,
                 kind: str = "butt", seed: int = 1000, step_mm: float = 1.0, n_profiles: int = 101,
                 artifacts: bool = True) -> AsBuilt:
    """The field family (bimadapt.sense.field.field_joint): every deviation at once."""
    from ..field import field_joint

    return field_joint(sections, T_world_joint, design_corners, a_id, b_id, length_mm, kind=kind, seed=seed,
                       step_mm=step_mm, n_profiles=n_profiles, artifacts=artifacts)


def _specimen_factory(name):
    def make(**params):
        return specimen(name, **params)

    make.__signature__ = inspect.signature(specimen).replace(parameters=list(inspect.signature(specimen).parameters.values())[1:])
    return make


GENERATORS = {
    **{name: _specimen_factory(name) for name in SPECIMENS},
    "virtual-joint": virtual_joint,
    "random-joint": random_joint,
    "door-frame": door_frame,
    "arbitrary-object": arbitrary_object,
    "field": _field_joint,
}
"""Generator names (the CLI's names) -> functions taking keyword parameters."""

MODIFIERS = {"background": with_background, "cable": with_cable, "occluder": with_occluder, "believed-error": with_believed_error}


def generate(name: str, **params) -> AsBuilt:
    """The as-built called ``name`` (a key of GENERATORS) with keyword ``params``."""
    try:
        fn = GENERATORS[name]
    except KeyError:
        raise AsBuiltSpecError(f"unknown as-built generator '{name}' (known: {', '.join(GENERATORS)})") from None
    params = _call(fn, params, f"as-built '{name}'")
    missing = [p.name for p in inspect.signature(fn).parameters.values() if p.default is p.empty and p.name not in params]
    if missing:
        raise AsBuiltSpecError(f"as-built '{name}': needs parameter(s) {', '.join(missing)} (give them in a SPEC.json)")
    return fn(**params)


def build(name_or_spec, **params) -> AsBuilt:
    """What the CLI calls: a SPEC.json path (or a dict) goes to :func:`asbuilt_from_spec`, a
    generator name to :func:`generate` with ``params`` (None values are dropped, so optional CLI
    flags fall back to the generator's defaults)."""
    params = {k: v for k, v in params.items() if v is not None}
    if isinstance(name_or_spec, dict) or str(name_or_spec).endswith(".json") or Path(str(name_or_spec)).is_file():
        if params:
            raise AsBuiltSpecError(f"{name_or_spec}: give parameters inside the spec, not as options ({', '.join(params)})")
        return asbuilt_from_spec(name_or_spec)
    return generate(str(name_or_spec), **params)


def _call(fn, params: dict, where: str):
    sig = inspect.signature(fn)
    names = [p for p in sig.parameters if p != "ab"]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise AsBuiltSpecError(f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(names)})")
    if "options" in params and isinstance(params["options"], dict):
        params = dict(params)
        try:
            params["options"] = VirtualJointOptions(**params["options"])
        except TypeError as exc:
            raise AsBuiltSpecError(f"{where}: options: {exc}") from None
    return params


def read_spec(path) -> dict:
    """The JSON object of a SPEC.json file; AsBuiltSpecError naming the file otherwise."""
    from ...jsonio import read_json

    return read_json(path, AsBuiltSpecError, missing="{path}: no such file",
                     unreadable="{path}: not a readable JSON spec ({exc})", not_object="{path}: the spec must be a JSON object")


def asbuilt_from_spec(spec) -> AsBuilt:
    """Build an as-built from a spec: a path to SPEC.json or the dict itself.

    Format: ``{"generator": NAME, "name": optional, "params": {...}, "modifiers": [{"type":
    "background" | "cable" | "occluder" | "believed-error", ...params}]}``; lengths mm, angles
    deg, poses as (4, 4) lists or [x, y, z, rx, ry, rz]. Errors name the file and the key.
    """
    where = str(spec) if isinstance(spec, (str, Path)) else "spec"
    if isinstance(spec, (str, Path)):
        spec = read_spec(spec)
    if not isinstance(spec, dict):
        raise AsBuiltSpecError(f"{where}: the spec must be a JSON object")
    unknown = sorted(set(spec) - {"generator", "name", "params", "modifiers", "format", "version"})
    if unknown:
        raise AsBuiltSpecError(f"{where}: unknown key(s) {', '.join(unknown)}")
    gen = spec.get("generator")
    if gen not in GENERATORS:
        raise AsBuiltSpecError(f"{where}: generator: '{gen}' is not one of {', '.join(GENERATORS)}")
    params = spec.get("params", {})
    if not isinstance(params, dict):
        raise AsBuiltSpecError(f"{where}: params must be an object")
    params = _call(GENERATORS[gen], params, f"{where}: params")
    try:
        ab = GENERATORS[gen](**params)
        for i, mod in enumerate(spec.get("modifiers", [])):
            mwhere = f"{where}: modifiers[{i}]"
            if not isinstance(mod, dict) or mod.get("type") not in MODIFIERS:
                raise AsBuiltSpecError(f"{mwhere}: type must be one of {', '.join(MODIFIERS)}")
            mp = {k: v for k, v in mod.items() if k != "type"}
            fn = MODIFIERS[mod["type"]]
            ab = fn(ab, **_call(fn, mp, mwhere))
    except (ValueError, TypeError) as exc:
        raise AsBuiltSpecError(f"{where}: {exc}") from None
    if spec.get("name"):
        ab = replace(ab, name=str(spec["name"]))
    return ab
