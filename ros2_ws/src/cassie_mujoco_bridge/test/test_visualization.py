"""What the bridge publishes for viewers: the body frames (/tf, /tf_static) and their bytes, the
terrain markers."""

from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time
from cassie_mujoco_bridge import visualization as viz
from cassie_mujoco_bridge.frames import WORLD_FRAME, BodyFrames, quat_mul
from cassie_mujoco_bridge.sim import CassieSim
from downstep_msgs.msg import TerrainState
from geometry_msgs.msg import TransformStamped
import mujoco
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray


@pytest.fixture(scope='module')
def sim():
    s = CassieSim()
    s.release()
    rng = np.random.default_rng(1)
    for _ in range(400):  # a state with every joint away from home (zero torque + noise)
        s.step(rng.normal(0.0, 5.0, 10))
    return s


def _tf_message(names, t_ns, pos, quat_wxyz) -> TFMessage:
    msg = TFMessage()
    sec, nsec = divmod(t_ns, 1_000_000_000)
    for (parent, child), p, q in zip(names, pos, quat_wxyz, strict=True):
        t = TransformStamped()
        t.header.stamp = Time(sec=sec, nanosec=nsec)
        t.header.frame_id, t.child_frame_id = parent, child
        tr, r = t.transform.translation, t.transform.rotation
        tr.x, tr.y, tr.z = (float(v) for v in p)
        r.w, r.x, r.y, r.z = (float(v) for v in q)
        msg.transforms.append(t)
    return msg


def test_tf_bytes_are_the_message(sim):
    frames = BodyFrames(sim.model)
    writer = viz.TfWriter(frames.dynamic_names)
    pos, quat = frames.dynamic(sim.data)
    t_ns = 12_345_678_901
    raw = writer.pack(t_ns, pos, quat)
    expected = _tf_message(frames.dynamic_names, t_ns, pos, quat)
    # same size as rclpy's serialization and the same message back (rclpy leaves the alignment
    # padding uninitialised, so the bytes are compared through the message)
    assert len(raw) == len(serialize_message(expected))
    assert deserialize_message(raw, TFMessage) == expected
    # filled in place: a second pack with other values is that message
    raw2 = writer.pack(t_ns + 5, pos + 1.0, quat[::-1].copy())
    assert deserialize_message(raw2, TFMessage) == _tf_message(
        frames.dynamic_names, t_ns + 5, pos + 1.0, quat[::-1]
    )
    assert deserialize_message(raw, TFMessage) == expected  # the first bytes are a copy


def test_frames_cover_every_body_and_compose_to_the_world_poses(sim):
    """world -> pelvis -> ... composed from the /tf and /tf_static transforms gives MuJoCo's
    xpos / xquat of every body of the robot."""
    m, d = sim.model, sim.data
    frames = BodyFrames(m)
    assert frames.dynamic_names[0] == (WORLD_FRAME, 'cassie-pelvis')
    assert len(frames.dynamic_names) == 23 and len(frames.static_names) == 2
    assert {c for _, c in frames.static_names} == {'left-knee-spring', 'right-knee-spring'}
    pos, quat = frames.dynamic(d)
    edges = {c: (p, x, q) for (p, c), x, q in zip(frames.dynamic_names, pos, quat, strict=True)}
    edges |= {
        c: (p, x, q)
        for (p, c), x, q in zip(
            frames.static_names, frames.static_pos, frames.static_quat_wxyz, strict=True
        )
    }
    assert sorted(edges) == sorted(frames.frame_names)

    def world(name):
        if name == WORLD_FRAME:
            return np.zeros(3), np.array([1.0, 0, 0, 0])
        parent, x, q = edges[name]
        pp, pq = world(parent)
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, pq)
        return pp + r.reshape(3, 3) @ x, quat_mul(pq[None], q[None])[0]

    for name in frames.frame_names:
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        p, q = world(name)
        assert np.abs(p - d.xpos[b]).max() < 1e-12, name
        assert abs(abs(float(np.dot(q, d.xquat[b]))) - 1.0) < 1e-12, name


def test_tf_message_is_the_standard_type():
    """Our tf2_msgs/TFMessage has the type hash of ROS 2 Jazzy's (rosbags' type store computes
    it independently), so Foxglove, RViz and rosbags read /tf as the standard type."""
    typesys = pytest.importorskip('rosbags.typesys')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    import json

    from ament_index_python.packages import get_package_share_directory

    share = get_package_share_directory('tf2_msgs')
    with open(f'{share}/msg/TFMessage.json') as f:
        ours = json.load(f)['type_hashes'][0]
    assert ours['type_name'] == 'tf2_msgs/msg/TFMessage'
    assert ours['hash_string'] == store.hash_rihs01('tf2_msgs/msg/TFMessage')


def test_tf_cost_per_message(sim):
    """The low-rate path's cost: frames from MuJoCo and their bytes (printed, median and p99),
    beside rclpy's message classes for the same message."""
    frames = BodyFrames(sim.model)
    writer = viz.TfWriter(frames.dynamic_names)
    ours, through_rclpy = [], []
    for i in range(300):
        t0 = time.perf_counter()
        writer.pack(i, *frames.dynamic(sim.data))
        t1 = time.perf_counter()
        if i % 10 == 0:
            serialize_message(_tf_message(frames.dynamic_names, i, *frames.dynamic(sim.data)))
            through_rclpy.append(time.perf_counter() - t1)
        ours.append(t1 - t0)
    med, p99 = (1e6 * np.percentile(ours, q) for q in (50, 99))
    ref = 1e6 * np.median(through_rclpy)
    print(f'/tf of 23 frames: {med:.0f} us median, {p99:.0f} us p99; via messages {ref:.0f} us')
    assert med < ref


def _terrain(**kw) -> TerrainState:
    m = TerrainState()
    m.header.stamp = Time(sec=5, nanosec=250_000_000)
    for k, v in kw.items():
        setattr(m, k, v)
    return m


def _by_id(array: MarkerArray) -> dict[int, Marker]:
    assert array.markers[0].action == Marker.DELETEALL
    return {m.id: m for m in array.markers[1:]}


def _top(m: Marker) -> float:
    return m.pose.position.z + 0.5 * m.scale.z


def test_terrain_markers_draw_the_section_its_depth_and_its_drop():
    armed = viz.terrain_marker_array(
        _terrain(active=True, kind=1, depth=0.1, x_start=2.0, x_end=2.3, drop_time=math.nan)
    )
    ms = _by_id(armed)
    assert set(ms) == {0, 1, 2, 3}  # no risers while level
    assert ms[1].scale.x == pytest.approx(0.3) and ms[1].pose.position.x == pytest.approx(2.15)
    assert _top(ms[1]) == pytest.approx(0.0) and _top(ms[0]) == pytest.approx(0.0)
    assert ms[3].type == Marker.TEXT_VIEW_FACING
    assert ms[3].text == 'unplanned 10.0 cm: level until the swing foot approaches'
    assert all(m.header.frame_id == WORLD_FRAME for m in armed.markers)
    assert armed.markers[1].header.stamp == Time(sec=5, nanosec=250_000_000)

    dropped = _by_id(
        viz.terrain_marker_array(
            _terrain(
                active=True,
                kind=1,
                depth=0.1,
                current_depth=0.1,
                x_start=2.0,
                x_end=2.3,
                drop_time=5.125,
            )
        )
    )
    assert _top(dropped[1]) == pytest.approx(-0.1)
    assert dropped[3].text == 'unplanned 10.0 cm: dropped at 5.125 s'
    for wall in (4, 5):  # the risers span the depth
        assert dropped[wall].scale.z == pytest.approx(0.1) and _top(dropped[wall]) == 0.0
    assert dropped[4].pose.position.x < 2.0 < 2.3 < dropped[5].pose.position.x

    planned_curb = _by_id(
        viz.terrain_marker_array(
            _terrain(
                active=True,
                kind=0,
                depth=0.05,
                current_depth=0.05,
                x_start=1.0,
                x_end=math.inf,
                drop_time=math.nan,
            )
        )
    )
    assert 2 not in planned_curb and 5 not in planned_curb  # a curb: no ground after
    assert planned_curb[1].scale.x == pytest.approx(viz.CURB_DRAWN_M)
    assert planned_curb[3].text == 'planned 5.0 cm: lowered'

    flat = _by_id(viz.terrain_marker_array(_terrain(active=False, x_start=math.nan)))
    assert set(flat) == {0} and _top(flat[0]) == pytest.approx(0.0)


def test_terrain_markers_are_rebuilt_only_on_change():
    cache = viz.TerrainMarkers()
    a = _terrain(active=True, kind=1, depth=0.1, x_start=2.0, x_end=2.3, drop_time=math.nan)
    first = cache.bytes_of(a)
    a.header.stamp = Time(sec=6)  # a later publication of the same terrain (NaN drop time)
    a.drop_time = float('nan')
    assert cache.bytes_of(a) is first
    a.current_depth, a.drop_time = 0.1, 6.0
    changed = cache.bytes_of(a)
    assert changed is not first
    assert _by_id(deserialize_message(changed, MarkerArray))[3].text.endswith('6.000 s')
