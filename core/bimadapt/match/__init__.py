"""Model fitting on 2D profiles: lookup tables, GRCSM (seed-faithful), admissible branch and bound,
exhaustive references, sub-cell refinement with covariance, CICP and Open3D ICP baselines, and the
scene -> association -> per-workpiece stage (seed 3.5.4, 4.3.4). One module per stage.

Pose convention (``types``): an in-plane pose (x, z, theta deg) maps MODEL points onto the DATA,
p' = R(theta) p + (x, z), theta positive from +x towards +z.
"""

import importlib

_API = {
    "associate": ("ProfileModel", "SceneModel", "SeedSceneModel", "associate_points", "fit_scene", "fit_workpiece",
                  "model_profile", "model_profile_grcsm", "prepare_scene", "prepare_scene_grcsm"),
    "bnb": ("bnb_match",), "brute": ("brute_match", "brute_scores"), "cicp": ("cicp_match",),
    "grcsm": ("agreement_rate", "build_grcsm_tables", "grcsm_brute", "grcsm_match"),
    "icp": ("icp_match",),  # the one user of open3d: imported when the ICP baseline is asked for
    "lookup": ("PrecomputedTable", "SceneTables", "SeedPyramid", "build_precomputed", "build_scene_tables",
               "build_seed_pyramid"),
    "options": ("AssociationOptions", "BnbOptions", "CicpOptions", "GrcsmOptions", "IcpOptions", "RefineOptions",
                "PRESETS", "mrcsm"),
    "refine": ("refine",), "types": ("IDENTITY", "FitResult", "Pose2D", "SearchWindow"),
}
_MODULE_OF = {name: module for module, names in _API.items() for name in names}


def __getattr__(name):
    """The names below load their module on first use (``import bimadapt.match.types`` stays cheap)."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


__all__ = [
    "AssociationOptions", "BnbOptions", "CicpOptions", "FitResult", "GrcsmOptions", "IDENTITY", "IcpOptions",
    "PRESETS", "Pose2D", "PrecomputedTable", "ProfileModel", "RefineOptions", "SceneModel", "SceneTables",
    "SearchWindow", "SeedPyramid", "agreement_rate", "associate_points", "bnb_match", "brute_match", "brute_scores",
    "build_grcsm_tables", "build_precomputed", "build_scene_tables", "build_seed_pyramid", "cicp_match",
    "fit_scene", "fit_workpiece", "grcsm_brute", "grcsm_match", "icp_match", "model_profile", "mrcsm",
    "prepare_scene", "refine", "SeedSceneModel", "model_profile_grcsm", "prepare_scene_grcsm",
]


def __dir__():
    return __all__
