"""Why no robot program may be written: typed refusal codes, never matched by text.

The planner marks each waypoint that cannot be filled with the codes of why
(``FillPlan.reason_codes``), and ``bimadapt.plan.gate.refusals_of`` turns the plan and the perceived
joint into ``Refusal`` values. The gate (no KRL) decides on the codes alone; the message is for people.
A new check is one member of ``RefusalCode`` plus the test that raises it.

A ``Refusal`` is a ``str`` (its message), so that reports, JSON and the host protocol carry it as
text, and it carries its ``code`` and the waypoint indices it concerns.

Example::

    from bimadapt.plan.refusal import Refusal, RefusalCode
    r = Refusal(RefusalCode.GAP_TOO_WIDE, "gap wider than the nozzle at 50 waypoint(s)", range(50))
    r.code is RefusalCode.GAP_TOO_WIDE, str(r), r.waypoints[:3]
"""

from __future__ import annotations

from enum import Enum


class RefusalCode(str, Enum):
    """The reasons a plan (or one of its waypoints) may not be executed; values are stable (plan.json)."""

    PLAN_REFUSED = "plan-refused"                  # the planner could not plan any segment
    PERCEPTION_UNCERTAIN = "perception-uncertain"  # 2-sigma perception beyond the process tolerances
    COVERAGE = "coverage"                          # the plan covers too little of the joint
    GAP_TOO_NARROW = "gap-too-narrow"              # the filler does not enter the gap
    GAP_TOO_WIDE = "gap-too-wide"                  # the nozzle does not span the gap
    SPEED_LIMITS = "speed-limits"                  # a clamped speed deposits a volume beyond tolerance
    NOTHING_TO_FILL = "nothing-to-fill"            # no waypoint of the plan can be filled
    UNREACHABLE = "unreachable"                    # the dispenser robot cannot reach a waypoint (kinematics)

    def __str__(self) -> str:
        return self.value


class Refusal(str):
    """One refusal: the message (the string itself), its ``code`` and the ``waypoints`` (indices) concerned."""

    code: RefusalCode
    waypoints: tuple[int, ...]

    def __new__(cls, code: RefusalCode, message: str, waypoints=()):
        self = super().__new__(cls, message)
        self.code = RefusalCode(code)
        self.waypoints = tuple(int(i) for i in waypoints)
        return self

    @property
    def message(self) -> str:
        return str.__str__(self)

    def __reduce__(self):  # pickles (the batch's workers) with code and waypoints
        return (Refusal, (self.code, self.message, self.waypoints))

    def as_dict(self) -> dict:
        """{"code", "message", "waypoints"}, for plan.json."""
        return {"code": self.code.value, "message": self.message, "waypoints": list(self.waypoints)}


def codes_of(refusals) -> set[RefusalCode]:
    """The codes of a sequence of Refusal values."""
    return {r.code for r in refusals}
