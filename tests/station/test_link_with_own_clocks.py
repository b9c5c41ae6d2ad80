"""Vehicles that each keep their own clock (real SITL instances): a link is lost when nothing
has arrived for the link timeout, not when a vehicle's clock runs behind the mission's.

An instance starved of CPU runs slower than the others (its ``time_boot_ms`` falls behind), one
stopped (SIGSTOP) and continued goes on from where its clock stopped: what it sends now is news.
"""

from __future__ import annotations

from gcs.geo import EnuPoint
from gcs.station.config import config_from_scenario
from gcs.station.mission import Mission
from gcs.station.state import CommandKind, EventKind
from gcs.vehicles.base import Telemetry, VehicleKind

from .conftest import shipped


def tel(vid: str, t: float, kind: VehicleKind = VehicleKind.COPTER) -> Telemetry:
    return Telemetry(vehicle_id=vid, kind=kind, time_s=t, position=EnuPoint(0, 0, 0),
                     velocity_enu_m_s=(0, 0, 0), heading_rad=0.0, armed=False, in_air=False,
                     mode="GUIDED", link_ok=True)


def link_events(m: Mission) -> list[tuple[float, str, str]]:
    return [(e.time_s, e.kind.value, e.data["uav_id"]) for e in m.drain().events
            if e.kind in (EventKind.LINK_LOST, EventKind.LINK_RESTORED)]


def test_a_vehicle_whose_clock_runs_slow_or_stopped_is_lost_only_while_silent() -> None:
    m = Mission(config_from_scenario(shipped("figure12")))
    m.operator_command(CommandKind.START_ESCORT)
    timeout = m.config.link_timeout_s
    seen: list[tuple[float, str, str]] = []
    clock2 = 0.0
    t = 0.0
    for _ in range(1000):  # 100 s; uav-2's clock runs at 0.9 of the others': 10 s behind
        t += 0.1
        clock2 += 0.09
        m.on_telemetry(tel("uav-1", t))
        m.on_telemetry(tel("uav-2", clock2))
        m.on_telemetry(tel("rover-1", t, VehicleKind.ROVER))
        m.tick(t)
        seen += link_events(m)
    assert t - clock2 > timeout  # behind by more than the link timeout, yet heard from
    assert seen == []
    stopped_at = t
    for _ in range(100):  # uav-2 stopped for 10 s
        t += 0.1
        m.on_telemetry(tel("uav-1", t))
        m.on_telemetry(tel("rover-1", t, VehicleKind.ROVER))
        m.tick(t)
        seen += link_events(m)
    ((lost_at, kind, vid),) = seen
    assert (kind, vid) == ("link-lost", "uav-2")
    # (heard from in the tick before the last one it sent: the mission clock is the tick's)
    assert timeout - 0.1 - 1e-9 < lost_at - stopped_at <= timeout + 0.1 + 1e-9
    m.on_telemetry(tel("uav-2", clock2 + 0.09))  # continued: its clock where it stopped
    t += 0.1
    m.tick(t)
    assert link_events(m) == [(t, "link-restored", "uav-2")]
