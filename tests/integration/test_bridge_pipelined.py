"""Pipelined lockstep (bridge `command_latency_ticks: 1`) against a fake controller in this test.

Claims: with latency 1, tick k is stepped with the command answering state k - 1 (the state
sequence equals a pure CassieSim fed that way), two runs fed the same commands are identical,
and against a controller that burns ~300 us per tick the pipelined loop is faster in wall time
than strict lockstep (the ratio is printed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip('rclpy')
from cassie_mujoco_bridge.params import BridgeParams  # noqa: E402
from cassie_mujoco_bridge.sim import CassieSim  # noqa: E402
from downstep_common.cdr import CommandWriter, StateDecoder  # noqa: E402
from downstep_common.command_channel import CHANNEL_TOPIC  # noqa: E402
from downstep_msgs.msg import CassieState, CommandChannel, TorqueCommand  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BRIDGE = ROOT / 'ros2_ws/install/cassie_mujoco_bridge/lib/cassie_mujoco_bridge/bridge_node'
PARAMS = ROOT / 'ros2_ws/src/cassie_mujoco_bridge/config/bridge.yaml'
RELEASE_S = 0.2


def qos(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def _torques(k: int) -> list[float]:
    """A deterministic, non-trivial command for the state of tick k [N m]."""
    return [5.0 * math.sin(0.01 * k + j) for j in range(10)]


class FakeController:
    """Answers every /cassie/state with the command of its tick after `burn_s` of busy work;
    keeps qpos/qvel per tick. Raw CDR in and out (no rclpy (de)serialisation cost)."""

    def __init__(self, test_node, burn_s: float = 0.0):
        self.test_node = test_node
        self.burn_s = burn_s
        self.states: dict[int, np.ndarray] = {}
        self.dec, self.cmd = StateDecoder(), CommandWriter()
        n = test_node.node
        # depth 2 both ways: a pipelined bridge publishes two states back to back when its
        # pipeline starts, and this controller may answer state k + 1 before the bridge took
        # the command of state k; on the bridge's command channel once it has it
        self.pub = None
        latched = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        n.create_subscription(CommandChannel, CHANNEL_TOPIC, self.on_channel, latched)
        n.create_subscription(CassieState, '/cassie/state', self.on_state, qos(2), raw=True)

    def on_channel(self, m: CommandChannel) -> None:
        if self.pub is None:
            self.pub = self.test_node.node.create_publisher(TorqueCommand, m.topic, qos(2))

    def on_state(self, raw: bytes) -> None:
        if self.pub is None:
            return  # the bridge re-publishes the state until it is answered
        sec, nsec, tick = self.dec.stamp_and_tick(raw)
        if tick not in self.states:
            obs = self.dec.decode(raw)
            self.states[tick] = np.concatenate((obs.qpos, obs.qvel))
        t_end = time.perf_counter() + self.burn_s
        while time.perf_counter() < t_end:
            pass
        self.pub.publish(self.cmd.pack(sec, nsec, tick, _torques(tick)))


def run_bridge(
    processes, ros_node, name: str, latency: int, n_ticks: int, tmp_path: Path, burn_s: float = 0.0
) -> tuple[dict, dict]:
    """Run a bridge to n_ticks (max_sim_time_s) against the fake controller; (states, stats)."""
    if not BRIDGE.is_file():
        pytest.fail(f'{BRIDGE} is not built: run scripts/setup.sh', pytrace=False)
    stats = tmp_path / f'{name}.json'
    cmd = [
        str(BRIDGE),
        '--ros-args',
        '--params-file',
        str(PARAMS),
        '-p',
        f'command_latency_ticks:={latency}',
        '-p',
        f'release_after_s:={RELEASE_S}',
        '-p',
        f'max_sim_time_s:={n_ticks * 0.0005}',
        '-p',
        f'stats_path:={stats}',
    ]
    proc = processes.start(cmd, name=name)
    ctl = FakeController(ros_node(f'fake_{name}'), burn_s)
    deadline = time.monotonic() + 120.0
    while proc.running and time.monotonic() < deadline:
        ctl.test_node.spin_once(0.01)
    assert not proc.running, f'{name} did not finish:\n{proc.tail()}'
    assert proc.poll() == 0, proc.tail()
    ctl.test_node.spin_for(0.2)
    return ctl.states, json.loads(stats.read_text())


def test_latency_one_steps_tick_k_with_the_command_of_state_k_minus_1(
    processes, ros_node, tmp_path
):
    n = 600
    states, stats = run_bridge(processes, ros_node, 'pipelined', 1, n, tmp_path)
    assert stats['command_latency_ticks'] == 1 and stats['ticks'] == n
    assert set(states) == set(range(n + 1))
    # The same sequence from the pure simulator: tick k with the command of state max(0, k-1).
    sim = CassieSim(BridgeParams().sim, BridgeParams().terrain)
    x = [np.concatenate((sim.data.qpos, sim.data.qvel))]
    for k in range(n):
        if sim.held and RELEASE_S <= sim.t_s:
            sim.release()
        sim.step(_torques(max(0, k - 1)))
        x.append(np.concatenate((sim.data.qpos, sim.data.qvel)))
    for k in range(n + 1):
        np.testing.assert_array_equal(states[k], x[k], err_msg=f'tick {k}')
    # and not the strict-lockstep sequence (tick k with command k): the delay is real
    sim.reset()
    for k in range(n):
        if sim.held and RELEASE_S <= sim.t_s:
            sim.release()
        sim.step(_torques(k))
    assert not np.array_equal(states[n], np.concatenate((sim.data.qpos, sim.data.qvel)))


def test_two_pipelined_runs_fed_the_same_commands_are_identical(processes, ros_node, tmp_path):
    n = 1200
    a, _ = run_bridge(processes, ros_node, 'run_a', 1, n, tmp_path)
    b, _ = run_bridge(processes, ros_node, 'run_b', 1, n, tmp_path)
    assert set(a) == set(b) == set(range(n + 1))
    for k in range(n + 1):
        assert np.array_equal(a[k], b[k]), k
    assert not np.array_equal(a[0], a[n])  # the commands moved the robot


def test_pipelined_is_faster_than_strict_against_a_300us_controller(processes, ros_node, tmp_path):
    n = 2000  # 1 s of sim time
    _, strict = run_bridge(processes, ros_node, 'strict', 0, n, tmp_path, burn_s=300e-6)
    _, piped = run_bridge(processes, ros_node, 'piped', 1, n, tmp_path, burn_s=300e-6)
    ratio = piped['stepping_wall_s'] / strict['stepping_wall_s']
    print(
        f'\nwall time of {n} ticks against a 300 us controller: strict '
        f'{strict["stepping_wall_s"]:.3f} s (RTF {strict["stepping_rtf"]:.2f}, per tick '
        f'{strict["tick_wall_median_us"]:.0f} us median), pipelined '
        f'{piped["stepping_wall_s"]:.3f} s (RTF {piped["stepping_rtf"]:.2f}, '
        f'{piped["tick_wall_median_us"]:.0f} us median); ratio {ratio:.2f}'
    )
    assert ratio < 1.0
