"""MAVLink companion autopilot for quadcopters: the flight core and, later, its asyncio shell."""

__version__ = "0.1.0"
