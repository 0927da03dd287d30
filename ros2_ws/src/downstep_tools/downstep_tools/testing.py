"""Integration-test harness: per-test DDS domains, managed node processes, rclpy in the test.

For rclpy integration tests of the graph (tests/conftest.py makes pytest fixtures of it):

- `lease_domain_id()` (downstep_tools.domains): a ROS_DOMAIN_ID no other harness user or run
  on this machine holds (an flock'd lock file per id) and whose Fast DDS ports are unused, in
  the ranges valid for Fast DDS on Linux outside the ephemeral ports (1..100, 215..232; 42 is
  left to scripts/env.sh users).
- `ProcessGroup`: starts node processes through scripts/env.sh, each in its own process
  group, stdout and stderr to a log file; stops them with SIGINT, then SIGTERM, then SIGKILL.
  If pytest itself dies (even SIGKILL) they get SIGTERM (setpriv --pdeathsig), and pytest's
  own SIGTERM becomes a KeyboardInterrupt so that the teardown runs.
- `clean_stale_shm()` (downstep_tools.domains): removes Fast DDS shared-memory files in
  /dev/shm that no live process holds (the method of `fastdds shm clean`: an flock on the
  segment's lock file).
- `RosTestNode`: an rclpy node on its own context in the test process, spun with timeouts
  (EventsExecutor.spin_once in a loop; never spin(), which hangs on this rclpy).
- `wait_for(predicate, timeout)`.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import weakref

from downstep_tools import graph
from downstep_tools.domains import (  # noqa: F401 - the harness's API, kept here
    DOMAIN_LOCK_DIR,
    EPHEMERAL_PORTS,
    SAFE_DOMAIN_IDS,
    DomainLease,
    clean_stale_shm,
    fastdds_ports,
    lease_domain_id,
    udp_ports_in_use,
)
from downstep_tools.paths import REPO_ROOT

ENV_SH = REPO_ROOT / 'scripts' / 'env.sh'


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


# ---------------------------------------------------------------------------------------------
# scripts/run_downstep.py as a subprocess (tests of the run's outcomes)

RUN_TIMEOUT_S = 300.0  # wall limit of one run [s]


def start_standing_run(ros_env: dict, domain: int, bag: Path) -> subprocess.Popen:
    """run_downstep.py standing for 60 s of sim time (longer than a test waits), stdout and
    stderr piped (text)."""
    cmd = [
        sys.executable,
        str(REPO_ROOT / 'scripts' / 'run_downstep.py'),
        *('--scenario', 'flat', '--stand', '--duration', '60', '--no-plots'),
        *('--domain-id', str(domain), '--bag', str(bag)),
    ]
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ros_env,
        cwd=REPO_ROOT,
    )


def wait_for_log(path: Path, needle: str, proc: subprocess.Popen, timeout_s: float) -> None:
    """Wait until `needle` is in the log file `path`; raises when `proc` ended or on timeout."""

    def seen() -> bool:
        if path.exists() and needle in path.read_text(errors='replace'):
            return True
        assert proc.poll() is None, f'the run ended early: rc {proc.returncode}'
        return False

    if not wait_for(seen, timeout_s, interval=0.2):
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


def finish_run(proc: subprocess.Popen) -> tuple[int, str, str]:
    """Wait for the run's end: (exit code, stdout, stderr)."""
    out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    return proc.returncode, out, err
