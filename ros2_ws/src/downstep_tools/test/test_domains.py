"""Domain leases of runs and of tests (downstep_tools.domains): who may share a domain."""

import json

from downstep_tools import domains, testing
import pytest


@pytest.fixture(autouse=True)
def lock_dir(tmp_path, monkeypatch):
    """Leases of this test only (another pytest's or run's leases do not interfere)."""
    monkeypatch.setattr(domains, 'DOMAIN_LOCK_DIR', tmp_path / 'locks')
    monkeypatch.setattr(domains, 'udp_ports_in_use', set)  # other graphs' ports: not here
    return tmp_path / 'locks'


def test_a_domain_a_run_holds_is_refused_to_another_run_and_named():
    first = domains.lease_run_domain(None, {'pid': 11, 'run_file': '/r/a-run.json'})
    try:
        d = first.domain_id
        assert d in domains.SAFE_DOMAIN_IDS
        assert domains.run_domain_holder(d) == {'pid': 11, 'run_file': '/r/a-run.json'}
        with pytest.raises(
            domains.DomainHeldError,
            match=rf'ROS_DOMAIN_ID {d} is held by the run of pid 11 \(/r/a-run.json\)',
        ):
            domains.lease_run_domain(d, {'pid': 12}, attempts=2)
        second = domains.lease_run_domain(None, {'pid': 12})
        assert second.domain_id != d
        second.release()
    finally:
        first.release()
    assert domains.run_domain_holder(d) is None
    again = domains.lease_run_domain(d, {'pid': 13})  # free once released
    assert json.loads((domains.DOMAIN_LOCK_DIR / f'{d}.run.lock').read_text()) == {'pid': 13}
    again.release()


def test_tests_and_runs_never_lease_the_same_domain():
    test_lease = testing.lease_domain_id(candidates=(5, 6))
    try:
        run = domains.lease_run_domain(None, {'pid': 1}, candidates=(5, 6))
        assert {test_lease.domain_id, run.domain_id} == {5, 6}
        with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID'):
            testing.lease_domain_id(candidates=(5, 6))  # one held by the test, one by the run
        with pytest.raises(domains.DomainHeldError, match='no free ROS_DOMAIN_ID'):
            domains.lease_run_domain(None, {'pid': 2}, candidates=(5, 6))
        run.release()
    finally:
        test_lease.release()


def test_a_run_told_the_domain_its_test_leased_takes_it():
    """The integration tests start runs with --domain-id of the domain they hold."""
    test_lease = testing.lease_domain_id(candidates=(7,))
    try:
        run = domains.lease_run_domain(7, {'pid': 1})
        assert run.domain_id == 7
        run.release()
    finally:
        test_lease.release()
