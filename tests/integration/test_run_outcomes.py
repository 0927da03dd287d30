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
from pathlib import Path
import signal
import subprocess
import sys
import time

from downstep_tools.paths import REPO_ROOT as ROOT
import pytest

pytestmark = [pytest.mark.ros]

RUN_TIMEOUT_S = 300.0  # wall limit of one run [s]


def start_run(ros_env: dict, domain: int, bag: Path) -> subprocess.Popen:
    """run_downstep.py standing for 60 s of sim time (longer than any of these tests waits)."""
    cmd = [
        sys.executable,
        str(ROOT / 'scripts' / 'run_downstep.py'),
        '--scenario',
        'flat',
        '--stand',
        '--duration',
        '60',
        '--no-plots',
        '--domain-id',
        str(domain),
        '--bag',
        str(bag),
    ]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ros_env, cwd=ROOT
    )


def wait_for_log(path: Path, needle: str, proc: subprocess.Popen, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if path.exists() and needle in path.read_text(errors='replace'):
            return
        assert proc.poll() is None, f'the run ended early: rc {proc.returncode}'
        time.sleep(0.2)
    raise AssertionError(f'{needle!r} not in {path} after {timeout_s} s')


def pid_of(executable: str, ros_log_dir: Path) -> int:
    """The pid of the node process started with this executable for this run (its environment
    holds the run's ROS_LOG_DIR)."""
    want = f'ROS_LOG_DIR={ros_log_dir}'.encode()
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmdline = (d / 'cmdline').read_bytes()
            environ = (d / 'environ').read_bytes()
        except OSError:
            continue
        if executable.encode() in cmdline and want in environ.split(b'\0'):
            return int(d.name)
    raise AssertionError(f'no {executable} process of this run')


def finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    return proc.returncode, out, err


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
