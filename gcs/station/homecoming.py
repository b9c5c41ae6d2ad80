"""The end of a UAV's flight: sent home at the end of the mission, and seen home.

* **At the end of the mission** (the convoy arrived, no threat open: phase ``complete``) every
  *plane* still flying for the mission is sent home, as at its fuel reserve
  (:func:`send_planes_home`): a plane cannot hover over the convoy's last waypoint for ever.
  How it goes home is the vehicle's (``fleet.plane_return``: ``"land"``, ArduPlane's own
  landing sequence DO_LAND_START / approach / NAV_LAND in AUTO; ``"loiter"``, RTL, which
  circles over home).  Copters are left as they were (they hover over the convoy's last
  waypoint until the operator's return-all).
* **Seen home** (:func:`check_returns`, every tick): a UAV returning to launch that is on the
  ground and disarmed has **landed**: a ``landed`` event (once) says where (distance from
  where it took off, its home); its role stays ``returning-to-launch`` (it is out of the
  team, on the ground: the snapshot's ``in_air`` and ``armed`` say so).  A plane sent to
  loiter at home that is within ``HOME_LOITER_M`` of its home is **loitering at home** (a
  ``loitering-at-home`` event, once).
* A run that ends with the mission (``end_when_route_done``) waits for that
  (:func:`returns_settled`), at most ``RETURN_WAIT_S`` of mission time after the completion.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.station.state import EventKind, UavRole
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

# RTL circles home at WP_LOITER_RAD (80 m on ArduPlane, flown ~97 m: docs/plane-sim.md); a
# plane inside this distance of its home is over it
HOME_LOITER_M = 200.0
# mission seconds a run that ends with the mission waits for its planes to be home: the way
# back across a few-km geofence at Va, ArduPlane's approach (400 m) and glide (~50 s at 16 m/s)
# and its disarm ~30 s after touching down
RETURN_WAIT_S = 400.0
_STAYING = (UavRole.STANDBY, UavRole.LOST, UavRole.TAKEN_OVER, UavRole.RETURNING_TO_LAUNCH)


def send_planes_home(m: Mission) -> None:
    """The mission is complete: every plane still flying for it goes home."""
    if m.config.uav_kind != VehicleKind.PLANE:
        return
    how = ("land (ArduPlane's landing sequence)" if m.config.plane_return == "land"
           else "loiter over home (RTL)")
    for uav in m.uavs.values():
        if uav.role in _STAYING:
            continue
        if uav.tel is not None and not uav.tel.in_air:
            m._set_role(uav, UavRole.STANDBY, "mission complete")
            continue
        m._send_home(uav, f"mission complete, it returns to {how}")


def check_returns(m: Mission) -> None:
    for uav in m.uavs.values():
        tel = uav.tel
        if uav.role != UavRole.RETURNING_TO_LAUNCH or tel is None:
            continue
        from_home_m = _from_home_m(uav)
        if uav.landed_s is None and not tel.in_air and not tel.armed:
            uav.landed_s = m.time_s
            where = ("" if from_home_m is None
                     else f", {from_home_m:.0f} m from where it took off")
            m.emit(EventKind.LANDED, f"{uav.uav_id} landed and disarmed{where}",
                   uav_id=uav.uav_id, x_m=tel.position.x_m, y_m=tel.position.y_m,
                   from_home_m=from_home_m)
        elif (m.config.uav_kind == VehicleKind.PLANE and m.config.plane_return == "loiter"
              and uav.home_loiter_s is None and tel.in_air and from_home_m is not None
              and from_home_m <= HOME_LOITER_M):
            uav.home_loiter_s = m.time_s
            m.emit(EventKind.LOITERING_AT_HOME,
                   f"{uav.uav_id} is loitering over its home ({from_home_m:.0f} m from it)",
                   uav_id=uav.uav_id, from_home_m=from_home_m)


def returns_settled(m: Mission) -> bool:
    """No plane is still on its way home (each landed, loitering at home, lost or taken over),
    or ``RETURN_WAIT_S`` passed since the mission completed.  Copters: at once (as before)."""
    if m.config.uav_kind != VehicleKind.PLANE:
        return True
    if m.completed_s is not None and m.time_s - m.completed_s >= RETURN_WAIT_S:
        return True
    return all(u.role != UavRole.RETURNING_TO_LAUNCH or u.landed_s is not None
               or u.home_loiter_s is not None for u in m.uavs.values())


def _from_home_m(uav: UavRecord) -> float | None:
    if uav.home is None or uav.tel is None:
        return None
    return uav.tel.position.distance_xy_m(uav.home)
