"""Pure control laws of the cascade (seed steps 10-22): no I/O, no clocks, no asyncio.

Each stage is a function or a small class that takes typed inputs and ``dt_s`` and returns a typed
message from :mod:`autopilot.messages`.
"""
