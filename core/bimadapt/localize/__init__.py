"""Camera-marker localization of a construction machine (dissertation chapter 2).

One module per concept: camera (pinhole + distortion, checkerboard calibration), tags (AprilTag 3
markers and boards, detection), pose (PnP with the planar ambiguity resolved, covariance), render
(tag renderer and the default image model), machine (backhoe kinematics, bucket four-bar), mapping
(generalized mapping calibration), site (IFC design grade and utilities), rig (the rig file),
track (per-frame chain site <- camera <- stick marker <- bucket input -> teeth), commands (the
file-in/file-out commands), simulate (sites, sequences and ground truth). The CLI commands call the functions re-exported here:

- ``calibrate-camera``  -> calibrate_camera(images, out)
- ``marker-pose``       -> marker_pose(camera, markers, images, out_csv)
- ``calibrate-mapping`` -> calibrate_mapping(rig, inputs, out, sensors=None)
- ``track``             -> track(rig, site, inputs, out_dir, sensors=None)
- ``simulate``          -> simulate(out_dir, SimulationOptions(...))
"""

from .camera import FIREFLY_MV_6MM, Camera, CheckerboardOptions, calibrate_camera, load_camera, save_camera
from .commands import calibrate_mapping, marker_pose, track
from .errors import CalibrationError, CameraFileError, ImageError, MarkerSpecError, RigFileError, SiteModelError
from .machine import BACKHOE_430E, MachineDims, MachinePose, forward
from .mapping import GeneralizedMapping, fit_mapping, fit_rotary_input
from .pose import MarkerPose, PoseOptions, estimate_marker_pose
from .render import DEFAULT_IMAGE_MODEL, LOW_LIGHT, MOTION_BLUR, ImageModel, render_markers
from .rig import Rig, load_rig
from .simulate import Scenario, SimulationOptions, simulate
from .site import SiteModel, SiteOptions, load_site, query_site
from .tags import DetectorOptions, Marker, detect_tags, parse_marker_spec, single_tag, stick_board, tag_board
from .track import FrameInput, FrameResult, TrackOptions, Tracker

__all__ = [
    "BACKHOE_430E", "DEFAULT_IMAGE_MODEL", "FIREFLY_MV_6MM", "LOW_LIGHT", "MOTION_BLUR",
    "CalibrationError", "Camera", "CameraFileError", "CheckerboardOptions", "DetectorOptions", "FrameInput", "FrameResult",
    "GeneralizedMapping", "ImageError", "ImageModel", "MachineDims", "MachinePose", "Marker", "MarkerPose", "MarkerSpecError",
    "PoseOptions", "Rig", "RigFileError", "Scenario", "SimulationOptions", "SiteModel", "SiteModelError", "SiteOptions",
    "TrackOptions", "Tracker", "calibrate_camera", "calibrate_mapping", "detect_tags", "estimate_marker_pose",
    "fit_mapping", "fit_rotary_input", "forward", "load_camera", "load_rig", "load_site", "marker_pose",
    "parse_marker_spec", "query_site", "render_markers", "save_camera", "simulate", "single_tag", "stick_board",
    "tag_board", "track",
]
