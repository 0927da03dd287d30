"""The one closed-loop simulation of the tools: the bridge's sim, the planner and the TSC in one
process (`closed_loop`), and what it shares with the other tools (`defs`)."""

from .closed_loop import (
    LOW_RATE_DIVIDER,
    SCENARIOS,
    ClosedLoop,
    DownstepEvent,
    LoopParams,
    LoopResult,
    observation,
)

__all__ = [
    'LOW_RATE_DIVIDER',
    'SCENARIOS',
    'ClosedLoop',
    'DownstepEvent',
    'LoopParams',
    'LoopResult',
    'observation',
]
