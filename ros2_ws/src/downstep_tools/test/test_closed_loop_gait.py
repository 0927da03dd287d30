"""Closed loop (bridge sim, TSC, planner) at 0.9 m/s: the sagittal step size settles (no ringing).

The paper's deadbeat gain rings on the robot with a period of about 3 steps at 0.9 m/s (step
std 0.155 m, steps 0.06-0.59 m; through the graph the 0.6 m cap makes it fall); the planner's
damped sagittal velocity gain at speed (downstep_planner README, "Gain schedule") is what this
guards. Judged on the simulated feet, with the graph's one-tick command
latency (pipelined bridge).
"""

from downstep_planner.params import PlannerParams
from downstep_tools.loop import ClosedLoop, LoopParams, tick_touchdowns
import numpy as np
import pytest

V_MPS = 0.9
T_WALK_S, ACCEL_MPS2 = 1.5, 0.9  # the speed ramp ends at 2.5 s
T_JUDGE_S, T_END_S = 5.0, 12.0


def touchdown_steps(a: dict, t_from: float) -> np.ndarray:
    """Sagittal step length (landing foot x - other foot x) at every touchdown after t_from."""
    feet_x = a['feet'][:, :, 0]
    onsets = tick_touchdowns(a, t_from)
    return np.array([feet_x[i, leg] - feet_x[i, 1 - leg] for _, leg, i, _ in onsets])


@pytest.mark.slow
def test_step_size_settles_at_0_9_mps_with_one_tick_latency():
    pp = PlannerParams(vx_mps=V_MPS, t_walk_start_s=T_WALK_S, accel_mps2=ACCEL_MPS2)
    # pipelined: the controller's torque applied one tick later (bridge command_latency_ticks 1)
    params = LoopParams(duration_s=T_END_S, release_after_s=0.7, pipelined=True, keep_ticks=True)
    res = ClosedLoop.build(params, planner_params=pp).run()
    assert not res.fell and res.n_exceptions == 0
    a = res.ticks.arrays()
    steps = touchdown_steps(a, T_JUDGE_S)
    assert len(steps) >= 14  # it walked: ~2.3 steps per second
    nominal = V_MPS * (pp.t_ssp_s + pp.t_dsp_s)
    assert abs(steps.mean() - nominal) < 0.1 * nominal + 0.05
    assert steps.std() < 0.06, np.round(steps, 3)
    assert steps.min() > 0.2 and steps.max() < 0.9 * pp.max_step_x_m, np.round(steps, 3)
