"""MAVSDK's own log lines, with a repeating one summarised.

A link whose peer is gone makes MAVSDK say the same thing dozens of times a second ("Sending
message failed", "Connect error: Connection refused") for as long as it lasts.
:class:`RepeatSummary` lets the first one through as it comes, then one line per
``interval_s`` with how many more came, and one line when it has not come for ``quiet_s``
(how many in all, over how long).  A line that does not repeat passes unchanged, so nothing
that matters is hidden.  Time is passed in (``now_s``, any monotonic clock): the class is pure
and thread-safe (MAVSDK calls its log callback from its own threads).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

SUMMARY_INTERVAL_S = 10.0
QUIET_S = 5.0

Record = tuple[int, str]  # (logging level, message)


@dataclass
class _Burst:
    first_s: float
    last_s: float
    reported_s: float  # when the last line about it went out
    total: int = 1
    since_report: int = 0


class RepeatSummary:
    def __init__(self, interval_s: float = SUMMARY_INTERVAL_S, quiet_s: float = QUIET_S) -> None:
        if not (interval_s > 0 and quiet_s > 0):
            raise ValueError("the summary's interval and quiet time must be positive")
        self.interval_s = interval_s
        self.quiet_s = quiet_s
        self._bursts: dict[Record, _Burst] = {}
        self._lock = threading.Lock()

    def feed(self, level: int, message: str, now_s: float) -> list[Record]:
        """One line from MAVSDK: what to log now (it, a count of its repeats, or nothing)."""
        key = (level, message)
        with self._lock:
            out = self._ended(now_s)
            burst = self._bursts.get(key)
            if burst is None:
                self._bursts[key] = _Burst(now_s, now_s, now_s)
                out.append(key)
                return out
            burst.last_s = now_s
            burst.total += 1
            burst.since_report += 1
            if now_s - burst.reported_s >= self.interval_s:
                out.append((level, f"{message} (MAVSDK said it {burst.since_report} more times "
                                   f"in the last {now_s - burst.reported_s:.0f} s; it goes on)"))
                burst.reported_s, burst.since_report = now_s, 0
            return out

    def flush(self, now_s: float, *, everything: bool = False) -> list[Record]:
        """Lines for repeats that have ended (not said for ``quiet_s``; all when ``everything``)."""
        with self._lock:
            return self._ended(now_s, everything)

    def _ended(self, now_s: float, everything: bool = False) -> list[Record]:
        out: list[Record] = []
        for key, burst in list(self._bursts.items()):
            if not everything and now_s - burst.last_s < self.quiet_s:
                continue
            del self._bursts[key]
            if burst.total > 1:
                level, message = key
                out.append((level, f"{message} (stopped: MAVSDK said it {burst.total} times "
                                   f"over {burst.last_s - burst.first_s:.0f} s)"))
        return out
