"""Each entry point's defaults, defined once (the CLI, the host protocol, the demo).

They differ on purpose where the entry points serve different users, documented here:

- ``bimadapt simulate`` (CLI_SIMULATE_CONDITION, 'ideal': sensor noise only) makes the reproducible
  test scans of the README and the tests; the host protocol's ``simulate`` and the demo
  (HOST_SIMULATE_CONDITION, DEMO_CONDITION, 'realistic': robot and hand-eye errors too) show a CAD
  user what a real cell would deliver.
- Every simulation defaults to the Gocator 2350 (DEFAULT_SENSOR), the profiler of the seed's
  chapter 4 specimens; ``adapt`` itself has no default sensor: it takes the scan's ``meta.sensor``.
- The host's ``simulate`` and the demo, given no as-built, take the first of AS_BUILT_CHOICES that
  fits the joint (sense.scenario.default_as_built): the left-right specimen on the specimen's joint
  (the shipped demo model), else the field family, built from the model's own sections, which fits
  every joint. The CLI's ``simulate`` needs ``--as-built``.
"""

from __future__ import annotations

DEFAULT_SENSOR = "gocator2350"
"""The profiler a simulation assumes when none is given (sense.profiler preset)."""
AS_BUILT_CHOICES = ("left-right", "field")
"""The as-built a simulation takes when none is given: the first of these families
(sense.asbuilt) that fits the joint (sense.scenario.fits_joint); the last fits every joint."""
CLI_SIMULATE_CONDITION = "ideal"
"""``bimadapt simulate --condition``: sensor noise only, for reproducible test scans."""
HOST_SIMULATE_CONDITION = "realistic"
"""The host protocol's ``simulate`` condition: what a real cell would deliver."""
DEMO_CONDITION = "realistic"
"""``bimadapt demo`` / demo.run_demo: as the host's."""
CONDITIONS = ("ideal", "realistic")
"""The simulation conditions (sense.simulate.IDEAL / REALISTIC)."""
CALIBRATION_ARTEFACT = "plate:d=30,t=10"
"""``bimadapt cell plan-calibration`` / ``simulate-calibration --artefact``: the plate with a hole,
the artefact whose 30-pose hand-eye calibration reaches issue 18's target (sphere: 0.039 mm p95;
docs/robot-cell.md)."""


def as_built_default_text() -> str:
    """How the default as-built is chosen, in the words every help text uses (plugins included)."""
    return "the first of " + ", ".join(AS_BUILT_CHOICES) + " that fits the joint"
