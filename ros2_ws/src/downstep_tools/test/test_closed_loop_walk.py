"""The closed loop (bridge sim <- TSC <- downstep_planner) without ROS: Cassie walks."""

from downstep_planner.params import PlannerParams
from downstep_tools.loop import ClosedLoop, LoopParams, tick_touchdowns, walking_summary
import pytest


def walk(v_mps, duration_s, t_walk_start_s=1.5):
    pp = PlannerParams(vx_mps=v_mps, t_walk_start_s=t_walk_start_s)
    params = LoopParams(duration_s=duration_s, release_after_s=0.7, keep_ticks=True)
    res = ClosedLoop.build(params, planner_params=pp).run()
    assert res.n_exceptions == 0
    return res, pp


def test_walks_short_on_flat_ground():
    """3.5 s of walking at 0.4 m/s (speed ramp included), judged on the simulated data."""
    res, pp = walk(0.4, 5.0)
    a = res.ticks.arrays()
    assert not res.fell
    assert a['pelvis_pos'][:, 2].min() > 0.9
    walking = a['t_s'] > pp.t_walk_start_s
    c = a['contact'][walking].astype(int)
    single = c.sum(axis=1) == 1
    assert single.mean() > 0.5  # mostly single support: it steps
    assert len(tick_touchdowns(a, pp.t_walk_start_s)) >= 6
    s = walking_summary(res, pp.t_walk_start_s + 1.5, 0.4)
    assert s['distance_m'] > 0.3
    assert abs(s['lateral_drift_m']) < 0.15
    assert s['max_heading_error_deg'] < 10.0


@pytest.mark.slow
@pytest.mark.long  # about 4 min each: scripts/test.sh --long
@pytest.mark.parametrize('v_mps', [0.3, 0.6, 0.9])
def test_walks_sixty_seconds(v_mps):
    """The issue's goal: 60 s without falling, mean speed within 15 %, heading kept."""
    res, pp = walk(v_mps, 62.0, t_walk_start_s=2.0)
    s = walking_summary(res, pp.t_walk_start_s + v_mps / pp.accel_mps2 + 1.0, v_mps)
    assert not s['fell']
    assert s['pelvis_z_min_m'] > 0.8
    assert abs(s['speed_error']) < 0.15
    assert s['max_heading_error_deg'] < 10.0
