"""The bridge's run statistics: wall time per stepped tick, the summary line, the JSON record.

Pure (no ROS). `scripts/bench_loop.py` reads the JSON that `write_stats` writes at exit.
"""

from __future__ import annotations

from array import array
import json
import math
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


def summary_line(ticks: int, sim_s: float, wall_s: float, step_stats: dict, counts: dict) -> str:
    """One log line: ticks, sim and wall time, real-time factor, per-tick times, counters."""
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
    )


def write_stats(path: str, **record) -> None:
    """The run's statistics as JSON at `path` (nothing when `path` is '')."""
    if not path:
        return
    with open(path, 'w') as f:
        json.dump(record, f, indent=2)


class RunStats:
    """What the bridge reports about a run: step times, the scheduler's counters, wall time."""

    def __init__(self, stats_path: str, mode: str, latency: int, counts: dict) -> None:
        self.stats_path, self.mode, self.latency = stats_path, mode, latency
        self.counts = counts  # the scheduler's counters (a live dict)
        self.steps = StepTimes()
        self.t_wall0 = time.monotonic()

    def summary(self, ticks: int, sim_s: float, dt_s: float) -> str:
        wall = time.monotonic() - self.t_wall0
        return summary_line(ticks, sim_s, wall, self.steps.stats(dt_s), self.counts)

    def write(self, ticks: int, sim_s: float, dt_s: float) -> None:
        """The run's statistics as JSON at stats_path (for scripts/bench_loop.py)."""
        write_stats(
            self.stats_path,
            mode=self.mode,
            command_latency_ticks=self.latency,
            ticks=ticks,
            sim_time_s=sim_s,
            wall_s=time.monotonic() - self.t_wall0,
            **self.steps.stats(dt_s),
            **self.counts,
        )
