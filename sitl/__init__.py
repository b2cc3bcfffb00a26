"""Software-in-the-loop plant for the autopilot: rigid-body dynamics, sensors, UDP bridge."""
