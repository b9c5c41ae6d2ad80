"""Parameters of a simulated vehicle and the MAVLink parameter protocol.

Each vehicle type declares its parameters (name, default, MAVLink type) in its behaviour; the
table keeps them in ArduPilot's order (alphabetical, as PARAM_VALUE indices are) and answers
PARAM_REQUEST_LIST *paced* (:data:`PARAMS_PER_TICK` per world tick, so a UDP receive buffer
does not overflow), PARAM_REQUEST_READ (by name or index) and PARAM_SET, each with PARAM_VALUE.
Values are carried as floats, as ArduPilot does ("param float" encoding, not byte-wise).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

PARAMS_PER_TICK = 5
REAL32 = mav.MAV_PARAM_TYPE_REAL32
INT8 = mav.MAV_PARAM_TYPE_INT8
INT16 = mav.MAV_PARAM_TYPE_INT16
INT32 = mav.MAV_PARAM_TYPE_INT32
_INT_RANGES = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-(2**31), 2**31 - 1)}


@dataclass(frozen=True)
class ParamDef:
    default: float
    ptype: int = REAL32


def common_params(sysid: int) -> dict[str, ParamDef]:
    """Parameters every ArduPilot vehicle has (those that matter to this simulator), under the
    names of ArduPilot 4.7 (the real SITL binaries: MAV_SYSID was SYSID_THISMAV, MAV_GCS_SYSID
    was SYSID_MYGCS, MAV1_* were SR0_*)."""
    return {
        "MAV_SYSID": ParamDef(sysid, INT16),
        "MAV_GCS_SYSID": ParamDef(255, INT16),
        "BATT_CAPACITY": ParamDef(3300, INT32),
        "BATT_MONITOR": ParamDef(4, INT8),
        "BATT_FS_CRT_ACT": ParamDef(0, INT8),
        "ARMING_CHECK": ParamDef(1, INT32),
        "MAV1_EXT_STAT": ParamDef(0, INT16),
        "MAV1_POSITION": ParamDef(0, INT16),
        "MAV1_EXTRA1": ParamDef(0, INT16),
        "MAV1_EXTRA2": ParamDef(0, INT16),
        "MAV1_EXTRA3": ParamDef(0, INT16),
        "SIM_SPEEDUP": ParamDef(1, REAL32),
    }


class ParamTable:
    """Values by name, in index order; ``on_change(name, value)`` runs after each PARAM_SET
    and may refuse the value by raising ValueError (the old value is then kept)."""

    def __init__(self, defs: Mapping[str, ParamDef], on_change: Callable[[str, float], None]):
        self._names = sorted(defs)
        self._types = {n: defs[n].ptype for n in self._names}
        self._values = {n: float(defs[n].default) for n in self._names}
        self._on_change = on_change
        self._pending: list[int] = []

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self._names)

    def set(self, name: str, value: float) -> bool:
        """Set a parameter as PARAM_SET does; False (nothing changed) when it cannot be."""
        if name not in self._values or not math.isfinite(value):
            return False
        ptype = self._types[name]
        if ptype in _INT_RANGES:
            low, high = _INT_RANGES[ptype]
            if not low <= value <= high:
                return False
            value = float(math.trunc(value))  # ArduPilot's float -> integer cast
        old, self._values[name] = self._values[name], value
        try:
            self._on_change(name, value)
        except ValueError:  # the vehicle cannot take this value: nothing changes
            self._values[name] = old
            return False
        return True

    # -- the protocol -------------------------------------------------------------------------

    def send_value(self, mavlink: mav.MAVLink, name: str) -> None:
        index = self._names.index(name)
        mavlink.param_value_send(name.encode(), self._values[name], self._types[name],
                                 len(self._names), index)

    def request_list(self) -> None:
        self._pending = list(range(len(self._names)))

    def send_pending(self, mavlink: mav.MAVLink) -> None:
        """Send the next few parameters of a list request (called once per world tick)."""
        for _ in range(min(PARAMS_PER_TICK, len(self._pending))):
            self.send_value(mavlink, self._names[self._pending.pop(0)])

    def read(self, mavlink: mav.MAVLink, name: str, index: int) -> None:
        if 0 <= index < len(self._names):
            name = self._names[index]
        if name in self._values:
            self.send_value(mavlink, name)

    def handle_set(self, mavlink: mav.MAVLink, name: str, value: float) -> None:
        if self.set(name, value):
            self.send_value(mavlink, name)
        elif name in self._values:
            self.send_value(mavlink, name)  # refused: report the unchanged value
