"""One simulated vehicle as a MAVLink endpoint: sockets, parsing, dispatch, streams, state.

A :class:`SimVehicle` speaks the ardupilotmega dialect as ArduPilot 4.x does, on its own TCP
server and UDP socket (:mod:`sitl.transport`).  It does nothing until its first client connects
(real SITL waits for a TCP client the same way), then boots: ``time_boot_ms`` counts simulated
time from that moment, and for ``position_delay_s`` it has no position (GPS without fix, failing
pre-arm checks).  The world (:mod:`sitl.world`) steps it with the shared simulated clock; the
vehicle type's behaviour (:mod:`sitl.modes`, :mod:`sitl.copter`, ...) turns modes, commands and
missions into targets for the pure physics (:mod:`sitl.physics`).

Every channel (a TCP client on SERIAL0/1/2, the UDP peer) has its own stream rates, as
ArduPilot's per-serial-port ``SRn_*`` rates: a REQUEST_DATA_STREAM or SET_MESSAGE_INTERVAL
changes the rates of the channel it came on, and replies (COMMAND_ACK, PARAM_VALUE, MISSION_*)
go to the asking channel only; STATUSTEXT goes to every channel.

Incoming messages addressed to another system (or to a component other than the autopilot) are
ignored; a message that cannot be parsed, or a handler that fails on odd values, is logged and
dropped, never allowed to end the vehicle.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.battery import CELL_FULL_V, Battery
from sitl.failsafes import Failsafes, battery_params
from sitl.frame import LocalOrigin
from sitl.ftp import on_file_transfer_protocol
from sitl.guided_item import fly_here
from sitl.mission import MissionStore
from sitl.modes import Command, behaviour_for
from sitl.params import ParamTable, common_params
from sitl.spec import Home, VehicleSpec
from sitl.telemetry import ALL_STREAMED, SENDERS, STREAM_GROUPS
from sitl.transport import LinkFaults, VehicleTransport
from sitl.vehicle_commands import COMMON_COMMANDS, position_target

log = logging.getLogger(__name__)

HEARTBEAT_INTERVAL_S = 1.0
MAX_HELD_PACKETS = 10_000  # what a frozen vehicle keeps of what it is sent


@dataclass(frozen=True)
class VehicleConfig:
    tcp_port: int
    udp_port: int | None
    host: str = "127.0.0.1"
    position_delay_s: float = 5.0  # simulated seconds without position after boot
    wait_for_client: bool = True  # like real SITL: nothing runs before the first client
    start_on_udp: bool = True  # a UDP datagram also counts as the first client


class _Fanout:
    """The file-like object pymavlink writes packed messages to."""

    def __init__(self, vehicle: SimVehicle) -> None:
        self._vehicle = vehicle

    def write(self, data: bytes) -> None:
        v = self._vehicle
        if v.reply_channel is None:
            v.transport.send(data)
        else:
            v.transport.send_to(v.reply_channel, data)


class SimVehicle:
    def __init__(self, spec: VehicleSpec, home: Home, config: VehicleConfig,
                 faults: LinkFaults | None = None) -> None:
        self.spec, self.config = spec, config
        self.sysid = spec.sysid
        self.behaviour = behaviour_for(spec.type)
        self.origin = LocalOrigin(home.lat_deg, home.lon_deg, home.alt_m)
        heading_rad = math.radians(90.0 - home.heading_deg)
        self.state = physics.State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, heading_rad)
        self.phys: physics.VehicleParams = self.behaviour.default_physics()
        full_v = CELL_FULL_V * self.behaviour.battery_cells
        defs = common_params(self.sysid) | battery_params(full_v) | self.behaviour.param_defs()
        self.failsafes = Failsafes()
        self.params = ParamTable(defs, self._param_changed)
        self.battery = Battery(self.params["BATT_CAPACITY"], self.behaviour.battery_cells)
        self.phys = self.behaviour.physics_from_params(self.phys, self.params)
        self.mission = MissionStore()
        self.mav = mav.MAVLink(_Fanout(self), srcSystem=self.sysid, srcComponent=1)
        self.faults = faults or LinkFaults()
        self.transport = VehicleTransport(
            config.host, config.tcp_port, config.udp_port, self.receive, self.faults,
            self._first_client, self._channel_closed, config.start_on_udp,
        )
        self._parsers: dict[object, mav.MAVLink] = {}
        self.world_now_s = 0.0
        self.boot_s = 0.0
        self.started = False
        self.crashed = False
        self.frozen = False  # the freeze switch (SIGSTOP of a real instance)
        self._held_input: list[tuple[object, bytes]] = []  # what came while frozen
        self.armed = False
        self.mode = self.behaviour.initial_mode
        self.home_set = False
        self.home_locked = False
        self.home_x_m = self.home_y_m = self.home_alt_m = 0.0
        # the rates a new channel starts with; each channel's own, once it has talked
        self.default_intervals: dict[int, float] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: HEARTBEAT_INTERVAL_S}
        self._streams: dict[object, dict[int, float]] = {}
        self._due: dict[tuple[object, int], float] = {}
        self.reply_channel: object | None = None  # where self.mav writes (None: every channel)
        self._param_channel: object | None = None
        self.mission_channel: object | None = None
        self.after_ack: list[Callable[[], object]] = []
        for msg_id in ALL_STREAMED:
            rate_hz = self.behaviour.default_stream_hz
            if rate_hz > 0:
                self.default_intervals[msg_id] = 1.0 / rate_hz
        if not config.wait_for_client:
            self._first_client()

    # -- lifecycle ----------------------------------------------------------------------------

    async def start(self) -> None:
        await self.transport.start()

    async def aclose(self) -> None:
        await self.transport.aclose()

    def _first_client(self) -> None:
        if not self.started:
            self.started = True
            self.boot_s = self.world_now_s
            log.info("sysid %d (%s) booted", self.sysid, self.spec.type.value)

    def freeze(self) -> None:
        self.frozen = True

    def thaw(self) -> None:
        """Go on: the clock from where it stopped (boot moves by the time frozen), then what
        was sent meanwhile, in order, as a stopped process reads its socket buffers."""
        if not self.frozen:
            return
        self.frozen = False
        held, self._held_input = self._held_input, []
        for channel, data in held:
            self.receive(channel, data)

    def _channel_closed(self, channel: object) -> None:
        self._parsers.pop(channel, None)
        self._streams.pop(channel, None)
        for key in [k for k in self._due if k[0] is channel]:
            del self._due[key]

    @property
    def tcp_port(self) -> int:
        """The TCP port this vehicle listens on (known once started, if 0 was configured)."""
        return self.transport.tcp_port

    @property
    def udp_port(self) -> int | None:
        return self.transport.udp_port

    # -- what the telemetry needs -------------------------------------------------------------

    @property
    def now_s(self) -> float:
        """Simulated seconds since boot."""
        return self.world_now_s - self.boot_s

    @property
    def time_boot_ms(self) -> int:
        return int(self.now_s * 1000) & 0xFFFFFFFF

    @property
    def position_ok(self) -> bool:
        return self.has_origin and not self.failsafes.position_lost(self.now_s)

    @property
    def has_origin(self) -> bool:
        """The EKF has had a position: GLOBAL_POSITION_INT carries its estimate from then on,
        also once the position is lost (ArduPilot sends the last one it has, not 0, 0)."""
        return self.started and self.now_s >= self.config.position_delay_s

    @property
    def position_deg(self) -> tuple[float, float]:
        return self.origin.to_geo(self.state.x_m, self.state.y_m)

    @property
    def altitude_amsl_m(self) -> float:
        return self.origin.alt_m + self.state.alt_m

    @property
    def relative_alt_m(self) -> float:
        return self.state.alt_m - self.home_alt_m

    def statustext(self, severity: int, text: str) -> None:
        """To every channel, as ArduPilot's ``send_text``."""
        asking, self.reply_channel = self.reply_channel, None
        try:
            self.mav.statustext_send(severity, text.encode()[:50])
        finally:
            self.reply_channel = asking

    def send_now(self, msg_id: int) -> bool:
        sender = SENDERS.get(msg_id)
        if sender is None:
            return False
        sender(self)
        return True

    def set_home_here(self) -> None:
        self.home_x_m, self.home_y_m = self.state.x_m, self.state.y_m
        self.home_alt_m = self.state.alt_m
        self.home_set = True
        self.send_now(mav.MAVLINK_MSG_ID_HOME_POSITION)
        self.send_now(mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)

    @property
    def intervals(self) -> dict[int, float]:
        """The stream intervals of the channel being answered (the defaults outside a reply)."""
        if self.reply_channel is None:
            return self.default_intervals
        return self._streams.setdefault(self.reply_channel, dict(self.default_intervals))

    def set_interval(self, msg_id: int, interval_s: float | None) -> None:
        """Stream ``msg_id`` every ``interval_s`` simulated seconds (None or <= 0: stop) on the
        channel being answered; outside a reply, on every channel and for new ones."""
        if self.reply_channel is None:
            targets = [self.default_intervals, *self._streams.values()]
        else:
            targets = [self.intervals]
        for intervals in targets:
            if interval_s is None or interval_s <= 0:
                intervals.pop(msg_id, None)
            else:
                intervals[msg_id] = max(interval_s, 0.02)
        for key in [k for k in self._due if k[1] == msg_id and
                    (self.reply_channel is None or k[0] is self.reply_channel)]:
            del self._due[key]

    def set_stream_group(self, stream_id: int, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM: every message of that ArduPilot stream group at rate_hz."""
        all_groups = stream_id == mav.MAV_DATA_STREAM_ALL
        ids = ALL_STREAMED if all_groups else STREAM_GROUPS.get(stream_id, ())
        for msg_id in ids:
            self.set_interval(msg_id, 1.0 / rate_hz if rate_hz > 0 else None)

    # -- the simulation step ------------------------------------------------------------------

    def step(self, world_now_s: float, dt_s: float) -> None:
        """Advance by ``dt_s`` simulated seconds (called by the world for every vehicle)."""
        if self.frozen:
            if self.started:
                self.boot_s += world_now_s - self.world_now_s  # its clock stands still
            self.world_now_s = world_now_s
            return
        self.world_now_s = world_now_s
        if not self.started or self.crashed:
            return
        if not self.home_set and self.position_ok:
            self.set_home_here()
            self.statustext(mav.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
        target = self.behaviour.target(self)
        self.state = physics.step(self.phys, self.state, target, dt_s)
        self.battery.update(self.state.energy_used_j, physics.energy_rate_w(self.phys, self.state))
        self.behaviour.after_step(self)
        self.failsafes.step(self)
        # each channel at its own rates (with no channel at all, the defaults are still encoded)
        for channel in self.transport.channels() or [None]:
            intervals = self._streams.get(channel) if channel is not None else None
            if intervals is None:
                intervals = self.default_intervals if channel is None else \
                    self._streams.setdefault(channel, dict(self.default_intervals))
            self.reply_channel = channel
            try:
                for msg_id, interval_s in intervals.items():
                    key = (channel, msg_id)
                    due = self._due.get(key, world_now_s)
                    if due <= world_now_s:
                        SENDERS[msg_id](self)
                        due += interval_s
                        self._due[key] = due if due > world_now_s else world_now_s + interval_s
            finally:
                self.reply_channel = None

    def tick(self) -> None:
        """Once per world tick (wall-clock paced work: paced parameter lists, mission retries),
        each to the channel that asked for it."""
        if self.started and not self.crashed and not self.frozen:
            try:
                self.reply_channel = self._param_channel
                self.params.send_pending(self.mav)
                self.reply_channel = self.mission_channel
                self.mission.tick(self)
            finally:
                self.reply_channel = None

    def _param_changed(self, name: str, value: float) -> None:
        if name == "BATT_CAPACITY" and value > 0:
            self.battery.capacity_mah = value
        if name == "SIM_BATT_VOLTAGE":
            if value <= 0:
                raise ValueError("SIM_BATT_VOLTAGE must be positive")
            self.battery.full_v = value
        self.phys = self.behaviour.physics_from_params(self.phys, self.params)

    # -- receiving ----------------------------------------------------------------------------

    def receive(self, channel: object, data: bytes) -> None:
        if self.frozen:
            if len(self._held_input) < MAX_HELD_PACKETS:  # a full socket buffer drops the rest
                self._held_input.append((channel, data))
            return
        if not self.started or self.crashed:
            return
        parser = self._parsers.get(channel)
        if parser is None:
            parser = mav.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            parser.robust_parsing = True
            self._parsers[channel] = parser
        try:
            messages = parser.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some corrupt input even when robust
            log.debug("sysid %d: unparsable input dropped: %s", self.sysid, exc)
            return
        for msg in messages:
            if not self.faults.passes_in():
                continue
            self.reply_channel = channel
            try:
                self._dispatch(msg)
            except Exception:
                log.exception("sysid %d: message %s dropped", self.sysid, msg.get_type())
            finally:
                self.reply_channel = None

    def _addressed_to_me(self, msg: mav.MAVLink_message) -> bool:
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.sysid) and target_component in (0, 1)

    def _dispatch(self, msg: mav.MAVLink_message) -> None:
        mtype = msg.get_type()
        handler = self._HANDLERS.get(mtype)
        if handler is None or not self._addressed_to_me(msg):
            return
        handler(self, msg)

    def _on_command_long(self, msg: mav.MAVLink_command_long_message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        # ArduPilot reads a COMMAND_LONG location as relative to home
        self._on_command(msg, Command(msg.command, p, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, False))

    def _on_command_int(self, msg: mav.MAVLink_command_int_message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7, msg.z)
        self._on_command(msg, Command(msg.command, p, msg.frame, True))

    def _on_command(self, msg: mav.MAVLink_message, cmd: Command) -> None:
        if self.faults.deny_commands:  # the deny-all fault switch: refuse, change nothing
            self.mav.command_ack_send(cmd.command, mav.MAV_RESULT_DENIED, 0, 0,
                                      msg.get_srcSystem(), msg.get_srcComponent())
            return
        common = COMMON_COMMANDS.get(cmd.command)
        try:
            if common is not None:
                result = common(self, cmd)
            else:
                result = self.behaviour.handle_command(self, cmd)
        except ValueError as exc:  # a target the physics refuses (e.g. an infinite altitude)
            log.debug("sysid %d: command %d refused: %s", self.sysid, cmd.command, exc)
            result = mav.MAV_RESULT_DENIED
        except Exception:
            log.exception("sysid %d: command %d failed", self.sysid, cmd.command)
            result = mav.MAV_RESULT_FAILED
        self.mav.command_ack_send(cmd.command, result, 0, 0, msg.get_srcSystem(),
                                  msg.get_srcComponent())
        actions, self.after_ack = self.after_ack, []
        for action in actions:
            action()

    def _on_set_mode(self, msg: mav.MAVLink_set_mode_message) -> None:
        if msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.behaviour.set_mode(self, msg.custom_mode)

    def _on_position_target(self, msg: mav.MAVLink_message) -> None:
        target = position_target(self, msg)
        if target is not None:
            self.behaviour.on_position_target(self, target)

    def _on_timesync(self, msg: mav.MAVLink_timesync_message) -> None:
        if msg.tc1 == 0:
            self.mav.timesync_send(int(self.now_s * 1e9), msg.ts1)

    def _on_request_data_stream(self, msg: mav.MAVLink_request_data_stream_message) -> None:
        rate_hz = msg.req_message_rate if msg.start_stop else 0
        self.set_stream_group(msg.req_stream_id, float(rate_hz))

    def _on_param_request_list(self, msg: mav.MAVLink_message) -> None:
        self._param_channel = self.reply_channel
        self.params.request_list()

    def _on_param_request_read(self, msg: mav.MAVLink_param_request_read_message) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        self.params.read(self.mav, name.rstrip("\x00"), msg.param_index)

    def _on_param_set(self, msg: mav.MAVLink_param_set_message) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        self.params.handle_set(self.mav, name.rstrip("\x00"), float(msg.param_value))

    def _on_mission_set_current(self, msg: mav.MAVLink_mission_set_current_message) -> None:
        if not self.mission.set_current(self, msg.seq):
            self.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _on_mission_item(self, msg: Any, is_int: bool) -> None:
        if msg.current in (2, 3) and getattr(msg, "mission_type", 0) == 0:
            fly_here(self, msg, is_int)  # the guided "fly here", not a mission upload
        else:
            self.mission.on_item(self, msg, is_int)

    def _mission_from_here(self, handler: Callable[[SimVehicle, Any], None], msg: Any) -> None:
        self.mission_channel = self.reply_channel  # its retries go where the transfer is
        handler(self, msg)

    _HANDLERS: ClassVar[dict[str, Callable[[SimVehicle, Any], None]]] = {
        "COMMAND_LONG": _on_command_long,
        "COMMAND_INT": _on_command_int,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_position_target,
        "SET_POSITION_TARGET_GLOBAL_INT": _on_position_target,
        "TIMESYNC": _on_timesync,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_COUNT": lambda v, m: v._mission_from_here(v.mission.on_count, m),
        "MISSION_ITEM_INT": lambda v, m: v._on_mission_item(m, True),
        "MISSION_ITEM": lambda v, m: v._on_mission_item(m, False),
        "FILE_TRANSFER_PROTOCOL": on_file_transfer_protocol,
        "MISSION_REQUEST_LIST": lambda v, m: v._mission_from_here(v.mission.on_request_list, m),
        "MISSION_REQUEST_INT": lambda v, m: v.mission.on_request(v, m, True),
        "MISSION_REQUEST": lambda v, m: v.mission.on_request(v, m, False),
        "MISSION_CLEAR_ALL": lambda v, m: v.mission.on_clear_all(v, m),
        "MISSION_SET_CURRENT": _on_mission_set_current,
    }
