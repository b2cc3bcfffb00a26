"""Navigation: setpoint smoothing, land detection and the flight modes built on them."""
