"""The project's one exception tree.

Every error the ground station raises on purpose derives from :class:`GcsError` and carries a
sentence an operator can act on (``str(exc)``).  Third-party failures (MAVSDK, MAVLink, SQLite,
pydantic) are translated at the edge that meets them, with ``raise OurError(...) from exc``.
The pure planner (``gcs.planner``) does not import this module: it raises ``ValueError`` for
impossible input, and the callers translate that into :class:`InputError` where it reaches a user.

::

    GcsError
     +-- InputError            bad input (CLI, API, scenario file); nothing was changed
     |    +-- ScenarioError     a scenario that is malformed or cannot be flown
     +-- PlanningError         a valid request the planner cannot meet (no detour, team too small)
     +-- VehicleError          something went wrong talking to a vehicle
     |    +-- ConnectionFailed  no vehicle answered at an address / within a time
     |    +-- LinkLost          a vehicle stopped sending heartbeats
     |    +-- CommandRejected   the vehicle answered DENIED / FAILED / UNSUPPORTED
     |    +-- VehicleTimeout    the vehicle did not answer in time
     +-- SimulatorError        the built-in or ArduPilot SITL could not be started
     +-- StoreError            the mission database could not be read or written
"""

from __future__ import annotations


class GcsError(Exception):
    """Root of every error the ground station raises on purpose."""


class InputError(GcsError):
    """Bad input from an operator, a command line or a file; nothing was changed."""


class ScenarioError(InputError):
    """A scenario file that is malformed or describes a mission that cannot be flown."""


class PlanningError(GcsError):
    """A well-formed request that the planner cannot satisfy."""


class VehicleError(GcsError):
    """A failure while talking to a vehicle."""

    def __init__(self, message: str, *, vehicle: str | None = None) -> None:
        super().__init__(message if vehicle is None else f"{vehicle}: {message}")
        self.vehicle = vehicle


class ConnectionFailed(VehicleError):
    """No vehicle answered at the given address within the allowed time."""


class LinkLost(VehicleError):
    """A vehicle stopped sending heartbeats."""


class CommandRejected(VehicleError):
    """The vehicle refused a command (DENIED, FAILED, UNSUPPORTED, ...)."""


class VehicleTimeout(VehicleError):
    """The vehicle did not answer in time."""


class SimulatorError(GcsError):
    """The built-in simulator or ArduPilot SITL could not be started or stopped."""


class StoreError(GcsError):
    """The mission database could not be read or written."""
