"""MAVSDK and MAVLink failures translated into :mod:`gcs.errors`, with a sentence to act on.

Every MAVSDK plugin raises its own ``<Plugin>Error`` carrying a ``result`` enum whose member names
follow one vocabulary (``COMMAND_DENIED``, ``TIMEOUT``, ``NO_SYSTEM``, ...); a MAVLink
COMMAND_ACK carries a ``MAV_RESULT``.  Both are mapped here, by name, onto::

    LinkLost          NO_SYSTEM, CONNECTION_ERROR (the vehicle is not reachable)
    VehicleTimeout    TIMEOUT (MAVSDK resent and gave up)
    CommandRejected   everything else (denied, unsupported, failed, busy, bad argument, ...)
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs.errors import CommandRejected, LinkLost, VehicleError, VehicleTimeout

LINK_RESULTS = frozenset({"NO_SYSTEM", "CONNECTION_ERROR"})
TIMEOUT_RESULTS = frozenset({"TIMEOUT"})

MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}

_ADVICE_REJECTED = (
    "check the vehicle's mode, arming state and pre-arm messages, then try again"
)
_ADVICE_TIMEOUT = "check the link to the vehicle and try again"
_ADVICE_LINK = "check the radio or network link and wait for the vehicle to reconnect"


def _describe(name: str) -> str:
    if name == "UNKNOWN":
        return "MAVSDK gave no reason"
    return name.lower().replace("_", " ")


def _said(status_texts: Sequence[str]) -> str:
    return f" (the vehicle said: {'; '.join(status_texts)})" if status_texts else ""


def result_error(
    result_name: str, doing: str, vehicle: str, status_texts: Sequence[str] = ()
) -> VehicleError:
    """The project error for a MAVSDK result name while ``doing`` something."""
    said = _said(status_texts)
    if result_name in LINK_RESULTS:
        return LinkLost(f"{doing} failed because the vehicle is not reachable{said}; "
                        f"{_ADVICE_LINK}.", vehicle=vehicle)
    if result_name in TIMEOUT_RESULTS:
        return VehicleTimeout(f"{doing} got no answer from the vehicle in time{said}; "
                              f"{_ADVICE_TIMEOUT}.", vehicle=vehicle)
    return CommandRejected(f"{doing} was refused ({_describe(result_name)}){said}; "
                           f"{_ADVICE_REJECTED}.", vehicle=vehicle)


def translate(
    exc: BaseException, doing: str, vehicle: str, status_texts: Sequence[str] = ()
) -> VehicleError:
    """A MAVSDK exception as a project error (the caller does ``raise ... from exc``)."""
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None)
    if not isinstance(name, str):
        name = "UNKNOWN"
    return result_error(name, doing, vehicle, status_texts)


def ack_error(
    mav_result: int, doing: str, vehicle: str, status_texts: Sequence[str] = ()
) -> VehicleError | None:
    """None for an accepted COMMAND_ACK, else the error to raise."""
    if mav_result == 0:
        return None
    name = MAV_RESULT_NAMES.get(mav_result, f"RESULT_{mav_result}")
    return CommandRejected(f"{doing} was refused ({_describe(name)}){_said(status_texts)}; "
                           f"{_ADVICE_REJECTED}.", vehicle=vehicle)


def link_down(doing: str, vehicle: str) -> LinkLost:
    return LinkLost(f"{doing} was not sent: no heartbeat from the vehicle for over 3 s; "
                    f"{_ADVICE_LINK}.", vehicle=vehicle)
