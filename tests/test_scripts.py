"""The user-facing scripts: `--help` everywhere, bad arguments refused, setup idempotent."""

from pathlib import Path
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / 'scripts'


def _is_command(path: Path) -> bool:
    text = path.read_text(errors='replace')
    return path.suffix == '.sh' or "if __name__ == '__main__':" in text


COMMANDS = sorted(
    p.name
    for p in SCRIPTS.iterdir()
    if p.is_file() and p.suffix in ('.sh', '.py') and p.name != 'env.sh' and _is_command(p)
)


def run(cmd, timeout=120):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize('name', COMMANDS)
def test_help(name):
    path = SCRIPTS / name
    cmd = (
        ['bash', str(path), '--help']
        if name.endswith('.sh')
        else [sys.executable, str(path), '--help']
    )
    res = run(cmd)
    assert res.returncode == 0, res.stderr
    assert 'usage' in (res.stdout + res.stderr).lower()


def test_commands_found():
    # The list above is discovered; make sure discovery did not silently find nothing.
    assert {'setup.sh', 'test.sh', 'run_downstep.sh', 'run_downstep.py'} <= set(COMMANDS)


@pytest.mark.parametrize(
    'args',
    [
        ['--height', '-0.1'],
        ['--height', 'nan'],
        ['--height', '0.5'],
        ['--speed', '9'],
        ['--scenario', 'cliff'],
        ['--duration', '0'],
        ['--scenario', 'flat', '--at', '3'],
    ],
)
def test_run_downstep_refuses_bad_arguments(args):
    res = run([sys.executable, str(SCRIPTS / 'run_downstep.py'), *args])
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'error' in res.stderr.lower()


def test_setup_is_idempotent_and_fast():
    """A second run of setup on a set-up tree only checks its stamps."""
    t0 = time.monotonic()
    res = run(['bash', str(SCRIPTS / 'setup.sh')], timeout=300)
    elapsed = time.monotonic() - t0
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'up to date' in res.stdout
    assert elapsed < 20.0, f'second setup run took {elapsed:.1f} s'


def test_run_downstep_survives_a_plotting_failure(tmp_path, capsys):
    """The figures come after the bag and the summary: a bag the plotter cannot read is reported
    (stderr, and the 'figures:' line says how to retry), not raised."""
    from downstep_tools.run import figures_line

    bag = tmp_path / 'broken.mcap'
    bag.write_bytes(b'not an mcap file')
    line = figures_line(bag)
    assert line.startswith('none (plotting failed') and str(bag) in line
    assert 'the figures failed' in capsys.readouterr().err
    assert not list(tmp_path.glob('*.png'))


# --- run_downstep: what the graph would reject is refused before anything starts -------------

RUN_DOWNSTEP = SCRIPTS / 'run_downstep.py'
INJECT = SCRIPTS / 'inject_downstep.py'


def run_env(**changes):
    """This environment without ROS_DOMAIN_ID (a run leases its domain), with `changes`."""
    import os

    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    env.update(changes)
    return env


def refused(cmd, env=None, timeout=60):
    """Run `cmd`; assert it exited 2 fast, started no graph; return its stderr."""
    t0 = time.monotonic()
    res = subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env or run_env()
    )
    report = f'rc {res.returncode}\n{res.stdout}\n{res.stderr}'
    assert res.returncode == 2, report
    assert 'error' in res.stderr.lower(), report
    assert 'run file' not in res.stdout, report  # no run started
    assert time.monotonic() - t0 < 30.0, report
    return res.stderr


def test_run_downstep_refuses_a_bag_that_is_not_mcap(tmp_path):
    """The summary <stem>.json would have overwritten a bag called run.json."""
    err = refused([sys.executable, str(RUN_DOWNSTEP), '--bag', str(tmp_path / 'run.json')])
    assert '--bag must end in .mcap' in err
    assert list(tmp_path.iterdir()) == []


def test_run_downstep_refuses_an_unwritable_bag_folder():
    err = refused([sys.executable, str(RUN_DOWNSTEP), '--bag', '/proc/nope/x.mcap'])
    assert 'cannot create the folder of --bag' in err and 'Traceback' not in err


def test_run_downstep_refuses_an_event_after_the_end(tmp_path):
    bag = str(tmp_path / 'late.mcap')
    err = refused([sys.executable, str(RUN_DOWNSTEP), '--at', '1e9', '--bag', bag])
    assert '--at 1e+09 s is not before the end of the run at sim time 12 s' in err
    # the default event time (3 s after walking starts) is checked too
    err = refused([sys.executable, str(RUN_DOWNSTEP), '--duration', '2', '--bag', bag])
    assert 'the event time 5 s (default) is not before the end' in err
    assert list(tmp_path.iterdir()) == []


def test_run_downstep_refuses_a_section_the_bridge_would_reject(tmp_path):
    """The bridge's own rule (terrain.min_length_m of its bridge.yaml), not a copy of it."""
    from downstep_tools import terrain_check
    from downstep_tools.run import parse_args

    shortest = terrain_check.min_length_m()
    assert shortest == 0.25  # bridge.yaml's terrain.min_length_m
    bag = str(tmp_path / 'short.mcap')
    err = refused([sys.executable, str(RUN_DOWNSTEP), '--length', '0.1', '--bag', bag])
    assert 'the bridge would reject this downstep' in err and f'[{shortest:g}, ' in err
    assert parse_args(['--length', str(shortest), '--bag', bag]).length == shortest
    assert parse_args(['--length', 'inf', '--bag', bag]).length == float('inf')
    assert parse_args(['--scenario', 'flat', '--length', '0.1', '--bag', bag]).length == 0.1


@pytest.mark.parametrize(
    ('args', 'env', 'needle'),
    [
        (['--domain-id', '233'], {}, '--domain-id must be in [0, 232]'),
        (['--domain-id', '-1'], {}, '--domain-id must be in [0, 232]'),
        ([], {'ROS_DOMAIN_ID': 'seven'}, "ROS_DOMAIN_ID='seven' in the environment"),
    ],
)
def test_run_downstep_refuses_a_bad_domain(tmp_path, args, env, needle):
    cmd = [sys.executable, str(RUN_DOWNSTEP), '--bag', str(tmp_path / 'd.mcap'), *args]
    assert needle in refused(cmd, env=run_env(**env))


def test_run_downstep_refuses_a_domain_another_run_holds(tmp_path):
    """--domain-id, or a set ROS_DOMAIN_ID, is honoured unless another run holds it: exit 2,
    naming the run; no run file, no folder of logs."""
    from downstep_tools import domains

    other = tmp_path / 'other-run.json'
    lease = domains.lease_run_domain(None, {'pid': 4242, 'run_file': str(other)})
    try:
        d = lease.domain_id
        bag = tmp_path / 'second.mcap'
        base = [sys.executable, str(RUN_DOWNSTEP), '--scenario', 'flat', '--bag', str(bag)]
        for cmd, env in (
            (base + ['--domain-id', str(d)], run_env()),
            (base, run_env(ROS_DOMAIN_ID=str(d))),
        ):
            err = refused(cmd, env=env)
            assert f'ROS_DOMAIN_ID {d} is held by the run of pid 4242 ({other})' in err, err
        assert not (tmp_path / 'second-run.json').exists()
        assert not (tmp_path / 'second-logs').exists()
    finally:
        lease.release()


def test_inject_refuses_what_the_bridge_would_reject():
    """Today's main printed 'sent' for a section shorter than the bridge's minimum."""
    for extra, needle in (
        (['--length', '0.1'], 'length must be'),
        (['--length', '0.2'], 'length must be'),
        (['--length', '1e4'], 'length must be'),  # beyond the ground boxes
    ):
        cmd = [sys.executable, str(INJECT), '--kind', 'planned', '--height', '0.1', *extra]
        err = refused(cmd)
        assert 'the bridge would reject it' in err and needle in err and 'nothing sent' in err


def test_inject_run_refuses_a_folder_without_a_running_run(tmp_path):
    base = [sys.executable, str(INJECT), '--kind', 'planned', '--height', '0.1', '--run']
    assert 'no such run folder' in refused([*base, str(tmp_path / 'missing')])
    assert 'no run file' in refused([*base, str(tmp_path)])
    (tmp_path / 'old-run.json').write_text('{"domain_id": 17, "pid": 1}')
    assert 'the run has ended' in refused([*base, str(tmp_path)])


def test_inject_run_publishes_on_the_domain_of_the_run(tmp_path):
    """With a run's domain held (as run.py holds it), --run takes that domain, not
    ROS_DOMAIN_ID: no bridge there, so it waits for a subscriber and exits 3."""
    import json

    from downstep_tools import domains

    run_file = tmp_path / 'live-run.json'
    lease = domains.lease_run_domain(None, {'pid': 1, 'run_file': str(run_file)})
    try:
        run_file.write_text(json.dumps({'domain_id': lease.domain_id}))
        cmd = [sys.executable, str(INJECT), '--kind', 'planned', '--height', '0.1']
        cmd += ['--timeout', '0.5', '--run', str(tmp_path)]
        res = subprocess.run(
            cmd, capture_output=True, text=True, timeout=60, env=run_env(ROS_DOMAIN_ID='0')
        )
    finally:
        lease.release()
    assert res.returncode == 3, res.stdout + res.stderr
    assert f'is on ROS_DOMAIN_ID {lease.domain_id}' in res.stdout
    assert 'no bridge_node on /downstep/inject' in res.stderr


def test_run_downstep_removes_stale_fastdds_shm_at_start(tmp_path):
    """Fast DDS files in /dev/shm of a dead process (lock file unlocked, older than 10 s) are
    removed when a run starts; this run is then refused (held domain), nothing else started."""
    import os
    import secrets

    from downstep_tools import domains

    shm = Path('/dev/shm')
    if not shm.is_dir() or not os.access(shm, os.W_OK):
        pytest.skip('no writable /dev/shm')
    base = shm / f'fastrtps_zz{secrets.token_hex(7)}'
    lock = base.with_name(base.name + '_el')
    for path in (base, lock):
        path.write_bytes(b'')
        os.utime(path, (time.time() - 60, time.time() - 60))
    lease = domains.lease_run_domain(None, {'pid': 1, 'run_file': 'x'})
    try:
        cmd = [sys.executable, str(RUN_DOWNSTEP), '--scenario', 'flat']
        cmd += ['--domain-id', str(lease.domain_id), '--bag', str(tmp_path / 's.mcap')]
        refused(cmd)
        left = [p.name for p in (base, lock) if p.exists()]
    finally:
        lease.release()
        for path in (base, lock):
            path.unlink(missing_ok=True)
    assert left == [], left
