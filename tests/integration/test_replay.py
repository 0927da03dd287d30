"""A replayed bag reaches a subscriber with the same messages, counts and order per topic."""

import signal
import subprocess
import time

from downstep_tools.paths import REPO_ROOT
import pytest

REPLAY = REPO_ROOT / 'scripts' / 'replay_bag.sh'
RATE_HZ = 2000.0
TICKS = 2000  # 1 s of bag at 2 kHz
T0_NS = 5_000_000_000  # log time (sim clock) of the first message [ns]
WALL0_NS = 1_700_000_000_000_000_000  # publish time (wall receive time) of the first [ns]
WALL_PER_SIM = 3.0  # the recorded run took 3 s of wall time per s of sim time [-]


def _stamp(msg_stamp, tick: int) -> None:
    t_ns = round(tick * 1e9 / RATE_HZ)
    msg_stamp.sec, msg_stamp.nanosec = divmod(t_ns, 1_000_000_000)


def aligned(messages: list[bytes]) -> list[bytes]:
    """CDR payloads padded with zeros to a multiple of 4 bytes, as Fast DDS delivers them
    (rclpy's serialize_message does not pad; the transport does)."""
    return [m + bytes(-len(m) % 4) for m in messages]


def make_bag(path, ticks: int = TICKS) -> dict[str, list[bytes]]:
    """A bag of graph traffic (per-tick topics at 2 kHz, low rate, a latched announce), written
    with the project's BagWriter as the recorder writes it (log time the sim clock, publish time
    the wall receive time of a run slower than real time); returns the CDR bytes per topic in
    log-time order."""
    from downstep_msgs.msg import CassieState, DownstepEvent, TorqueCommand
    from downstep_tools.bags.bag_writer import BagWriter
    from downstep_tools.bags.graph_topics import GRAPH_TOPICS
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    writer = BagWriter(path)
    channels = {
        t: writer.add_topic(t, GRAPH_TOPICS[t].type_name, GRAPH_TOPICS[t].qos)
        for t in (
            '/clock',
            '/cassie/state',
            '/cassie/torque_command',
            '/cassie/state/low_rate',
            '/downstep/announce',
        )
    }
    expected = {t: [] for t in channels}
    state, command, clock, event = CassieState(), TorqueCommand(), Clock(), DownstepEvent()
    state.qpos = [0.1] * 35
    state.qvel = [0.2] * 32
    for tick in range(ticks):
        t_log = T0_NS + round(tick * 1e9 / RATE_HZ)
        t_wall = WALL0_NS + round(WALL_PER_SIM * tick * 1e9 / RATE_HZ)
        _stamp(clock.clock, tick)
        _stamp(state.header.stamp, tick)
        _stamp(command.header.stamp, tick)
        state.tick = command.tick = tick
        out = [('/clock', clock), ('/cassie/state', state), ('/cassie/torque_command', command)]
        if tick % 10 == 0:
            out.append(('/cassie/state/low_rate', state))
        if tick in (0, ticks // 2):
            event.depth = 0.05 + tick * 1e-5
            out.append(('/downstep/announce', event))
        for topic, msg in out:
            data = serialize_message(msg)
            writer.write(channels[topic], data, t_log, t_wall)
            expected[topic].append(data)
    writer.close()
    return expected


class RawCollector:
    """Raw subscriptions (bytes as received) on the given topics of a RosTestNode."""

    def __init__(self, test_node, topics: list[str]):
        from downstep_tools.bags.conversions import message_class, qos_profile
        from downstep_tools.bags.graph_topics import GRAPH_TOPICS

        self.received = {t: [] for t in topics}
        self.first_wall, self.last_wall = None, None
        for topic in topics:
            spec = GRAPH_TOPICS[topic]
            test_node.node.create_subscription(
                message_class(spec.type_name),
                topic,
                self._callback(topic),
                qos_profile(spec.qos, depth=4000),
                raw=True,
            )

    def _callback(self, topic):
        def on_message(data: bytes) -> None:
            now = time.monotonic()
            if self.first_wall is None:
                self.first_wall = now
            self.last_wall = now
            self.received[topic].append(data)

        return on_message

    def total(self) -> int:
        return sum(len(v) for v in self.received.values())


def replay(processes, bag, *args):
    return processes.start(
        [REPLAY, bag, '--wait-for-subscribers', '20', '--delay', '0.5', *args],
        'replay',
        through_env_sh=False,
    )


@pytest.mark.ros
def test_replayed_messages_arrive_with_the_same_counts_bytes_and_order(
    processes, ros_node, tmp_path
):
    bag = tmp_path / 'source.mcap'
    expected = make_bag(bag)
    node = ros_node('replay_subscriber')
    collector = RawCollector(node, sorted(expected))
    player = replay(processes, bag)
    want = sum(len(v) for v in expected.values())
    node.wait_for(lambda: collector.total() >= want or not player.running, 60.0)
    node.spin_for(0.3)  # anything extra would show up now
    assert player.wait(15) == 0, player.tail()
    for topic, messages in expected.items():
        got = collector.received[topic]
        assert len(got) == len(messages), f'{topic}: {len(got)} received of {len(messages)}'
        assert aligned(got) == aligned(messages), f'{topic}: bytes or order differ'
    # Paced by log time (sim time): the bag spans (TICKS - 1) / RATE_HZ s of it, and 3 times
    # that of publish time (wall time of the recorded run), which must not matter.
    span_s = (TICKS - 1) / RATE_HZ
    assert 0.9 * span_s < collector.last_wall - collector.first_wall < 1.5 * span_s + 0.3


@pytest.mark.ros
def test_topic_selection_and_rate(processes, ros_node, tmp_path):
    bag = tmp_path / 'source.mcap'
    expected = make_bag(bag)
    node = ros_node('replay_subscriber')
    collector = RawCollector(node, sorted(expected))
    player = replay(processes, bag, '--topics', '/clock', '/downstep/announce', '--rate', '4')
    node.wait_for(lambda: not player.running, 60.0)
    assert player.wait(1) == 0, player.tail()
    node.spin_for(0.3)
    assert aligned(collector.received['/clock']) == aligned(expected['/clock'])
    assert aligned(collector.received['/downstep/announce']) == aligned(
        expected['/downstep/announce']
    )
    for topic in ('/cassie/state', '/cassie/torque_command', '/cassie/state/low_rate'):
        assert collector.received[topic] == [], f'{topic} was not selected'
    span_s = (TICKS - 1) / RATE_HZ / 4
    assert 0.9 * span_s < collector.last_wall - collector.first_wall < span_s + 1.5


@pytest.mark.ros
def test_loop_replays_until_stopped(processes, ros_node, tmp_path):
    bag = tmp_path / 'short.mcap'
    expected = make_bag(bag, ticks=20)
    node = ros_node('replay_subscriber')
    collector = RawCollector(node, ['/clock'])
    player = replay(processes, bag, '--topics', '/clock', '--loop', '--rate', '2')
    assert node.wait_for(lambda: len(collector.received['/clock']) >= 3 * 20, 30.0), player.tail()
    player.send_signal(signal.SIGINT)
    assert player.wait(10) == 0, player.tail()
    got = collector.received['/clock']
    full = len(got) // 20 * 20
    assert aligned(got[:full]) == aligned(expected['/clock']) * (full // 20)  # whole passes
    assert 'stopped by SIGINT' in player.log()


@pytest.mark.ros
def test_bad_arguments_are_refused(ros_env, tmp_path):
    bag = tmp_path / 'source.mcap'
    make_bag(bag, ticks=5)
    for args, needle in (
        ([tmp_path / 'missing.mcap'], 'not found'),
        ([bag, '--rate', '0'], '--rate'),
        ([bag, '--rate', 'nan'], '--rate'),
        ([bag, '--topics', '/nope'], 'not in the bag'),
    ):
        result = subprocess.run(
            [REPLAY, *map(str, args)], env=ros_env, capture_output=True, text=True, timeout=60
        )
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        assert needle in result.stderr, (args, result.stderr)
