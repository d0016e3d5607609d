"""User-caused errors of the localization subpackage (BimAdaptError subclasses, exit code 2).

Each message names the file, image, marker or rig field at fault.
"""

from __future__ import annotations

from ..errors import BimAdaptError


class CameraFileError(BimAdaptError):
    """A camera file that is missing, malformed, or holds an uncalibrated camera."""


class ImageError(BimAdaptError):
    """An image that cannot be read, or has the wrong size for its camera."""


class CalibrationError(BimAdaptError):
    """Camera or mapping calibration that cannot be done from the given data."""


class MarkerSpecError(BimAdaptError):
    """A marker specification that cannot be parsed or contradicts itself."""


class RigFileError(BimAdaptError):
    """A rig configuration that is missing, malformed or contradicts itself."""


class SiteModelError(BimAdaptError):
    """A site model without a usable design grade, or with unusable utility geometry."""
