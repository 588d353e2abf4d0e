"""Link faults on demand: what happens to an outgoing packet before the socket.

All times are simulated seconds (at ``--speedup 1`` the same as wall time).

* drop-out window ``[start, start + SIM_DROP_LEN)``: nothing is sent;
* ``SIM_LOSS_PCT``: each packet is dropped with that probability;
* ``SIM_LATENCY`` + uniform ``[0, SIM_JITTER]``: a packet leaves that much
  later, never before the packet queued ahead of it (a radio does not reorder);
* garbage bytes, NaN samples, link close and reboot are triggered by the
  server through :class:`FaultState` and fire once.
"""

from __future__ import annotations

import collections
import dataclasses
import random

__all__ = ["FaultState", "OutQueue"]


@dataclasses.dataclass
class FaultState:
    """Global fault switches, read live from the parameter table."""

    params: object
    rng: random.Random = dataclasses.field(default_factory=random.Random)
    drop_start: float | None = None
    link_closed_until: float | None = None
    reboot_silence_until: float | None = None
    dropped_loss: int = 0
    dropped_window: int = 0

    def in_drop_window(self, now: float) -> bool:
        if self.drop_start is None:
            return False
        return self.drop_start <= now < self.drop_start + self.params["SIM_DROP_LEN"]

    def silent(self, now: float) -> bool:
        """True while a reboot is in progress (the autopilot sends nothing)."""
        return self.reboot_silence_until is not None and now < self.reboot_silence_until

    def release_time(self, now: float, last_release: float) -> float | None:
        """When a packet queued at ``now`` goes out, or None if it is lost."""
        if self.in_drop_window(now):
            self.dropped_window += 1
            return None
        loss = self.params["SIM_LOSS_PCT"]
        if loss > 0.0 and self.rng.random() * 100.0 < loss:
            self.dropped_loss += 1
            return None
        delay = self.params["SIM_LATENCY"]
        jitter = self.params["SIM_JITTER"]
        if jitter > 0.0:
            delay += self.rng.uniform(0.0, jitter)
        return max(now + delay, last_release)

    def garbage(self, n: int) -> bytes:
        return bytes(self.rng.getrandbits(8) for _ in range(int(n)))


class OutQueue:
    """Per-link FIFO of (release time, bytes) behind the fault filter."""

    def __init__(self):
        self._q: collections.deque = collections.deque()
        self.last_release = 0.0

    def __len__(self) -> int:
        return len(self._q)

    def push(self, release: float, data: bytes) -> None:
        self.last_release = release
        self._q.append((release, data))

    def pop_due(self, now: float) -> bytes:
        out = bytearray()
        q = self._q
        while q and q[0][0] <= now:
            out += q.popleft()[1]
        return bytes(out)

    def clear(self) -> None:
        self._q.clear()
        self.last_release = 0.0
