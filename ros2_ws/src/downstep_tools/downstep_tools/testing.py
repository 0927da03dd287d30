"""Integration-test harness: per-test DDS domains, managed node processes, rclpy in the test.

For rclpy integration tests of the graph (tests/conftest.py makes pytest fixtures of it):

- `lease_domain_id()`: a ROS_DOMAIN_ID no other harness user on this machine holds (an flock'd
  lock file per id) and whose Fast DDS ports are unused, in the ranges valid for Fast DDS on
  Linux outside the ephemeral ports (1..101, 215..232; 42 is left to scripts/env.sh users).
- `ProcessGroup`: starts node processes through scripts/env.sh, each in its own process
  group, stdout and stderr to a log file; stops them with SIGINT, then SIGTERM, then SIGKILL.
  If pytest itself dies (even SIGKILL) they get SIGTERM (setpriv --pdeathsig), and pytest's
  own SIGTERM becomes a KeyboardInterrupt so that the teardown runs.
- `clean_stale_shm()`: removes Fast DDS shared-memory files in /dev/shm that no live process
  holds (the method of `fastdds shm clean`: an flock on the segment's lock file).
- `RosTestNode`: an rclpy node on its own context in the test process, spun with timeouts
  (EventsExecutor.spin_once in a loop; never spin(), which hangs on this rclpy).
- `wait_for(predicate, timeout)`.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import errno
import fcntl
import itertools
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import tempfile
import time
import weakref

from downstep_tools import graph
from downstep_tools.paths import REPO_ROOT

ENV_SH = REPO_ROOT / 'scripts' / 'env.sh'


def fastdds_ports(domain_id: int) -> range:
    """The UDP ports Fast DDS uses on a domain (port base 7400, domain gain 250)."""
    return range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))


# Domains 0..232 fit in 16 bits. A domain is safe when its whole port block is clear of
# Linux's ephemeral range (32768..60999 by default): 1..100 and 215..232 (101's block reaches
# 32899). 0 and 42 (env.sh's default) are what people use by hand.
EPHEMERAL_PORTS = range(32768, 61000)
SAFE_DOMAIN_IDS = tuple(
    d
    for d in range(1, 233)
    if d != 42
    and (
        fastdds_ports(d).stop <= EPHEMERAL_PORTS.start
        or fastdds_ports(d).start >= EPHEMERAL_PORTS.stop
    )
)
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / 'downstep-ros-domains'
_lease_counter = itertools.count()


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
    """A ROS_DOMAIN_ID held for one test; `release()` frees it."""

    domain_id: int
    _fd: int | None = field(default=None, repr=False)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock
            self._fd = None


def lease_domain_id(candidates: Sequence[int] = SAFE_DOMAIN_IDS) -> DomainLease:
    """Lease a free domain id: start from one derived from the pid and a counter, take the
    first whose lock file can be flock'd and whose Fast DDS ports are all unused."""
    DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = (os.getpid() * 7919 + next(_lease_counter) * 13) % len(candidates)
    busy_ports = udp_ports_in_use()
    for i in range(len(candidates)):
        domain_id = candidates[(start + i) % len(candidates)]
        fd = os.open(DOMAIN_LOCK_DIR / f'{domain_id}.lock', os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if busy_ports.intersection(fastdds_ports(domain_id)):
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise RuntimeError(f'no free ROS_DOMAIN_ID among {len(candidates)} candidates')


def ros_environment(domain_id: int, log_dir: Path, base: dict | None = None) -> dict:
    """Environment for processes of one test: its domain, localhost discovery, its log dir."""
    env = dict(os.environ if base is None else base)
    env.update(
        {
            'ROS_DOMAIN_ID': str(domain_id),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_LOG_DIR': str(log_dir),
            'ROS_HOME': str(log_dir.parent),
            'PYTHONUNBUFFERED': '1',
            'RCUTILS_COLORIZED_OUTPUT': '0',
        }
    )
    env.pop('ROS_STATIC_PEERS', None)
    return env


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


# ---------------------------------------------------------------------------------------------
# Processes

_live_groups: 'weakref.WeakSet[ProcessGroup]' = weakref.WeakSet()
SETPRIV = shutil.which('setpriv')


@dataclass
class ManagedProcess:
    """A node process started by a ProcessGroup."""

    name: str
    cmd: list[str]
    log_path: Path
    popen: subprocess.Popen
    stop_signal_used: str | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    def send_signal(self, sig: int) -> None:
        """Signal the process's whole group."""
        try:
            os.killpg(self.pid, sig)  # start_new_session: the group id is the pid
        except ProcessLookupError:
            pass

    def wait(self, timeout: float) -> int:
        """Wait for exit; subprocess.TimeoutExpired if still running."""
        return self.popen.wait(timeout)

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 40) -> str:
        return '\n'.join(self.log().splitlines()[-lines:])


class ProcessGroup:
    """Starts processes from scripts/env.sh's environment and stops every one of them."""

    def __init__(self, log_dir: Path, env: dict):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.processes: list[ManagedProcess] = []
        _live_groups.add(self)

    def start(
        self,
        cmd: Sequence[str],
        name: str,
        env: dict | None = None,
        cwd: Path = REPO_ROOT,
        through_env_sh: bool = True,
    ) -> ManagedProcess:
        """Start `cmd` (through `source scripts/env.sh` unless told not to) in its own
        process group; its stdout and stderr go to `<log_dir>/<name>.log`."""
        if any(p.name == name for p in self.processes):
            raise ValueError(f'a process named {name!r} was already started')
        cmd = [str(c) for c in cmd]
        full = (
            [
                'bash',
                '-c',
                'source "$1" >/dev/null || exit 97; shift; exec "$@"',
                'harness',
                str(ENV_SH),
                *cmd,
            ]
            if through_env_sh
            else cmd
        )
        if SETPRIV is not None:  # SIGTERM to the node if pytest dies without its teardown
            full = [SETPRIV, '--pdeathsig', 'TERM', *full]
        log_path = self.log_dir / f'{name}.log'
        with open(log_path, 'wb') as log:
            popen = subprocess.Popen(
                full,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=cwd,
                env=self.env if env is None else env,
                start_new_session=True,
            )
        proc = ManagedProcess(name, cmd, log_path, popen)
        self.processes.append(proc)
        return proc

    def start_node(
        self, node: str, overrides: dict | None = None, name: str | None = None
    ) -> ManagedProcess:
        """Start one node of the graph (`graph.NODES`: 'bridge_node', 'planner_node',
        'controller_node') with its installed parameter file and `overrides`; the process is
        named `name` (default: the node's name)."""
        return self.start(graph.node_command(node, overrides), name or node)

    def get(self, name: str) -> ManagedProcess:
        for proc in self.processes:
            if proc.name == name:
                return proc
        raise KeyError(name)

    def stop(
        self, proc: ManagedProcess, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0
    ) -> int:
        """SIGINT, then SIGTERM, then SIGKILL to the process group; returns the exit code."""
        for sig, timeout in (
            (signal.SIGINT, sigint_timeout),
            (signal.SIGTERM, sigterm_timeout),
            (signal.SIGKILL, 5.0),
        ):
            if proc.poll() is not None:
                break
            proc.stop_signal_used = sig.name
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        # Children that outlived the leader get the same treatment, without waiting long.
        proc.send_signal(signal.SIGKILL)
        return proc.popen.wait(5.0)

    def stop_all(self) -> None:
        """Stop every process, the last started first."""
        for proc in reversed(self.processes):
            self.stop(proc)

    def report(self, lines: int = 40) -> str:
        """The tail of every process's log, with how it ended."""
        parts = []
        for proc in self.processes:
            parts.append(
                f'----- {proc.name} (pid {proc.pid}, exit {proc.poll()}, '
                f'stopped with {proc.stop_signal_used}) {proc.log_path}\n'
                f'$ {" ".join(proc.cmd)}\n{proc.tail(lines)}'
            )
        return '\n'.join(parts)


def kill_leftover_processes() -> None:
    """atexit: SIGKILL the groups of processes a test left running (e.g. pytest interrupted)."""
    for group in list(_live_groups):
        for proc in group.processes:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)


# ---------------------------------------------------------------------------------------------
# Waiting and rclpy in the test process


def wait_for(
    predicate: Callable[[], object],
    timeout: float,
    interval: float = 0.01,
    spin: Callable[[float], None] | None = None,
) -> object:
    """Poll `predicate` until it returns something truthy (returned) or `timeout` s pass
    (returns the last falsy value). `spin(dt)` replaces the sleep between polls."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() >= deadline:
            return value
        if spin is None:
            time.sleep(interval)
        else:
            spin(interval)


class RosTestNode:
    """An rclpy node in the test process, on its own context and domain.

    Spun by `spin_once`/`spin_for`/`wait_for` with timeouts. `executor='events'` (default)
    uses rclpy's EventsExecutor (fast: about 16k messages/s here); 'single' the
    SingleThreadedExecutor (slower, but with message info callbacks).
    """

    def __init__(self, name: str, domain_id: int, executor: str = 'events'):
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(
            context=self.context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        try:
            self.node = rclpy.create_node(name, context=self.context)
            if executor == 'events':
                from rclpy.experimental import EventsExecutor

                self.executor = EventsExecutor(context=self.context)
            elif executor == 'single':
                from rclpy.executors import SingleThreadedExecutor

                self.executor = SingleThreadedExecutor(context=self.context)
            else:
                raise ValueError(f"executor must be 'events' or 'single', got {executor!r}")
            self.executor.add_node(self.node)
        except Exception:
            self.context.try_shutdown()
            raise
        self._closed = False

    def spin_once(self, timeout_s: float = 0.01) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_for(self, seconds: float) -> None:
        """Run callbacks for `seconds` of wall time."""
        deadline = time.monotonic() + seconds
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.01))

    def wait_for(self, predicate: Callable[[], object], timeout: float) -> object:
        """Spin until `predicate()` is truthy or `timeout` s pass; returns its last value."""
        return wait_for(predicate, timeout, interval=0.005, spin=self.spin_for)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.executor.shutdown()
        finally:
            self.node.destroy_node()
            self.context.try_shutdown()
