"""Closed loop MuJoCo <- TaskSpaceController without ROS: Cassie stands after a held start."""

from downstep_controller.controller import TaskSpaceController
from downstep_controller.params import ControllerParams
from downstep_controller.standing import StandingReference
from downstep_tools.loop.held_sim import (
    CassieSim,
    HoldParams,
    run,
)
import numpy as np
import pytest


def test_stands_after_held_start(model_path):
    """Held 0.7 s from `home`, then released: 2.5 s of standing, judged on the simulated data."""
    sim = CassieSim(model_path, HoldParams(release_s=0.7))
    ctl = TaskSpaceController(ControllerParams(), model_path)
    log = run(sim, ctl, StandingReference(), 2.5)
    a = log.arrays()
    assert not log.fell
    after = a['t_s'] > 0.7
    assert a['pelvis_pos'][:, 2].min() > 0.9
    assert np.degrees(np.abs(a['pelvis_rpy'][after, :2]).max()) < 3.0
    assert a['contact'][after].mean() > 0.98  # both feet stay down
    assert np.abs(a['com_vel'][after & (a['t_s'] > 1.5), 2]).max() < 0.05  # no bouncing
    assert all(s.qp_status == 1 for s in log.status)
    assert not any(s.fallback_in_use for s in log.status)


@pytest.mark.slow
def test_stands_five_seconds(model_path):
    sim = CassieSim(model_path, HoldParams(release_s=0.7))
    ctl = TaskSpaceController(ControllerParams(), model_path)
    log = run(sim, ctl, StandingReference(), 5.7, keep_status=False)
    a = log.arrays()
    assert not log.fell and a['pelvis_pos'][:, 2].min() > 0.9
    assert np.degrees(np.abs(a['pelvis_rpy'][:, :2]).max()) < 3.0
