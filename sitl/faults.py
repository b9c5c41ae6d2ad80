"""Fault switches as text, for the command line and the launcher's console.

One fault is ``KIND:SYSID[:ARG...][@T]``; ``@T`` schedules it at simulated time T seconds (else it
applies at once)::

    drop:2            vehicle 2 goes silent and deaf        restore:2     its link comes back
    loss:2:20[:5]     drop 20 % of packets to it (and 5 % of those it sends; default the same)
    latency:2:0.3     delay its packets by 0.3 s each way   crash:2       vehicle 2's task ends
    battery:1@120     vehicle 1's battery fails at t = 120 s
    deny:2            vehicle 2 answers every command DENIED  allow:2   it obeys again
    freeze:2          vehicle 2's process stops (SIGSTOP)     thaw:2    it goes on (SIGCONT)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sitl.world import World

_KINDS: dict[str, tuple[int, Callable[[World, int, list[float]], None]]] = {
    "drop": (0, lambda w, s, a: w.drop_link(s)),
    "restore": (0, lambda w, s, a: w.restore_link(s)),
    "loss": (1, lambda w, s, a: w.set_packet_loss(s, a[0], a[1] if len(a) > 1 else None)),
    "latency": (1, lambda w, s, a: w.set_latency(s, a[0])),
    "crash": (0, lambda w, s, a: w.crash(s)),
    "deny": (0, lambda w, s, a: w.deny_commands(s, True)),
    "allow": (0, lambda w, s, a: w.deny_commands(s, False)),
    "battery": (0, lambda w, s, a: w.fail_battery(s)),
    "freeze": (0, lambda w, s, a: w.freeze(s)),
    "thaw": (0, lambda w, s, a: w.thaw(s)),
}


@dataclass(frozen=True)
class Fault:
    kind: str
    sysid: int
    args: tuple[float, ...] = ()
    at_s: float | None = None  # simulated time; None: now

    def apply(self, world: World) -> None:
        _KINDS[self.kind][1](world, self.sysid, list(self.args))


def parse_fault(text: str) -> Fault:
    """Parse ``KIND:SYSID[:ARG...][@T]``; ValueError with a one-sentence reason otherwise."""
    body, _, at_text = text.strip().partition("@")
    parts = [p.strip() for p in body.split(":")]
    kind = parts[0].lower()
    if kind not in _KINDS:
        raise ValueError(f"unknown fault {kind!r}: use one of {', '.join(_KINDS)}")
    n_args = _KINDS[kind][0]
    if not n_args + 2 <= len(parts) <= n_args + 3 or (n_args == 0 and len(parts) != 2):
        raise ValueError(f"fault {text!r} is not {kind}:SYSID{':VALUE' * n_args}[@T]")
    try:
        sysid = int(parts[1])
        args = tuple(float(p) for p in parts[2:])
        at_s = float(at_text) if at_text else None
    except ValueError:
        raise ValueError(f"fault {text!r} has a part that is not a number") from None
    if not 1 <= sysid <= 254:
        raise ValueError(f"system id {sysid} is not in 1..254")
    return Fault(kind, sysid, args, at_s)
