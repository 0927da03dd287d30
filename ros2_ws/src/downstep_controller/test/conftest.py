"""Shared fixtures: the Cassie model path and a loaded CassieDynamics."""

from cassie_description import model_paths
from downstep_controller.cassie_dynamics import CassieDynamics
import pytest


@pytest.fixture(scope='session')
def model_path() -> str:
    """The project's model when present, else the shared reference model (DOWNSTEP_SHARED)."""
    for find in (model_paths.project_scene_path, model_paths.reference_scene_path):
        try:
            return str(find())
        except FileNotFoundError:
            continue
    pytest.skip('no Cassie MJCF found')


@pytest.fixture(scope='module')
def dyn(model_path) -> CassieDynamics:
    """A CassieDynamics of the model, one per test module (its state is set per test)."""
    return CassieDynamics(model_path)
