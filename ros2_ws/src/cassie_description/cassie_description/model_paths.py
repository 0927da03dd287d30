"""Where the Cassie models are: the project's (installed share or source tree), the reference.

- `project_scene_path()`: share/cassie_description/models/scene.xml of the installed package
  (ament_index), else models/scene.xml of the source tree.
- `reference_scene_path()`: <shared>/models/agility_cassie/scene.xml, where <shared> is the
  environment variable DOWNSTEP_SHARED or, by default, <repo>/../shared.
- `scene_path(model)` / `load_scene_spec(model)` / `load_model(model)` accept 'project',
  'reference' or a path to an MJCF file. `load_scene_spec` returns an MjSpec, so callers can add
  geoms (terrain) before compiling; see model_builder.add_ground_geom for their contact bits.
Every function raises FileNotFoundError naming the path it looked for when a file is missing.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco

PACKAGE = 'cassie_description'
SHARED_ENV = 'DOWNSTEP_SHARED'
MODELS = ('project', 'reference')
_REFERENCE_SCENE = Path('models', 'agility_cassie', 'scene.xml')
_SOURCE_MODELS_DIR = Path(__file__).resolve().parents[1] / 'models'


def _existing(path: Path, what: str, hint: str) -> Path:
    if not path.is_file():
        raise FileNotFoundError(f'{what} not found: {path} does not exist ({hint})')
    return path


def _installed_models_dir() -> Path | None:
    """share/<package>/models of the installed package, or None when it is not installed."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE)) / 'models'
    except (LookupError, OSError, ValueError):  # not installed; no AMENT_PREFIX_PATH
        return None


def project_models_dir() -> Path:
    """Directory of the project's cassie.xml and scene.xml: installed share dir, else source."""
    installed = _installed_models_dir()
    if installed is not None and (installed / 'scene.xml').is_file():
        return installed
    return _SOURCE_MODELS_DIR


def project_scene_path() -> Path:
    """The project's scene (robot + floor)."""
    return _existing(
        project_models_dir() / 'scene.xml',
        "the project's Cassie scene",
        'run scripts/generate_cassie_model.py, or build the package with colcon',
    )


def repo_root() -> Path:
    """The repository: the first directory above this file that holds ros2_ws/src."""
    for parent in Path(__file__).resolve().parents:
        if (parent / 'ros2_ws' / 'src').is_dir():
            return parent
    raise FileNotFoundError(
        f'cannot find the repository (a directory holding ros2_ws/src) above {__file__}; '
        f'set {SHARED_ENV} to the shared directory'
    )


def shared_dir() -> Path:
    """The shared read-only directory: $DOWNSTEP_SHARED, else <repo>/../shared."""
    env = os.environ.get(SHARED_ENV)
    return Path(env) if env else repo_root().parent / 'shared'


def reference_scene_path() -> Path:
    """The reference (MuJoCo Menagerie agility_cassie) scene; it is never part of the repo."""
    return _existing(
        shared_dir() / _REFERENCE_SCENE,
        'the reference Cassie scene',
        f'set {SHARED_ENV} to the directory that holds {_REFERENCE_SCENE}',
    )


def scene_path(model: str | os.PathLike = 'project') -> Path:
    """Path of a scene: 'project', 'reference', or a path to an MJCF file."""
    if model == 'project':
        return project_scene_path()
    if model == 'reference':
        return reference_scene_path()
    if isinstance(model, str) and not model.endswith('.xml') and os.sep not in model:
        raise ValueError(f'model must be one of {MODELS} or a path to an .xml file, got {model!r}')
    return _existing(Path(model), 'MJCF file', 'give an existing .xml path')


def load_scene_spec(model: str | os.PathLike = 'project') -> mujoco.MjSpec:
    """MjSpec of a scene; add geoms to spec.worldbody, then spec.compile() -> MjModel."""
    return mujoco.MjSpec.from_file(str(scene_path(model)))


def load_model(model: str | os.PathLike = 'project') -> mujoco.MjModel:
    """Compiled MjModel of a scene."""
    return mujoco.MjModel.from_xml_path(str(scene_path(model)))
