"""PX4 flight modes on the wire: ``HEARTBEAT.custom_mode = main << 16 | sub << 24`` (px4_custom_mode.h)."""

from __future__ import annotations

from autopilot.nav.types import FlightMode

_MAIN_ALTCTL = 2
_MAIN_POSCTL = 3
_MAIN_AUTO = 4
_MAIN_OFFBOARD = 6
_MAIN_STABILIZED = 7

# (main mode, sub mode) of each mode we fly
PX4_MODE: dict[FlightMode, tuple[int, int]] = {
    FlightMode.POSCTL: (_MAIN_POSCTL, 0),
    FlightMode.ALTCTL: (_MAIN_ALTCTL, 0),
    FlightMode.STABILIZED: (_MAIN_STABILIZED, 0),
    FlightMode.AUTO_TAKEOFF: (_MAIN_AUTO, 2),
    FlightMode.AUTO_LOITER: (_MAIN_AUTO, 3),
    FlightMode.AUTO_MISSION: (_MAIN_AUTO, 4),
    FlightMode.AUTO_RTL: (_MAIN_AUTO, 5),
    FlightMode.AUTO_LAND: (_MAIN_AUTO, 6),
    FlightMode.OFFBOARD: (_MAIN_OFFBOARD, 0),
}
_BY_PAIR = {pair: mode for mode, pair in PX4_MODE.items()}

# PX4 modes that exist but this vehicle does not fly (refused, not faked)
PX4_UNSUPPORTED: dict[tuple[int, int], str] = {
    (1, 0): "MANUAL",
    (4, 1): "AUTO.READY",
    (4, 7): "AUTO.RTGS",
    (4, 8): "AUTO.FOLLOW_TARGET",
    (4, 9): "AUTO.PRECLAND",
    (5, 0): "ACRO",
    (8, 0): "RATTITUDE",
}


def custom_mode(mode: FlightMode) -> int:
    """``HEARTBEAT.custom_mode`` of ``mode``."""
    main, sub = PX4_MODE[mode]
    return (main << 16) | (sub << 24)


def mode_from_px4(main: int, sub: int) -> FlightMode | None:
    """The mode a DO_SET_MODE (p2 main, p3 sub) asks for, or None if we do not fly it.

    For non-AUTO main modes the sub mode is ignored, as PX4 and MAVSDK do.
    """
    if main != _MAIN_AUTO:
        sub = 0
    return _BY_PAIR.get((main, sub))


def px4_mode_name(main: int, sub: int) -> str:
    """A readable name for a (main, sub) pair, for refusal messages."""
    if main != _MAIN_AUTO:
        sub = 0
    mode = _BY_PAIR.get((main, sub))
    if mode is not None:
        return mode.value
    return PX4_UNSUPPORTED.get((main, sub), f"main {main} sub {sub}")
