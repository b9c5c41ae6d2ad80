"""In-process simulated vehicles: the fast path for tests and Monte-Carlo runs.

:class:`SimulatedVehicle` implements :class:`gcs.vehicles.base.Vehicle` by stepping the
simulator's pure physics (:func:`sitl.physics.step`) on an injected clock owned by a
:class:`SimulatedWorld`; no sockets, no MAVLink, no wall clock.  The world is stepped by its
owner (``SimulatedWorld.step``), and every vehicle then offers one telemetry snapshot.

Fault switches (per vehicle, settable at any time): ``link_lost`` (no telemetry, commands raise
:class:`~gcs.errors.LinkLost`), ``stalled`` (the vehicle freezes: no telemetry, it stops moving
and commands raise :class:`~gcs.errors.VehicleTimeout`), ``deny_commands`` (commands raise
:class:`~gcs.errors.CommandRejected`), and :meth:`SimulatedVehicle.switch_mode_from_outside`
(another ground station or a pilot changes its mode: it holds where it is, and the next setpoint
is refused, as the MAVSDK driver refuses to take a vehicle back into GUIDED by itself).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Sequence

from gcs.errors import CommandRejected, ConnectionFailed, LinkLost, VehicleTimeout
from gcs.geo import EnuPoint
from gcs.vehicles.ardupilot import LAND_APPROACH_ALT_M, LAND_APPROACH_M  # its landing sequence
from gcs.vehicles.base import (
    FlightLimits,
    LoiterSetpoint,
    PositionVelocitySetpoint,
    Setpoint,
    Telemetry,
    VehicleKind,
)
from sitl import physics
from sitl.spec import VehicleType

WAYPOINT_ACCEPT_M = 2.0  # a rover's mission item counts as reached within this distance
AIRBORNE_FRACTION = 0.9  # take-off returns once this share of the altitude is reached
PHYSICS_DT_S = 0.02  # the built-in simulator's physics step (sitl.world: 50 Hz)
LAND_SHORT_M = 45.0  # ArduPlane touches down this far short of the land point (measured)


class SimulatedWorld:
    """The shared clock of a set of simulated vehicles."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.time_s = start_s
        self.vehicles: list[SimulatedVehicle] = []

    def add(self, vehicle: SimulatedVehicle) -> SimulatedVehicle:
        self.vehicles.append(vehicle)
        return vehicle

    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s`` in physics steps of at most :data:`PHYSICS_DT_S`, as the built-in
        simulator does: one 0.1 s Euler step per tick let a copter's position-plus-velocity
        tracking overshoot (a 9 m/s dash flew at 9.9 m/s), so fast and flown runs disagreed."""
        n = max(1, math.ceil(dt_s / PHYSICS_DT_S - 1e-9))
        start_s = self.time_s
        for i in range(1, n + 1):
            self.time_s = start_s + dt_s * i / n  # the last step ends at start + dt exactly
            for v in self.vehicles:
                v.step(dt_s / n, publish=i == n)


class SimulatedVehicle:
    """One vehicle in a :class:`SimulatedWorld`; positions in the mission frame."""

    def __init__(
        self,
        world: SimulatedWorld,
        vehicle_id: str,
        kind: VehicleKind,
        home: EnuPoint,
        *,
        heading_rad: float = 0.0,
        params: physics.VehicleParams | None = None,
        land_on_return: bool = False,
    ) -> None:
        self._world = world
        self._id = vehicle_id
        self._kind = kind
        self.home = home
        self.params = params or physics.default_params(VehicleType(kind.value))
        self.state = physics.parked_state(0.0, 0.0, heading_rad)
        self.target: physics.Target = physics.Idle()
        self.mode = "STABILIZE" if kind != VehicleKind.ROVER else "MANUAL"
        self.armed = False
        self.link_lost = False
        self.stalled = False
        self.deny_commands = False
        self._outside_mode = False  # see switch_mode_from_outside
        self._mission: list[EnuPoint] = []
        self._mission_speed_m_s: float | None = None
        self._mission_item = 0
        self._takeoff_alt_m: float | None = None
        # planes: a return lands (as ArduPlane's landing sequence, gcs.vehicles.ardupilot:
        # the approach point LAND_APPROACH_M south of home, then straight in northwards) or,
        # without it, loiters over home as ArduPlane's RTL does
        self.land_on_return = land_on_return
        self._landing_leg = 0  # 1: to the approach point, 2: the glide to home
        self._latest: asyncio.Queue[Telemetry] = asyncio.Queue(maxsize=1)
        self._airborne = asyncio.Event()
        self._closed = False
        world.add(self)

    # ---- the world's side ------------------------------------------------------------------

    def step(self, dt_s: float, publish: bool = True) -> None:
        if self.stalled or self._closed:
            return
        if self._kind == VehicleKind.ROVER and self.mode == "AUTO":
            self._advance_mission()
        self.state = physics.step(self.params, self.state, self.target, dt_s)
        if self._takeoff_alt_m is not None and (
            self.state.alt_m >= AIRBORNE_FRACTION * self._takeoff_alt_m
        ):
            self._airborne.set()
        if self._kind == VehicleKind.PLANE and self._landing_leg:
            self._plane_landing()
        elif self.mode == "RTL" and self._kind == VehicleKind.COPTER:
            if isinstance(self.target, physics.GoTo) and self._near_home():
                self.target = physics.Land()
            if self.state.on_ground:
                self.armed = False
        if publish and not self.link_lost:  # one telemetry snapshot per world step
            snap = self.snapshot()
            if self._latest.full():
                self._latest.get_nowait()
            self._latest.put_nowait(snap)

    def snapshot(self) -> Telemetry:
        s = self.state
        return Telemetry(
            vehicle_id=self._id,
            kind=self._kind,
            time_s=self._world.time_s,
            position=EnuPoint(self.home.x_m + s.x_m, self.home.y_m + s.y_m, s.alt_m),
            velocity_enu_m_s=(s.ve_m_s, s.vn_m_s, s.vu_m_s),
            heading_rad=s.heading_rad,
            armed=self.armed,
            in_air=not s.on_ground,
            mode=self.mode,
            link_ok=True,
            energy_used_wh=s.energy_used_j / 3600.0,
            mission_item=self._mission_item if self._kind == VehicleKind.ROVER else None,
        )

    def _advance_mission(self) -> None:
        while self._mission_item < len(self._mission):
            wp = self._local(self._mission[self._mission_item])
            if math.hypot(wp[0] - self.state.x_m, wp[1] - self.state.y_m) > WAYPOINT_ACCEPT_M:
                break
            self._mission_item += 1
        if self._mission_item < len(self._mission):
            wp = self._local(self._mission[self._mission_item])
            self.target = physics.GoTo(wp[0], wp[1], 0.0, self._mission_speed_m_s)
        else:
            self.mode = "HOLD"
            self.target = physics.Hold(self.state.x_m, self.state.y_m, 0.0)

    def _local(self, p: EnuPoint) -> tuple[float, float, float]:
        return p.x_m - self.home.x_m, p.y_m - self.home.y_m, p.z_m

    # ---- the Vehicle protocol ---------------------------------------------------------------

    @property
    def vehicle_id(self) -> str:
        return self._id

    @property
    def kind(self) -> VehicleKind:
        return self._kind

    def switch_mode_from_outside(self, mode: str) -> None:
        """Fault switch: somebody else switched the vehicle to ``mode`` (e.g. LOITER)."""
        self.mode = mode
        self._outside_mode = True
        s = self.state
        self.target = physics.Hold(s.x_m, s.y_m, s.alt_m)

    def _check(self, what: str) -> None:
        if self.link_lost:
            raise LinkLost(f"no link; cannot {what}", vehicle=self._id)
        if self.stalled:
            raise VehicleTimeout(f"did not answer the {what} command", vehicle=self._id)
        if self.deny_commands:
            raise CommandRejected(f"refused the {what} command (DENIED)", vehicle=self._id)

    async def connect(self, timeout_s: float) -> None:
        if self.link_lost or self.stalled:
            raise ConnectionFailed(
                f"no simulated vehicle answered within {timeout_s:g} s", vehicle=self._id
            )

    async def arm(self) -> None:
        self._check("arm")
        self.armed = True

    async def takeoff(self, altitude_m: float) -> None:
        self._check("take-off")
        if self._kind == VehicleKind.ROVER:
            return
        if not self.armed:
            raise CommandRejected("refused take-off: not armed", vehicle=self._id)
        self.mode, self._landing_leg = "GUIDED", 0
        self._takeoff_alt_m = altitude_m
        self._airborne.clear()
        self.target = physics.Takeoff(altitude_m)
        await self._airborne.wait()

    async def flight_limits(self) -> FlightLimits | None:
        """A plane's airspeed and bank limits (its physics' parameters); None otherwise."""
        p = self.params
        if not isinstance(p, physics.PlaneParams):
            return None
        return FlightLimits(p.airspeed_min_m_s, p.airspeed_max_m_s, p.bank_max_deg)

    async def follow(self, setpoint: Setpoint) -> None:
        self._check("setpoint")
        if self._outside_mode:
            self._outside_mode = False
            raise CommandRejected(f"not taking it back into GUIDED from {self.mode} (changed "
                                  "from outside)", vehicle=self._id)
        self.mode, self._landing_leg = "GUIDED", 0
        if isinstance(setpoint, PositionVelocitySetpoint):
            x, y, z = self._local(setpoint.position)
            ve, vn, vu = setpoint.velocity_enu_m_s
            ae, an, _au = setpoint.accel_enu_m_s2
            self.target = physics.PosVelTarget(x, y, z, ve, vn, vu, setpoint.heading_rad, ae, an)
        elif isinstance(setpoint, LoiterSetpoint):
            x, y, z = self._local(setpoint.center)
            self.target = physics.Loiter(
                x, y, z, setpoint.radius_m, setpoint.clockwise, setpoint.speed_m_s
            )

    async def upload_mission(self, waypoints: Sequence[EnuPoint], speed_m_s: float) -> None:
        self._check("mission upload")
        if not waypoints:
            raise CommandRejected("refused an empty mission", vehicle=self._id)
        self._mission = list(waypoints)
        self._mission_speed_m_s = speed_m_s
        self._mission_item = 0

    async def start_mission(self) -> None:
        self._check("mission start")
        self.armed = True
        self.mode = "AUTO"

    async def hold(self) -> None:
        self._check("hold")
        self.mode = "HOLD" if self._kind == VehicleKind.ROVER else "BRAKE"
        self._landing_leg = 0
        s = self.state
        self.target = physics.Hold(s.x_m, s.y_m, s.alt_m)

    async def return_to_launch(self) -> None:
        self._check("return-to-launch")
        self.mode = "RTL"
        if self._kind == VehicleKind.ROVER:
            self.target = physics.GoTo(0.0, 0.0, 0.0)
        elif self._kind == VehicleKind.PLANE and self.land_on_return:
            self.mode = "AUTO"
            self._landing_leg = 1
            self.target = physics.GoTo(0.0, -LAND_APPROACH_M, LAND_APPROACH_ALT_M)
        elif self._kind == VehicleKind.PLANE:  # RTL: circle over home
            assert isinstance(self.params, physics.PlaneParams)
            self.target = physics.Loiter(0.0, 0.0, max(self.state.alt_m, 30.0),
                                         self.params.loiter_radius_m)
        else:
            self.target = physics.Land() if self._near_home() else physics.GoTo(
                0.0, 0.0, max(self.state.alt_m, 15.0)
            )

    def _plane_landing(self) -> None:
        s = self.state
        if self._landing_leg == 1 and math.hypot(s.x_m, s.y_m + LAND_APPROACH_M) < 60.0:
            self._landing_leg = 2  # straight in to home, descending
        if self._landing_leg == 2 and not s.on_ground:
            if s.alt_m < 2.0:
                self.target = physics.Land()  # the flare
            elif not isinstance(self.target, physics.Land):
                # ArduPlane's glide slope: from the approach point to touch down about
                # LAND_SHORT_M short of the land point, at the approach airspeed (halfway
                # between AIRSPEED_MIN and AIRSPEED_CRUISE), as measured (docs/plane-sim.md)
                p = self.params
                assert isinstance(p, physics.PlaneParams)
                d = math.hypot(s.x_m, s.y_m)
                alt = LAND_APPROACH_ALT_M * max(d - LAND_SHORT_M, 0.0) / (
                    LAND_APPROACH_M - LAND_SHORT_M)
                speed = 0.5 * (p.airspeed_min_m_s + p.airspeed_cruise_m_s)
                self.target = physics.GoTo(0.0, 0.0, alt, speed)
        elif s.on_ground and math.hypot(s.ve_m_s, s.vn_m_s) < 0.5:
            self.armed, self._landing_leg = False, 0  # stopped: ArduPlane disarms

    def _near_home(self) -> bool:
        return math.hypot(self.state.x_m, self.state.y_m) < 1.0

    async def telemetry(self) -> AsyncIterator[Telemetry]:
        while not self._closed:
            yield await self._latest.get()

    async def aclose(self) -> None:
        self._closed = True
