"""The user-facing scripts: `--help` everywhere, bad arguments refused, setup idempotent."""

from pathlib import Path
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / 'scripts'


def _is_command(path: Path) -> bool:
    text = path.read_text(errors='replace')
    return path.suffix == '.sh' or "if __name__ == '__main__':" in text


COMMANDS = sorted(
    p.name
    for p in SCRIPTS.iterdir()
    if p.is_file() and p.suffix in ('.sh', '.py') and p.name != 'env.sh' and _is_command(p)
)


def run(cmd, timeout=120):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize('name', COMMANDS)
def test_help(name):
    path = SCRIPTS / name
    cmd = (
        ['bash', str(path), '--help']
        if name.endswith('.sh')
        else [sys.executable, str(path), '--help']
    )
    res = run(cmd)
    assert res.returncode == 0, res.stderr
    assert 'usage' in (res.stdout + res.stderr).lower()


def test_commands_found():
    # The list above is discovered; make sure discovery did not silently find nothing.
    assert {'setup.sh', 'test.sh', 'run_downstep.sh', 'run_downstep.py'} <= set(COMMANDS)


@pytest.mark.parametrize(
    'args',
    [
        ['--height', '-0.1'],
        ['--height', 'nan'],
        ['--height', '0.5'],
        ['--speed', '9'],
        ['--scenario', 'cliff'],
        ['--duration', '0'],
        ['--scenario', 'flat', '--at', '3'],
    ],
)
def test_run_downstep_refuses_bad_arguments(args):
    res = run([sys.executable, str(SCRIPTS / 'run_downstep.py'), *args])
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'error' in res.stderr.lower()


def test_setup_is_idempotent_and_fast():
    """A second run of setup on a set-up tree only checks its stamps."""
    t0 = time.monotonic()
    res = run(['bash', str(SCRIPTS / 'setup.sh')], timeout=300)
    elapsed = time.monotonic() - t0
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'up to date' in res.stdout
    assert elapsed < 20.0, f'second setup run took {elapsed:.1f} s'


def test_run_downstep_survives_a_plotting_failure(tmp_path, capsys):
    """The figures come after the bag and the summary: a bag the plotter cannot read is reported
    (stderr, and the 'figures:' line says how to retry), not raised."""
    from downstep_tools.run import figures_line

    bag = tmp_path / 'broken.mcap'
    bag.write_bytes(b'not an mcap file')
    line = figures_line(bag)
    assert line.startswith('none (plotting failed') and str(bag) in line
    assert 'the figures failed' in capsys.readouterr().err
    assert not list(tmp_path.glob('*.png'))
