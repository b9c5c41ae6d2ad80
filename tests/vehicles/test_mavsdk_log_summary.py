"""MAVSDK's repeating log lines (a dead link's "Sending message failed", ~60 a second) are
summarised: the first as it comes, a count every interval while it lasts, one line when it ends;
a line that does not repeat is passed unchanged."""

from __future__ import annotations

import logging
import threading

import pytest

from gcs.vehicles import mavsdk_hub
from gcs.vehicles.mavsdk_log import RepeatSummary

E, W = logging.ERROR, logging.WARNING
SEND = "Sending message failed"


def test_a_burst_is_told_once_then_counted_then_ended() -> None:
    s = RepeatSummary(interval_s=10.0, quiet_s=5.0)
    out = []
    # 60 a second for 25 s
    for i in range(25 * 60):
        out += s.feed(E, SEND, i / 60)
    assert out[0] == (E, SEND)
    counts = out[1:]
    assert len(counts) == 2  # at 10 s and 20 s
    assert counts[0] == (E, f"{SEND} (MAVSDK said it 600 more times in the last 10 s; it goes on)")
    assert counts[1][1].startswith(f"{SEND} (MAVSDK said it 600 more times")
    assert s.flush(25.0 + 4.9) == []  # still within the quiet time
    assert s.flush(25.0 + 5.0) == [(E, f"{SEND} (stopped: MAVSDK said it 1500 times over 25 s)")]
    assert s.flush(100.0) == []
    # it starts again: told again as a new burst
    assert s.feed(E, SEND, 200.0) == [(E, SEND)]


def test_lines_that_do_not_repeat_pass_unchanged_and_say_no_end() -> None:
    s = RepeatSummary(interval_s=10.0, quiet_s=5.0)
    lines = [(W, "Heartbeats timed out"), (E, "Connect error: Connection refused"),
             (W, "Vehicle type changed")]
    out = []
    for t, (level, text) in enumerate(lines):
        out += s.feed(level, text, float(t))
    assert out == lines
    assert s.flush(1000.0) == []  # one of each: nothing to summarise


def test_two_bursts_are_counted_apart_and_an_ending_one_is_told_on_the_next_line() -> None:
    s = RepeatSummary(interval_s=10.0, quiet_s=5.0)
    refused = "Connect error: Connection refused"
    out = []
    for i in range(30):
        out += s.feed(E, SEND, i * 0.1)
        out += s.feed(E, refused, i * 0.1)
    assert out == [(E, SEND), (E, refused)]
    # only SEND goes on; REFUSED ends, which the next MAVSDK line of any kind reveals
    assert s.feed(E, SEND, 4.0) == [] and s.feed(E, SEND, 6.0) == []
    out = s.feed(E, SEND, 8.0)  # REFUSED's last was at 2.9 s
    assert out == [(E, f"{refused} (stopped: MAVSDK said it 30 times over 3 s)")]
    out = s.flush(9.0, everything=True)
    assert out == [(E, f"{SEND} (stopped: MAVSDK said it 33 times over 8 s)")]


def test_same_text_at_another_level_is_another_line() -> None:
    s = RepeatSummary()
    assert s.feed(W, SEND, 0.0) == [(W, SEND)]
    assert s.feed(E, SEND, 0.1) == [(E, SEND)]


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="positive"):
        RepeatSummary(interval_s=0.0)


def test_feeding_from_many_threads_counts_every_line() -> None:
    s = RepeatSummary(interval_s=1e9, quiet_s=1e9)

    def burst() -> None:
        for i in range(2000):
            s.feed(E, SEND, i * 1e-3)

    threads = [threading.Thread(target=burst) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert s.flush(0.0, everything=True) == [
        (E, f"{SEND} (stopped: MAVSDK said it 8000 times over 2 s)")]


def test_the_hub_routes_mavsdk_lines_through_the_summary(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
) -> None:
    """The callback MAVSDK calls: 500 identical ERROR lines become one line (the rest are told
    when the hub flushes), and an INFO line of MAVSDK's stays at DEBUG."""
    import mavsdk.logging as mavsdk_logging

    monkeypatch.setattr(mavsdk_hub, "_repeats", RepeatSummary())
    caplog.set_level(logging.DEBUG, logger="gcs.vehicles.mavsdk")
    for _ in range(500):
        assert mavsdk_hub._route_mavsdk_log(mavsdk_logging.LogLevel.ERROR, SEND, None, 0)
    mavsdk_hub._route_mavsdk_log(mavsdk_logging.LogLevel.INFO, "New system on: 127.0.0.1", None, 0)
    records = [(r.levelno, r.getMessage()) for r in caplog.records]
    assert records == [(E, SEND), (logging.DEBUG, "New system on: 127.0.0.1")]
    mavsdk_hub._flush_mavsdk_log(everything=True)
    last = caplog.records[-1]
    assert last.levelno == E and last.getMessage().startswith(
        f"{SEND} (stopped: MAVSDK said it 500 times over ")
