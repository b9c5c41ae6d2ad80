"""An ArduPilot-compatible MAVLink simulator (copter, plane, rover) and a launcher for real
ArduPilot SITL binaries.  ``python -m sitl --help``."""
