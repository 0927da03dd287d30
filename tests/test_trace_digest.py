"""The deterministic one-process loop gives the same trace as the recorded digests.

Each digest is the sha256 of qpos and qvel at every 200 Hz sample of `scripts/sim_downstep.py
--pipelined` (flat walking, planned and unplanned 10 cm at 0.6 m/s), one set per TSC backend
(`tsc_backend`): the Python formulation's (trace_digests.json) and the compiled one's
(trace_digests_compiled.json). The two backends build the same QP to rounding (1e-13), and
rounding differences grow over seconds of walking, so each has its own set. A refactor must
leave them unchanged; a change of behaviour changes them and is re-recorded with the bench
beside it: `python tests/test_trace_digest.py --write [python|compiled ...]`.

`grf_split: smoothstep` (the planner's leg split before the aSLIP one became the default) keeps
the downstep digests it had: `digests_grf_split_smoothstep` holds those of the planned and
unplanned runs with `--planner-param grf_split=smoothstep` (the flat run has no downstep).
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import tempfile

import pytest

ROOT = Path(__file__).resolve().parent.parent
DIGESTS = {
    'python': ROOT / 'tests' / 'data' / 'trace_digests.json',
    'compiled': ROOT / 'tests' / 'data' / 'trace_digests_compiled.json',
}
RUNS = {
    'flat': ['--scenario', 'flat', '--duration', '4'],
    'planned': ['--scenario', 'planned', '--height', '0.10', '--at', '5.0', '--duration', '6'],
    'unplanned': ['--scenario', 'unplanned', '--height', '0.10', '--at', '5.0', '--duration', '6'],
}
SMOOTHSTEP = ['--planner-param', 'grf_split=smoothstep']
SMOOTHSTEP_KEY = 'digests_grf_split_smoothstep'


def run_digests(backend: str, extra_args=(), names=tuple(RUNS)) -> dict[str, str]:
    """The runs `names` of one TSC backend side by side (two cores), each with `extra_args`;
    scenario -> state sha256."""
    with tempfile.TemporaryDirectory() as tmp:
        procs = {}
        for name in names:
            extra = RUNS[name]
            out = Path(tmp) / f'{name}.json'
            cmd = [sys.executable, str(ROOT / 'scripts' / 'sim_downstep.py'), '--speed', '0.6']
            cmd += ['--pipelined', '--quiet', '--json', str(out), *extra, *extra_args]
            cmd += ['--controller-param', f'tsc_backend={backend}']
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
@pytest.mark.parametrize('backend', list(DIGESTS))
def test_one_process_trace_is_unchanged(backend):
    expected = json.loads(DIGESTS[backend].read_text())['digests']
    got = run_digests(backend)
    changed = [name for name in expected if got[name] != expected[name]]
    assert not changed, f'{backend} trace changed for {changed}: {got}'


@pytest.mark.slow
@pytest.mark.parametrize('backend', list(DIGESTS))
def test_the_smoothstep_split_keeps_its_downstep_traces(backend):
    expected = json.loads(DIGESTS[backend].read_text())[SMOOTHSTEP_KEY]
    got = run_digests(backend, SMOOTHSTEP, tuple(expected))
    changed = [name for name in expected if got[name] != expected[name]]
    assert not changed, f'{backend}, grf_split smoothstep: trace changed for {changed}: {got}'


if __name__ == '__main__':
    backends = sys.argv[2:] or list(DIGESTS)
    if sys.argv[1:2] != ['--write'] or not set(backends) <= set(DIGESTS):
        sys.exit(
            'usage: python tests/test_trace_digest.py --write [python|compiled ...]  '
            '(re-records the digests of the backends given, default both)'
        )
    for backend in backends:
        data = json.loads(DIGESTS[backend].read_text()) if DIGESTS[backend].exists() else {}
        data['about'] = json.loads(DIGESTS['python'].read_text())['about'] + (
            f' Backend: tsc_backend={backend}.' if backend != 'python' else ''
        )
        data['digests'] = run_digests(backend)
        data[SMOOTHSTEP_KEY] = run_digests(backend, SMOOTHSTEP, ('planned', 'unplanned'))
        DIGESTS[backend].write_text(json.dumps(data, indent=1) + '\n')
        print(backend, json.dumps(data['digests'], indent=1))
