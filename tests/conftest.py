"""The integration tests' fixtures: those of downstep_tools.pytest_fixtures (domain, environment,
processes, nodes; see there)."""

from downstep_tools.pytest_fixtures import (  # noqa: F401
    processes,
    pytest_configure,
    pytest_runtest_makereport,
    ros_domain,
    ros_env,
    ros_node,
    shm_cleanup,
)
