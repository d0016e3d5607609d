"""As-built generators: what the robot will really find, with exact ground truth.

The designed model says where a joint should be; an as-built says where the workpieces really are.
Each generator returns an :class:`AsBuilt`: closed triangle meshes by object id (the same ids as the
design model's, so a simulated scan can be matched against the design) and the ground truth of the
joint, both in the robot's frame ("world" as the robot believes it, docs/architecture.md).

Ground truth is what the sensor cuts: at station ``s`` (mm along the *designed* joint) the data
collection plan puts the scan plane through the designed gap frame at ``s``, normal to the designed
path tangent (seed 4.3.3). The true corners p1..p4 at ``s`` are where the true corner curves of the
workpieces cross that plane; the true gap frame is built from them with the seed's aggregated-level
equations (4.33-4.36, the path tangent being the exact derivative of the section midpoints along
``s``), and width and fill area from :func:`bimadapt.joint.profile.profile_geometry` (4.7, 4.14) in
that plane. For the CNC specimens of 4.4.3 the corner curves are the closed-form functions of eqs
4.42-4.51 (the meshes approximate them to a computed chord error); for every other generator the
lofted mesh *is* the as-built and its corner edges are the truth.

Generators: the five specimens (:func:`specimen`), the randomized virtual joint of 3.6.2.1
(:func:`virtual_joint`), a foam board broken in two (:func:`random_joint`), a door jamb and casing
(:func:`door_frame`), the arbitrary object of 3.6.1 (:func:`arbitrary_object`). Modifiers compose
with any of them: :func:`with_background`, :func:`with_cable`, :func:`with_occluder`,
:func:`with_believed_error`. :func:`asbuilt_from_spec` builds one from a small JSON spec.

Example::

    >>> import numpy as np
    >>> from bimadapt.sense.asbuilt import specimen
    >>> ab = specimen("narrow-wide", mount=None)
    >>> sorted(ab.meshes), ab.truth.width_mm.shape
    (['A', 'B'], (51,))
    >>> w = ab.truth_at(np.linspace(0.0, 100.0, 601)).width_mm
    >>> round(float(w.min()), 3), round(float(w.max()), 3)
    (2.0, 6.0)
"""

# One file per section (``from bimadapt.sense.asbuilt import X`` holds for every name):
#   mesh.py        Meshes: boxes (triangulating and lofting are geometry.mesh's).
#   corners.py     Corner curves: the machinery that cuts the true workpieces with a plane.
#   truth.py       Truth: the joint's true corners, gap frame, width and fill area at the scan planes.
#   base.py        The as-built: meshes by object id with their roles, the truth, and its JSON record.
#   specimens.py   The performance specimens of seed 4.4.3 (eqs 4.42-4.51).
#   virtual.py     The randomized virtual joint of seed 3.6.2.1.
#   foam.py        A foam board broken in two (seed 4.4.1).
#   door.py        Door jamb and casing (seed 4.4.2).
#   arbitrary.py   The arbitrary object of seed 3.6.1.
#   modifiers.py   Modifiers: background, unexpected objects, the robot's believed-pose error.
#   registry.py    Registry and the JSON spec: building an as-built by generator name or from a spec file.

from __future__ import annotations

# names importers take from here: the error class and the ones other generators share
from ...errors import AsBuiltSpecError  # noqa: F401
from ...geometry.mesh import loft  # noqa: F401 (re-exported: sense.field and the tests loft through here)
from .mesh import _box  # noqa: F401
from .corners import _AnalyticCorners, _MovedCorners, _PolylineCorners  # noqa: F401
from .truth import JointTruth, _joint_truth, _unit  # noqa: F401
from .base import AsBuilt, ROLES, _pose_param, _round_list, random_rigid_error  # noqa: F401
from .specimens import SPECIMENS, SPECIMEN_DEPTH_MM, SPECIMEN_LENGTH_MM, SPECIMEN_OUTER_Y_MM, _specimen_coef, _specimen_deriv, _specimen_design_frame, _square_design_corners, specimen, specimen_corners, specimen_mount, specimen_step_mm, specimen_wave  # noqa: F401
from .virtual import VirtualJointOptions, _virtual_sections, virtual_joint, virtual_joint_deviations  # noqa: F401
from .foam import _random_walk, random_joint  # noqa: F401
from .door import _corner_vertex, door_frame  # noqa: F401
from .arbitrary import ARBITRARY_OBJECT_POSES, _arc, arbitrary_object, arbitrary_object_profile  # noqa: F401
from .modifiers import _joint_extent, _with_mesh, moved, with_background, with_believed_error, with_cable, with_occluder  # noqa: F401
from .registry import GENERATORS, MODIFIERS, _call, _field_joint, _specimen_factory, asbuilt_from_spec, build, generate, read_spec  # noqa: F401
