"""The run script's outcome when the run goes wrong: its exit code, its summary and its line.

Claims:
- a node killed (SIGKILL) mid-run ends the run with exit 4, the node named on stderr, in the
  one-line summary and in the summary JSON (`outcome` died, `dead_nodes`), even when the robot
  then collapses (the first fault decides);
- Ctrl-C (SIGINT to the run script) ends it with exit 130 and a complete summary
  (`outcome` interrupted);
- a downstep that never came under a foot ends it with exit 5 and the reason.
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


def run_with_fault(ros_env, domain, bag, fault) -> tuple[int, str, str, dict | None]:
    """A standing run, `fault(proc, logs)` once 1 s of sim is stepped (the pelvis released), to
    its end: (exit code, stdout, stderr, the summary; None without one)."""
    logs = bag.parent / f'{bag.stem}-logs'
    proc = start_run(ros_env, domain, bag)
    try:
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 120.0)
        fault(proc, logs)
        rc, out, err = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    path = bag.with_suffix('.json')
    return rc, out, err, json.loads(path.read_text()) if path.exists() else None


@pytest.mark.parametrize('node', ['controller', 'planner'])
def test_a_killed_node_ends_the_run_with_4_and_is_named(ros_env, ros_domain, tmp_path, node):
    def kill(_proc, logs):
        os.kill(pid_of(f'{node}_node', logs / 'ros'), signal.SIGKILL)

    bag = tmp_path.resolve() / 'killed.mcap'
    rc, out, err, summary = run_with_fault(ros_env, ros_domain, bag, kill)
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 4, report
    assert f'{node} exited during the run' in err, report
    assert f'[DIED: {node}]' in out, report
    assert summary['outcome'] == 'died' and summary['dead_nodes'] == [node], summary
    assert summary['exit_code'] == 4


def test_ctrl_c_ends_the_run_with_130_and_a_summary(ros_env, ros_domain, tmp_path):
    def ctrl_c(proc, _logs):
        proc.send_signal(signal.SIGINT)

    bag = tmp_path.resolve() / 'interrupted.mcap'
    rc, out, err, summary = run_with_fault(ros_env, ros_domain, bag, ctrl_c)
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 130, report
    assert '[INTERRUPTED]' in out, report
    assert summary['outcome'] == 'interrupted' and summary['dead_nodes'] == [], summary
    assert summary['sim_time_s'] > 0.0 and summary['exit_code'] == 130, summary


def test_a_downstep_that_never_comes_under_a_foot_is_not_realised_5(ros_env, ros_domain, tmp_path):
    """An unplanned event 50 ms before the end: the bridge accepts it and places the section
    at the next touchdown, which the run never reaches: exit 5, the reason on stderr, the
    decision in the summary, [NOT REALISED] in its line (the old code said [ok] and 0)."""
    import subprocess
    import sys

    from downstep_tools.paths import REPO_ROOT

    bag = tmp_path.resolve() / 'late.mcap'
    cmd = [
        sys.executable,
        str(REPO_ROOT / 'scripts' / 'run_downstep.py'),
        *('--scenario', 'unplanned', '--height', '0.05', '--duration', '2', '--at', '3.95'),
        *('--no-plots', '--domain-id', str(ros_domain), '--bag', str(bag)),
    ]
    result = subprocess.run(
        cmd, capture_output=True, text=True, env=ros_env, cwd=REPO_ROOT, timeout=300
    )
    report = f'rc {result.returncode}\n{result.stdout}\n{result.stderr}'
    assert result.returncode == 5, report
    summary = json.loads(bag.with_suffix('.json').read_text())
    assert summary['exit_code'] == 5 and not summary['fell'], summary
    assert [e['accepted'] for e in summary['events']] == [True], summary['events']
    assert summary['scenario_problem'] in result.stderr, report
    assert '[NOT REALISED]' in result.stdout, report
