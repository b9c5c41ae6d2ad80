"""The station's snapshot serialised once per control-loop tick and shared by every reader.

``GET /api/snapshot``, ``GET /api/fleet`` and every WebSocket subscriber read the same bytes
until the station publishes a new snapshot (:attr:`gcs.api.bridge.StationBridge.version`: each
tick and each write, so a client reads its own write; :meth:`invalidate`, called by
:class:`gcs.api.shedding.LoadShedder` when a write finishes, renews it too).  Built on the
API's thread from the snapshot the station's thread published.  Under load, N readers per tick
cost one conversion to WGS84 and one ``json.dumps``, not N.
"""

from __future__ import annotations

import json
import time
from typing import Any

from gcs.api.views import SnapshotView
from gcs.station.facade import MissionFacade


def dumps(content: Any) -> bytes:
    """Compact, strict JSON (no Infinity / NaN tokens), as every answer of the API."""
    return json.dumps(content, separators=(",", ":"), allow_nan=False).encode()


class SnapshotCache:
    def __init__(self, facade: MissionFacade, view: SnapshotView) -> None:
        self.facade = facade
        self.view = view
        self._writes = 0
        self._key: tuple[int, int] | None = None
        self._data: dict[str, Any] = {}
        self._bytes: dict[str, bytes] = {}
        self.builds = 0  # how many snapshots were serialised (tests, diagnostics)

    def invalidate(self) -> None:
        self._writes += 1

    def _current(self) -> None:
        ticks = getattr(self.facade, "version", None)  # the bridge's: every tick and write
        if not isinstance(ticks, int):
            ticks = getattr(self.facade, "ticks", None)  # the Station's tick counter
        if not isinstance(ticks, int):  # another facade: renew at the control loop's 10 Hz
            ticks = int(time.monotonic() * 10)
        key = (ticks, self._writes)
        if key != self._key:
            self._data = self.view.snapshot(self.facade.snapshot())
            self._bytes = {}
            self._key = key
            self.builds += 1

    def _get(self, part: str) -> bytes:
        self._current()
        out = self._bytes.get(part)
        if out is None:
            if part == "snapshot":
                out = dumps(self._data)
            elif part == "fleet":
                out = dumps(self._data["uavs"])
            else:  # the stream's message wraps the same snapshot bytes
                out = b'{"type":"snapshot","data":' + self._get("snapshot") + b"}"
            self._bytes[part] = out
        return out

    def snapshot_json(self) -> bytes:
        """``GET /api/snapshot``'s body."""
        return self._get("snapshot")

    def fleet_json(self) -> bytes:
        """``GET /api/fleet``'s body."""
        return self._get("fleet")

    def message(self) -> str:
        """The stream's ``{"type": "snapshot", "data": ...}`` text frame."""
        return self._get("message").decode()
