"""Telemetry logs: every vehicle's MAVLink traffic, in and out, as a ``.tlog`` per vehicle.

The ``.tlog`` format of QGroundControl and MAVProxy (read by pymavlink, MAVExplorer): each
MAVLink packet preceded by its arrival time, an 8-byte big-endian count of microseconds since
1970.  :class:`TlogRecorder` subscribes to MAVSDK's message interception (its C API's
``mavsdk_subscribe_incoming_messages_json`` / ``..._outgoing_...``: the Python wrapper does not
expose them), which hands over every message MAVSDK receives or sends, decoded to JSON; each is
packed again as MAVLink 2 with pymavlink (its system and component id as received; the sequence
number is the log's own) and written to the file of its vehicle: incoming by the sender's system
id, outgoing by the target system (MAVSDK's broadcasts, such as its own heartbeat, are not
logged).  Files are ``sysid-<N>-<UTC start>.tlog`` in one folder; one that reaches ``max_bytes``
is closed and a new one started, and only the newest ``keep`` files of a vehicle are kept (a
long ``gcs serve`` session does not fill the disk).

The tap (:class:`MessageTap`) also feeds the forward endpoints
(:mod:`gcs.vehicles.mavsdk_forward`).  Its callbacks run on MAVSDK's threads; a lock keeps the
files whole.  A message pymavlink cannot pack (a dialect mismatch) is counted in
:attr:`MessageTap.dropped`, not raised.
"""

from __future__ import annotations

import ctypes
import json
import logging
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import InputError

logger = logging.getLogger(__name__)

DEFAULT_MAX_BYTES = 100 * 1024 * 1024
DEFAULT_KEEP = 10
_BY_NAME: dict[str, Any] = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}


class _Message(ctypes.Structure):
    """``mavsdk_message_t`` of MAVSDK's C API (mavsdk.h)."""

    _fields_ = [
        ("message_name", ctypes.c_char_p),
        ("system_id", ctypes.c_uint32),
        ("component_id", ctypes.c_uint32),
        ("target_system_id", ctypes.c_uint32),
        ("target_component_id", ctypes.c_uint32),
        ("fields_json", ctypes.c_char_p),
    ]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, _Message, ctypes.c_void_p)


Sink = Callable[[bool, int, str, bytes], None]  # outgoing?, vehicle sysid, name, packet


class MessageTap:
    """Every message MAVSDK receives or sends, packed once, handed to each sink (on MAVSDK's
    threads: a sink must be quick and thread-safe)."""

    def __init__(self, sinks: list[Sink]) -> None:
        self.sinks = sinks
        self.dropped = 0
        self._lock = threading.Lock()
        self._mav = mavlink.MAVLink(None)
        self._subscriptions: list[tuple[Callable[..., None], Any]] = []
        self._callbacks: list[Any] = []
        self._handle: Any = None

    def attach(self, sdk: Any) -> None:
        """Subscribe to the messages of ``sdk`` (a ``mavsdk.mavsdk.Mavsdk``, the ctypes one)."""
        lib, self._handle = sdk._lib, sdk._handle
        for name, outgoing in (("incoming", False), ("outgoing", True)):
            subscribe = getattr(lib, f"mavsdk_subscribe_{name}_messages_json")
            unsubscribe = getattr(lib, f"mavsdk_unsubscribe_{name}_messages_json")
            subscribe.argtypes = [ctypes.c_void_p, _CALLBACK, ctypes.c_void_p]
            subscribe.restype = ctypes.c_void_p
            unsubscribe.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            unsubscribe.restype = None
            callback = _CALLBACK(self._outgoing if outgoing else self._incoming)
            self._callbacks.append(callback)  # kept alive while subscribed
            self._subscriptions.append((unsubscribe, subscribe(self._handle, callback, None)))

    def detach(self) -> None:
        for unsubscribe, sub in self._subscriptions:
            unsubscribe(self._handle, sub)
        self._subscriptions.clear()

    def _incoming(self, msg: _Message, _user: Any) -> int:
        self.handle(False, msg.system_id, msg.system_id, msg.component_id, msg.message_name,
                    msg.fields_json)
        return 1  # keep the message

    def _outgoing(self, msg: _Message, _user: Any) -> int:
        if msg.target_system_id:  # MAVSDK's broadcasts (its heartbeat) belong to no vehicle
            self.handle(True, msg.target_system_id, msg.system_id, msg.component_id,
                        msg.message_name, msg.fields_json)
        return 1

    def handle(self, outgoing: bool, vehicle_sysid: int, src_system: int, src_component: int,
               name_b: bytes | None, fields_b: bytes | None) -> None:
        with self._lock:
            try:
                name = (name_b or b"").decode()
                packet = pack(self._mav, name, json.loads(fields_b or b"{}"), src_system,
                              src_component)
            except Exception as exc:  # a message this dialect cannot pack: counted, not raised
                self.dropped += 1
                if self.dropped == 1:
                    logger.warning("a MAVLink message could not be packed for the .tlog or the "
                                   "forward endpoints (%s); later ones are counted only", exc)
                return
            for sink in self.sinks:
                sink(outgoing, vehicle_sysid, name, packet)


def pack(mav: Any, name: str, fields: dict[str, Any], sysid: int, compid: int) -> bytes:
    """One message from MAVSDK's JSON, packed as MAVLink 2 from ``sysid``/``compid``."""
    cls = _BY_NAME[name]
    args = []
    for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        value = fields.get(fname, 0)
        if ftype == "char" and isinstance(value, str):
            value = value.encode()
        args.append(value)
    msg = cls(*args)
    mav.srcSystem, mav.srcComponent = sysid, compid
    packed: bytes = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return packed


@dataclass
class _File:
    path: Path
    handle: IO[bytes]
    size: int = 0


@dataclass
class TlogRecorder:
    """Writes one rotating ``.tlog`` per vehicle into ``folder`` (a :class:`MessageTap` sink)."""

    folder: Path
    max_bytes: int = DEFAULT_MAX_BYTES
    keep: int = DEFAULT_KEEP
    clock: Callable[[], float] = time.time
    written: dict[int, dict[str, int]] = field(default_factory=dict)  # sysid -> name -> count
    _files: dict[int, _File] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.max_bytes < 1024:
            raise InputError(f"a .tlog size limit of {self.max_bytes} bytes is too small; give "
                             "at least 1024")
        if self.keep < 1:
            raise InputError("keep at least one .tlog per vehicle")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the telemetry log folder {self.folder}: "
                             f"{exc.strerror}") from exc

    def __call__(self, outgoing: bool, vehicle_sysid: int, name: str, packet: bytes) -> None:
        """Append ``packet``, timestamped, to ``vehicle_sysid``'s log (under the tap's lock)."""
        stamped = struct.pack(">Q", int(self.clock() * 1e6)) + packet
        f = self._file(vehicle_sysid, len(stamped))
        f.handle.write(stamped)
        f.size += len(stamped)
        counts = self.written.setdefault(vehicle_sysid, {})
        counts[name] = counts.get(name, 0) + 1

    def close(self) -> None:
        for f in self._files.values():
            f.handle.close()
        self._files.clear()

    def _file(self, sysid: int, adding: int) -> _File:
        f = self._files.get(sysid)
        if f is not None and f.size + adding <= self.max_bytes:
            return f
        if f is not None:
            f.handle.close()
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(self.clock()))
        path = self.folder / f"sysid-{sysid}-{stamp}.tlog"
        n = 1
        while path.exists():  # rotated within the same second
            path = self.folder / f"sysid-{sysid}-{stamp}-{n}.tlog"
            n += 1
        f = self._files[sysid] = _File(path, open(path, "wb"))  # noqa: SIM115 (kept open)
        old = sorted(self.folder.glob(f"sysid-{sysid}-*.tlog"), key=lambda p: p.stat().st_mtime)
        for stale in old[:-self.keep]:
            if stale != path:
                stale.unlink(missing_ok=True)
        return f

    def paths(self) -> list[Path]:
        return sorted(self.folder.glob("sysid-*.tlog"))
