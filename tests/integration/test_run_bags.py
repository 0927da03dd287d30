"""A run's bag: complete from the first tick, and surviving a recorder killed mid-run.

Claims:
- the bridge steps nothing before the recorder receives its states (the start gate,
  wait_for_recorder + /recorder/ready): the bag's first /clock is tick 0 (sim time 0), every
  tick stepped is in it once (the /cassie/state messages after tick 0 number the ticks the
  bridge stepped, its statistics' `ticks`); every topic the graph publishes before its first
  step (START_TOPICS) starts before it (log time 0) and has no gap after its first message (a
  head, counted in `head_missing`, can only be copies published before the first step, to a
  recorder that had not matched their writer yet);
- a recorder killed with SIGKILL mid-run: exit 4 naming the recorder, the run script recovers
  the bag (no summary, index or footer) into a valid indexed MCAP that opens in the mcap
  seeking reader and in rosbags, whose last /clock is within 1 s of sim time of the kill (the
  latest /clock the test saw when it sent the SIGKILL), and the summary is written from it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys

from downstep_common.command_channel import is_channel_topic
from downstep_tools.bags.graph_topics import START_TOPICS
from downstep_tools.bags.recover import bag_problem
from downstep_tools.paths import REPO_ROOT
from downstep_tools.testing import (
    RUN_TIMEOUT_S,
    finish_run,
    pid_of,
    start_standing_run,
    wait_for_log,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest

pytestmark = [pytest.mark.ros]

# the recorder is killed at a random sim time in this window (the pelvis is released at 1 s,
# the writer closes a chunk every 0.5 s of log time: any moment of a chunk's life) [s]
KILL_WINDOW_S = (2.0, 2.5)
LOSS_LIMIT_S = 1.0  # the most sim time a killed recorder may lose [s]


def stamp_ns(t) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def per_tick(bag: Path) -> dict:
    """/clock times and /cassie/state ticks of a bag, in file order, read by the seeking
    reader (its summary and indexes)."""
    out = {'clock_ns': [], 'state_ticks': [], 'clock_log_ns': []}
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, f'{bag}: no summary or index'
        for _, channel, message, msg in reader.iter_decoded_messages(
            topics=['/clock', '/cassie/state']
        ):
            if channel.topic == '/clock':
                out['clock_ns'].append(stamp_ns(msg.clock))
                out['clock_log_ns'].append(message.log_time)
            else:
                out['state_ticks'].append(msg.tick)
    return out


def first_log_times(bag: Path) -> dict[str, int]:
    firsts = {}
    with open(bag, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            firsts.setdefault(channel.topic, message.log_time)
    return firsts


def test_the_bag_holds_the_run_from_its_first_tick(ros_env, ros_domain, tmp_path):
    bag = tmp_path.resolve() / 'first.mcap'
    cmd = [
        sys.executable,
        str(REPO_ROOT / 'scripts' / 'run_downstep.py'),
        *('--scenario', 'flat', '--stand', '--duration', '1', '--no-plots'),
        *('--domain-id', str(ros_domain), '--bag', str(bag)),
    ]
    result = subprocess.run(
        cmd,
        env=ros_env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    report = f'rc {result.returncode}\n{result.stdout}\n{result.stderr}'
    assert result.returncode == 0, report
    stats = json.loads(bag.with_name('first-bridge_stats.json').read_text())
    ticks = stats['ticks']  # ticks stepped: states 0..ticks were published
    assert ticks >= 3999, stats  # 2 s of sim at 2 kHz
    got = per_tick(bag)
    assert got['clock_ns'][0] == 0, got['clock_ns'][:5]  # tick 0, before the first step
    assert got['state_ticks'][0] == 0, got['state_ticks'][:5]
    after_start = [k for k in got['state_ticks'] if k > 0]
    # every stepped tick once, in order; tick 0 may come several times (the bridge's discovery
    # re-publications until the controller's first command)
    assert after_start == list(range(1, ticks + 1)), (len(after_start), ticks)
    assert len(got['state_ticks']) - got['state_ticks'].count(0) == ticks
    assert [t for t in got['clock_ns'] if t > 0] == [500_000 * k for k in range(1, ticks + 1)]
    counts = json.loads(bag.with_name('first.mcap.counts.json').read_text())
    firsts = first_log_times(bag)
    channels = [t for t in counts['sequence_gaps'] if is_channel_topic(t)]
    assert len(channels) == 1, counts['sequence_gaps']  # the run's command channel, recorded
    for topic in (*START_TOPICS, *channels):
        # nothing lost after the first message, and the first one is from before the first
        # step (log time 0: the sim clock of tick 0): a head (the first one's sequence number
        # - 1, counted) can only be copies of what the graph published before it stepped
        head = counts['head_missing'][topic]
        assert counts['sequence_gaps'][topic] == head, (topic, counts)
        assert firsts[topic] == 0, (topic, firsts)
        if head:
            print(f'{topic}: {head} pre-start copies published before the recorder matched')
    log = bag.with_name('first-logs') / 'bridge.log'
    assert 'recorder ready (/recorder/ready) at tick 0' in log.read_text()


def test_a_killed_recorder_is_named_and_its_bag_recovered(ros_env, ros_domain, ros_node, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock

    seen = {'clock_ns': -1}
    node = ros_node('clock_watch')

    def on_clock(msg) -> None:
        seen['clock_ns'] = max(seen['clock_ns'], stamp_ns(msg.clock))

    node.node.create_subscription(
        Clock, '/clock', on_clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    bag = tmp_path.resolve() / 'killed.mcap'
    logs = bag.parent / 'killed-logs'
    proc = start_standing_run(ros_env, ros_domain, bag)
    try:
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 120.0)
        kill_at_s = random.uniform(*KILL_WINDOW_S)
        assert node.wait_for(lambda: seen['clock_ns'] >= kill_at_s * 1e9, 120.0), seen
        node.spin_once(0.0)
        kill_ns = seen['clock_ns']
        os.kill(pid_of('downstep_tools.bags.recorder_node', logs / 'ros'), signal.SIGKILL)
        rc, out, err = finish_run(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 4, report
    assert 'recorder exited during the run' in err and '[DIED: recorder]' in out, report
    assert 'the recorder left a truncated bag' in err, report
    truncated = bag.with_name('killed.mcap.truncated')
    assert 'is truncated' in bag_problem(truncated)
    assert bag_problem(bag) is None, report

    got = per_tick(bag)
    with open(bag, 'rb') as f:  # the seeking reader, undecoded: the index covers every message
        reader = make_reader(f)
        counted = reader.get_summary().statistics.channel_message_counts
        assert sum(1 for _ in reader.iter_messages()) == sum(counted.values())
    lost_s = (kill_ns - got['clock_ns'][-1]) * 1e-9
    print(f'killed at sim {kill_ns * 1e-9:.4f} s; last /clock recovered {lost_s:.3f} s before')
    assert lost_s < LOSS_LIMIT_S, (kill_ns, got['clock_ns'][-1])
    assert got['clock_ns'][0] == 0 and got['clock_log_ns'] == sorted(got['clock_log_ns'])
    with AnyReader([bag]) as reader:
        clock = [c for c in reader.connections if c.topic == '/clock']
        n_clock = sum(1 for _ in reader.messages(connections=clock))
        assert n_clock == len(got['clock_ns'])
        assert reader.end_time >= got['clock_log_ns'][-1]

    summary = json.loads(bag.with_suffix('.json').read_text())
    assert summary['outcome'] == 'died' and summary['dead_nodes'] == ['recorder'], summary
    assert summary['exit_code'] == 4 and summary['sim_time_s'] > 1.0, summary
    recovery = summary['bag_recovery']
    assert recovery['truncated_bag'] == str(truncated) and recovery['messages'] > 0, recovery
    assert summary['recorder_counts']['/clock'] == len(got['clock_ns']), summary
