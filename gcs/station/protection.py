"""Protection: which schedule the escorting UAVs fly, re-phased when the team changes.

While the convoy is stopped the escorts fly the optimal protection orbits of Corollary 2.3
(:func:`gcs.planner.static.static_schedule`); while it drives, the alternating arcs of
Section 2.3 anchored to the convoy's motion (:func:`gcs.planner.moving.moving_schedule`).  On a
mode switch a new schedule is built and each escort takes the slot whose reference is nearest to
it; on a team change (a UAV dispatched, back, lost) the schedule's own ``rephased`` keeps the
remaining UAVs' phases as far as even spacing allows.  With fewer escorts than the chapter's
minimum N the station says so (``team-below-minimum``).  Each UAV keeps its own altitude layer
(``MissionConfig.layer_altitude_m``), so crossing orbits never share an altitude.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from gcs.geo import EnuPoint
from gcs.planner.dubins import Turn
from gcs.planner.moving import MovingSchedule, moving_protection, moving_schedule
from gcs.planner.reference import ReferenceStates
from gcs.planner.static import StaticSchedule, min_uavs_static, static_schedule
from gcs.station.config import MissionConfig
from gcs.station.plane_formation import matched_schedule
from gcs.station.plane_guidance import MATCHED, PlaneEnvelope, escort_circle
from gcs.station.plane_l1 import capture_turn_radius_m
from gcs.station.state import EventKind, ProtectionMode, ProtectionSlot, ProtectionStatus
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission

Reference = tuple[EnuPoint, tuple[float, float, float], float]  # position, velocity, heading
# The reference's acceleration is its velocity differenced over this half-width (s) either side:
# the centripetal acceleration of an arc (v^2 / R), and a blend across a joint of two arcs.
ACCEL_HALF_WIDTH_S = 0.05


class ProtectionController:
    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        self.mode = ProtectionMode.NONE
        self.schedule: StaticSchedule | MovingSchedule | None = None
        self.ids: list[str] = []
        self.epoch = 0
        self.team_needed = 0
        self._cache: tuple[float, ReferenceStates] | None = None
        self._accel_cache: tuple[float, np.ndarray, np.ndarray] | None = None

    def minimum_team(self, mode: ProtectionMode) -> int:
        cfg = self.config
        if mode == ProtectionMode.STATIC:
            return min_uavs_static(cfg.camera_radius_m, cfg.turn_radius_m)
        return moving_protection(cfg.camera_radius_m, cfg.turn_radius_m, cfg.cruise_speed_m_s,
                                 convoy_speed_m_s=cfg.convoy_speed_m_s).min_uavs

    @property
    def period_s(self) -> float:
        s = self.schedule
        if isinstance(s, StaticSchedule):
            return s.period_s
        if isinstance(s, MovingSchedule):
            return s.protection.meeting_period_s or 0.0
        return 0.0

    def ensure(self, m: Mission, mode: ProtectionMode, escorts: list[str]) -> bool:
        """Make the schedule fit the mode and team; True if it changed."""
        if mode == self.mode and sorted(escorts) == sorted(self.ids) and self.schedule:
            return False
        n = len(escorts)
        old_mode = self.mode
        if mode != self.mode or self.schedule is None:
            self.schedule = self._fresh(m, mode, n)
            self.ids = self._nearest_slots(m, escorts)
            if (isinstance(self.schedule, StaticSchedule)
                    and self.config.uav_kind == VehicleKind.PLANE
                    and m.plane.formation == MATCHED):
                self.schedule, self.ids = self._matched(m, self.schedule, escorts)
        else:
            kept = [self.ids.index(u) for u in escorts if u in self.ids]
            self.schedule = self.schedule.rephased(n, keep=kept)
            self.ids = [self.ids[k] for k in kept] + [u for u in escorts if u not in self.ids]
        self.mode = mode
        self.epoch += 1
        self._cache = self._accel_cache = None
        self.team_needed = self.minimum_team(mode)
        m.emit(EventKind.PROTECTION_REPLANNED,
               f"{mode.value} protection for {n} UAVs"
               + ("" if old_mode == mode else f" (was {old_mode.value})"),
               mode=mode.value, team=list(self.ids), period_s=self.period_s,
               team_needed=self.team_needed)
        if n < self.team_needed:
            m.emit(EventKind.TEAM_BELOW_MINIMUM,
                   f"{n} escorting UAVs, fewer than the {self.team_needed} the chapter needs for "
                   f"{mode.value} protection: the convoy is uncovered at times",
                   team_present=n, team_needed=self.team_needed, mode=mode.value)
        return True

    def _fresh(self, m: Mission, mode: ProtectionMode, n: int) -> StaticSchedule | MovingSchedule:
        cfg = self.config
        common = dict(n_uavs=n, start_time_s=m.time_s, base_altitude_m=cfg.escort_altitude_m,
                      layer_spacing_m=cfg.altitude_layer_m)
        if mode == ProtectionMode.STATIC:
            return static_schedule(cfg.camera_radius_m, cfg.turn_radius_m, cfg.cruise_speed_m_s,
                                   **common)  # type: ignore[arg-type]
        return moving_schedule(cfg.camera_radius_m, cfg.turn_radius_m, cfg.cruise_speed_m_s,
                               convoy_speed_m_s=cfg.convoy_speed_m_s,
                               convoy_heading_rad=m.convoy.heading_rad,
                               **common)  # type: ignore[arg-type]

    def _matched(self, m: Mission, schedule: StaticSchedule, escorts: list[str]
                 ) -> tuple[StaticSchedule, list[str]]:
        """Planes: the static schedule started where the planes will each be on their slot
        soonest (:mod:`gcs.station.plane_formation`); they hold slots by airspeed only."""
        tels = [m.uavs[u].tel for u in escorts]
        if any(t is None for t in tels):
            return schedule, self._nearest_slots(m, escorts)
        cfg = self.config
        v = cfg.cruise_speed_m_s
        env = PlaneEnvelope.of(cfg, m.plane.limits)
        lim = m.plane.limits
        pos = np.array([[t.position.x_m, t.position.y_m] for t in tels if t is not None])
        head = np.array([t.heading_rad for t in tels if t is not None])
        c = m.convoy.position
        shifted, ids, _latest = matched_schedule(
            schedule, (c.x_m, c.y_m), escorts, pos, head, v,
            0.0 if lim is None else capture_turn_radius_m(lim, v),
            env.max_speed_m_s - v, v - env.min_speed_m_s)
        return shifted, ids

    def _nearest_slots(self, m: Mission, escorts: list[str]) -> list[str]:
        """Greedy: each slot of the new schedule to the nearest escort (fewest long chases)."""
        refs = self._sample(m)
        n = len(escorts)
        pos = np.array([[m.uavs[u].tel.position.x_m, m.uavs[u].tel.position.y_m]  # type: ignore[union-attr]
                        for u in escorts])
        dist = np.hypot(refs.x_m[:, None] - pos[None, :, 0], refs.y_m[:, None] - pos[None, :, 1])
        slot_of: list[str | None] = [None] * n
        used: set[int] = set()
        for flat in np.argsort(dist, axis=None):
            k, j = divmod(int(flat), n)
            if slot_of[k] is None and j not in used:
                slot_of[k] = escorts[j]
                used.add(j)
        return [u for u in slot_of if u is not None]

    def _sample(self, m: Mission) -> ReferenceStates:
        if self._cache is not None and self._cache[0] == m.time_s:
            return self._cache[1]
        refs = self._states(m, 0.0)
        self._cache = (m.time_s, refs)
        return refs

    def _states(self, m: Mission, ahead_s: float) -> ReferenceStates:
        """The references ``ahead_s`` from now, the convoy moved on at its present velocity."""
        s = self.schedule
        assert s is not None
        c = m.convoy.position
        if isinstance(s, MovingSchedule):
            vx, vy = m.convoy.velocity
            phi = m.convoy.heading_rad
            speed = max(0.0, vx * math.cos(phi) + vy * math.sin(phi))
            return s.reference(m.time_s + ahead_s, c.x_m + vx * ahead_s, c.y_m + vy * ahead_s,
                               convoy_heading_rad=phi, convoy_speed_m_s=speed)
        return s.reference(m.time_s + ahead_s, c.x_m, c.y_m)

    def reference_accel(self, m: Mission, uav_id: str) -> tuple[float, float, float]:
        """The reference's horizontal acceleration (m/s^2, ENU), fed forward to a copter so that
        it flies the arc instead of settling outside it (ArduCopter's position controller, as
        the built-in copter's, otherwise lags a turning target: ~1 m on a 30 m arc at 6 m/s)."""
        if self.schedule is None or uav_id not in self.ids:
            return (0.0, 0.0, 0.0)
        if self._accel_cache is None or self._accel_cache[0] != m.time_s:
            h = ACCEL_HALF_WIDTH_S
            after, before = self._states(m, h), self._states(m, -h)
            ax = (after.vx_m_s - before.vx_m_s) / (2.0 * h)
            ay = (after.vy_m_s - before.vy_m_s) / (2.0 * h)
            self._accel_cache = (m.time_s, np.asarray(ax), np.asarray(ay))
        k = self.ids.index(uav_id)
        ax_k, ay_k = float(self._accel_cache[1][k]), float(self._accel_cache[2][k])
        if not (math.isfinite(ax_k) and math.isfinite(ay_k)):
            return (0.0, 0.0, 0.0)
        return (ax_k, ay_k, 0.0)

    def reference(self, m: Mission, uav_id: str) -> Reference | None:
        if self.schedule is None or uav_id not in self.ids:
            return None
        k = self.ids.index(uav_id)
        refs = self._sample(m)
        alt = m.uavs[uav_id].layer_alt_m
        return (EnuPoint(float(refs.x_m[k]), float(refs.y_m[k]), alt),
                (float(refs.vx_m_s[k]), float(refs.vy_m_s[k]), 0.0), float(refs.heading_rad[k]))

    def status(self, m: Mission) -> ProtectionStatus:
        cfg = self.config
        c = m.convoy.position
        covered = any(u.tel is not None and u.tel.in_air and u.link_ok
                      and u.tel.position.distance_xy_m(c) <= cfg.camera_radius_m
                      for u in m.uavs.values())
        slots: list[ProtectionSlot] = []
        s = self.schedule
        if s is not None and self.ids:
            offsets = s.entry_offsets_s if isinstance(s, StaticSchedule) else s.meeting_offsets_s
            refs = self._sample(m)
            for k, uid in enumerate(self.ids):
                tel = m.uavs[uid].tel
                found = escort_circle(m, uid)
                circle = found[0] if found is not None else None
                slots.append(ProtectionSlot(
                    uav_id=uid, phase_s=float(offsets[k]),
                    reference=EnuPoint(float(refs.x_m[k]), float(refs.y_m[k]),
                                       m.uavs[uid].layer_alt_m),
                    in_convoy_circle=bool(tel and tel.position.distance_xy_m(c)
                                          <= cfg.camera_radius_m),
                    orbit_center=None if circle is None else EnuPoint(
                        circle.center_x_m, circle.center_y_m, m.uavs[uid].layer_alt_m),
                    orbit_radius_m=None if circle is None else circle.radius_m,
                    orbit_clockwise=None if circle is None else circle.turn == Turn.RIGHT))
        return ProtectionStatus(
            mode=self.mode, team_needed=self.team_needed, team_present=len(self.ids),
            covered_now=covered, period_s=self.period_s, slots=tuple(slots),
            camera_radius_m=cfg.camera_radius_m, turn_radius_m=cfg.turn_radius_m,
        )
