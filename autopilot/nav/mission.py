"""The stored plans — mission, geofence and rally points — and the one place they are kept.

:class:`MissionStore` holds the three plans of MAVLink's ``MAV_MISSION_TYPE`` and the current mission
item; the mission service (``autopilot.mavlink.mission_service``) fills it, the mission executor reads
it. The items are :mod:`autopilot.nav.mission_model`'s, checked by :mod:`autopilot.nav.mission_checks`;
both are re-exported here, where the rest of the code imports them from.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from autopilot.nav.mission_checks import validate_item, validate_plan
from autopilot.nav.mission_model import (
    COMMANDS_BY_TYPE,
    DEG_E7,
    EXECUTED_COMMANDS,
    FENCE_COMMANDS,
    GLOBAL_FRAMES,
    MAX_ABS_ALTITUDE_M,
    PLAN_TYPES,
    POSITION_COMMANDS,
    RALLY_COMMANDS,
    RELATIVE_ALT_FRAMES,
    SKIPPED_COMMANDS,
    TERRAIN_FRAMES,
    Command,
    Frame,
    MissionItem,
    MissionResult,
    MissionState,
    MissionType,
    Rejection,
)

__all__ = [
    "COMMANDS_BY_TYPE",
    "DEG_E7",
    "EXECUTED_COMMANDS",
    "FENCE_COMMANDS",
    "GLOBAL_FRAMES",
    "MAX_ABS_ALTITUDE_M",
    "PLAN_TYPES",
    "POSITION_COMMANDS",
    "RALLY_COMMANDS",
    "RELATIVE_ALT_FRAMES",
    "SKIPPED_COMMANDS",
    "TERRAIN_FRAMES",
    "Command",
    "Frame",
    "MissionItem",
    "MissionResult",
    "MissionState",
    "MissionStore",
    "MissionType",
    "PlanRejectedError",
    "Rejection",
    "validate_item",
    "validate_plan",
]


def _always_feasible(_mission_type: int, _items: Sequence[MissionItem]) -> None:
    return None


class PlanRejectedError(ValueError):
    """Raised by :meth:`MissionStore.replace` for a plan :func:`validate_plan` refuses."""

    def __init__(self, rejection: Rejection) -> None:
        super().__init__(str(rejection))
        self.rejection = rejection
        """The MISSION_ACK result and the reason."""


# --- the store -----------------------------------------------------------------------------------------


class MissionStore:
    """The three plans (mission, fence, rally) and the current mission item.

    Plans are replaced whole (an upload that fails halfway never shows), only ever hold items that
    pass :func:`validate_plan`, and are handed out as immutable tuples, so a reader (a download in
    progress, the executor) keeps a consistent snapshot even while a new plan is stored.
    """

    __slots__ = ("_current_seq", "_generations", "_plans", "feasible")

    def __init__(self) -> None:
        self.feasible: Callable[[int, Sequence[MissionItem]], Rejection | None] = _always_feasible
        """A check of the vehicle's own (the geofence: :mod:`autopilot.nav.feasibility`), after
        :func:`validate_plan`; its rejection refuses the plan the same way."""
        self._plans: dict[int, tuple[MissionItem, ...]] = dict.fromkeys(PLAN_TYPES, ())
        self._generations: dict[int, int] = dict.fromkeys(PLAN_TYPES, 0)
        self._current_seq = 0

    @staticmethod
    def _plan_type(mission_type: int) -> int:
        if mission_type not in COMMANDS_BY_TYPE:
            raise ValueError(f"mission type {mission_type} is not MISSION, FENCE or RALLY")
        return mission_type

    def items(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored plan of ``mission_type`` (empty when none). ValueError for ALL or unknown types."""
        return self._plans[self._plan_type(mission_type)]

    def count(self, mission_type: int) -> int:
        """Number of items in the ``mission_type`` plan."""
        return len(self.items(mission_type))

    def generation(self, mission_type: int) -> int:
        """Counter bumped by every replace or clear of the ``mission_type`` plan (change detection)."""
        return self._generations[self._plan_type(mission_type)]

    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Store ``items`` as the whole ``mission_type`` plan, atomically.

        For the mission, the current item becomes the first one uploaded with ``current == 1``
        (item 0 when none is). Raises :class:`PlanRejectedError` (a ValueError; the old plan is kept) when
        :func:`validate_plan` refuses the items.
        """
        plan_type = self._plan_type(mission_type)
        plan = tuple(items)
        rejection = validate_plan(plan_type, plan) or self.feasible(plan_type, plan)
        if rejection is not None:
            raise PlanRejectedError(rejection)
        self._plans[plan_type] = plan
        self._generations[plan_type] += 1
        if plan_type == MissionType.MISSION:
            self._current_seq = next((item.seq for item in plan if item.current == 1), 0)

    def clear(self, mission_type: int) -> None:
        """Empty the ``mission_type`` plan (``MissionType.ALL``: all three)."""
        types = PLAN_TYPES if mission_type == MissionType.ALL else (self._plan_type(mission_type),)
        for plan_type in types:
            self._plans[plan_type] = ()
            self._generations[plan_type] += 1
            if plan_type == MissionType.MISSION:
                self._current_seq = 0

    @property
    def current_seq(self) -> int:
        """Index of the current mission item (0 when there is no mission)."""
        return self._current_seq

    def set_current(self, seq: int) -> bool:
        """Make mission item ``seq`` current; False (and no change) unless 0 ≤ seq < mission count."""
        if not 0 <= seq < len(self._plans[MissionType.MISSION]):
            return False
        self._current_seq = seq
        return True
