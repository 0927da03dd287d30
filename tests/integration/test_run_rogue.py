"""A rogue publisher floods /cassie/torque_command during a run: the robot stands on, unaffected.

Claims, for a standing run of the whole graph (lockstep, wait_for_planner, recorder): a process
that answers every /cassie/state on /cassie/torque_command before the controller does (the
state's tick, 30 N m on every joint) and sends a NaN command after each, does not reach the
bridge, which takes commands from the run's channel (/cassie/torque_command/run_<token>) only:
- the run ends with exit 0, the robot did not fall and its pelvis stayed at standing height
  (the bag's /cassie/odom);
- the watchdog never tripped (bridge statistics) and no recorded state is in damping mode (the
  bag's /cassie/state/low_rate);
- the bridge has no subscription on /cassie/torque_command (none of the flood reaches its
  process) and names the rogue publisher (`unpaired_publishers` in its statistics and its
  summary line); the bag holds the rogue's commands, and the run's one-line summary counts
  them.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

from downstep_tools.gait import FALL_HEIGHT_M
from downstep_tools.paths import REPO_ROOT
from downstep_tools.summary import read_topics
from downstep_tools.testing import RUN_TIMEOUT_S, wait_for_log
import pytest

pytestmark = [pytest.mark.ros]

rclpy = pytest.importorskip('rclpy')
from downstep_common.cdr import CommandWriter  # noqa: E402
from downstep_msgs.msg import CassieState, TorqueCommand  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

DURATION_S = 6.0  # standing, from the start of standing [s sim]
STAND_HEIGHT_MIN_M = 0.8  # the pelvis of the standing robot stays above this [m]
BATCH, BATCH_S = 10, 0.01  # rogue commands per batch, wall time between batches [-, s]


def test_a_rogue_command_flood_does_not_reach_the_robot(ros_env, ros_domain, ros_node, tmp_path):
    bag = tmp_path.resolve() / 'rogue.mcap'
    logs = bag.parent / 'rogue-logs'
    cmd = [
        sys.executable,
        str(REPO_ROOT / 'scripts' / 'run_downstep.py'),
        *('--scenario', 'flat', '--stand', '--duration', str(DURATION_S), '--no-plots'),
        *('--domain-id', str(ros_domain), '--bag', str(bag)),
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ros_env, cwd=REPO_ROOT
    )
    node = ros_node('rogue')
    reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.node.create_publisher(TorqueCommand, '/cassie/torque_command', reliable)
    writer = CommandWriter()
    latest = [0]  # the tick of the latest low-rate state (200 Hz of sim time)
    sent = 0
    n_readers = 0  # the most subscriptions matched with the rogue's publisher at once
    try:
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 180.0)
        node.node.create_subscription(
            CassieState,
            '/cassie/state/low_rate',
            lambda m: latest.__setitem__(0, m.tick),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
        )
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < RUN_TIMEOUT_S:
            node.spin_once(BATCH_S)
            # the ticks the bridge is at or about to reach: well-formed (30 N m) and NaN
            for k in range(latest[0], latest[0] + BATCH // 2):
                sec, nsec = divmod(k * 500_000, 1_000_000_000)
                pub.publish(writer.pack(sec, nsec, k, [30.0] * 10))
                pub.publish(writer.pack(sec, nsec, k, [math.nan] * 10))
            sent += BATCH
            n_readers = max(n_readers, pub.get_subscription_count())
        flood_s = time.monotonic() - t0
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = f'rc {proc.returncode}\n{out}\n{err}'
    assert proc.returncode == 0, report
    summary = json.loads(bag.with_suffix('.json').read_text())
    bridge = summary['bridge']
    print(
        f'\nrogue: {sent} commands in {flood_s:.1f} s wall ({sent / flood_s:.0f}/s); '
        f'bridge: unpaired_publishers {bridge["unpaired_publishers"]}, watchdog_trips '
        f'{bridge["watchdog_trips"]}; pelvis min {summary["pelvis_height_min_m"]:.3f} m, end '
        f'{summary["pelvis_height_end_m"]:.3f} m'
    )
    assert sent >= 200 * flood_s, sent  # the flood ran through the run
    assert not summary['fell'] and summary['pelvis_height_min_m'] > STAND_HEIGHT_MIN_M, summary
    assert summary['pelvis_height_min_m'] > FALL_HEIGHT_M
    assert bridge['watchdog_trips'] == 0 and bridge['hung_peer'] is None, bridge
    assert bridge['bad_commands'] == 0, bridge  # the NaN ones never reached the scheduler
    assert n_readers == 1  # the recorder's (on the old code 2: the bridge read it too)
    assert bridge['unpaired_publishers'] == 1, bridge
    assert 'unpaired_publishers 1' in (logs / 'bridge.log').read_text()
    data = read_topics(bag, {'/cassie/state/low_rate', '/cassie/torque_command'})
    modes = [m.mode for _, m in data['/cassie/state/low_rate']]
    assert len(modes) > 100 and CassieState.MODE_DAMPING not in modes
    n_rogue = len(data['/cassie/torque_command'])  # the bag holds the rogue's commands
    assert 0 < n_rogue <= sent
    assert f'; {n_rogue} commands of 1 publisher(s) off the run channel ignored' in out, out
