"""The perceived joint: corners, gap frame, width, fill area, uncertainty."""

from .profile import FILL_PROFILES, FLUSH, FillProfile, ProfileGeometry, profile_geometry

__all__ = ["FILL_PROFILES", "FLUSH", "FillProfile", "ProfileGeometry", "profile_geometry"]
