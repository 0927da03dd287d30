"""downstep_tools.loop: its parameters, its records and short runs of the loop itself."""

import math

from downstep_controller.params import ControllerParams
from downstep_planner.params import PlannerParams
from downstep_tools.loop import (
    LOW_RATE_DIVIDER,
    ClosedLoop,
    DownstepEvent,
    LoopParams,
    Push,
    TickLog,
    quat_to_rpy,
    tick_touchdowns,
)
import numpy as np
import pytest


@pytest.mark.parametrize(
    'kw',
    [
        {'duration_s': 0.0},
        {'duration_s': math.inf},
        {'duration_s': 1.0, 'release_after_s': math.nan},
        {'duration_s': 1.0, 'keep_status': True},  # status rows need the tick rows
    ],
)
def test_loop_params_refuse_bad_values(kw):
    with pytest.raises(ValueError):
        LoopParams(**kw)


@pytest.mark.parametrize(
    'kw',
    [{'kind': 'sideways'}, {'depth_m': -0.1}, {'depth_m': 0.5}, {'at_s': math.nan}],
)
def test_downstep_event_refuses_bad_values(kw):
    with pytest.raises(ValueError):
        DownstepEvent(**kw)


def test_push_window_is_half_open():
    p = Push(force_n=100.0, t_start_s=2.0, duration_s=0.1)
    assert not p.active(1.999) and p.active(2.0) and p.active(2.099) and not p.active(2.1)
    with pytest.raises(ValueError):
        Push(force_n=100.0, t_start_s=2.0, duration_s=0.0)


def test_quat_to_rpy_of_known_rotations():
    np.testing.assert_allclose(quat_to_rpy(np.array([1.0, 0.0, 0.0, 0.0])), 0.0)
    h = math.sqrt(0.5)
    np.testing.assert_allclose(quat_to_rpy(np.array([h, 0.0, 0.0, h])), [0, 0, math.pi / 2])
    np.testing.assert_allclose(quat_to_rpy(np.array([h, h, 0.0, 0.0])), [math.pi / 2, 0, 0])


def test_tick_touchdowns_debounce_and_unloaded_time():
    t = np.arange(0.0, 1.0, 0.0005)
    fz = np.full((len(t), 2), 300.0)
    fz[(t >= 0.2) & (t < 0.5), 0] = 0.0  # left: 0.3 s in the air, lands at 0.5 s
    fz[(t >= 0.6) & (t < 0.62), 1] = 0.0  # right: 20 ms unloaded: no touchdown (debounce)
    (td,) = tick_touchdowns({'t_s': t, 'fz': fz})
    assert td[0] == pytest.approx(0.5) and td[1] == 0 and t[td[2]] == td[0]
    assert td[3] == pytest.approx(0.3)
    assert tick_touchdowns({'t_s': t, 'fz': fz}, t_from_s=0.6) == []


@pytest.fixture(scope='module')
def stand_runs():
    """0.2 s runs with the hold released at 0.1 s: twice the same, once pipelined."""
    params = LoopParams(duration_s=0.2, release_after_s=0.1, keep_ticks=True, keep_status=True)
    a = ClosedLoop.build(params).run()
    b = ClosedLoop.build(params).run()
    c = ClosedLoop.build(LoopParams(duration_s=0.2, release_after_s=0.1, pipelined=True)).run()
    return a, b, c


def test_a_run_is_deterministic_and_pipelining_changes_it(stand_runs):
    a, b, c = stand_runs
    assert len(a.state_sha256) == 64 and a.state_sha256 == b.state_sha256
    assert c.state_sha256 != a.state_sha256
    assert not a.fell and a.n_exceptions == 0


def test_run_records_the_200_hz_series_and_every_tick(stand_runs):
    a = stand_runs[0]
    n = 400  # 0.2 s at 2 kHz
    assert len(a.series.t) == n // LOW_RATE_DIVIDER
    np.testing.assert_allclose(np.diff(a.series.t), LOW_RATE_DIVIDER * 0.0005)
    mode = a.series.mode
    assert mode[0] == 0 and mode[-1] == 1  # held, then released at 0.1 s
    assert isinstance(a.ticks, TickLog) and len(a.ticks.status) == n
    arr = a.ticks.arrays()
    assert arr['t_s'].shape == (n,) and arr['feet'].shape == (n, 2, 3)
    assert arr['pelvis_rpy'].shape == (n, 3) and arr['contact'].dtype == bool
    assert all(s is not None and s.qp_status == 1 for s in a.ticks.status)
    assert a.t_reference_s is None and a.t_step_s is None  # time_ticks off


def test_on_tick_sees_every_tick_and_timing_is_per_tick():
    seen = []
    params = LoopParams(duration_s=0.05, time_ticks=True)
    res = ClosedLoop.build(params, planner_params=PlannerParams()).run(
        on_tick=lambda obs, ref, tau, status: seen.append((obs.t_s, len(tau)))
    )
    assert len(seen) == 100 and seen[0] == (0.0, 10)
    assert res.t_reference_s.shape == res.t_step_s.shape == (100,)
    assert np.all(res.t_step_s > 0.0)
    assert res.series.refs, 'the planner published'


def test_a_push_moves_the_pelvis_forward():
    """A 300 N push over 50 ms on the standing robot: the pelvis moves along +x."""
    params = LoopParams(duration_s=0.3, release_after_s=0.05, keep_ticks=True)
    push = Push(force_n=300.0, t_start_s=0.1, duration_s=0.05)
    cp = ControllerParams()
    free = ClosedLoop.build(params, controller_params=cp).run().ticks.arrays()
    pushed = ClosedLoop.build(params, controller_params=cp, push=push).run().ticks.arrays()
    before = free['t_s'] < 0.1
    np.testing.assert_array_equal(pushed['pelvis_pos'][before], free['pelvis_pos'][before])
    dv = pushed['com_vel'][-1, 0] - free['com_vel'][-1, 0]
    dx = pushed['pelvis_pos'][-1, 0] - free['pelvis_pos'][-1, 0]
    assert dx > 0.03 and dv > 0.1, (dx, dv)  # 15 N s on 33 kg: about 0.45 m/s at first
