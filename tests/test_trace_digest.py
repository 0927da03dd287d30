"""The deterministic one-process loop gives the same trace as the recorded digests.

Each digest is the sha256 of qpos and qvel at every 200 Hz sample of `scripts/sim_downstep.py
--pipelined` (flat walking, planned and unplanned 10 cm at 0.6 m/s). A refactor must leave them
unchanged; a change of behaviour changes them and is re-recorded with the bench beside it:
`python tests/test_trace_digest.py --write`.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import tempfile

import pytest

ROOT = Path(__file__).resolve().parent.parent
DIGESTS = ROOT / 'tests' / 'data' / 'trace_digests.json'
RUNS = {
    'flat': ['--scenario', 'flat', '--duration', '4'],
    'planned': ['--scenario', 'planned', '--height', '0.10', '--at', '5.0', '--duration', '6'],
    'unplanned': ['--scenario', 'unplanned', '--height', '0.10', '--at', '5.0', '--duration', '6'],
}


def run_digests() -> dict[str, str]:
    """The three runs side by side (two cores); scenario -> state sha256."""
    with tempfile.TemporaryDirectory() as tmp:
        procs = {}
        for name, extra in RUNS.items():
            out = Path(tmp) / f'{name}.json'
            cmd = [sys.executable, str(ROOT / 'scripts' / 'sim_downstep.py'), '--speed', '0.6']
            cmd += ['--pipelined', '--quiet', '--json', str(out), *extra]
            procs[name] = (
                subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT),
                out,
            )
        digests = {}
        for name, (proc, out) in procs.items():
            text = proc.communicate(timeout=600)[0].decode()
            assert proc.returncode == 0, f'{name}: exit {proc.returncode}\n{text}'
            digests[name] = json.loads(out.read_text())['state_sha256']
    return digests


@pytest.mark.slow
def test_one_process_trace_is_unchanged():
    expected = json.loads(DIGESTS.read_text())['digests']
    got = run_digests()
    changed = [name for name in expected if got[name] != expected[name]]
    assert not changed, f'trace changed for {changed}: {got}'


if __name__ == '__main__':
    if sys.argv[1:] != ['--write']:
        sys.exit('usage: python tests/test_trace_digest.py --write  (re-records the digests)')
    data = json.loads(DIGESTS.read_text())
    data['digests'] = run_digests()
    DIGESTS.write_text(json.dumps(data, indent=1) + '\n')
    print(json.dumps(data['digests'], indent=1))
