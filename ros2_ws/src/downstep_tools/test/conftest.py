"""Shared fixtures: the project's Cassie scene."""

from cassie_description import model_paths
import pytest


@pytest.fixture(scope='session')
def model_path() -> str:
    """The project's scene (robot + floor)."""
    return str(model_paths.project_scene_path())
