"""scripts/bench_downsteps.py: the one-process downstep loop over a grid (no ROS).

One grid cell runs here (planned 10 cm at 0.6 m/s, event at 5.0 s, the section 0.30 m ahead of
the landing foot instead of the run script's 0.27 m: about 25 s of wall time): with the
planner's defaults it must be traversed (no fall in 12 s, the foot that met the section stood
on its floor, >= 2 m past the section). The whole grid is a benchmark, not a test (see the
planner README, "Embedding the surfaces at 0.6 m/s").
"""

import json
from pathlib import Path
import subprocess
import sys

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / 'scripts' / 'bench_downsteps.py'


def bench(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=900
    )


def test_planned_10cm_is_traversed_in_the_one_process_loop(tmp_path):
    out = tmp_path / 'bench.json'
    proc = bench(
        [
            '--kinds',
            'planned',
            '--depths',
            '0.1',
            '--at',
            '5.0',
            '--step-lengths',
            '0.30',
            '--jobs',
            '1',
            '--json',
            str(out),
        ]
    )
    assert out.exists(), proc.stdout + proc.stderr
    (r,) = json.loads(out.read_text())['results']
    assert 'error' not in r, r
    assert r['step_length_m'] == 0.30
    assert r['traversed'] and not r['fell'] and r['past_m'] >= 2.0, r
    assert r['floor_reached'], r
    # the force peaks of the pit foot: the touchdown (50 ms) below the weight acceptance (0.2 s)
    assert 0.0 < r['impact_n'] < r['loading_n'], r
    assert r['com_lowered_m'] > 0.03, r  # planned 10 cm: the CoM goes down before
    assert proc.returncode == 0, proc.stdout


@pytest.mark.parametrize(
    'args',
    [
        ['--depths', '0'],
        ['--depths', '0.3'],
        ['--jobs', '0'],
        ['--duration', '0'],
        ['--step-lengths', '0.05'],
    ],
)
def test_bad_arguments_are_refused(args):
    proc = bench(args)
    assert proc.returncode == 2
    assert 'error' in proc.stderr
