"""inject_downstep.py refuses bad values before sending, and delivers a good event intact."""

import math
import subprocess
import sys

from downstep_tools.paths import REPO_ROOT
import pytest

INJECT = REPO_ROOT / 'scripts' / 'inject_downstep.py'

BAD = [
    (['--kind', 'sideways', '--height', '0.1'], 'unknown kind'),
    (['--kind', 'planned', '--height', 'nan'], 'not a number'),
    (['--kind', 'planned', '--height', '-0.05'], 'out of range'),
    (['--kind', 'unplanned', '--height', '0'], 'out of range'),
    (['--kind', 'unplanned', '--height', '0.31'], 'out of range'),
    (['--kind', 'planned', '--height', 'inf'], 'out of range'),
    (['--kind', 'planned', '--height', '0.1', '--length', '-1'], 'length'),
    (['--kind', 'planned', '--height', '0.1', '--length', 'nan'], 'length'),
    (['--kind', 'planned', '--height', '0.1', '--x-start', 'nan'], 'x-start'),
    (['--kind', 'planned'], 'required'),
]


def run_inject(args, env, timeout=60):
    return subprocess.run(
        [sys.executable, INJECT, *args], env=env, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture
def inject_listener(ros_node):
    from downstep_msgs.msg import DownstepEvent

    node = ros_node('inject_listener')
    received = []
    node.node.create_subscription(DownstepEvent, '/downstep/inject', received.append, 10)
    return node, received


@pytest.mark.ros
def test_bad_values_are_refused_and_nothing_is_sent(ros_env, inject_listener):
    node, received = inject_listener
    for args, needle in BAD:
        result = run_inject(args, ros_env)
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        assert needle in result.stderr, (args, result.stderr)
        if needle != 'required':
            assert 'nothing sent' in result.stderr
    node.spin_for(0.5)
    assert received == []


@pytest.mark.ros
def test_a_good_event_arrives_with_the_right_fields(ros_env, inject_listener):
    from downstep_msgs.msg import DownstepEvent

    node, received = inject_listener
    proc = subprocess.Popen(
        [
            sys.executable,
            INJECT,
            '--kind',
            'unplanned',
            '--height',
            '0.075',
            '--length',
            'inf',
            '--x-start',
            '1.25',
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert node.wait_for(lambda: received or proc.poll() is not None, 30.0)
        node.spin_for(0.2)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert len(received) == 1, received
    event = received[0]
    assert event.kind == DownstepEvent.KIND_UNPLANNED
    assert event.depth == 0.075 and math.isinf(event.length) and event.x_start == 1.25
    assert (event.header.stamp.sec, event.header.stamp.nanosec) == (0, 0)  # zero: now
    assert 'sent a unplanned downstep of 0.075 m' in out


@pytest.mark.ros
def test_defaults_mean_one_step_and_automatic_placement(ros_env, inject_listener):
    from downstep_msgs.msg import DownstepEvent

    node, received = inject_listener
    proc = subprocess.Popen(
        [sys.executable, INJECT, '--kind', 'planned', '--height', '0.1'],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert node.wait_for(lambda: received or proc.poll() is not None, 30.0)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    event = received[0]
    assert event.kind == DownstepEvent.KIND_PLANNED and event.depth == 0.1
    assert event.length == 0.0 and math.isnan(event.x_start)


@pytest.mark.ros
def test_no_subscriber_is_a_clear_failure(ros_env):
    result = run_inject(['--kind', 'planned', '--height', '0.1', '--timeout', '1.0'], ros_env)
    assert result.returncode == 3
    assert 'no subscriber on /downstep/inject' in result.stderr
