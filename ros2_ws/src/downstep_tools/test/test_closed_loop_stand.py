"""The closed loop (bridge sim <- TSC) without ROS: Cassie stands after the held start."""

from downstep_tools.loop import ClosedLoop, LoopParams
import numpy as np
import pytest

RELEASE_S = 0.7  # the hold's release [s]


def stand(duration_s: float, keep_status: bool):
    params = LoopParams(
        duration_s=duration_s,
        release_after_s=RELEASE_S,
        keep_ticks=True,
        keep_status=keep_status,
    )
    res = ClosedLoop.build(params).run()  # no planner: the standing reference throughout
    return res, res.ticks.arrays()


def test_stands_after_held_start():
    """Held 0.7 s from `home`, then released: 2.5 s of standing, judged on the simulated data."""
    res, a = stand(2.5, keep_status=True)
    assert not res.fell and res.n_exceptions == 0
    after = a['t_s'] > RELEASE_S
    assert a['pelvis_pos'][:, 2].min() > 0.9
    assert np.degrees(np.abs(a['pelvis_rpy'][after, :2]).max()) < 3.0
    assert a['contact'][after].mean() > 0.98  # both feet stay down
    assert np.abs(a['com_vel'][after & (a['t_s'] > 1.5), 2]).max() < 0.05  # no bouncing
    assert all(s.qp_status == 1 for s in res.ticks.status)
    assert not any(s.fallback_in_use for s in res.ticks.status)


@pytest.mark.slow
def test_stands_five_seconds():
    res, a = stand(5.7, keep_status=False)
    assert not res.fell and res.n_exceptions == 0 and a['pelvis_pos'][:, 2].min() > 0.9
    assert np.degrees(np.abs(a['pelvis_rpy'][:, :2]).max()) < 3.0
