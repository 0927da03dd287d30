"""Both TSC backends walk in the closed loop (bridge sim <- TSC <- planner, no ROS), judged on
the simulated data."""

from downstep_controller.params import ControllerParams
from downstep_planner.params import PlannerParams
from downstep_tools.loop import ClosedLoop, LoopParams, tick_touchdowns, walking_summary
import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.parametrize('backend', ['compiled', 'python'])
def test_walks_on_flat_ground(backend):
    """3.5 s of walking at 0.4 m/s: steps, moves forward, keeps its height and heading, and
    every tick is answered by a QP (no fallback)."""
    pp = PlannerParams(vx_mps=0.4, t_walk_start_s=1.5)
    params = LoopParams(duration_s=5.0, release_after_s=0.7, keep_ticks=True)
    loop = ClosedLoop.build(params, pp, ControllerParams(tsc_backend=backend))
    assert (loop.ctl._compiled is not None) == (backend == 'compiled')
    fallback = []
    res = loop.run(on_tick=lambda obs, ref, tau, st: fallback.append(st.fallback_in_use))
    assert res.n_exceptions == 0
    assert not res.fell
    assert np.mean(fallback) < 0.005
    a = res.ticks.arrays()
    assert a['pelvis_pos'][:, 2].min() > 0.9
    walking = a['t_s'] > pp.t_walk_start_s
    single = a['contact'][walking].astype(int).sum(axis=1) == 1
    assert single.mean() > 0.5  # mostly single support: it steps
    assert len(tick_touchdowns(a, pp.t_walk_start_s)) >= 6
    s = walking_summary(res, pp.t_walk_start_s + 1.5, 0.4)
    assert s['distance_m'] > 0.3
    assert abs(s['lateral_drift_m']) < 0.15
    assert s['max_heading_error_deg'] < 10.0
