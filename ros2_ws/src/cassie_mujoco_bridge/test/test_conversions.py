"""Conversions: the simulator's observation through the codec and through the message filler
give the same CassieState; DownstepEvent -> DownstepRequest."""

import math

import numpy as np
import pytest

pytest.importorskip('downstep_msgs.msg', reason='needs the ROS environment (scripts/env.sh)')
from cassie_mujoco_bridge.conversions import (  # noqa: E402
    CdrWriter,
    MessageFiller,
    request_from_event,
)
from cassie_mujoco_bridge.params import SimParams  # noqa: E402
from cassie_mujoco_bridge.sim import CassieSim, resolve_model_path  # noqa: E402
from downstep_common.cdr import StateDecoder  # noqa: E402
from downstep_msgs.msg import CassieState, DownstepEvent  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402


@pytest.fixture(scope='module')
def sim():
    for name in ('project', 'reference'):
        try:
            resolve_model_path(name)
        except FileNotFoundError:
            continue
        s = CassieSim(SimParams(model_path=name))
        s.release()
        rng = np.random.default_rng(0)
        for _ in range(700):  # falling and tumbling: every field non-trivial
            s.step(rng.uniform(-0.2, 0.2, 10) * s.torque_upper)
        return s
    pytest.skip('no Cassie model available')


def test_cdr_state_equals_rclpy_serialization(sim):
    fill = MessageFiller(
        sim.dt, sim.joint_names, sim.joint_qpos_adr, sim.joint_dof_adr, sim.joint_actuator
    )
    cdr = CdrWriter(sim.dt, sim.model.nq, sim.model.nv)
    o = sim.observation()
    msg = fill.fill_state(o, 1230, 7)
    ours = cdr.state_bytes(o, 1230, 7)
    theirs = serialize_message(msg)
    assert len(ours) == len(theirs)
    back = deserialize_message(ours, CassieState)
    assert back == msg  # every field, bit for bit
    assert (back.planner_tick, back.planner_references) == (1230, 7)
    # and the values are the observation's (not merely self-consistent)
    assert back.tick == o.tick and back.header.frame_id == 'world'
    assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == o.tick * 500_000
    np.testing.assert_array_equal(np.array(back.qpos), o.qpos)
    np.testing.assert_array_equal(np.array(back.qvel), o.qvel)
    q = back.pelvis_pose.orientation
    np.testing.assert_array_equal([q.w, q.x, q.y, q.z], o.quat_pelvis_wxyz)
    f = back.right_foot_wrench.torque
    np.testing.assert_array_equal([f.x, f.y, f.z], o.wrench_feet_in_world[1, 3:])
    np.testing.assert_array_equal(back.applied_torque, o.applied_torque)
    assert (back.left_contact, back.right_contact) == o.contact
    assert back.mode == o.mode


def test_decoder_reads_the_simulators_state(sim):
    """What the controller decodes is the observation the simulator gave the writer."""
    o = sim.observation()
    obs = StateDecoder().decode(CdrWriter(sim.dt, sim.model.nq, sim.model.nv).state_bytes(o))
    assert (obs.tick, obs.mode, obs.t_s) == (o.tick, o.mode, o.t_s)
    np.testing.assert_array_equal(obs.qpos, o.qpos)
    np.testing.assert_array_equal(obs.qvel, o.qvel)
    np.testing.assert_array_equal(obs.p_com_in_world, o.p_com_in_world)
    np.testing.assert_array_equal(obs.v_com_in_world, o.v_com_in_world)
    np.testing.assert_array_equal(obs.p_left_foot_in_world, o.p_feet_in_world[0])
    np.testing.assert_array_equal(obs.p_right_foot_in_world, o.p_feet_in_world[1])
    assert obs.contact.tolist() == list(o.contact)


def test_events():
    e = DownstepEvent()
    e.kind, e.depth, e.length, e.x_start = 1, 0.1, math.inf, math.nan
    r = request_from_event(e)
    assert (r.kind, r.depth_m, r.length_m) == (1, 0.1, math.inf) and math.isnan(r.x_start_m)
