"""Unit tests of the integration-test harness: domain leases, shm cleanup, process stopping."""

import fcntl
import os
from pathlib import Path
import sys
import time

from downstep_tools import testing as harness
import pytest


def test_leased_domains_are_distinct_valid_and_reusable_after_release():
    leases = [harness.lease_domain_id() for _ in range(5)]
    ids = [lease.domain_id for lease in leases]
    assert len(set(ids)) == 5
    assert all(d in harness.SAFE_DOMAIN_IDS and d != 42 for d in ids)
    for lease in leases:
        lease.release()
    only = harness.lease_domain_id(candidates=(ids[0],))
    assert only.domain_id == ids[0]
    with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID'):
        harness.lease_domain_id(candidates=(ids[0],))  # held by `only`
    only.release()


def test_every_candidate_domain_is_clear_of_the_ephemeral_ports():
    """All candidates, not a leased sample: a lease depends on the pid, so a sample test
    passes or fails by luck (domain 101, ports 32650..32899, once failed CI this way)."""
    assert 42 not in harness.SAFE_DOMAIN_IDS and 0 not in harness.SAFE_DOMAIN_IDS
    for d in harness.SAFE_DOMAIN_IDS:  # Linux's ephemeral ports: 32768..60999 by default
        ports = harness.fastdds_ports(d)
        assert max(ports) < 32768 or min(ports) > 60999, d
    assert len(harness.SAFE_DOMAIN_IDS) >= 100


def test_domain_with_bound_fastdds_port_is_skipped():
    import socket

    lease = harness.lease_domain_id()
    domain_id = lease.domain_id
    lease.release()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(('127.0.0.1', harness.fastdds_ports(domain_id)[11]))
    except OSError:
        pytest.skip('port taken by someone else meanwhile')
    try:
        with pytest.raises(RuntimeError):
            harness.lease_domain_id(candidates=(domain_id,))
    finally:
        sock.close()


def test_clean_stale_shm_removes_only_unlocked_old_files(tmp_path):
    old = time.time() - 3600
    names = {
        'stale_segment': ['fastrtps_0123456789abcdef', 'fastrtps_0123456789abcdef_el'],
        'live_segment': ['fastrtps_fedcba9876543210', 'fastrtps_fedcba9876543210_el'],
        'young_segment': ['fastrtps_00000000000000aa', 'fastrtps_00000000000000aa_el'],
        'stale_port': ['fastrtps_port7411', 'fastrtps_port7411_el', 'sem.fastrtps_port7411_mutex'],
        'other': ['something_else'],
    }
    for group, files in names.items():
        for name in files:
            (tmp_path / name).write_bytes(b'x')
            if group != 'young_segment':
                os.utime(tmp_path / name, (old, old))
    holder = os.open(tmp_path / 'fastrtps_fedcba9876543210_el', os.O_RDWR)
    fcntl.flock(holder, fcntl.LOCK_SH)  # a live process holds its segment
    try:
        removed = harness.clean_stale_shm(tmp_path, min_age_s=10.0)
    finally:
        os.close(holder)
    assert sorted(removed) == sorted(names['stale_segment'] + names['stale_port'])
    left = set(os.listdir(tmp_path))
    assert left == set(names['live_segment'] + names['young_segment'] + names['other'])


def test_process_group_stops_with_sigint_then_escalates(tmp_path):
    group = harness.ProcessGroup(tmp_path, dict(os.environ))
    # polite even when pytest was started with SIGINT ignored (a background job of a
    # non-interactive shell: its children inherit SIG_IGN, and Python then keeps it)
    polite = group.start(
        [
            sys.executable,
            '-c',
            'import signal, time\n'
            'signal.signal(signal.SIGINT, signal.default_int_handler)\n'
            'print("up", flush=True)\n'
            'time.sleep(60)',
        ],
        'polite',
        through_env_sh=False,
    )
    stubborn = group.start(
        [
            sys.executable,
            '-c',
            'import signal, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
            'print("ready", flush=True)\n'
            'time.sleep(60)',
        ],
        'stubborn',
        through_env_sh=False,
    )
    assert harness.wait_for(lambda: 'ready' in stubborn.log() and 'up' in polite.log(), 10.0)
    assert os.getpgid(polite.pid) == polite.pid  # its own process group
    t0 = time.monotonic()
    assert group.stop(polite) != 0 and polite.stop_signal_used == 'SIGINT'
    assert group.stop(stubborn, sigint_timeout=0.3, sigterm_timeout=0.3) == -9
    assert stubborn.stop_signal_used == 'SIGKILL'
    assert time.monotonic() - t0 < 8.0
    assert 'up' in group.report() and 'stubborn' in group.report()
    with pytest.raises(ValueError, match='already'):
        group.start(['true'], 'polite', through_env_sh=False)


def test_wait_for_returns_the_value_or_the_last_falsy_one():
    calls = []
    assert harness.wait_for(lambda: calls.append(1) or len(calls) >= 3 and 'done', 5.0) == 'done'
    t0 = time.monotonic()
    assert harness.wait_for(lambda: 0, 0.2) == 0
    assert 0.2 <= time.monotonic() - t0 < 2.0


def test_started_processes_die_with_their_parent(tmp_path):
    """A node started by a ProcessGroup gets SIGTERM when the process that started it dies."""
    import subprocess
    import textwrap

    if harness.SETPRIV is None:
        pytest.skip('setpriv (util-linux) not installed: no parent-death signal')
    pid_file = tmp_path / 'child.pid'
    script = textwrap.dedent(f"""
        import os, sys, time
        from downstep_tools import testing as harness
        group = harness.ProcessGroup({str(tmp_path)!r}, dict(os.environ))
        child = group.start([sys.executable, '-c', 'import time; time.sleep(60)'], 'orphan',
                            through_env_sh=False)
        open({str(pid_file)!r}, 'w').write(str(child.pid))
        time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, '-c', script])
    assert harness.wait_for(pid_file.exists, 10.0)
    time.sleep(0.2)
    child_pid = int(pid_file.read_text())
    parent.kill()  # no teardown, no atexit
    parent.wait(5)

    def child_gone() -> bool:
        try:
            os.kill(child_pid, 0)
        except ProcessLookupError:
            return True
        # a zombie is gone for our purposes (its parent is dead; init reaps it)
        return Path(f'/proc/{child_pid}/stat').read_text().split()[2] == 'Z'

    assert harness.wait_for(child_gone, 5.0), 'the child outlived its parent'
