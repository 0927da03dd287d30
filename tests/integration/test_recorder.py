"""The MCAP recorder keeps every message published into it, on the sim clock, and its bags open
without our code (mcap + mcap_ros2 alone, and rosbags)."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from downstep_tools.paths import REPO_ROOT
from downstep_tools.testing import wait_for
import pytest

NODES = Path(__file__).resolve().parent / 'nodes'
RECORD = REPO_ROOT / 'scripts' / 'record_bag.py'
PER_TICK_TOPICS = ('/clock', '/cassie/state', '/cassie/torque_command', '/controller/status')


def read_bag_without_project(bag: Path) -> dict:
    """The standalone reader (mcap + mcap_ros2 only) in an environment without the workspace."""
    env = {'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', tempfile.gettempdir())}
    result = subprocess.run(
        [sys.executable, NODES / 'read_bag_standalone.py', bag],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def start_recorder(processes, bag: Path, *args: str):
    ready = bag.with_suffix('.ready')
    recorder = processes.start(
        ['python', RECORD, '-o', bag, '--ready-file', ready, *args], 'recorder'
    )
    assert wait_for(lambda: ready.exists() or not recorder.running, 20.0) and recorder.running, (
        f'recorder did not come up:\n{recorder.tail()}'
    )
    return recorder


@pytest.mark.ros
def test_nothing_published_at_2khz_is_missing_from_the_bag(processes, tmp_path):
    bag = tmp_path / 'graph.mcap'
    recorder = start_recorder(processes, bag, '--all')
    report_path = tmp_path / 'sent.json'
    t_wall_before_ns = time.time_ns()
    publisher = processes.start(
        [
            'python',
            NODES / 'graph_publisher.py',
            '--rate',
            '2000',
            '--ticks',
            '3000',
            '--settle',
            '0.5',
            '--report',
            report_path,
        ],
        'publisher',
    )
    assert publisher.wait(90) == 0, publisher.tail()
    t_wall_after_ns = time.time_ns()
    report = json.loads(report_path.read_text())
    timing = {k: v for k, v in report.items() if k not in ('keys', 'sent')}
    # Nominally 2 kHz per topic; a loaded machine stalls the publisher now and then (it then
    # shifts its schedule instead of bursting, as a lockstep bridge would).
    assert report['achieved_rate_hz'] > 1000, timing
    assert processes.stop(recorder) == 0 and recorder.stop_signal_used == 'SIGINT', recorder.tail()

    bag_view = read_bag_without_project(bag)
    assert not bag_view['workspace_importable']  # decoded from the bag's schemas alone
    assert bag_view['profile'] == 'ros2' and bag_view['has_summary']
    assert bag_view['chunks'] >= 1 and bag_view['indexed_chunks'] == bag_view['chunks']
    assert set(bag_view['compressions']) <= {'zstd', 'lz4'}
    topics = bag_view['topics']
    for topic, keys in report['keys'].items():
        assert topic in topics, f'{topic} not in the bag'
        got = topics[topic]
        assert got['schema_encoding'] == 'ros2msg' and got['message_encoding'] == 'cdr'
        assert got['qos_metadata']
        missing = sorted(set(keys) - set(got['keys']))
        assert not missing, (
            f'{topic}: {len(missing)} of {len(keys)} missing, first '
            f'{missing[:5]}; publisher timing {timing}'
        )
        assert got['keys'] == keys, f'{topic}: order or duplicates differ from what was sent'
        assert got['log_times'] == sorted(got['log_times']), f'{topic}: log_time not monotonic'
        # log_time: the sim clock (the publisher's /clock runs from 0 at tick / rate)
        assert 0 <= got['log_times'][0] and got['log_times'][-1] <= report['keys']['/clock'][-1]
        publish = got['publish_times']  # the wall receive time
        assert t_wall_before_ns < publish[0] and publish[-1] < t_wall_after_ns, topic
    assert topics['/clock']['log_times'] == report['keys']['/clock']  # its own value
    for topic in PER_TICK_TOPICS:
        assert len(report['keys'][topic]) == 3000

    counts = json.loads(bag.with_name(bag.name + '.counts.json').read_text())
    assert counts['counts'] == {t: e['count'] for t, e in topics.items()}
    assert counts['total'] == bag_view['statistics_message_count']
    assert not any(counts['sequence_gaps'].values()), counts['sequence_gaps']
    assert 'total' in recorder.log() and str(counts['total']) in recorder.log()


@pytest.mark.ros
def test_sigterm_closes_the_bag_and_discovered_topics_get_the_publisher_qos(
    processes, ros_node, tmp_path
):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header

    bag = tmp_path / 'discovered.mcap'
    recorder = start_recorder(
        processes, bag, '/extra/best_effort', '/clock', '--discovery-period', '0.1'
    )
    node = ros_node('extra_publisher')
    # Not a graph topic: the recorder must find it and subscribe best effort (a reliable
    # subscription would never match this publisher).
    pub = node.node.create_publisher(
        Header,
        '/extra/best_effort',
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    ignored = node.node.create_publisher(Header, '/extra/not_selected', 10)
    assert node.wait_for(lambda: pub.get_subscription_count() > 0, 20.0), recorder.tail()
    node.spin_for(0.5)
    sent = []
    for i in range(50):
        msg = Header(frame_id=f'm{i}')
        msg.stamp.sec, msg.stamp.nanosec = 100 + i, 7
        pub.publish(msg)
        ignored.publish(msg)
        sent.append((100 + i) * 1_000_000_000 + 7)
        node.spin_for(0.01)
    node.spin_for(0.5)
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(10) == 0, recorder.tail()

    topics = read_bag_without_project(bag)['topics']
    assert '/extra/not_selected' not in topics
    assert topics['/extra/best_effort']['keys'] == sent
    assert topics['/clock']['count'] == 0
    assert 'best_effort' in recorder.log()
    assert '(stopped by SIGTERM)' in recorder.log()
    # No /clock at all: the messages that waited for one are written at their receive time.
    counts = json.loads(bag.with_name(bag.name + '.counts.json').read_text())
    assert counts['log_time'] == 'receive' and counts['log_time_fallback'] == 'no /clock received'
    log_times = topics['/extra/best_effort']['log_times']
    assert log_times == topics['/extra/best_effort']['publish_times'] == sorted(log_times)
    assert 'WARNING: log_time is the receive time' in recorder.log()


@pytest.mark.ros
def test_log_time_follows_the_sim_clock_and_the_bag_opens_in_rosbags(
    processes, ros_node, tmp_path
):
    """A /clock publisher and a stamped topic (stamps unrelated to the clock), recorded by the
    real recorder: log_time is the latest /clock, publish_time the wall receive time, channels
    carry the type hash rclpy reports, and rosbags' timeline is the /clock span."""
    from mcap.reader import make_reader
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header

    bag = tmp_path / 'sim.mcap'
    recorder = start_recorder(
        processes, bag, '/clock', '/sim/stamped', '--discovery-period', '0.1'
    )
    node = ros_node('sim_publisher')
    qos = QoSProfile(depth=1000)  # reliable; deep, so that nothing is lost at the match
    pub_clock = node.node.create_publisher(Clock, '/clock', qos)
    pub = node.node.create_publisher(Header, '/sim/stamped', qos)
    assert node.wait_for(
        lambda: pub.get_subscription_count() > 0 and pub_clock.get_subscription_count() > 0,
        20.0,
    ), recorder.tail()
    node.spin_for(0.5)
    t_wall_before_ns = time.time_ns()

    def stamped(key: str, stamp_s: int) -> Header:
        msg = Header(frame_id=key)
        msg.stamp.sec = stamp_s
        return msg

    early = [f'early{i}' for i in range(3)]
    for key in early:  # before any /clock
        pub.publish(stamped(key, 999))
        node.spin_for(0.01)
    node.spin_for(0.2)
    ticks, t0_ns, dt_ns = 200, 10_000_000_000, 2_000_000  # 0.4 s of sim time from 10 s
    clock_ns = [t0_ns + k * dt_ns for k in range(ticks)]
    for k, t_ns in enumerate(clock_ns):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        pub_clock.publish(msg)
        pub.publish(stamped(f't{k}', 1_000_000 - k))  # stamps going back: log time does not
        time.sleep(0.004)  # about 0.8 s of wall time for the 0.4 s of sim time
    t_wall_after_ns = time.time_ns()
    node.spin_for(0.5)
    assert processes.stop(recorder) == 0, recorder.tail()

    endpoint_hashes = {
        topic: {str(i.topic_type_hash) for i in node.node.get_publishers_info_by_topic(topic)}
        for topic in ('/clock', '/sim/stamped')
    }
    with open(bag, 'rb') as f:
        reader = make_reader(f)
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
        rows = [(c.topic, m) for _, c, m in reader.iter_messages(log_time_order=False)]
    for topic, hashes in endpoint_hashes.items():
        (ros_hash,) = hashes
        assert ros_hash.startswith('RIHS01_')
        assert channels[topic].metadata['topic_type_hash'] == ros_hash, topic

    log_times = [m.log_time for _, m in rows]
    assert log_times == sorted(log_times), 'log_time decreases in the file'
    clock_log = [m.log_time for t, m in rows if t == '/clock']
    assert clock_log == clock_ns  # every /clock, at its own value
    publish = [m.publish_time for _, m in rows]
    assert all(t_wall_before_ns < t < t_wall_after_ns for t in publish)  # wall receive time
    assert publish == sorted(publish)

    # Each stamped message is at the latest /clock received before it: the one published just
    # before it (its tick), or, if it overtook that /clock on the way, the previous one.
    with AnyReader([bag]) as bag_reader:
        assert bag_reader.message_count == len(rows) == ticks + len(early) + ticks
        assert bag_reader.start_time == clock_ns[0]
        assert bag_reader.end_time - 1 == clock_ns[-1]  # rosbags' end is exclusive
        connections = [c for c in bag_reader.connections if c.topic == '/sim/stamped']
        placed = {}
        for connection, t_log, raw in bag_reader.messages(connections=connections):
            placed[bag_reader.deserialize(raw, connection.msgtype).frame_id] = t_log
    assert list(placed) == early + [f't{k}' for k in range(ticks)]
    assert all(placed[key] == clock_ns[0] for key in early)  # held for the first /clock
    offsets = [(clock_ns[k] - placed[f't{k}']) // dt_ns for k in range(ticks)]
    assert set(offsets) <= {0, 1}, offsets
    assert offsets.count(0) >= 0.9 * ticks, offsets

    counts = json.loads(bag.with_name(bag.name + '.counts.json').read_text())
    assert counts['log_time'] == 'sim_clock' and counts['held_before_first_clock'] == 3
    assert counts['start_time_ns'] == clock_ns[0] and counts['end_time_ns'] == clock_ns[-1]
    wall_s = (counts['receive_end_time_ns'] - counts['receive_start_time_ns']) * 1e-9
    assert counts['duration_s'] == pytest.approx((ticks - 1) * dt_ns * 1e-9)
    assert wall_s > 1.5 * counts['duration_s']  # the timeline is not the wall time


@pytest.mark.ros
def test_negative_stamps_are_recorded_not_fatal(processes, ros_node, tmp_path):
    """A negative header stamp and a negative /clock are legal ROS; MCAP times are unsigned.
    The recorder keeps every message (publish time: the receive time; log time: >= 0)."""
    from downstep_msgs.msg import DownstepEvent
    from rosgraph_msgs.msg import Clock

    bag = tmp_path / 'negative.mcap'
    recorder = start_recorder(
        processes, bag, '/downstep/inject', '/clock', '--publish-time', 'header'
    )
    node = ros_node('negative_stamps')
    events = node.node.create_publisher(DownstepEvent, '/downstep/inject', 10)
    clock = node.node.create_publisher(Clock, '/clock', 10)
    assert node.wait_for(
        lambda: events.get_subscription_count() > 0 and clock.get_subscription_count() > 0, 20.0
    ), recorder.tail()
    node.spin_for(0.5)
    for i, sec in enumerate((-5, -1, 0, 3)):
        tick = Clock()
        tick.clock.sec = sec
        clock.publish(tick)
        ev = DownstepEvent(kind=DownstepEvent.KIND_UNPLANNED, depth=0.05 + 0.01 * i)
        ev.header.stamp.sec = sec
        events.publish(ev)
        node.spin_for(0.1)
    node.spin_for(0.5)
    assert recorder.running, recorder.tail()
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(10) == 0, recorder.tail()
    topics = read_bag_without_project(bag)['topics']
    assert topics['/downstep/inject']['count'] == 4 and topics['/clock']['count'] == 4
    assert [k // 1_000_000_000 for k in topics['/downstep/inject']['keys']] == [-5, -1, 0, 3]
    for entry in topics.values():
        assert min(entry['log_times']) >= 0 and min(entry['publish_times']) >= 0
    assert topics['/clock']['log_times'][-1] == 3_000_000_000


@pytest.mark.ros
def test_recorder_refuses_bad_arguments_before_starting(ros_env, tmp_path):
    existing = tmp_path / 'exists.mcap'
    existing.write_bytes(b'')
    for args, needle in (
        ([], 'nothing to record'),
        (['--all', '-o', str(existing)], 'exists'),
        (['relative/topic', '-o', str(tmp_path / 'x.mcap')], 'absolute'),
        (['--all', '--duration', '-1', '-o', str(tmp_path / 'y.mcap')], '--duration'),
    ):
        result = subprocess.run(
            [sys.executable, RECORD, *args],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 2, (args, result.stderr)
        assert needle in result.stderr, (args, result.stderr)
    assert existing.read_bytes() == b''
