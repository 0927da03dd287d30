"""Start and stop the graph's node processes (there is no `ros2 launch` in the PyPI wheels).

Each node runs in its own process group with its output in a log file; `stop()` ends them in
reverse start order (the ones named in `first` before all others) with SIGINT, then SIGTERM, then
SIGKILL after timeouts, so Fast DDS can release its shared-memory segments.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import time

from downstep_tools.paths import REPO_ROOT

INSTALL = REPO_ROOT / 'ros2_ws' / 'install'


def node_executable(package: str, executable: str) -> Path:
    """Path of a console script installed by colcon, with a clear error when it is missing."""
    path = INSTALL / package / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(
            f'{path} does not exist: build the workspace with scripts/setup.sh'
        )
    return path


def share_file(package: str, *parts: str) -> Path:
    """A file in a package's installed share directory."""
    path = INSTALL / package / 'share' / package / Path(*parts)
    if not path.exists():
        raise FileNotFoundError(
            f'{path} does not exist: build the workspace with scripts/setup.sh'
        )
    return path


def ros_args(params_file: Path | None = None, params: dict | None = None) -> list[str]:
    """`--ros-args` for a node: a parameter file, then overrides (later wins)."""
    args = ['--ros-args']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    for key, value in (params or {}).items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        args += ['-p', f'{key}:={value}']
    return args


@dataclass
class NodeProcess:
    """One started process and its log file."""

    name: str
    popen: subprocess.Popen
    log_path: Path

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log_tail(self, lines: int = 30) -> str:
        try:
            text = self.log_path.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])


@dataclass
class ProcessGroup:
    """Processes of one run; stopped in reverse order of start."""

    log_dir: Path
    env: dict = field(default_factory=lambda: dict(os.environ))
    processes: list = field(default_factory=list)

    def start(self, name: str, cmd: list[str]) -> NodeProcess:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f'{name}.log'
        log = open(log_path, 'w')  # noqa: SIM115 - owned by the child for its lifetime
        popen = subprocess.Popen(
            [str(c) for c in cmd],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=self.env,
            start_new_session=True,
        )
        log.close()
        proc = NodeProcess(name, popen, log_path)
        self.processes.append(proc)
        return proc

    def dead(self) -> list[NodeProcess]:
        """Processes that exited on their own."""
        return [p for p in self.processes if not p.alive()]

    def stop_one(self, proc: NodeProcess, timeout_s: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL to the process group; returns the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not proc.alive():
                break
            try:
                os.killpg(proc.popen.pid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + timeout_s
            while proc.alive() and time.monotonic() < deadline:
                time.sleep(0.02)
        return proc.popen.wait()

    def stop(self, timeout_s: float = 5.0, first: tuple[str, ...] = ()) -> dict:
        """Stop everything: the processes named in `first` (in that order), then the rest newest
        first; returns {name: exit code}.

        A run stops the simulator first: stopping the controller while the bridge still steps
        would let the robot collapse under the watchdog's damping, and the recorder would keep
        that end in the bag."""
        named = {p.name: p for p in self.processes}
        order = [named[n] for n in first if n in named]
        order += [p for p in reversed(self.processes) if p not in order]
        codes = {}
        for proc in order:
            codes[proc.name] = self.stop_one(proc, timeout_s)
        return codes
