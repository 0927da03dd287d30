"""The few definitions the closed loop shares with the other tools, in one place.

Same names and signatures as the tools' `params_cli.dataclass_overrides`,
`gait.FALL_HEIGHT_M`, `gait.step_period_s` and `gait.expected_step_length`; this module is
where the loop takes them from.
"""

from __future__ import annotations

from dataclasses import fields

FALL_HEIGHT_M = 0.55  # pelvis below this height: fallen [m]


def step_period_s(planner_params) -> float:
    """One step of the planner: t_ssp_s + t_dsp_s [s]."""
    return float(planner_params.t_ssp_s + planner_params.t_dsp_s)


def expected_step_length(speed_mps: float, planner_params) -> float:
    """The run script's terrain.expected_step_length_m: |speed| x step period, clipped to
    [0.2, 0.45] m [m]."""
    return float(min(0.45, max(0.2, abs(speed_mps) * step_period_s(planner_params))))


def dataclass_overrides(items: list[str], cls, prog: str = 'sim_downstep') -> dict:
    """NAME=VALUE strings -> overrides of a parameter dataclass, each value converted to its
    field's type (float, int, bool: 1/true/yes, else the string); an unknown name or a missing
    '=' ends the script with a clear message."""
    kinds = {f.name: f.type for f in fields(cls)}
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name not in kinds:
            raise SystemExit(f'{prog}: unknown parameter {item!r} for {cls.__name__}')
        kind = kinds[name]
        if kind in (float, 'float'):
            out[name] = float(value)
        elif kind in (int, 'int'):
            out[name] = int(value)
        elif kind in (bool, 'bool'):
            out[name] = value.lower() in ('1', 'true', 'yes')
        else:
            out[name] = value
    return out
