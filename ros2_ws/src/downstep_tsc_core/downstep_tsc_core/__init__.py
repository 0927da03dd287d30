"""The TSC tick's hot path in C++: the controller's compiled backend (`tsc_backend: compiled`).

`load()` returns the extension module `downstep_tsc_core._core` after checking that it was
built against the MuJoCo that Python imports. A missing extension or a version mismatch is a
`CoreUnavailable` error that says how to fix it, never a silent fallback to the Python path.
"""

from __future__ import annotations

import importlib


class CoreUnavailable(ImportError):  # noqa: N818 (the name the controller and docs use)
    """The compiled core cannot be used: not built, or built against another MuJoCo."""


_REBUILD = 'rebuild it with scripts/setup.sh (or select the Python backend: --tsc-backend python)'


def load(module: str = 'downstep_tsc_core._core'):
    """The compiled module, checked against the imported mujoco's version.

    `module` is the extension's import name (tests pass another to check the error path).
    """
    import mujoco

    try:
        core = importlib.import_module(module)
    except ImportError as exc:
        raise CoreUnavailable(
            f'the compiled TSC core ({module}) is not built or cannot be loaded ({exc}); '
            f'{_REBUILD}'
        ) from exc
    built = getattr(core, 'MUJOCO_VERSION_BUILT', None)
    linked = core.mujoco_version_linked() if hasattr(core, 'mujoco_version_linked') else None
    if built != mujoco.__version__ or linked != mujoco.__version__:
        raise CoreUnavailable(
            f'the compiled TSC core was built against MuJoCo {built} (links {linked}), but '
            f'Python imports mujoco {mujoco.__version__}; {_REBUILD}'
        )
    return core
