"""DDS domains of one machine: leases of ROS_DOMAIN_ID, and stale Fast DDS shared memory.

Runs (scripts/run_downstep.sh) and the integration tests share this machine's DDS domains; two
graphs on one domain would take each other's messages. A domain is held by an flock on a lock
file in `DOMAIN_LOCK_DIR`, released when its holder closes it or dies (even by SIGKILL):

- `<id>.lock`: taken by `lease_domain_id()` (tests, benchmarks) and by a run's automatic
  lease, so neither takes the domain of the other;
- `<id>.run.lock`: taken by every run (`lease_run_domain`), also when it was told its domain
  (--domain-id, ROS_DOMAIN_ID), so a second run asked for it is refused; it holds a line of
  JSON naming its holder (`run_domain_holder`). Tests start runs on the domain they leased, so
  an explicit domain does not need `<id>.lock`.

`clean_stale_shm()` removes the Fast DDS shared-memory files in /dev/shm that no live process
holds (the method of `fastdds shm clean`: an flock on the segment's lock file).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import errno
import fcntl
import itertools
import json
import os
from pathlib import Path
import re
import tempfile
import time

MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID Fast DDS accepts on Linux (16-bit ports)


def fastdds_ports(domain_id: int) -> range:
    """The UDP ports Fast DDS uses on a domain (port base 7400, domain gain 250)."""
    return range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))


# Domains 0..232 fit in 16 bits. A domain is safe when its whole port block is clear of
# Linux's ephemeral range (32768..60999 by default): 1..100 and 215..232 (101's block reaches
# 32899). 0 and 42 (env.sh's default) are what people use by hand.
EPHEMERAL_PORTS = range(32768, 61000)
SAFE_DOMAIN_IDS = tuple(
    d
    for d in range(1, MAX_DOMAIN_ID + 1)
    if d != 42
    and (
        fastdds_ports(d).stop <= EPHEMERAL_PORTS.start
        or fastdds_ports(d).start >= EPHEMERAL_PORTS.stop
    )
)
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'downstep-ros-domains'
_lease_counter = itertools.count()


class DomainHeldError(RuntimeError):
    """The domain a run asked for is held by another run (or no domain is free)."""


def udp_ports_in_use() -> set[int]:
    """Local UDP ports bound on this host (from /proc/net/udp and udp6)."""
    ports = set()
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ':' in fields[1]:
                ports.add(int(fields[1].rsplit(':', 1)[1], 16))
    return ports


@dataclass
class DomainLease:
    """A ROS_DOMAIN_ID held by this process; `release()` frees it."""

    domain_id: int
    _fd: int | None = field(default=None, repr=False)
    _more_fds: list[int] = field(default_factory=list, repr=False)

    def release(self) -> None:
        for fd in [self._fd, *self._more_fds]:
            if fd is not None:
                os.close(fd)  # closing drops the flock
        self._fd, self._more_fds = None, []


def _lock_path(domain_id: int) -> Path:
    return DOMAIN_LOCK_DIR / f'{domain_id}.lock'


def _run_lock_path(domain_id: int) -> Path:
    return DOMAIN_LOCK_DIR / f'{domain_id}.run.lock'


def _try_lock(path: Path) -> int | None:
    """An fd holding an exclusive flock on `path`, or None if another holds it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _held(path: Path) -> bool:
    """True if another process holds the flock on `path` (probed by taking it briefly)."""
    fd = _try_lock(path)
    if fd is None:
        return True
    os.close(fd)
    return False


def lease_domain_id(candidates: Sequence[int] = SAFE_DOMAIN_IDS) -> DomainLease:
    """Lease a free domain id (for a test or a benchmark): start from one derived from the pid
    and a counter, take the first whose lock file can be flock'd, that no run holds and whose
    Fast DDS ports are all unused."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = (os.getpid() * 7919 + next(_lease_counter) * 13) % len(candidates)
    busy_ports = udp_ports_in_use()
    for i in range(len(candidates)):
        domain_id = candidates[(start + i) % len(candidates)]
        fd = _try_lock(_lock_path(domain_id))
        if fd is None:
            continue
        if _held(_run_lock_path(domain_id)) or busy_ports.intersection(fastdds_ports(domain_id)):
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise RuntimeError(f'no free ROS_DOMAIN_ID among {len(candidates)} candidates')


def run_domain_holder(domain_id: int) -> dict | None:
    """What the run holding `domain_id` wrote of itself (pid, run_file), or None if no run
    holds it."""
    path = _run_lock_path(domain_id)
    if not path.exists() or not _held(path):
        return None
    try:
        return json.loads(path.read_text() or '{}')
    except (OSError, ValueError):
        return {}


def _describe_holder(holder: dict | None) -> str:
    if not holder:
        return 'another run'
    return f'the run of pid {holder.get("pid", "?")} ({holder.get("run_file", "?")})'


def lease_run_domain(
    requested: int | None,
    holder: dict,
    candidates: Sequence[int] = SAFE_DOMAIN_IDS,
    attempts: int = 5,
) -> DomainLease:
    """The domain of one run, held until `release()` (or the process's end).

    `requested` (from --domain-id or ROS_DOMAIN_ID) is honoured unless another run holds it
    (DomainHeldError, naming that run). With None, a domain that no run, test or benchmark
    holds and whose Fast DDS ports are unused is leased. `holder` (JSON-able, e.g. pid and run
    file) is written into the lock file for `run_domain_holder`.
    """
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    if requested is not None:
        for attempt in range(attempts):  # another process's probe holds it for microseconds
            fd = _try_lock(_run_lock_path(requested))
            if fd is not None:
                _write_holder(fd, holder)
                return DomainLease(requested, fd)
            time.sleep(0.02 * (attempt + 1))
        raise DomainHeldError(
            f'ROS_DOMAIN_ID {requested} is held by '
            f'{_describe_holder(run_domain_holder(requested))}'
        )
    start = (os.getpid() * 7919 + next(_lease_counter) * 13) % len(candidates)
    busy_ports = udp_ports_in_use()
    for i in range(len(candidates)):
        domain_id = candidates[(start + i) % len(candidates)]
        run_fd = _try_lock(_run_lock_path(domain_id))
        if run_fd is None:
            continue
        fd = _try_lock(_lock_path(domain_id))
        if fd is None or busy_ports.intersection(fastdds_ports(domain_id)):
            for f in (fd, run_fd):
                if f is not None:
                    os.close(f)
            continue
        _write_holder(run_fd, holder)
        return DomainLease(domain_id, run_fd, [fd])
    raise DomainHeldError(f'no free ROS_DOMAIN_ID among {len(candidates)} candidates')


def _write_holder(fd: int, holder: dict) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(holder) + '\n').encode(), 0)


# ---------------------------------------------------------------------------------------------
# Shared memory

_SEGMENT_LOCK_RE = re.compile(r'^fastrtps_[0-9a-z]{16}(_el|_sl)$')
_PORT_LOCK_RE = re.compile(r'^fastrtps_port\d{1,5}(_el|_sl)$')


def _is_locked(path: Path) -> bool:
    """True if a live process holds an flock on `path` (lockf/fcntl locks are another kind)."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return True  # cannot tell: leave it alone
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        return exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES)
    finally:
        os.close(fd)
    return False


def clean_stale_shm(shm_dir: Path = Path('/dev/shm'), min_age_s: float = 10.0) -> list[str]:
    """Remove Fast DDS segments and ports whose lock file no live process holds.

    Files younger than `min_age_s` are left alone (a starting process may not have locked
    them yet). Returns the names removed.
    """
    removed = []
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return removed
    now = time.time()
    for name in names:
        segment = _SEGMENT_LOCK_RE.match(name)
        port = _PORT_LOCK_RE.match(name)
        if not (segment or port):
            continue
        lock = shm_dir / name
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
        except OSError:
            continue
        if _is_locked(lock):
            continue
        base = name[:-3]
        victims = [name, base] + ([f'sem.{base}_mutex'] if port else [])
        for victim in victims:
            try:
                os.remove(shm_dir / victim)
                removed.append(victim)
            except OSError:
                pass
    return removed
