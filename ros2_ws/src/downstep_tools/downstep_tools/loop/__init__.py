"""The one closed-loop simulation of the tools: the bridge's sim, the planner and the TSC in one
process (`closed_loop`), its per-tick records and the figures judged from them (`records`), and
the run's facts and output lines (`report`)."""

from .closed_loop import (
    LOW_RATE_DIVIDER,
    SCENARIOS,
    ClosedLoop,
    DownstepEvent,
    LoopParams,
    LoopResult,
    Push,
    observation,
)
from .records import TickLog, quat_to_rpy, tick_touchdowns, walking_summary

__all__ = [
    'LOW_RATE_DIVIDER',
    'SCENARIOS',
    'ClosedLoop',
    'DownstepEvent',
    'LoopParams',
    'LoopResult',
    'Push',
    'TickLog',
    'observation',
    'quat_to_rpy',
    'tick_touchdowns',
    'walking_summary',
]
