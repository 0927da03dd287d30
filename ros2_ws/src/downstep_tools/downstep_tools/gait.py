"""The gait figures the tools judge runs by: the fall height and the expected step length."""

from __future__ import annotations

FALL_HEIGHT_M = 0.55  # pelvis below this height: fallen [m]
MIN_STEP_LENGTH_M = 0.2  # the foot is 0.2 m long: no expected step is shorter [m]
MAX_STEP_LENGTH_M = 0.45  # the longest expected step of the automatic placement [m]


def step_period_s(planner_params) -> float:
    """One step of the planner's gait: single plus double support, t_ssp_s + t_dsp_s [s].

    Rounded to the nanosecond, so that the period is the decimal the parameter files say
    (0.35 + 0.1 is 0.45, not 0.44999999999999996). `planner_params` is a
    `downstep_planner.params.PlannerParams` (or anything with those two fields)."""
    return round(float(planner_params.t_ssp_s + planner_params.t_dsp_s), 9)


def expected_step_length(speed_mps: float, planner_params) -> float:
    """Foothold to next foothold along x at this speed, |speed| x step period, within
    [MIN_STEP_LENGTH_M, MAX_STEP_LENGTH_M]: the bridge's `terrain.expected_step_length_m`, with
    which its automatic placement centres a section on the next foothold [m]."""
    length = abs(speed_mps) * step_period_s(planner_params)
    return float(min(MAX_STEP_LENGTH_M, max(MIN_STEP_LENGTH_M, length)))
