"""Shared fixtures: the reference model path and a loaded CassieDynamics."""

from pathlib import Path

from downstep_controller.cassie_dynamics import CassieDynamics
import pytest

REFERENCE_MODEL = Path('/work/shared/models/agility_cassie/scene.xml')
PROJECT_MODEL = Path(__file__).resolve().parents[2] / 'cassie_description' / 'models' / 'scene.xml'


@pytest.fixture(scope='session')
def model_path() -> str:
    """The project's model when present, else the shared reference model."""
    for p in (PROJECT_MODEL, REFERENCE_MODEL):
        if p.is_file():
            return str(p)
    pytest.skip('no Cassie MJCF found')


@pytest.fixture(scope='module')
def dyn(model_path) -> CassieDynamics:
    """A CassieDynamics of the model, one per test module (its state is set per test)."""
    return CassieDynamics(model_path)
