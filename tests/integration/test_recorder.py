"""The MCAP recorder keeps every message published into it, and its bags open without our code."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile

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
        assert got['publish_times'] == keys, f'{topic}: publish_time is not the header stamp'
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
