"""The flight modes, one module each: what each flies every position-loop period.

A mode's :meth:`~autopilot.nav.modes.base.Mode.setpoint` returns the trajectory setpoint of the period,
or None when the mode has just ended and handed over to holding (the navigator then flies the hold of
the same period). Modes switch the navigator's mode and the commander's landed state themselves, as
PX4's navigator modes do through their navigator.
"""
