"""bridge_node as a separate process, driven by a fake lockstep controller in this test.

Claims: state at 2 kHz of sim time (tick +1, stamps 0.5 ms apart) with a monotonic /clock and
the ground-truth topics at their rate; a bad /downstep/inject event is rejected and nothing
changes; two lockstep runs fed the same commands give identical states; only the commands on
the run's command channel count (a rogue answering every state first on /cassie/torque_command
is not even read: named, counted, never applied); every event of a burst is answered, accepted
or rejected, in the log and on /downstep/decision; the watchdog damps and a fresh command
resumes (a command for a tick not published yet does not); realtime follows the wall clock;
/cassie/release releases; SIGINT and SIGTERM end the node cleanly (exit 0). Processes, domains
and test nodes come from the shared harness (downstep_tools.testing, its fixtures
downstep_tools.pytest_fixtures via tests/conftest.py): per-test ROS_DOMAIN_ID, process groups,
SIGINT/SIGTERM/SIGKILL cleanup also on failure.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import re
import signal
import subprocess
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip('rclpy')
from downstep_common import command_channel  # noqa: E402
from downstep_common.command_channel import CHANNEL_TOPIC  # noqa: E402
from downstep_msgs.msg import (  # noqa: E402
    CassieState,
    CommandChannel,
    DownstepDecision,
    DownstepEvent,
    TerrainState,
    TorqueCommand,
)
from geometry_msgs.msg import Vector3Stamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Empty  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BRIDGE = ROOT / 'ros2_ws/install/cassie_mujoco_bridge/lib/cassie_mujoco_bridge/bridge_node'
PARAMS = ROOT / 'ros2_ws/src/cassie_mujoco_bridge/config/bridge.yaml'
DT_NS = 500_000


def qos(depth, transient_local=False):
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


class Bridge:
    """The bridge process, started and stopped by the harness's ProcessGroup."""

    def __init__(self, processes, name: str, *params: str):
        if not BRIDGE.is_file():
            pytest.fail(f'{BRIDGE} is not built: run scripts/setup.sh', pytrace=False)
        cmd = [str(BRIDGE), '--ros-args', '--params-file', str(PARAMS)]
        for p in params:
            cmd += ['-p', p]
        self.processes = processes
        self.proc = processes.start(cmd, name=name)

    def output(self) -> str:
        return self.proc.log()

    def stop(self, first=signal.SIGINT, timeout=15.0) -> int:
        """`first` signal to the group; the harness escalates to SIGTERM and SIGKILL."""
        if first != signal.SIGINT and self.proc.running:
            self.proc.send_signal(first)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        return self.processes.stop(self.proc, sigint_timeout=timeout)


class FakeController:
    """Answers every /cassie/state with a TorqueCommand of the same tick (lockstep), on the
    bridge's command channel once it has it, and records every topic of the bridge. Built on
    the harness's RosTestNode."""

    def __init__(self, test_node, torque_of_tick=None, stop_at_tick=None):
        self.test_node = test_node
        self.torque_of_tick = torque_of_tick or (lambda k: [0.0] * 10)
        self.stop_at_tick = stop_at_tick
        self.states, self.clock_ns = [], []
        self.applied: dict[int, np.ndarray] = {}  # tick -> CassieState.applied_torque [N m]
        self.before_answer = None  # called with each state before it is answered
        self.low, self.odom, self.joints, self.terrain, self.announce = [], [], [], [], []
        self.wrench = {'left': [], 'right': []}
        self.force_peak = []
        n = test_node.node
        self.pub_cmd = None  # on the channel's topic
        self.channel: list[CommandChannel] = []
        n.create_subscription(
            CommandChannel, CHANNEL_TOPIC, self.on_channel, qos(10, transient_local=True)
        )
        self.pub_inject = n.create_publisher(DownstepEvent, '/downstep/inject', qos(10))
        self.pub_release = n.create_publisher(Empty, '/cassie/release', qos(1))
        n.create_subscription(CassieState, '/cassie/state', self.on_state, qos(1))
        n.create_subscription(
            Clock,
            '/clock',
            lambda m: self.clock_ns.append(m.clock.sec * 10**9 + m.clock.nanosec),
            qos(1),
        )
        n.create_subscription(CassieState, '/cassie/state/low_rate', self.low.append, qos(10))
        n.create_subscription(Odometry, '/cassie/odom', self.odom.append, qos(10))
        n.create_subscription(JointState, '/cassie/joint_states', self.joints.append, qos(10))
        for side in ('left', 'right'):
            n.create_subscription(
                WrenchStamped, f'/cassie/foot_wrench/{side}', self.wrench[side].append, qos(10)
            )
        n.create_subscription(
            Vector3Stamped, '/cassie/foot_force_peak', self.force_peak.append, qos(10)
        )
        n.create_subscription(TerrainState, '/downstep/terrain', self.terrain.append, qos(10))
        n.create_subscription(
            DownstepEvent,
            '/downstep/announce',
            self.announce.append,
            qos(10, transient_local=True),
        )
        self.cmd = TorqueCommand()

    def on_channel(self, m: CommandChannel):
        self.channel.append(m)
        if self.pub_cmd is None:
            self.pub_cmd = self.test_node.node.create_publisher(TorqueCommand, m.topic, qos(1))

    def on_state(self, m: CassieState):
        self.states.append(
            (
                m.tick,
                m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                np.array(m.qpos),
                np.array(m.qvel),
                m.mode,
                m.left_foot_wrench.force.z,
            )
        )
        self.applied[m.tick] = np.array(m.applied_torque)
        if self.before_answer is not None:
            self.before_answer(m)
        if self.pub_cmd is None or self.stop_at_tick is not None and m.tick >= self.stop_at_tick:
            return
        self.cmd.header.stamp = m.header.stamp
        self.cmd.tick = m.tick
        self.cmd.torque = np.asarray(self.torque_of_tick(m.tick), dtype=float)
        self.pub_cmd.publish(self.cmd)

    def spin_until(self, cond, timeout_s: float, bridge: Bridge) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            self.test_node.spin_once(0.01)
            if cond():
                return True
            if not bridge.proc.running:
                raise AssertionError(
                    f'the bridge exited (rc {bridge.proc.poll()}):\n' + bridge.output()[-3000:]
                )
        return False

    def last_tick(self) -> int:
        return self.states[-1][0] if self.states else -1

    def close(self):
        self.test_node.close()


@pytest.fixture
def graph(processes, ros_node):
    """Factory: start a bridge and a fake controller on this test's domain (the harness stops
    and closes them at teardown)."""
    count = [0]

    def start(*params, torque_of_tick=None, stop_at_tick=None):
        count[0] += 1
        bridge = Bridge(processes, f'bridge{count[0]}', *params)
        ctl = FakeController(ros_node(f'fake_controller{count[0]}'), torque_of_tick, stop_at_tick)
        return bridge, ctl

    return start


def test_state_at_2khz_with_monotonic_clock_and_ground_truth(graph):
    n = 2000  # 1 s of sim time
    bridge, ctl = graph('release_after_s:=0.5')
    assert ctl.spin_until(lambda: ctl.last_tick() >= n, 120.0, bridge), (
        f'only reached tick {ctl.last_tick()}:\n{bridge.output()[-2000:]}'
    )
    ctl.spin_until(lambda: False, 0.3, bridge)  # collect the low-rate stragglers
    ticks = np.array([s[0] for s in ctl.states])
    stamps = np.array([s[1] for s in ctl.states])
    # Discovery may repeat state 0; after that every tick exactly once, in order.
    first = int(np.argmax(ticks > 0))
    assert (ticks[:first] == 0).all()
    np.testing.assert_array_equal(np.diff(ticks[first - 1 :]), 1)
    np.testing.assert_array_equal(stamps, ticks * DT_NS)  # 0.5 ms of sim time per tick
    clock = np.array(ctl.clock_ns)
    assert (np.diff(clock) >= 0).all() and clock[-1] >= n * DT_NS
    assert (np.diff(clock[clock > 0]) > 0).all()  # strictly increasing once stepping
    # The hold is released at 0.5 s of sim time.
    modes = {s[0]: s[4] for s in ctl.states}
    assert modes[500] == CassieState.MODE_HELD and modes[1002] == CassieState.MODE_RUNNING
    # 200 Hz topics: every 10 ticks, stamped on multiples of 5 ms.
    k_last = ctl.last_tick()
    for name, msgs in (
        ('low_rate', ctl.low),
        ('odom', ctl.odom),
        ('joints', ctl.joints),
        ('wrench left', ctl.wrench['left']),
        ('wrench right', ctl.wrench['right']),
        ('force peak', ctl.force_peak),
    ):
        st = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs])
        st = np.unique(st)  # discovery repeats tick 0
        assert len(st) >= k_last // 10 - 1, name
        np.testing.assert_array_equal(st % (10 * DT_NS), 0, err_msg=name)
        np.testing.assert_array_equal(np.diff(st), 10 * DT_NS, err_msg=name)
    assert ctl.odom[-1].header.frame_id == 'world'
    assert len(ctl.joints[-1].name) == len(ctl.joints[-1].position) > 10
    # The ground pushes up on the feet once the hold is released (the unpowered robot bounces,
    # so a foot may be in the air at any one sample: the largest force over the run counts).
    assert max(m.wrench.force.z for m in ctl.wrench['left']) > 50.0
    assert max(m.wrench.force.z for m in ctl.wrench['right']) > 50.0
    assert len(ctl.terrain) >= 10  # 10 Hz of sim time over 1 s
    # /cassie/foot_force_peak: the largest left-foot force of the 10 ticks up to its own (the
    # states carry every tick's force); the release at 0.5 s drops the robot onto its feet
    fz_left = {s[0]: s[5] for s in ctl.states}
    checked = 0
    for m in ctl.force_peak:
        k = (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // DT_NS
        window = [fz_left[j] for j in range(k - 9, k + 1) if j in fz_left]
        if k >= 10 and len(window) == 10:
            assert m.vector.x == pytest.approx(max(window), abs=1e-9), k
            checked += 1
    assert checked >= k_last // 10 - 5, checked
    assert max(m.vector.x for m in ctl.force_peak) > 50.0  # the feet were loaded
    # SIGINT ends the node cleanly.
    rc = bridge.stop()
    assert rc == 0, bridge.output()[-2000:]
    assert 'done:' in bridge.output()


def _event(kind, depth, length=0.0, x_start=math.nan):
    e = DownstepEvent()
    e.kind, e.depth, e.length, e.x_start = kind, depth, length, x_start
    return e


def test_bad_inject_is_rejected_and_nothing_changes(graph):
    bridge, ctl = graph()
    assert ctl.spin_until(lambda: ctl.last_tick() >= 200, 60.0, bridge)
    assert ctl.spin_until(lambda: ctl.pub_inject.get_subscription_count() > 0, 10.0, bridge)
    bad = [
        _event(0, math.nan),
        _event(0, -0.05),
        _event(0, 0.5),
        _event(9, 0.1),
        _event(0, 0.1, length=-1.0),
    ]
    n_terrain = len(ctl.terrain)
    for e in bad:
        ctl.pub_inject.publish(e)
    ctl.spin_until(lambda: bridge.output().count('REJECTED') >= len(bad), 10.0, bridge)
    out = bridge.output()
    assert out.count('REJECTED') == len(bad), out[-3000:]
    for why in (
        'depth must be finite',
        'depth must be >= 0',
        'exceeds max_depth_m',
        'unknown kind',
        'length must be',
    ):
        assert why in out
    t_stop = ctl.last_tick() + 400  # 0.2 s of sim time: two 10 Hz terrain messages
    assert ctl.spin_until(lambda: ctl.last_tick() >= t_stop, 60.0, bridge)
    assert len(ctl.terrain) > n_terrain
    assert all(not t.active and t.current_depth == 0.0 for t in ctl.terrain)
    assert ctl.announce == []
    # A good planned event is accepted and announced with its placement; a second one while it
    # is under way is rejected.
    ctl.pub_inject.publish(_event(0, 0.1, length=0.4, x_start=0.6))
    assert ctl.spin_until(lambda: len(ctl.announce) == 1 and ctl.terrain[-1].active, 20.0, bridge)
    a = ctl.announce[0]
    assert (a.kind, a.depth, a.x_start) == (0, 0.1, 0.6) and a.length == pytest.approx(0.4)
    assert ctl.terrain[-1].current_depth == 0.1 and ctl.terrain[-1].x_end == pytest.approx(1.0)
    ctl.pub_inject.publish(_event(1, 0.05, x_start=3.0))
    ctl.spin_until(lambda: 'under way' in bridge.output(), 10.0, bridge)
    assert 'under way' in bridge.output()
    assert ctl.terrain[-1].x_start == 0.6 and len(ctl.announce) == 1


def test_a_burst_of_events_is_answered_event_by_event_in_the_log_and_on_the_topic(graph):
    """10 invalid events, then 50 well-formed ones (the first is accepted, the others come
    while it is under way), sent back to back: each gets its decision, in order."""
    bridge, ctl = graph()
    node = ctl.test_node.node
    decisions: list[DownstepDecision] = []
    node.create_subscription(DownstepDecision, '/downstep/decision', decisions.append, qos(1000))
    keep_all = QoSProfile(
        depth=10, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE
    )
    burst = node.create_publisher(DownstepEvent, '/downstep/inject', keep_all)
    assert ctl.spin_until(lambda: ctl.last_tick() >= 200, 60.0, bridge)
    assert ctl.spin_until(lambda: burst.get_subscription_count() > 0, 10.0, bridge)
    events = [_event(7, 0.2)] * 5 + [_event(0, math.nan)] * 5  # unknown kind, NaN depth
    events += [_event(0, 0.001 * (i + 1)) for i in range(50)]  # distinct depths, auto placement
    for e in events:
        burst.publish(e)
    assert ctl.spin_until(lambda: len(decisions) >= len(events), 60.0, bridge), (
        f'{len(decisions)} decisions:\n{bridge.output()[-3000:]}'
    )
    ctl.spin_until(lambda: False, 0.3, bridge)
    assert [d.sequence for d in decisions] == list(range(1, len(events) + 1))
    for e, d in zip(events, decisions, strict=True):
        assert d.event.kind == e.kind and str(d.event.depth) == str(e.depth)
        assert d.accepted == (d.sequence == 11) and d.reason
        assert d.accepted_count + d.rejected_count == d.sequence
    assert (decisions[-1].accepted_count, decisions[-1].rejected_count) == (1, 59)
    assert sum('unknown kind' in d.reason for d in decisions) == 5
    assert sum('depth must be finite' in d.reason for d in decisions) == 5
    assert sum('under way' in d.reason for d in decisions) == 49
    out = bridge.output()
    lines = [ln for ln in out.splitlines() if re.search(r'event \d+: downstep kind=', ln)]
    assert len(lines) == len(events), out[-3000:]
    assert sum('REJECTED' in ln for ln in lines) == 59
    assert bridge.stop() == 0
    assert 'events_accepted 1, events_rejected 59' in bridge.output()


def test_only_the_commands_on_the_run_channel_count(graph, ros_node, tmp_path):
    """A rogue publisher answers every state on /cassie/torque_command before the controller
    (the right tick, 30 N m on every joint, then NaN), another on a channel topic of another
    token: the bridge has no subscription on either, names each publisher once, and applies
    the controller's torques only."""
    stats = tmp_path / 'stats.json'
    bridge, ctl = graph(f'stats_path:={stats}')
    rogue_node = ros_node('rogue').node
    rogue = rogue_node.create_publisher(TorqueCommand, '/cassie/torque_command', qos(1))
    stale_topic = command_channel.topic_of(command_channel.new_token())  # another run's
    stale = rogue_node.create_publisher(TorqueCommand, stale_topic, qos(1))
    sent = [0]
    forged, poisoned = TorqueCommand(), TorqueCommand()
    forged.torque = np.full(10, 30.0)
    poisoned.torque = np.full(10, math.nan)

    def flood(m: CassieState) -> None:
        for c in (forged, poisoned):
            c.header.stamp, c.tick = m.header.stamp, m.tick
            rogue.publish(c)
            stale.publish(c)
            sent[0] += 2

    ctl.before_answer = flood
    assert ctl.spin_until(lambda: ctl.last_tick() >= 600, 120.0, bridge), bridge.output()[-2000:]
    assert rogue.get_subscription_count() == stale.get_subscription_count() == 0
    assert len(ctl.channel) == 1 and ctl.channel[0].topic.startswith('/cassie/torque_command/run_')
    for k in range(1, 601):  # the torque applied at tick k - 1: the controller's zero
        np.testing.assert_array_equal(ctl.applied[k], 0.0, err_msg=f'tick {k}')
    assert all(s[4] != CassieState.MODE_DAMPING for s in ctl.states)
    # the bridge looks the publishers up once a second (wall)
    ctl.spin_until(
        lambda: bridge.output().count('rogue on /cassie/torque_command') >= 2, 20, bridge
    )
    assert bridge.stop() == 0
    out = bridge.output()
    named = [ln for ln in out.splitlines() if 'rogue on /cassie/torque_command' in ln]
    assert len(named) == 2, out[-3000:]
    assert sum(f'{stale_topic} ignored' in ln for ln in named) == 1
    assert all('takes commands from /cassie/torque_command/run_' in ln for ln in named)
    record = json.loads(stats.read_text())
    assert record['unpaired_publishers'] == 2 and 'unpaired_publishers 2' in out
    assert record['command_channel'] == ctl.channel[0].topic
    assert record['bad_commands'] == 0 and record['watchdog_trips'] == 0
    print(f'\nrogue: {sent[0]} commands on /cassie/torque_command, none read, none applied')


def _torques(k: int):
    """A deterministic, non-trivial command sequence [N m]."""
    return [5.0 * math.sin(0.01 * k + j) for j in range(10)]


def test_two_lockstep_runs_fed_the_same_commands_are_identical(graph):
    n = 1200
    runs = []
    for _ in range(2):
        bridge, ctl = graph('release_after_s:=0.2', torque_of_tick=_torques, stop_at_tick=n)
        assert ctl.spin_until(lambda c=ctl: c.last_tick() >= n, 120.0, bridge)
        by_tick = {}
        for tick, _stamp, q, v, _mode, _fz in ctl.states:
            by_tick.setdefault(tick, (q, v))  # discovery duplicates of tick 0 are equal anyway
        runs.append(by_tick)
        ctl.close()
        assert bridge.stop() == 0
    a, b = runs
    assert set(a) == set(b) and len(a) == n + 1
    for k in range(n + 1):
        assert np.array_equal(a[k][0], b[k][0]) and np.array_equal(a[k][1], b[k][1]), k
    # the commands did something: the state moved away from the start
    assert not np.array_equal(a[0][0], a[n][0])


def test_watchdog_damps_when_commands_stop_and_a_fresh_command_resumes(graph):
    bridge, ctl = graph('watchdog_lockstep_s:=0.3', stop_at_tick=400)
    assert ctl.spin_until(lambda: ctl.last_tick() >= 400, 60.0, bridge)
    # No answer to tick 400: after 0.3 s of wall time the bridge damps and steps on its own.
    assert ctl.spin_until(lambda: ctl.last_tick() >= 600, 20.0, bridge), bridge.output()[-2000:]
    modes = {s[0]: s[4] for s in ctl.states}
    assert modes[399] == CassieState.MODE_HELD
    # (keep_last 1: a slow subscriber may miss states while the bridge steps on its own)
    damped = [k for k in modes if 400 < k < 600]
    assert len(damped) > 20 and all(modes[k] == CassieState.MODE_DAMPING for k in damped)
    assert 'watchdog: controller silent for' in bridge.output()
    # Commands for ticks not published yet do not end damping.
    k_damp = ctl.last_tick()
    late = TorqueCommand()
    for tick in (k_damp + 100, k_damp + 10**6, 2**63):
        late.tick = tick
        ctl.pub_cmd.publish(late)
    ctl.spin_until(lambda: False, 0.3, bridge)
    assert 'leaving damping mode' not in bridge.output()
    assert ctl.states[-1][4] == CassieState.MODE_DAMPING and ctl.last_tick() > k_damp
    # The controller answers again: damping ends, lockstep resumes.
    ctl.stop_at_tick = None
    k_resume = ctl.last_tick()
    assert ctl.spin_until(
        lambda: any(s[4] == CassieState.MODE_HELD and s[0] > k_resume for s in ctl.states[-50:]),
        20.0,
        bridge,
    )
    assert 'leaving damping mode' in bridge.output()
    k = ctl.last_tick()
    assert ctl.spin_until(lambda: ctl.last_tick() >= k + 200, 30.0, bridge)
    ticks = [s[0] for s in ctl.states if s[0] > k]
    assert ticks == list(range(k + 1, k + 1 + len(ticks)))
    assert bridge.stop() == 0


def test_realtime_mode_follows_the_wall_clock(graph, tmp_path):
    stats = tmp_path / 'realtime.json'
    bridge, ctl = graph('mode:=realtime', 'watchdog_realtime_s:=0.5', f'stats_path:={stats}')
    assert ctl.spin_until(lambda: ctl.last_tick() >= 1, 60.0, bridge)
    t0, k0 = time.monotonic(), ctl.last_tick()
    ctl.spin_until(lambda: False, 2.0, bridge)
    wall, ticks = time.monotonic() - t0, ctl.last_tick() - k0
    rate = ticks * 0.0005 / wall
    assert 0.2 < rate < 1.05, f'sim/wall = {rate:.2f}'  # never faster than real time
    seq = [s[0] for s in ctl.states]
    assert all(b > a for a, b in zip(seq, seq[1:], strict=False) if a > 0)
    assert bridge.stop(first=signal.SIGTERM) == 0  # SIGTERM ends it cleanly too
    assert 'signal SIGTERM: shutting down' in bridge.output()
    assert 'late_ticks' in bridge.output()
    # the deadline books: every stepped tick is booked, on time or missed
    books = json.loads(stats.read_text())
    assert books['deadline_ticks'] == books['stepped_ticks'] == books['ticks'] > 0
    assert books['on_time_ticks'] + books['missed_ticks'] == books['deadline_ticks']
    assert books['missed_ticks'] >= books['late_ticks']  # an older command: a miss
    assert '% on time (' in bridge.output()
    print(
        f'\nrealtime against the test-process controller: '
        f'{100 * books["on_time_fraction"]:.1f} % of {books["deadline_ticks"]} ticks on time, '
        f'worst lateness {books["worst_lateness_ms"]:.2f} ms'
    )


def test_release_topic_releases_the_pelvis(graph):
    bridge, ctl = graph('release_after_s:=-1.0')  # never by time
    assert ctl.spin_until(lambda: ctl.last_tick() >= 300, 60.0, bridge)
    assert ctl.spin_until(lambda: ctl.pub_release.get_subscription_count() > 0, 10.0, bridge)
    assert all(s[4] == CassieState.MODE_HELD for s in ctl.states)
    ctl.pub_release.publish(Empty())
    assert ctl.spin_until(lambda: ctl.states[-1][4] == CassieState.MODE_RUNNING, 20.0, bridge)
    assert '(/cassie/release)' in bridge.output()
    k = ctl.last_tick()
    assert ctl.spin_until(lambda: ctl.last_tick() >= k + 100, 20.0, bridge)
    assert all(s[4] == CassieState.MODE_RUNNING for s in ctl.states if s[0] >= k)
