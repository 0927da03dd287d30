"""Where the checkout is: DOWNSTEP_ROOT (set by scripts/env.sh), else this source tree."""

from __future__ import annotations

import os
from pathlib import Path

# ros2_ws/src/downstep_tools/downstep_tools/paths.py -> the repository root (symlink-install
# resolves to the source file)
REPO_ROOT = Path(os.environ.get('DOWNSTEP_ROOT') or Path(__file__).resolve().parents[4])
