"""The bridge's run statistics: wall time per stepped tick, the summary line, the JSON record.

Pure (no ROS). `scripts/bench_loop.py` and the run summary (`downstep_tools.summary`) read the
JSON that `write_stats` writes at exit; in realtime mode it holds the deadline books
(`deadlines.DeadlineBook.record`: on-time fraction, missed ticks, worst lateness).
"""

from __future__ import annotations

from array import array
import json
import math
import os
import time

import numpy as np


class StepTimes:
    """Wall time (perf_counter) after every stepped tick."""

    def __init__(self) -> None:
        self.t = array('d')  # [s]

    def mark(self) -> None:
        self.t.append(time.perf_counter())

    def stats(self, dt_s: float) -> dict:
        """Wall time per stepped tick (between consecutive steps) and the real-time factor."""
        t = self.t
        n = len(t) - 1
        if n < 1:
            return dict(stepped_ticks=len(t))
        dt = np.diff(np.frombuffer(t, dtype=np.float64))
        wall = t[-1] - t[0]
        return dict(
            stepped_ticks=len(t),
            stepping_wall_s=wall,
            stepping_rtf=n * dt_s / wall if wall > 0 else math.nan,
            tick_wall_median_us=float(np.median(dt) * 1e6),
            tick_wall_p99_us=float(np.percentile(dt, 99) * 1e6),
            tick_wall_max_us=float(dt.max() * 1e6),
        )


def summary_line(
    ticks: int,
    sim_s: float,
    wall_s: float,
    step_stats: dict,
    counts: dict,
    deadlines: dict | None = None,
) -> str:
    """One log line: ticks, sim and wall time, real-time factor, per-tick times, counters, and
    in realtime mode the deadline books."""
    per_tick = (
        f'; per tick {step_stats["tick_wall_median_us"]:.0f} us median, '
        f'{step_stats["tick_wall_p99_us"]:.0f} us p99'
        if 'tick_wall_median_us' in step_stats
        else ''
    )
    return (
        f'{ticks} ticks, sim {sim_s:.3f} s in {wall_s:.2f} s wall '
        f'({sim_s / wall_s if wall_s > 0 else 0.0:.2f}x real time){per_tick}; '
        + ', '.join(f'{k} {v}' for k, v in counts.items())
        + (deadline_line(deadlines) if deadlines is not None else '')
    )


def deadline_line(d: dict) -> str:
    """The deadline books in words: '; deadlines: 99.95 % on time (3 of 6000 missed, ...)'."""
    if not d.get('deadline_ticks'):
        return '; deadlines: no tick stepped on the wall clock'
    return (
        f'; deadlines: {100.0 * d["on_time_fraction"]:.2f} % on time ({d["missed_ticks"]} of '
        f'{d["deadline_ticks"]} missed, worst lateness {d["worst_lateness_ms"]:.2f} ms)'
    )


def write_stats(path: str, **record) -> None:
    """The run's statistics as JSON at `path` (nothing when `path` is ''), replaced whole
    (a reader never sees half a file)."""
    if not path:
        return
    tmp = f'{path}.tmp'
    with open(tmp, 'w') as f:
        json.dump(record, f, indent=2)
    os.replace(tmp, path)


class RunStats:
    """What the bridge reports about a run: step times, the scheduler's counters, wall time."""

    def __init__(
        self,
        stats_path: str,
        mode: str,
        latency: int,
        counts: dict,
        deadlines=None,
        wait_for_planner: bool = False,
    ) -> None:
        self.stats_path, self.mode, self.latency = stats_path, mode, latency
        self.counts = counts  # the scheduler's counters (a live dict)
        self.deadlines = deadlines  # realtime: the scheduler's DeadlineBook, else None
        self.wait_for_planner = wait_for_planner
        self.steps = StepTimes()
        self.t_wall0 = time.monotonic()

    def summary(self, ticks: int, sim_s: float, dt_s: float) -> str:
        now = time.monotonic()
        books = self.deadlines.record(now) if self.deadlines is not None else None
        return summary_line(
            ticks, sim_s, now - self.t_wall0, self.steps.stats(dt_s), self.counts, books
        )

    def write(self, ticks: int, sim_s: float, dt_s: float, **extra) -> None:
        """The run's statistics as JSON at stats_path, with `extra` (the watchdog's
        `hung_peer`: the first peer silence, with `detected_unix_s`, its wall time)."""
        now = time.monotonic()
        write_stats(
            self.stats_path,
            mode=self.mode,
            command_latency_ticks=self.latency,
            wait_for_planner=self.wait_for_planner,
            ticks=ticks,
            sim_time_s=sim_s,
            wall_s=now - self.t_wall0,
            **self.steps.stats(dt_s),
            **self.counts,
            **(self.deadlines.record(now) if self.deadlines is not None else {}),
            **extra,
        )
