"""downstep_tsc_core.load() and the controller's backend selection: the built core loads; a
missing one, or one built against another MuJoCo, is a CoreUnavailableError that says what to do;
the compiled backend never falls back to Python silently."""

import sys
import types

from cassie_description import model_paths
from downstep_controller.controller import TaskSpaceController
from downstep_controller.params import ControllerParams
from downstep_tsc_core import CoreUnavailableError, load
import mujoco
import pytest


def test_built_core_loads_and_links_the_imported_mujoco():
    core = load()
    assert core.MUJOCO_VERSION_BUILT == mujoco.__version__
    assert core.mujoco_version_linked() == mujoco.__version__
    assert hasattr(core, 'Formulation')


def test_missing_extension_is_a_clear_error():
    with pytest.raises(CoreUnavailableError, match=r'not built .*scripts/setup\.sh.*python'):
        load('downstep_tsc_core._no_such_core')


def test_core_built_against_another_mujoco_is_refused(tmp_path, monkeypatch):
    """A stand-in module (a file on sys.path) that says it was built against MuJoCo 0.0.1."""
    (tmp_path / 'stand_in_core.py').write_text(
        "MUJOCO_VERSION_BUILT = '0.0.1'\n"
        f'def mujoco_version_linked():\n    return {mujoco.__version__!r}\n'
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    expected = rf'built against MuJoCo 0\.0\.1 .*imports mujoco {mujoco.__version__}'
    with pytest.raises(CoreUnavailableError, match=expected):
        load('stand_in_core')


def stand_in(monkeypatch, name, built, linked):
    mod = types.ModuleType(name)
    mod.MUJOCO_VERSION_BUILT = built
    mod.mujoco_version_linked = lambda: linked
    monkeypatch.setitem(sys.modules, name, mod)


def test_core_linked_to_another_mujoco_is_refused(monkeypatch):
    stand_in(monkeypatch, 'stand_in_linked', mujoco.__version__, '0.0.2')
    with pytest.raises(CoreUnavailableError, match=r'links 0\.0\.2'):
        load('stand_in_linked')


def test_compiled_backend_refuses_a_mismatched_core_and_python_needs_none(monkeypatch):
    path = str(model_paths.scene_path('project'))
    stand_in(monkeypatch, 'downstep_tsc_core._core', '0.0.1', '0.0.1')
    with pytest.raises(CoreUnavailableError, match=r'built against MuJoCo 0\.0\.1'):
        TaskSpaceController(ControllerParams(tsc_backend='compiled'), path)
    ctl = TaskSpaceController(ControllerParams(tsc_backend='python'), path)
    assert ctl._compiled is None


def test_unknown_backend_is_rejected():
    with pytest.raises(ValueError, match=r"tsc_backend must be one of \['compiled', 'python'\]"):
        ControllerParams(tsc_backend='fortran')
    assert ControllerParams().tsc_backend == 'compiled'
