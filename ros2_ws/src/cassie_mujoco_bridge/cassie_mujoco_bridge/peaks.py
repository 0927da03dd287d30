"""Peak hold between low-rate samples, for forces whose spikes are shorter than a sample period.

A hard touchdown's vertical force peaks within 2-5 ms (4-10 ticks at 2 kHz), so a 200 Hz sample
of the foot force can miss it; `/cassie/foot_force_peak` carries the maximum over the ticks
since the previous sample instead (README, "Bridge node"; GRAPH.md).
"""

from __future__ import annotations

import numpy as np


class WindowPeak:
    """Per-channel maximum of the values added since the last `take()` (-inf if none)."""

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f'WindowPeak needs at least one channel, got {n}')
        self._max = np.full(n, -np.inf)

    def add(self, values) -> None:
        np.maximum(self._max, values, out=self._max)

    def take(self) -> np.ndarray:
        """The maxima since the last take; starts a new window."""
        out = self._max.copy()
        self._max.fill(-np.inf)
        return out
