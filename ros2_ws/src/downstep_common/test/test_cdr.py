"""The CDR codec against rclpy's (de)serialisation, byte for byte and field by field."""

import math
import struct
import timeit
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip('downstep_msgs.msg', reason='needs the ROS environment (scripts/env.sh)')
from downstep_common import cdr  # noqa: E402
from downstep_common.reference_sample import Domain, Leg  # noqa: E402
from downstep_msgs.msg import CassieState, TorqueCommand  # noqa: E402
from downstep_msgs.msg import ControllerStatus as StatusMsg  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

DT_S = 0.0005
NQ, NV = 35, 32  # Cassie's


def _xyz(p, v):
    p.x, p.y, p.z = (float(x) for x in v)


def random_state(rng, nq=NQ, nv=NV, tick=123_457):
    """(flat vector as the simulator gives it, contact, mode, tick)."""
    flat = rng.normal(size=cdr.STATE_FLAT_QPOS + nq + nv)
    flat[cdr.STATE_FLAT['contact']] = 0.0
    return flat, (bool(rng.integers(2)), bool(rng.integers(2))), int(rng.integers(3)), tick


def same_bytes_but_padding(ours: bytes, theirs: bytes, layout: cdr.Layout) -> bool:
    """Equal bytes everywhere except in the alignment padding (rclpy leaves it unset)."""
    if len(ours) != len(theirs):
        return False
    keep = bytearray(b'\xff' * len(ours))
    off = 0
    for piece in layout.fmt:
        n = struct.calcsize('<' + piece.lstrip('<'))
        if piece.endswith('x'):
            keep[off : off + n] = bytes(n)
        off += n
    mask = bytes(keep)
    return bytes(a & m for a, m in zip(ours, mask, strict=True)) == bytes(
        b & m for b, m in zip(theirs, mask, strict=True)
    )


def message_of(flat, contact, mode, tick, nq=NQ, frame_id='world', planner=(-1, -1)):
    """The CassieState rclpy would publish for the same values (filled field by field)."""
    f, q0 = cdr.STATE_FLAT, cdr.STATE_FLAT_QPOS
    m = CassieState()
    m.header.frame_id = frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(tick * 500_000, 1_000_000_000)
    m.tick = tick
    m.qpos = flat[q0 : q0 + nq].tolist()
    m.qvel = flat[q0 + nq :].tolist()
    _xyz(m.pelvis_pose.position, flat[f['p_pelvis']])
    o = m.pelvis_pose.orientation
    o.w, o.x, o.y, o.z = flat[f['quat_pelvis']].tolist()
    _xyz(m.pelvis_twist.linear, flat[f['v_pelvis']])
    _xyz(m.pelvis_twist.angular, flat[f['w_pelvis']])
    _xyz(m.com_position, flat[f['p_com']])
    _xyz(m.com_velocity, flat[f['v_com']])
    _xyz(m.left_foot_position, flat[19:22])
    _xyz(m.right_foot_position, flat[22:25])
    w = flat[f['wrench']]
    _xyz(m.left_foot_wrench.force, w[0:3])
    _xyz(m.left_foot_wrench.torque, w[3:6])
    _xyz(m.right_foot_wrench.force, w[6:9])
    _xyz(m.right_foot_wrench.torque, w[9:12])
    m.left_contact, m.right_contact = contact
    m.applied_torque = flat[f['torque']]
    m.mode = mode
    _xyz(m.angular_momentum, flat[f['angmom']])
    m.planner_tick, m.planner_references = planner
    return m


@pytest.mark.parametrize('frame_id', ['world', '', 'a-much-longer-frame'])
@pytest.mark.parametrize('nq,nv', [(NQ, NV), (7, 6)])
def test_state_writer_bytes_equal_rclpy_serialisation(frame_id, nq, nv):
    rng = np.random.default_rng(nq + len(frame_id))
    flat, contact, mode, tick = random_state(rng, nq, nv)
    writer = cdr.StateWriter(DT_S, nq, nv, frame_id)
    planner = (tick - 7, 2**40 + 3)  # the planner answer the bridge confirmed
    ours = writer.pack(tick, flat, contact, mode, *planner)
    msg = message_of(flat, contact, mode, tick, nq, frame_id, planner)
    assert same_bytes_but_padding(ours, serialize_message(msg), writer.layout)
    assert deserialize_message(ours, CassieState) == msg  # every field, bit for bit
    # not gated: the defaults
    ungated = deserialize_message(writer.pack(tick, flat, contact, mode), CassieState)
    assert (ungated.planner_tick, ungated.planner_references) == (-1, -1)


@pytest.mark.parametrize('frame_id', ['world', '', 'a-much-longer-frame'])
def test_state_decoder_reads_what_rclpy_serialised(frame_id):
    rng = np.random.default_rng(3)
    flat, _, _, tick = random_state(rng)
    msg = message_of(flat, (True, False), 2, tick, frame_id=frame_id, planner=(tick - 3, 17))
    raw = serialize_message(msg)
    dec = cdr.StateDecoder()
    obs = dec.decode(raw)
    assert dec.planner_gate(raw) == (tick - 3, 17)
    assert obs.tick == msg.tick and obs.mode == msg.mode
    assert obs.t_s == msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    np.testing.assert_array_equal(obs.qpos, msg.qpos)
    np.testing.assert_array_equal(obs.qvel, msg.qvel)
    np.testing.assert_array_equal(obs.p_com_in_world, flat[13:16])
    np.testing.assert_array_equal(obs.v_com_in_world, flat[16:19])
    np.testing.assert_array_equal(obs.p_left_foot_in_world, flat[19:22])
    np.testing.assert_array_equal(obs.p_right_foot_in_world, flat[22:25])
    assert obs.contact.tolist() == [True, False]
    assert cdr.StateDecoder.stamp_and_tick(raw) == (
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
        msg.tick,
    )
    # a cached layout is re-checked: another shape decodes afresh
    flat2, contact2, mode2, _ = random_state(rng, 7, 6)
    raw2 = cdr.StateWriter(DT_S, 7, 6).pack(5, flat2, contact2, mode2, 0, 2)
    obs2 = dec.decode(raw2)
    np.testing.assert_array_equal(obs2.qvel, flat2[cdr.STATE_FLAT_QPOS + 7 :])
    assert obs2.contact.tolist() == list(contact2) and obs2.tick == 5
    assert dec.planner_gate(raw2) == (0, 2)


def test_state_decoder_rejects_what_is_not_a_state():
    flat, contact, mode, tick = random_state(np.random.default_rng(4))
    raw = cdr.StateWriter(DT_S, NQ, NV).pack(tick, flat, contact, mode)
    with pytest.raises(ValueError, match='expected'):
        cdr.StateDecoder().decode(raw[:-20])
    with pytest.raises(ValueError, match='little-endian'):
        cdr.StateDecoder().decode(b'\x00\x00' + raw[2:])


@pytest.mark.parametrize('tick', [0, 1, 1999, 2000, 123_456_789])
def test_clock_bytes(tick):
    m = deserialize_message(cdr.StateWriter(DT_S, NQ, NV).clock_bytes(tick), Clock)
    assert m.clock.sec * 10**9 + m.clock.nanosec == tick * 500_000


def test_command_bytes_round_trip_through_rclpy():
    tau = np.linspace(-100.0, 100.0, 10)
    raw = cdr.CommandWriter().pack(12, 345_000_000, 2_000_123, tau.tolist())
    m = deserialize_message(raw, TorqueCommand)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (
        12,
        345_000_000,
        'world',
    )
    assert m.tick == 2_000_123
    np.testing.assert_array_equal(m.torque, tau)
    assert same_bytes_but_padding(raw, serialize_message(m), cdr.command_layout(6))
    # and the decoder reads what rclpy serialises, for any frame length
    m.header.frame_id = 'x' * 13
    tick, back = cdr.decode_command(serialize_message(m))
    assert tick == 2_000_123
    np.testing.assert_array_equal(back, tau)
    with pytest.raises(ValueError, match='expected'):
        cdr.decode_command(raw[:-8])


def test_torque_is_finite():
    assert cdr.torque_is_finite(np.arange(10.0))
    for bad in (math.nan, math.inf):
        t = np.arange(10.0)
        t[3] = bad
        assert not cdr.torque_is_finite(t)
    assert not cdr.torque_is_finite(np.zeros(9))


def test_status_bytes_deserialise_to_the_status():
    s = SimpleNamespace(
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
    raw = cdr.StatusWriter().pack(3, 500_000, 6001, s, tick_time_s=2e-3)
    m = deserialize_message(raw, StatusMsg)
    expected = StatusMsg(**{**cdr.status_fields(s), 'tick_time': 2e-3})
    for name in expected.get_fields_and_field_types():
        if name in ('header', 'tick'):
            continue
        a, b = getattr(m, name), getattr(expected, name)
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), name
    assert m.tick == 6001 and (m.header.stamp.sec, m.header.stamp.nanosec) == (3, 500_000)
    assert same_bytes_but_padding(raw, serialize_message(m), cdr.status_layout(6))


def test_codec_is_much_faster_than_rclpy():
    flat, contact, mode, tick = random_state(np.random.default_rng(5))
    writer, dec = cdr.StateWriter(DT_S, NQ, NV), cdr.StateDecoder()
    raw = writer.pack(tick, flat, contact, mode)
    msg = message_of(flat, contact, mode, tick)

    def best(fn, n):
        return min(timeit.repeat(fn, number=n, repeat=5)) / n

    decode, deserialise = (
        best(lambda: dec.decode(raw), 200),
        best(lambda: deserialize_message(raw, CassieState), 20),
    )
    encode, serialise = (
        best(lambda: writer.pack(tick, flat, contact, mode), 200),
        best(lambda: serialize_message(msg), 20),
    )
    assert decode < 0.5 * deserialise, f'{decode * 1e6:.1f} us vs {deserialise * 1e6:.1f} us'
    assert encode < 0.5 * serialise, f'{encode * 1e6:.1f} us vs {serialise * 1e6:.1f} us'


def test_decode_command_checked_says_why():
    raw = cdr.CommandWriter().pack(1, 2, 77, [1.0] * 10)
    tick, tau, why = cdr.decode_command_checked(raw)
    assert tick == 77 and tau.tolist() == [1.0] * 10 and why == ''
    bad = cdr.CommandWriter().pack(1, 2, 78, [1.0] * 9 + [math.nan])
    assert cdr.decode_command_checked(bad)[1:] == (None, 'its torques are not finite')
    tick, tau, why = cdr.decode_command_checked(raw[:20])
    assert (tick, tau) == (-1, None) and 'expected' in why
