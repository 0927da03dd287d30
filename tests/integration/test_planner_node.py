"""planner_node as a process, fed synthetic CassieState through rclpy (harness fixtures).

Claims: (1) in a closed loop with a toy LIP robot run in this test (states out on
/cassie/state/low_rate, references back on /planner/reference) the node stands, publishes each
step's reference before the step starts and walks the toy robot forward; (2) a planned downstep
latched on /downstep/announce (transient local, published before the node starts) is accepted;
(3) an unknown parameter makes it exit with a message; (4) SIGINT ends it cleanly.
"""

from __future__ import annotations

from downstep_tools.paths import REPO_ROOT
import numpy as np
import pytest

pytestmark = pytest.mark.ros

PKG = REPO_ROOT / 'ros2_ws' / 'src' / 'downstep_planner'
NODE = REPO_ROOT / 'ros2_ws/install/downstep_planner/lib/downstep_planner/planner_node'
PARAMS = PKG / 'config' / 'planner.yaml'


def start_planner(processes, *params: str, name='planner'):
    if not NODE.is_file():
        pytest.fail(f'{NODE} is not built: run scripts/setup.sh', pytrace=False)
    cmd = [NODE, '--ros-args', '--params-file', PARAMS]
    for p in params:
        cmd += ['-p', p]
    return processes.start(cmd, name)


def qos(depth, transient_local=False):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def state_msg(sim, t_s):
    from downstep_common.reference_msg import stamp_from_seconds
    from downstep_common.reference_sample import Leg
    from downstep_msgs.msg import CassieState

    m = CassieState()
    m.header.stamp = stamp_from_seconds(t_s)
    m.header.frame_id = 'world'
    m.tick = int(round(t_s / 0.0005))
    m.com_position.x, m.com_position.y, m.com_position.z = (float(v) for v in sim.com)
    m.com_velocity.x, m.com_velocity.y, m.com_velocity.z = (float(v) for v in sim.vcom)
    for leg, point in ((Leg.LEFT, m.left_foot_position), (Leg.RIGHT, m.right_foot_position)):
        point.x, point.y, point.z = (float(v) for v in sim.feet[leg])
    m.left_contact, m.right_contact = sim.contact(Leg.LEFT), sim.contact(Leg.RIGHT)
    m.mode = CassieState.MODE_RUNNING
    return m


def test_closed_loop_stand_then_walk_and_announce(processes, ros_node):
    from downstep_common.reference import MODE_STAND, MODE_WALK
    from downstep_common.reference_msg import from_msg, seconds
    from downstep_common.reference_sample import Leg
    from downstep_msgs.msg import CassieState, DownstepEvent, PlannerReference
    from downstep_planner.lip_sim import LipSim
    from downstep_planner.params import PlannerParams
    from downstep_planner.planner import Planner

    node = ros_node('planner_test')
    received = []
    node.node.create_subscription(
        PlannerReference, '/planner/reference', lambda m: received.append(m), qos(100)
    )
    state_pub = node.node.create_publisher(CassieState, '/cassie/state/low_rate', qos(10))
    announce_pub = node.node.create_publisher(
        DownstepEvent, '/downstep/announce', qos(10, transient_local=True)
    )
    ev = DownstepEvent(kind=DownstepEvent.KIND_PLANNED, depth=0.05, length=0.3, x_start=3.0)
    announce_pub.publish(ev)  # latched: the node gets it when it connects
    proc = start_planner(processes, 't_walk_start_s:=1.0', 'vx_mps:=0.4', 'accel_mps2:=1.0')
    assert node.wait_for(
        lambda: (
            state_pub.get_subscription_count() > 0
            and node.node.count_publishers('/planner/reference') > 0
        ),
        20.0,
    ), proc.tail()

    # the toy robot; its planner object is unused: references come from the node
    sim = LipSim(Planner(PlannerParams(use_surfaces=False)))
    t_end, n_sub = 2.6, 10  # 200 Hz states, the toy robot at 2 kHz
    first_pub = {}
    while sim.t < t_end:
        t_state = sim.t
        n_before = len(received)
        state_pub.publish(state_msg(sim, t_state))
        # lockstep-ish: wait briefly for the answer to this state (most states get none)
        node.wait_for(lambda n=n_before: len(received) > n, 0.012)
        for m in received[n_before:]:
            ref = from_msg(m)
            sim.buf.add(ref)
            sim.published.append((t_state, ref))
            first_pub.setdefault((ref.mode, ref.step_index), seconds(m.header.stamp))
        for _ in range(n_sub):
            ref = sim.buf.active(sim.t)
            if ref is not None:
                sim.tick(ref)
            sim.t += sim.dt

    refs = [r for _, r in sim.published]
    assert refs and refs[0].mode == MODE_STAND, proc.tail()
    np.testing.assert_allclose(refs[0].p_com_xy_stand[0], [0.0, 0.0], atol=1e-9)
    walk = [r for r in refs if r.mode == MODE_WALK]
    idx = sorted({r.step_index for r in walk})
    assert idx[:4] == [0, 1, 2, 3], idx
    for k in idx:  # each step's reference arrived before the step started
        t_pub = first_pub[(MODE_WALK, k)]
        start = next(r.t_step_start for r in walk if r.step_index == k)
        assert t_pub < start, (k, t_pub, start)
    assert walk[0].stance_leg == Leg.LEFT and len(walk[0].swing_bezier_x) == 6
    assert sim.com[0] > 0.15, sim.com  # walked forward
    assert 'announce depth 0.050' in proc.log(), proc.tail()
    assert processes.stop(proc) == 0 and proc.stop_signal_used == 'SIGINT'
    assert 'shutting down' in proc.log()


def test_unknown_parameter_is_an_error(processes):
    proc = start_planner(processes, 'no_such_param:=1.0', name='bad')
    assert proc.wait(30) == 2, proc.tail()
    assert 'unknown parameter' in proc.log() and 'accepted' in proc.log()
