"""controller_node's CDR fast paths against rclpy's (de)serialisation, field by field."""

import math

import numpy as np
import pytest

pytest.importorskip('downstep_msgs.msg', reason='needs the ROS environment (scripts/env.sh)')
from cassie_mujoco_bridge.conversions import CdrWriter, MessageFiller  # noqa: E402
from cassie_mujoco_bridge.params import SimParams  # noqa: E402
from cassie_mujoco_bridge.sim import CassieSim  # noqa: E402
from downstep_common.reference_sample import Domain, Leg  # noqa: E402
from downstep_controller.controller import ControllerStatus  # noqa: E402
from downstep_controller.conversions import (  # noqa: E402
    CommandWriter,
    StateDecoder,
    StatusWriter,
    status_fields,
)
from downstep_msgs.msg import CassieState, TorqueCommand  # noqa: E402
from downstep_msgs.msg import ControllerStatus as StatusMsg  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402


@pytest.fixture(scope='module')
def sim():
    s = CassieSim(SimParams())
    s.release()
    rng = np.random.default_rng(1)
    for _ in range(400):  # falling: every field non-trivial
        s.step(rng.uniform(-0.2, 0.2, 10) * s.torque_upper)
    return s


def _vec(p):
    return [p.x, p.y, p.z]


@pytest.mark.parametrize('frame_id', ['world', '', 'a-much-longer-frame'])
def test_state_decoder_reads_what_rclpy_serialised(sim, frame_id):
    o = sim.observation()
    fill = MessageFiller(
        sim.dt, sim.joint_names, sim.joint_qpos_adr, sim.joint_dof_adr, sim.joint_actuator
    )
    msg = fill.fill_state(o)
    msg.header.frame_id = frame_id  # another frame length: other offsets
    msg.left_contact, msg.right_contact = True, False
    raw = serialize_message(msg)
    dec = StateDecoder()
    obs, mode = dec.decode(raw)
    assert obs.tick == msg.tick and mode == msg.mode
    assert obs.t_s == msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    np.testing.assert_array_equal(obs.qpos, msg.qpos)
    np.testing.assert_array_equal(obs.qvel, msg.qvel)
    np.testing.assert_array_equal(obs.p_com_in_world, _vec(msg.com_position))
    np.testing.assert_array_equal(obs.v_com_in_world, _vec(msg.com_velocity))
    np.testing.assert_array_equal(obs.p_left_foot_in_world, _vec(msg.left_foot_position))
    np.testing.assert_array_equal(obs.p_right_foot_in_world, _vec(msg.right_foot_position))
    assert obs.contact.tolist() == [True, False]
    assert StateDecoder.stamp_and_tick(raw) == (
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
        msg.tick,
    )
    # the bridge's own fast path decodes the same, and a cached layout is re-checked
    raw2 = CdrWriter(sim.dt, sim.model.nq, sim.model.nv).state_bytes(o)
    obs2, _ = dec.decode(raw2)
    np.testing.assert_array_equal(obs2.qvel, o.qvel)
    assert obs2.contact.tolist() == list(o.contact)


def test_state_decoder_rejects_a_short_message(sim):
    raw = CdrWriter(sim.dt, sim.model.nq, sim.model.nv).state_bytes(sim.observation())
    with pytest.raises(ValueError, match='expected'):
        StateDecoder().decode(raw[:-20])


def test_command_bytes_deserialise_to_the_command():
    tau = np.linspace(-100.0, 100.0, 10)
    raw = CommandWriter().pack(12, 345_000_000, 2_000_123, tau.tolist())
    m = deserialize_message(raw, TorqueCommand)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (
        12,
        345_000_000,
        'world',
    )
    assert m.tick == 2_000_123
    np.testing.assert_array_equal(m.torque, tau)
    assert len(raw) == len(serialize_message(m))


def test_status_bytes_deserialise_to_the_status():
    s = ControllerStatus(
        domain=Domain.DSP,
        stance_leg=Leg.RIGHT,
        qp_status=7,
        qp_iterations=200,
        qp_solve_time_s=1.5e-4,
        tick_time_s=1.2e-3,
        backup_in_use=True,
        fallback_in_use=False,
        grf_z=np.array([100.0, 220.0]),
        grf_lower=np.array([math.nan, 150.0]),
        grf_upper=np.array([math.nan, 300.0]),
        z_com_desired=0.85,
        z_com_actual=0.84,
    )
    raw = StatusWriter().pack(3, 500_000, 6001, s, tick_time_s=2e-3)
    m = deserialize_message(raw, StatusMsg)
    expected = StatusMsg(**{**status_fields(s), 'tick_time': 2e-3})
    for name in expected.get_fields_and_field_types():
        if name in ('header', 'tick'):
            continue
        a, b = getattr(m, name), getattr(expected, name)
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), name
    assert m.tick == 6001 and (m.header.stamp.sec, m.header.stamp.nanosec) == (3, 500_000)
    assert len(raw) == len(serialize_message(m))


def test_decode_is_much_faster_than_rclpy(sim):
    import timeit

    raw = CdrWriter(sim.dt, sim.model.nq, sim.model.nv).state_bytes(sim.observation())
    dec = StateDecoder()
    ours = min(timeit.repeat(lambda: dec.decode(raw), number=200, repeat=5)) / 200
    theirs = (
        min(timeit.repeat(lambda: deserialize_message(raw, CassieState), number=20, repeat=5)) / 20
    )
    assert ours < 0.5 * theirs, f'{ours * 1e6:.1f} us vs rclpy {theirs * 1e6:.1f} us'
