"""The MAVLink edge: frame conversions, sans-I/O codec, datagram links and services."""
