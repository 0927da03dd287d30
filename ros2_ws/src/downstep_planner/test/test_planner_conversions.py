"""The planner's conversions: CassieState -> Observation, DownstepEvent -> announce (needs
the built messages: run under scripts/env.sh; skipped, and reported as skipped, without them)."""

import math

import pytest

msg = pytest.importorskip('downstep_msgs.msg', reason='downstep_msgs not built/sourced')

from downstep_planner import conversions as conv  # noqa: E402

pytestmark = pytest.mark.ros


def test_state_to_observation_and_announce():
    s = msg.CassieState()
    s.header.stamp.sec, s.header.stamp.nanosec = 3, 500_000_000
    s.com_position.x, s.com_position.z = 0.1, 0.87
    s.left_foot_position.y = 0.13
    s.right_contact = True
    s.mode = msg.CassieState.MODE_HELD
    o = conv.obs_from_state(s)
    assert o.t_s == pytest.approx(3.5) and o.p_com_in_world[2] == pytest.approx(0.87)
    assert o.p_left_foot_in_world[1] == pytest.approx(0.13)
    assert o.in_contact(1) and not o.in_contact(0) and not o.running
    ev = msg.DownstepEvent(
        kind=msg.DownstepEvent.KIND_PLANNED, depth=0.1, x_start=2.0, length=math.inf
    )
    assert conv.announce_args(ev) == (0.1, 2.0, math.inf)
    ev.kind = msg.DownstepEvent.KIND_UNPLANNED
    assert conv.announce_args(ev) is None
