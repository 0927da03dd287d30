"""Runs that cannot collide: each run of run_downstep.py holds a ROS domain of its own.

Claims:
- two runs started at once, told no domain, lease different domains (their run files and
  summaries say which) and both end with exit 0;
- a third run asked for a domain one of them holds (--domain-id) is refused with exit 2 before
  it starts anything;
- inject_downstep.py --run DIR finds a running run's domain in its run file and its event
  reaches that run's bridge (accepted in the bridge's log, on /downstep/inject in the bag),
  whatever ROS_DOMAIN_ID the caller has.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import time

from downstep_tools.paths import REPO_ROOT as ROOT
import pytest

pytestmark = [pytest.mark.ros]

RUN = ROOT / 'scripts' / 'run_downstep.py'
INJECT = ROOT / 'scripts' / 'inject_downstep.py'
RUN_TIMEOUT_S = 300.0  # wall limit of one run [s]


def env_without_domain(ros_env: dict) -> dict:
    return {k: v for k, v in ros_env.items() if k != 'ROS_DOMAIN_ID'}


def start(env: dict, bag: Path, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, str(RUN), '--no-plots', '--bag', str(bag), *args]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT
    )


def wait_for_run_file(bag: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> dict:
    path = bag.with_name(f'{bag.stem}-run.json')
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if path.exists():
            try:
                return json.loads(path.read_text())
            except ValueError:
                pass  # being written
        assert proc.poll() is None, f'the run ended early: rc {proc.returncode}'
        time.sleep(0.1)
    raise AssertionError(f'no {path} after {timeout_s} s')


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, f'rc {proc.returncode}\n{out}\n{err}'


def test_two_runs_at_once_take_different_domains_and_a_held_one_is_refused(ros_env, tmp_path):
    env = env_without_domain(ros_env)
    bags = [tmp_path.resolve() / 'a' / 'a.mcap', tmp_path.resolve() / 'b' / 'b.mcap']
    short = ('--scenario', 'flat', '--stand', '--duration', '3')
    procs = [start(env, bag, *short) for bag in bags]
    try:
        records = [wait_for_run_file(bag, p) for bag, p in zip(bags, procs, strict=True)]
        held = records[0]['domain_id']
        third = subprocess.run(
            [
                sys.executable,
                str(RUN),
                '--no-plots',
                *short,
                '--domain-id',
                str(held),
                '--bag',
                str(tmp_path / 'c' / 'c.mcap'),
            ],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
            cwd=ROOT,
        )
        results = [finish(p) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert third.returncode == 2, third.stdout + third.stderr
    assert f'ROS_DOMAIN_ID {held} is held by the run of pid {records[0]["pid"]}' in third.stderr
    assert not (tmp_path / 'c' / 'c-run.json').exists()
    for (rc, report), record, bag in zip(results, records, bags, strict=True):
        assert rc == 0, report
        assert record['domain_source'] == 'leased'
        assert f'ROS_DOMAIN_ID {record["domain_id"]} (leased)' in report
        assert json.loads(bag.with_suffix('.json').read_text())['domain_id'] == record['domain_id']
    assert records[0]['domain_id'] != records[1]['domain_id'], records


def test_inject_run_reaches_the_running_run(ros_env, ros_domain, tmp_path):
    env = env_without_domain(ros_env)
    bag = tmp_path.resolve() / 'inj' / 'inj.mcap'
    proc = start(env, bag, '--scenario', 'flat', '--duration', '4')
    try:
        record = wait_for_run_file(bag, proc)
        assert record['domain_id'] != ros_domain
        inject = subprocess.run(
            [
                sys.executable,
                str(INJECT),
                '--kind',
                'planned',
                '--height',
                '0.05',
                '--timeout',
                '60',
                '--run',
                str(bag.parent),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            env=ros_env,  # on the test's domain
        )
        rc, report = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert inject.returncode == 0, inject.stdout + inject.stderr
    assert f'is on ROS_DOMAIN_ID {record["domain_id"]}' in inject.stdout
    assert rc in (0, 3), report  # a fall after the step is not this test's claim
    bridge_log = (bag.parent / 'inj-logs' / 'bridge.log').read_text(errors='replace')
    assert 'depth=0.05' in bridge_log and 'accepted' in bridge_log, bridge_log[-3000:]
    from mcap.reader import make_reader

    with open(bag, 'rb') as f:
        events = list(make_reader(f).iter_messages(topics=['/downstep/inject']))
    assert len(events) == 1, events  # the injected one (a flat run sends none)
