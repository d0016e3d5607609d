"""Model fitting on 2D profiles: lookup tables, GRCSM (seed-faithful), admissible branch and bound,
exhaustive references, sub-cell refinement with covariance, CICP and Open3D ICP baselines, and the
scene -> association -> per-workpiece stage (seed 3.5.4, 4.3.4). One module per stage.

Pose convention (``types``): an in-plane pose (x, z, theta deg) maps MODEL points onto the DATA,
p' = R(theta) p + (x, z), theta positive from +x towards +z.
"""

from .associate import (ProfileModel, SceneModel, SeedSceneModel, associate_points, fit_scene, fit_workpiece,
                        model_profile, model_profile_grcsm, prepare_scene, prepare_scene_grcsm)
from .bnb import bnb_match
from .brute import brute_match, brute_scores
from .cicp import cicp_match
from .grcsm import agreement_rate, build_grcsm_tables, grcsm_brute, grcsm_match
from .icp import icp_match
from .lookup import PrecomputedTable, SceneTables, SeedPyramid, build_precomputed, build_scene_tables, build_seed_pyramid
from .options import (AssociationOptions, BnbOptions, CicpOptions, GrcsmOptions, IcpOptions, RefineOptions,
                      PRESETS, mrcsm)
from .refine import refine
from .types import IDENTITY, FitResult, Pose2D, SearchWindow

__all__ = [
    "AssociationOptions", "BnbOptions", "CicpOptions", "FitResult", "GrcsmOptions", "IDENTITY", "IcpOptions",
    "PRESETS", "Pose2D", "PrecomputedTable", "ProfileModel", "RefineOptions", "SceneModel", "SceneTables",
    "SearchWindow", "SeedPyramid", "agreement_rate", "associate_points", "bnb_match", "brute_match", "brute_scores",
    "build_grcsm_tables", "build_precomputed", "build_scene_tables", "build_seed_pyramid", "cicp_match",
    "fit_scene", "fit_workpiece", "grcsm_brute", "grcsm_match", "icp_match", "model_profile", "mrcsm",
    "prepare_scene", "refine", "SeedSceneModel", "model_profile_grcsm", "prepare_scene_grcsm",
]
