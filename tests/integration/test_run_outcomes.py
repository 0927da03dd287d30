"""The run script's outcome when the run goes wrong: its exit code, its summary and its line.

Claims:
- a node killed (SIGKILL) mid-run ends the run with exit 4, the node named on stderr, in the
  one-line summary and in the summary JSON (`outcome` died, `dead_nodes`), even when the robot
  then collapses (the first fault decides);
- Ctrl-C (SIGINT to the run script) ends it with exit 130 and a complete summary
  (`outcome` interrupted).
"""

from __future__ import annotations

import json
import os
import signal

from downstep_tools.testing import finish_run as finish
from downstep_tools.testing import pid_of, wait_for_log
from downstep_tools.testing import start_standing_run as start_run
import pytest

pytestmark = [pytest.mark.ros]


def test_a_killed_controller_ends_the_run_with_4_and_is_named(ros_env, ros_domain, tmp_path):
    bag = tmp_path.resolve() / 'killed.mcap'
    logs = bag.parent / 'killed-logs'
    proc = start_run(ros_env, ros_domain, bag)
    try:
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 120.0)  # 1 s of sim
        os.kill(pid_of('controller_node', logs / 'ros'), signal.SIGKILL)
        rc, out, err = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 4, report
    assert 'controller exited during the run' in err, report
    assert '[DIED: controller]' in out, report
    summary = json.loads(bag.with_suffix('.json').read_text())
    assert summary['outcome'] == 'died' and summary['dead_nodes'] == ['controller'], summary
    assert summary['exit_code'] == 4


def test_ctrl_c_ends_the_run_with_130_and_a_summary(ros_env, ros_domain, tmp_path):
    bag = tmp_path.resolve() / 'interrupted.mcap'
    logs = bag.parent / 'interrupted-logs'
    proc = start_run(ros_env, ros_domain, bag)
    try:
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 120.0)  # 1 s of sim
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 130, report
    assert '[INTERRUPTED]' in out, report
    summary = json.loads(bag.with_suffix('.json').read_text())
    assert summary['outcome'] == 'interrupted' and summary['dead_nodes'] == [], summary
    assert summary['sim_time_s'] > 0.0 and summary['exit_code'] == 130, summary
