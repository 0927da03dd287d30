"""What viewers draw, from a bag of a short run: /tf, /tf_static, /robot_description and the
terrain marker are in it, read by rosbags (a reader that knows only the standard types); the
transforms are the model's body poses at the recorded state (recomputed with MuJoCo from the
/cassie/state/low_rate qpos of the same tick); the URDF parses and names every body; a recorder
that starts after the bridge still gets the latched topics.

One run: planned 10 cm downstep at 0.6 m/s, event at 3 s, 3 s of walking (about 15-25 s of wall
time on the 2-core machine), the 2 kHz topics left out of the bag.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import time
import xml.etree.ElementTree as ET

from cassie_description import model_paths
from cassie_description.urdf import robot_bodies, urdf_from_model
from downstep_tools.bags.bag_writer import counts_path
from downstep_tools.paths import REPO_ROOT as ROOT
from downstep_tools.testing import wait_for
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import mujoco
import numpy as np
import pytest

pytestmark = pytest.mark.ros

SMALL_BAG = '^/(clock|cassie/state|cassie/torque_command|cassie/joint_states)$'
VIEW_TOPICS = {
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
    '/robot_description': 'std_msgs/msg/String',
    '/downstep/terrain_marker': 'visualization_msgs/msg/MarkerArray',
}
DEPTH_M = 0.10


_CACHE: dict = {}  # the one run and what is read from its bag, shared by the tests


def _run(ros_env, ros_domain, tmp_path) -> tuple[Path, str]:
    if 'run' not in _CACHE:
        bag = tmp_path / 'view.mcap'
        cmd = [
            'bash',
            str(ROOT / 'scripts' / 'run_downstep.sh'),
            *('--scenario', 'planned', '--height', str(DEPTH_M), '--speed', '0.6'),
            *('--at', '3', '--duration', '3', '--pipelined', '--no-plots'),
            *('--domain-id', str(ros_domain), '--record-exclude', SMALL_BAG, '--bag', str(bag)),
        ]
        res = subprocess.run(
            cmd, capture_output=True, text=True, timeout=600, env=ros_env, cwd=ROOT
        )
        report = (
            f'$ {" ".join(cmd)}\nrc {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}'
        )
        assert res.returncode == 0 and bag.exists(), report
        _CACHE['run'] = (bag, report)
    return _CACHE['run']


def _rosbags_messages(bag: Path) -> dict[str, list]:
    """(log_time, message) per viewer topic, decoded by rosbags."""
    from rosbags.highlevel import AnyReader

    out = {t: [] for t in VIEW_TOPICS}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in VIEW_TOPICS]
        for c in conns:
            assert c.msgtype == VIEW_TOPICS[c.topic], c.topic
        for c, t, raw in reader.messages(connections=conns):
            out[c.topic].append((t, reader.deserialize(raw, c.msgtype)))
    return out


def _states(bag: Path) -> dict[int, np.ndarray]:
    """stamp [ns] -> qpos of /cassie/state/low_rate."""
    out = {}
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=['/cassie/state/low_rate']):
            s = msg.header.stamp
            out[s.sec * 1_000_000_000 + s.nanosec] = np.array(msg.qpos)
    return out


@pytest.fixture
def run(ros_env, ros_domain, tmp_path):
    return _run(ros_env, ros_domain, tmp_path)


@pytest.fixture
def view(run):
    if 'view' not in _CACHE:
        _CACHE['view'] = _rosbags_messages(run[0])
    return _CACHE['view']


@pytest.fixture
def states(run):
    if 'states' not in _CACHE:
        _CACHE['states'] = _states(run[0])
    return _CACHE['states']


@pytest.fixture(scope='module')
def model():
    return model_paths.load_model('project')


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_the_bag_has_the_viewer_topics(run, view, states):
    bag, report = run
    with open(bag, 'rb') as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    counts = {
        c.topic: summary.statistics.channel_message_counts.get(i, 0)
        for i, c in summary.channels.items()
    }
    for topic in VIEW_TOPICS:
        assert topic in channels, f'{topic} not in the bag\n{report}'
    for topic in ('/tf_static', '/robot_description'):
        assert counts[topic] == 1, (topic, counts[topic])
        assert 'durability: 1' in channels[topic].metadata['offered_qos_profiles']  # latched
    # /tf at the low rate: one per low-rate state (those of tick 0 repeated until the first
    # command too), over 5 s of sim time at 200 Hz
    assert abs(counts['/tf'] - counts['/cassie/state/low_rate']) <= 2, counts
    assert counts['/tf'] > 1000, counts
    assert len(states) > 1000
    assert len(view['/downstep/terrain_marker']) >= 50  # 10 Hz over 6 s of sim


def test_transforms_are_the_models_body_poses_at_the_recorded_state(view, states, model):
    """Every 10th /tf: each parent -> child transform against MuJoCo's kinematics of the
    /cassie/state/low_rate qpos with the same stamp (computed here with MuJoCo's functions)."""
    data = mujoco.MjData(model)
    checked = 0
    for _, msg in view['/tf'][::10]:
        t_ns = _stamp_ns(msg.transforms[0].header.stamp)
        assert all(_stamp_ns(t.header.stamp) == t_ns for t in msg.transforms)
        if t_ns not in states:
            continue
        data.qpos[:] = states[t_ns]
        mujoco.mj_kinematics(model, data)
        for t in msg.transforms:
            c = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, t.child_frame_id)
            p = (
                0
                if t.header.frame_id == 'world'
                else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, t.header.frame_id)
            )
            assert c > 0 and p >= 0 and int(model.body_parentid[c]) == p, t.child_frame_id
            rel = data.xmat[p].reshape(3, 3).T @ (data.xpos[c] - data.xpos[p])
            q = np.zeros(4)
            conj = np.zeros(4)
            mujoco.mju_negQuat(conj, data.xquat[p])
            mujoco.mju_mulQuat(q, conj, data.xquat[c])
            tr, r = t.transform.translation, t.transform.rotation
            assert np.abs(rel - (tr.x, tr.y, tr.z)).max() < 1e-9, t.child_frame_id
            assert abs(abs(float(np.dot(q, (r.w, r.x, r.y, r.z)))) - 1.0) < 1e-12
        checked += 1
    assert checked > 90, checked
    # the pelvis moved forward over the run (a walking robot, not a frozen one)
    xs = [m.transforms[0].transform.translation.x for _, m in view['/tf']]
    assert xs[-1] - xs[0] > 1.0


def test_the_urdf_parses_and_names_every_body(view, model):
    ((_, description),) = view['/robot_description']
    root = ET.fromstring(description.data)
    links = [link.get('name') for link in root.iter('link')]
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in robot_bodies(model)]
    assert links == bodies and len(links) == 25
    assert description.data == urdf_from_model(model)  # the bridge's model, as generated
    ((_, static),) = view['/tf_static']
    _, first = view['/tf'][0]
    children = [t.child_frame_id for t in static.transforms + first.transforms]
    assert sorted(children) == sorted(links)  # every link has its frame, from /tf or /tf_static


def test_the_terrain_marker_draws_the_lowered_section(view, run):
    from downstep_tools import series as bag_series

    terrain = [m for _, m in bag_series.load(run[0]).terrain if m.active]
    assert terrain, 'no section in the run'
    section = terrain[-1]
    last = view['/downstep/terrain_marker'][-1][1]
    by_id = {m.id: m for m in last.markers if m.action == 0}  # ADD
    box = by_id[1]
    assert box.header.frame_id == 'world'
    assert box.pose.position.x - box.scale.x / 2 == pytest.approx(section.x_start, abs=1e-9)
    assert box.pose.position.x + box.scale.x / 2 == pytest.approx(section.x_end, abs=1e-9)
    assert box.pose.position.z + box.scale.z / 2 == pytest.approx(-DEPTH_M, abs=1e-9)
    assert by_id[3].text == 'planned 10.0 cm: lowered'
    first = view['/downstep/terrain_marker'][0][1]
    assert [m.id for m in first.markers if m.action == 0] == [0]  # flat before the event


def test_a_late_recorder_still_gets_the_latched_topics(processes, tmp_path):
    """The bridge alone (lockstep, no controller: it never steps), the recorder started 2 s
    after it: /robot_description and /tf_static are in the bag (transient local)."""
    bridge = processes.start_node('bridge_node')
    assert wait_for(lambda: 'model ' in bridge.log() or not bridge.running, 60.0), bridge.tail()
    assert bridge.running, bridge.tail()
    time.sleep(2.0)
    bag = tmp_path / 'late.mcap'
    ready = bag.with_suffix('.ready')
    recorder = processes.start(
        ['python', ROOT / 'scripts' / 'record_bag.py', '--all', '-o', bag, '--ready-file', ready],
        'recorder',
    )
    assert wait_for(lambda: ready.exists() or not recorder.running, 30.0), recorder.tail()
    time.sleep(3.0)
    assert processes.stop(recorder) == 0, recorder.tail()
    counts = json.loads(counts_path(bag).read_text())['counts']
    assert counts.get('/robot_description') == 1 and counts.get('/tf_static') == 1, counts
