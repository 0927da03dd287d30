"""Realtime mode's books: which ticks met their deadline, how late the others were. Pure.

Tick k is due at wall time due_k (the realtime clock: one tick per dt from the first command,
re-based after an overrun). State k is published when tick k - 1 is stepped, and the step of
tick k is the one that should apply the command answering state k. Tick k is **on time** when
that step applies the command answering state k and happens before the next tick's wall-clock
deadline due_k + dt. Every other stepped tick is **missed**, for one of two reasons:
- the step applied an older command (the answer had not arrived; or damping mode, which applies
  no command at all);
- the step itself came at or after due_k + dt (the bridge fell behind its clock).

The **lateness** of a tick is the wall time from its deadline due_k + dt until a command
answering state k or a later one was applied (<= 0 for a tick on time): a step that applied an
older command leaves the tick pending until the first step applying an answer to k or later; a
tick still pending at the end of the run gets the end as a lower bound. Every stepped tick is
counted once, as on time or missed; none is left out (overruns re-base the clock, but the ticks
stepped while catching up are judged against the deadlines they had).
"""

from __future__ import annotations

from collections import deque
import math


class DeadlineBook:
    """On-time and missed ticks and the worst lateness of a realtime run (module docstring)."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s  # simulation tick [s]
        self.on_time = 0  # ticks on time [-]
        self.missed = 0  # ticks missed [-]
        self.worst_lateness_s = -math.inf  # largest lateness of a missed tick [s]
        self.lateness_sum_s = 0.0  # sum of the lateness of the resolved missed ticks [s]
        self.resolved = 0  # missed ticks whose lateness is known [-]
        self._pending: deque[tuple[int, float]] = deque()  # (tick, deadline) awaiting an answer

    @property
    def ticks(self) -> int:
        return self.on_time + self.missed

    def step(self, tick: int, command_tick: int, due_s: float, now: float) -> None:
        """Tick `tick`, due at `due_s`, is stepped at wall time `now` with the command answering
        state `command_tick` (-1: no command, damping)."""
        while self._pending and self._pending[0][0] <= command_tick:
            self._late(now - self._pending.popleft()[1])
        deadline = due_s + self.dt_s
        if command_tick >= tick:
            if now < deadline:
                self.on_time += 1
            else:
                self.missed += 1
                self._late(now - deadline)
        else:
            self.missed += 1
            self._pending.append((tick, deadline))

    def _late(self, lateness_s: float) -> None:
        self.resolved += 1
        self.lateness_sum_s += lateness_s
        self.worst_lateness_s = max(self.worst_lateness_s, lateness_s)

    def record(self, now: float) -> dict:
        """The books at wall time `now` (the end of the run: pending ticks get `now` as their
        answer, a lower bound on their lateness; they stay pending for later calls)."""
        worst, total, n = self.worst_lateness_s, self.lateness_sum_s, self.resolved
        for _tick, deadline in self._pending:
            worst = max(worst, now - deadline)
            total += now - deadline
            n += 1
        return dict(
            deadline_ticks=self.ticks,
            on_time_ticks=self.on_time,
            missed_ticks=self.missed,
            unanswered_ticks=len(self._pending),  # missed, and no answer applied since
            on_time_fraction=self.on_time / self.ticks if self.ticks else None,
            worst_lateness_ms=1e3 * worst if n else 0.0,
            mean_lateness_missed_ms=1e3 * total / n if n else 0.0,
        )
