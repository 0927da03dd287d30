"""run_downstep --viewer and downstep_tools.viewer where there is no display: said clearly,
non-zero exit, nothing started. (The viewer window itself needs a display; CI has none.)"""

import os
from pathlib import Path
import subprocess
import sys

from downstep_tools.viewer import display_problem

ROOT = Path(__file__).resolve().parent.parent
RUN_DOWNSTEP = ROOT / 'scripts' / 'run_downstep.py'


def _env(**set_vars) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ('DISPLAY', 'WAYLAND_DISPLAY')}
    return env | set_vars


def _run(cmd, env):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)


def test_display_problem():
    assert display_problem({}) is not None and 'DISPLAY' in display_problem({})
    assert display_problem({'DISPLAY': ':0'}) is None
    assert display_problem({'WAYLAND_DISPLAY': 'wayland-0'}) is None


def test_run_with_viewer_and_no_display_is_refused_before_anything_starts(tmp_path):
    bag = tmp_path / 'run' / 'x.mcap'
    res = _run([sys.executable, str(RUN_DOWNSTEP), '--viewer', '--bag', str(bag)], _env())
    assert res.returncode == 2, res.stdout + res.stderr
    assert '--viewer: no display: neither DISPLAY nor WAYLAND_DISPLAY is set' in res.stderr
    assert 'scripts/render_bag.py' in res.stderr  # what to do instead
    assert not bag.parent.exists()  # refused before the run made anything


def test_viewer_without_a_display_exits_2():
    res = _run([sys.executable, '-m', 'downstep_tools.viewer'], _env())
    assert res.returncode == 2, res.stdout + res.stderr
    assert res.stderr.startswith('viewer: no display')


def test_viewer_on_a_display_that_cannot_be_opened_exits_3():
    res = _run([sys.executable, '-m', 'downstep_tools.viewer'], _env(DISPLAY=':87'))
    assert res.returncode == 3, res.stdout + res.stderr
    assert "viewer: the display ':87' cannot be opened" in res.stderr
    assert 'Traceback' not in res.stderr
