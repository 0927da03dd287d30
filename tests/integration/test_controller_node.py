"""controller_node as a process, driven by a lockstep simulator loop in this test (no planner).

Claims: before any reference it answers every state tick (standing), with a command that
carries the state's tick and stamp and finite torques, and a /controller/status per tick; a
reference published later is taken up; the commands go to the command channel's topic the
bridge latched (/cassie/command_channel), none to /cassie/torque_command, and a second channel
is refused; SIGINT and SIGTERM end it cleanly (exit 0); it takes
its parameters from its ROS parameter file (config/controller.yaml) and `-p` overrides; an
unknown parameter (the former `params_file` included) ends it with exit 2 and a message naming
the accepted ones.
"""

from __future__ import annotations

from pathlib import Path
import re
import signal
import time

from downstep_tools.testing import wait_for
import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip('rclpy')
from cassie_mujoco_bridge.conversions import CdrWriter  # noqa: E402
from cassie_mujoco_bridge.params import SimParams  # noqa: E402
from cassie_mujoco_bridge.sim import CassieSim  # noqa: E402
from downstep_common import command_channel  # noqa: E402
from downstep_common.reference import StepReference  # noqa: E402
from downstep_common.reference_msg import to_msg  # noqa: E402
from downstep_msgs.msg import (  # noqa: E402
    CassieState,
    CommandChannel,
    ControllerStatus,
    PlannerReference,
    TorqueCommand,
)
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]

CONTROLLER = (
    REPO_ROOT / 'ros2_ws/install/downstep_controller/lib/downstep_controller/controller_node'
)
PARAMS = REPO_ROOT / 'ros2_ws/src/downstep_controller/config/controller.yaml'


def qos(depth, reliable=True):
    return QoSProfile(
        depth=depth,
        reliability=(ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT),
    )


def latched_qos() -> QoSProfile:
    return QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


class LockstepSim:
    """The bridge's simulator behind /cassie/state, stepped on every command of its tick (on
    the command channel it latched, as the bridge does)."""

    def __init__(self, test_node):
        self.node = test_node
        self.sim = CassieSim(SimParams())
        self.cdr = CdrWriter(self.sim.dt, self.sim.model.nq, self.sim.model.nv)
        n = test_node.node
        self.pub_state = n.create_publisher(CassieState, '/cassie/state', qos(1))
        self.pub_ref = n.create_publisher(  # transient local, as the planner's (GRAPH.md)
            PlannerReference, '/planner/reference', latched_qos()
        )
        self.token = command_channel.new_token()
        self.topic = command_channel.topic_of(self.token)
        self.pub_channel = n.create_publisher(
            CommandChannel, command_channel.CHANNEL_TOPIC, latched_qos()
        )
        self.pub_channel.publish(CommandChannel(token=self.token, topic=self.topic))
        self.commands: list[TorqueCommand] = []
        self.unpaired: list[TorqueCommand] = []  # on /cassie/torque_command: none expected
        self.status: list[ControllerStatus] = []
        n.create_subscription(TorqueCommand, self.topic, self.on_command, qos(2))
        n.create_subscription(
            TorqueCommand, command_channel.UNPAIRED_TOPIC, self.unpaired.append, qos(10)
        )
        n.create_subscription(
            ControllerStatus, '/controller/status', self.status.append, qos(10, reliable=False)
        )

    def publish(self) -> None:
        self.pub_state.publish(self.cdr.state_bytes(self.sim.observation()))

    def on_command(self, m: TorqueCommand) -> None:
        self.commands.append(m)
        if m.tick == self.sim.tick:
            self.sim.step(np.asarray(m.torque))
            self.publish()

    def run_until(self, tick: int, timeout_s: float, proc) -> None:
        t_end = time.monotonic() + timeout_s
        t_pub = 0.0
        while self.sim.tick < tick and time.monotonic() < t_end:
            if not self.commands and time.monotonic() - t_pub > 0.1:
                self.publish()  # discovery, as the bridge does
                t_pub = time.monotonic()
            self.node.spin_once(0.01)
            assert proc.running, proc.tail()
        assert self.sim.tick >= tick, f'stalled at tick {self.sim.tick}:\n{proc.tail()}'


def start_controller(processes, name='controller', *params):
    if not CONTROLLER.is_file():
        pytest.fail(f'{CONTROLLER} is not installed: run scripts/setup.sh', pytrace=False)
    cmd = [str(CONTROLLER), '--ros-args', '--params-file', str(PARAMS)]
    for p in params:
        cmd += ['-p', p]
    return processes.start(cmd, name=name)


def test_answers_every_tick_before_and_after_a_reference(processes, ros_node):
    proc = start_controller(processes)
    loop = LockstepSim(ros_node('fake_bridge'))
    loop.run_until(300, 120.0, proc)
    answered = [m.tick for m in loop.commands]
    assert set(range(300)) <= set(answered)
    by_tick = {m.tick: m for m in loop.commands}
    for k in range(300):
        m = by_tick[k]
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == k * 500_000
        assert np.isfinite(m.torque).all()
    assert any(np.abs(m.torque).max() > 1.0 for m in loop.commands)  # it does hold the robot
    assert loop.unpaired == []  # the channel's topic only
    # A second bridge's channel is refused: the commands stay on the first one.
    other = command_channel.new_token()
    loop.pub_channel.publish(CommandChannel(token=other, topic=command_channel.topic_of(other)))
    assert loop.node.wait_for(lambda: 'a second command channel' in proc.log(), 20.0)
    n_before = len(loop.commands)
    loop.run_until(loop.sim.tick + 20, 60.0, proc)
    assert len(loop.commands) >= n_before + 20 and loop.unpaired == []
    # A STAND reference of the planner is taken up.
    ref = StepReference(
        stamp=loop.sim.t_s,
        t_ssp=1.0,
        knot_tau=np.array([0.0, 1.0]),
        z_com=np.array([0.8, 0.8]),
        dz_com=np.zeros(2),
        grf_stance=np.full(2, 160.0),
        dgrf_stance=np.zeros(2),
        grf_swing=np.full(2, 160.0),
        dgrf_swing=np.zeros(2),
        p_com_xy_stand=np.zeros((1, 2)),
    )
    ref.t_step_start = loop.sim.t_s
    loop.pub_ref.publish(to_msg(ref))
    assert loop.node.wait_for(lambda: 'first reference' in proc.log(), 20.0), proc.tail()
    loop.run_until(500, 60.0, proc)
    loop.node.spin_for(0.3)
    assert len({s.tick for s in loop.status}) > 300  # best effort: most of them
    last = max(loop.status, key=lambda s: s.tick)
    assert last.z_com_desired == pytest.approx(0.8)
    assert processes.stop(proc) == 0, proc.tail()
    done = [line for line in proc.log().splitlines() if 'done:' in line]
    assert done and '0 errors' in done[-1], proc.tail()
    standing = re.search(r'(\d+) standing ticks before the first', done[-1])
    assert standing and int(standing.group(1)) >= 300, done[-1]


def test_sigterm_ends_it_cleanly(processes, ros_node):
    proc = start_controller(processes, 'controller_term')
    loop = LockstepSim(ros_node('fake_bridge_term'))
    loop.run_until(20, 120.0, proc)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(20.0) == 0, proc.tail()
    assert 'signal SIGTERM: shutting down' in proc.log()


@pytest.mark.parametrize('param', ['kp_typo:=1.0', 'params_file:=controller.yaml'])
def test_unknown_parameter_exits_2(processes, param):
    proc = start_controller(processes, 'controller_bad', param)
    assert proc.wait(60.0) == 2, proc.tail()
    name = param.split(':=')[0]
    assert f'unknown parameter(s) [{name!r}]' in proc.log() and 'kp_com_z' in proc.log()


def test_a_parameter_override_is_taken(processes):
    """-p force_embedding:=false (a node parameter) turns the GRF band off, as logged."""
    proc = start_controller(processes, 'controller_p', 'force_embedding:=false')
    assert wait_for(lambda: 'force embedding off' in proc.log(), 60.0), proc.tail()
