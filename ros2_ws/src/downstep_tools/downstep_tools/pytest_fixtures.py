"""pytest fixtures of the integration-test harness (`downstep_tools.testing`), for any test tree.

A conftest.py imports them by name (tests/conftest.py does):

    from downstep_tools.pytest_fixtures import (  # noqa: F401
        processes, pytest_configure, pytest_runtest_makereport, ros_domain, ros_env, ros_node,
        shm_cleanup,
    )

and a test uses them:

    @pytest.mark.ros
    def test_something(processes, ros_node, tmp_path):
        bridge = processes.start_node('bridge_node', {'mode': 'lockstep'})  # via scripts/env.sh
        node = ros_node('probe')                  # rclpy in this process, on the test's domain
        got = []
        node.node.create_subscription(Clock, '/clock', got.append, 10)
        assert node.wait_for(lambda: len(got) > 10, timeout=20.0), bridge.tail()

Every process is stopped at teardown (SIGINT, SIGTERM, SIGKILL) and its log tail printed if
the test failed; `ros_env` is the environment the processes get (for subprocess.run).
"""

import atexit
import os
import signal

import pytest

from downstep_tools import testing as harness

atexit.register(harness.kill_leftover_processes)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item, so fixtures can tell whether the test failed."""
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report


def _test_failed(request) -> bool:
    return any(
        getattr(request.node, f'rep_{when}', None) is not None
        and getattr(request.node, f'rep_{when}').failed
        for when in ('setup', 'call')
    )


def _require_ros_environment() -> None:
    if 'DOWNSTEP_ROOT' not in os.environ:
        pytest.fail(
            'ROS integration test without the project environment: run '
            'scripts/test.sh, or `source scripts/env.sh` first (or deselect with '
            "-m 'not ros')",
            pytrace=False,
        )
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        pytest.fail(f'rclpy is not importable ({exc}): run scripts/setup.sh', pytrace=False)


@pytest.fixture(scope='session')
def shm_cleanup():
    harness.clean_stale_shm()
    yield
    harness.clean_stale_shm()


@pytest.fixture
def ros_domain(shm_cleanup, monkeypatch, tmp_path):
    """This test's ROS_DOMAIN_ID (leased, unique across pytest processes on this machine);
    also set in os.environ with localhost discovery and ROS_LOG_DIR in the test's tmp dir."""
    _require_ros_environment()
    lease = harness.lease_domain_id()
    log_dir = tmp_path / 'ros_log'
    log_dir.mkdir()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_LOG_DIR', str(log_dir))
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_env(ros_domain, tmp_path) -> dict:
    """The environment for node processes of this test."""
    return harness.ros_environment(ros_domain, tmp_path / 'ros_log')


@pytest.fixture
def processes(request, ros_env, tmp_path):
    """A ProcessGroup; every process is stopped at teardown (SIGINT, SIGTERM, SIGKILL), and the
    tails of their logs are printed when the test failed."""
    group = harness.ProcessGroup(tmp_path / 'logs', ros_env)
    yield group
    group.stop_all()
    if _test_failed(request) and group.processes:
        print(f'\n===== process logs (test failed) =====\n{group.report()}')


@pytest.fixture
def ros_node(ros_domain):
    """Factory of RosTestNode objects (rclpy in the test process), closed at teardown."""
    nodes = []

    def make(name: str = 'test_node', executor: str = 'events') -> harness.RosTestNode:
        node = harness.RosTestNode(name, ros_domain, executor=executor)
        nodes.append(node)
        return node

    yield make
    for node in reversed(nodes):
        node.close()


def _sigterm_as_keyboard_interrupt(_signum, _frame):
    raise KeyboardInterrupt('SIGTERM')


def pytest_configure(config):
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:  # so that teardowns still run
        signal.signal(signal.SIGTERM, _sigterm_as_keyboard_interrupt)
    # rosidl's parser imports lark, which imports deprecated stdlib modules: not our concern.
    for module in ('sre_parse', 'sre_constants'):
        config.addinivalue_line(
            'filterwarnings', f"ignore:module '{module}' is deprecated:DeprecationWarning"
        )
