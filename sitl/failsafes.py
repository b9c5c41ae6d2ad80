"""ArduPilot's own failsafes in the built-in simulator, driven by ArduPilot's parameters.

What real ArduCopter 4.7 SITL does with the same parameters (measured with
``tests/reliability/failsafe_probe.py`` on both; see docs/reliability.md), one vehicle step at
a time:

* **Battery** (``AP_BattMonitor``): ``SIM_BATT_VOLTAGE`` is the simulated pack's full voltage
  (the built-in copter's pack is 4S, 16.8 V; real SITL's default is 12.6 V); the reported
  voltage follows it at once.  Below ``BATT_LOW_VOLT`` (when > 0) without a break for
  ``BATT_LOW_TIMER`` seconds: ``Battery 1 is low 9.50V used
  142 mAh``, ``Battery Failsafe``, and what ``BATT_FS_LOW_ACT`` says (the behaviour's
  ``battery_actions``: copter 1 LAND, 2 RTL, 3 SMART_RTL; 0, the default: nothing); below
  ``BATT_CRT_VOLT`` likewise, ``critical`` and ``BATT_FS_CRT_ACT``.  A failsafe only rises (low,
  then critical), never clears in flight, and acts only while armed.
* **GPS lost** (``SIM_GPS1_ENABLE = 0``): GPS_RAW_INT says no fix at once; the EKF
  dead-reckons for :data:`DEAD_RECKONING_S`, then has no position (GUIDED and the other
  position modes are refused).  The copter's EKF check (``FS_EKF_THRESH`` > 0, armed, in a
  mode that needs a position) fails for :data:`EKF_CHECK_S`: ``EKF variance``, then
  ``FS_EKF_ACTION`` (1 or 3: LAND, 2: ALT_HOLD) and ``EKF Failsafe: changed to LAND Mode``.
  The GPS switched on again gives the position back at once.

Not simulated: real ArduCopter's later ``EKF3 IMU0 stopped aiding`` (7 s after the failsafe)
and ``SmartRTL deactivated: bad position``, its landing texts (``SIM Hit ground``), the rover's
and the plane's EKF failsafes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.params import INT8, REAL32, ParamDef

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

# measured on real ArduCopter 4.7 SITL, hovering in GUIDED (failsafe_probe, 2 runs each, 0.25 s
# resolution): no GPS fix at once, the EKF failsafe 7.5-7.75 s after SIM_GPS1_ENABLE = 0
DEAD_RECKONING_S = 6.75  # the EKF's position is gone then
EKF_CHECK_S = 1.0  # ArduCopter's ekf_check: 10 failed checks at 10 Hz
NONE, LOW, CRITICAL = 0, 1, 2


def battery_params(full_v: float) -> dict[str, ParamDef]:
    """The battery monitor's failsafe parameters and the simulated pack's voltage (ArduPilot's
    names, types and defaults)."""
    return {
        "SIM_BATT_VOLTAGE": ParamDef(full_v, REAL32),
        "BATT_LOW_VOLT": ParamDef(10.5, REAL32),
        "BATT_LOW_TIMER": ParamDef(10, INT8),
        "BATT_FS_LOW_ACT": ParamDef(0, INT8),
        "BATT_CRT_VOLT": ParamDef(0, REAL32),
        "SIM_GPS1_ENABLE": ParamDef(1, INT8),
    }


class Failsafes:
    """One vehicle's failsafe state; :meth:`step` after each physics step."""

    def __init__(self) -> None:
        self.battery_level = NONE
        self._below_since_s: dict[int, float | None] = {LOW: None, CRITICAL: None}
        self.gps_off_since_s: float | None = None
        self._ekf_bad_since_s: float | None = None
        self.ekf_failsafe = False

    @property
    def gps_ok(self) -> bool:
        return self.gps_off_since_s is None

    def position_lost(self, now_s: float) -> bool:
        """The EKF has no position any more (the GPS off for longer than it dead-reckons)."""
        return self.gps_off_since_s is not None and now_s - self.gps_off_since_s > \
            DEAD_RECKONING_S

    def step(self, v: SimVehicle) -> None:
        now_s = v.now_s
        gps_on = v.params["SIM_GPS1_ENABLE"] != 0
        if not gps_on and self.gps_off_since_s is None:
            self.gps_off_since_s = now_s
        elif gps_on:
            self.gps_off_since_s = None
        self._battery(v, now_s)
        self._ekf(v, now_s)

    def _battery(self, v: SimVehicle, now_s: float) -> None:
        volts = v.battery.voltage_v
        for level, limit_name, action_name in ((LOW, "BATT_LOW_VOLT", "BATT_FS_LOW_ACT"),
                                               (CRITICAL, "BATT_CRT_VOLT", "BATT_FS_CRT_ACT")):
            limit = v.params[limit_name]
            if not (limit > 0 and volts < limit):
                self._below_since_s[level] = None
                continue
            since = self._below_since_s[level]
            if since is None:
                self._below_since_s[level] = since = now_s
            if level <= self.battery_level or now_s - since < v.params["BATT_LOW_TIMER"]:
                continue
            self.battery_level = level
            name = "low" if level == LOW else "critical"
            v.statustext(mav.MAV_SEVERITY_WARNING, f"Battery 1 is {name} {volts:.2f}V used "
                         f"{v.battery.consumed_mah:.0f} mAh")
            v.behaviour.battery_failsafe(v, int(v.params[action_name]))

    def _ekf(self, v: SimVehicle, now_s: float) -> None:
        bad = v.armed and "FS_EKF_THRESH" in v.params and v.params["FS_EKF_THRESH"] > 0 \
            and self.position_lost(now_s)
        if not bad:
            self._ekf_bad_since_s = None
            if self.ekf_failsafe and not self.position_lost(now_s):
                self.ekf_failsafe = False
                v.statustext(mav.MAV_SEVERITY_CRITICAL, "EKF Failsafe Cleared")
            return
        if self._ekf_bad_since_s is None:
            self._ekf_bad_since_s = now_s
        if self.ekf_failsafe or now_s - self._ekf_bad_since_s < EKF_CHECK_S:
            return
        self.ekf_failsafe = True
        v.statustext(mav.MAV_SEVERITY_CRITICAL, "EKF variance")
        mode = v.behaviour.ekf_failsafe(v, int(v.params["FS_EKF_ACTION"]))
        if mode is not None:
            v.statustext(mav.MAV_SEVERITY_CRITICAL, f"EKF Failsafe: changed to {mode} Mode")
