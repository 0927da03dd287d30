"""Graceful stop of a tool process: SIGINT and SIGTERM set a flag that its loop polls."""

from __future__ import annotations

import signal


def stop_on_signals() -> dict:
    """{'why': None} that SIGINT or SIGTERM sets to the signal's name; the caller's loop ends
    when it is set and closes what it writes (a bag is closed, never cut)."""
    stop = {'why': None}

    def on_signal(signum, _frame):
        stop['why'] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop
