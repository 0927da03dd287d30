#!/usr/bin/env python3
"""Downstep traversal rate of the one-process loop (scripts/sim_downstep.py) over a grid.

Runs every (kind, depth, event time, step length) of the grid, `--jobs` at a time, each as its own
`sim_downstep.py --pipelined` process (deterministic; about 15-25 s of wall time each), and prints
one line per run and a table: traversed (no fall, the foot that met the section stood on its floor,
and at least --past m walked beyond the lowered section's far edge), distance past the section,
fall time. "off the floor": the foot met the section but never stood on its floor (its heel on the
upper level at the near edge: the robot did not step down at all;
`downstep_tools.series.downstep_facts` 'floor_reached'). A traversal that works for one placement
of the feet only is not robust, and two knobs change the placement: the event time picks the step
(the section is placed at the next touchdown, so event times within one step give the SAME run;
0.43 s apart give another step, the other foot), and `--step-lengths` moves the section along the
walk relative to that touchdown (terrain `expected_step_length_m`, the distance from the landing
foot to the section's centre; at 0.6 m/s values below 0.27 m are clipped by the terrain's clearance
from the landing foot). Extra arguments after `--` go to every run (e.g. `-- --planner-param
episode_embedding_planned=human`; the planner README has the commands of its table).

    source scripts/env.sh
    python scripts/bench_downsteps.py                      # 2 kinds x 4 depths x 3 times
    python scripts/bench_downsteps.py --kinds planned --step-lengths 0.27 0.30 0.33
    python scripts/bench_downsteps.py --kinds planned --depths 0.1 -- --planner-param X=Y

Exit 0 when every run traversed, 1 otherwise, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ThreadPoolExecutor
import json
import math
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SIM = ROOT / 'scripts' / 'sim_downstep.py'


def parse_args(argv=None) -> argparse.Namespace:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if '--' in argv:
        i = argv.index('--')
        argv, extra = argv[:i], argv[i + 1 :]
    p = argparse.ArgumentParser(
        prog='scripts/bench_downsteps.py',
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog='Arguments after -- are passed to every sim_downstep.py run.',
    )
    p.add_argument(
        '--kinds', nargs='+', choices=('planned', 'unplanned'), default=['planned', 'unplanned']
    )
    p.add_argument(
        '--depths',
        nargs='+',
        type=float,
        default=[0.025, 0.05, 0.075, 0.10],
        help='depths, positive = down [m]',
    )
    p.add_argument('--at', nargs='+', type=float, default=[5.0, 5.45, 5.9], help='event times [s]')
    p.add_argument(
        '--step-lengths',
        nargs='+',
        type=float,
        default=[None],
        help="terrain expected_step_length_m values [m] (default: the run script's 0.45 s x v)",
    )
    p.add_argument('--speed', type=float, default=0.6, help='commanded forward speed [m/s]')
    p.add_argument('--duration', type=float, default=10.0, help='sim seconds after walking starts')
    p.add_argument(
        '--past',
        type=float,
        default=2.0,
        help='traversed: walked at least this far past the section [m]',
    )
    p.add_argument('--jobs', type=int, default=2, help='runs at a time (one per core)')
    p.add_argument('--json', type=Path, default=None, help='write all results here')
    a = p.parse_args(argv)
    bad = [d for d in a.depths if not (0.0 < d <= 0.2)]
    if bad:
        p.error(f'depths must be in (0, 0.2] m, got {bad}')
    bad = [v for v in a.step_lengths if v is not None and not (0.1 <= v <= 1.0)]
    if bad:
        p.error(f'step lengths must be in [0.1, 1] m, got {bad}')
    if a.jobs < 1:
        p.error('--jobs must be >= 1')
    if a.duration <= 0.0 or a.past < 0.0:
        p.error('--duration must be > 0 and --past >= 0')
    a.extra = extra
    return a


def run_one(
    kind: str, depth: float, at: float, sl: float | None, a: argparse.Namespace, tmp: Path
) -> dict:
    out = tmp / f'{kind}_{depth:g}_{at:g}_{sl}.json'
    cmd = [
        sys.executable,
        str(SIM),
        '--scenario',
        kind,
        '--height',
        str(depth),
        '--at',
        str(at),
        '--speed',
        str(a.speed),
        '--duration',
        str(a.duration),
        '--pipelined',
        '--quiet',
        '--json',
        str(out),
        *([] if sl is None else ['--expected-step-length', str(sl)]),
        *a.extra,
    ]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    r = {
        'kind': kind,
        'depth_m': depth,
        'at_s': at,
        'step_length_m': sl,
        'wall_s': time.monotonic() - t0,
    }
    if not out.exists():
        r['error'] = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ['no output']
        return r
    facts = json.loads(out.read_text())
    ds = facts.get('downstep') or {}
    past = ds.get('distance_past_section_m')
    r.update(
        fell=bool(facts.get('fell')),
        t_fall_s=facts.get('t_fall_s'),
        past_m=past if past is not None and math.isfinite(past) else None,
        line=proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else '',
    )
    met = ds.get('met') or {}
    r['floor_reached'] = bool(met.get('floor_reached'))
    for key, name in (('grf_impact_peak', 'impact_n'), ('grf_loading_peak', 'loading_n')):
        r[name] = (ds.get(key) or {}).get('fz_n')
    r['com_lowered_m'] = ds.get('com_lowered_before_touchdown_m')
    r['traversed'] = (
        (not r['fell'])
        and r['floor_reached']
        and r['past_m'] is not None
        and r['past_m'] >= a.past
    )
    return r


def _sl(r: dict) -> str:
    sl = r.get('step_length_m')
    return '' if sl is None else f', step {sl:g} m'


def _median(rs: list[dict], key: str, scale: float = 1.0) -> str:
    v = [scale * r[key] for r in rs if r.get(key) is not None and math.isfinite(r[key])]
    return f'{np.median(v):5.0f}' if v else '    -'


def _print_behaviour(results: list[dict], a: argparse.Namespace) -> None:
    """Medians over the placements of each kind and depth (the runs that met the section):
    the impact (50 ms) and loading (0.2 s) peaks of the pit foot (peak hold over the 2 kHz
    ticks) and the CoM lowering before the touchdown (downstep_tools.series.downstep_facts)."""
    print(
        '\nmedians over the placements (pit foot: impact 50 ms / loading 0.2 s [N]; CoM '
        'lowered before the touchdown [mm]):'
    )
    for d in a.depths:
        cells = []
        for k in a.kinds:
            rs = [r for r in results if r['kind'] == k and r['depth_m'] == d]
            cells.append(
                f'{k} {_median(rs, "impact_n")} / {_median(rs, "loading_n")} N, '
                f'{_median(rs, "com_lowered_m", 1000.0)} mm'
            )
        print(f'  {100 * d:4.1f} cm  ' + '   '.join(cells))


def main(argv=None) -> int:
    a = parse_args(argv)
    grid = [
        (k, d, t, sl) for k in a.kinds for d in a.depths for t in a.at for sl in a.step_lengths
    ]
    print(f'{len(grid)} runs, {a.jobs} at a time; extra: {" ".join(a.extra) or "-"}', flush=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(a.jobs) as pool:
        futures = [pool.submit(run_one, k, d, t, sl, a, Path(tmp)) for k, d, t, sl in grid]
        for i, f in enumerate(futures, 1):
            r = f.result()
            results.append(r)
            if 'error' in r:
                print(
                    f'[{i}/{len(grid)}] {r["kind"]} {r["depth_m"]:g} m at {r["at_s"]:g} s'
                    f'{_sl(r)}: '
                    f'ERROR {r["error"]}',
                    flush=True,
                )
                continue
            if r['traversed']:
                verdict = 'traversed'
            elif r['fell']:
                verdict = 'FELL'
            else:
                verdict = 'short' if r['floor_reached'] else 'off the floor'
            if r['fell'] and not r['floor_reached']:
                verdict += ', off the floor'
            past = f'{r["past_m"]:.2f} m past' if r['past_m'] is not None else 'not past'
            fall = f', fell at {r["t_fall_s"]:.2f} s' if r['fell'] else ''
            print(
                f'[{i}/{len(grid)}] {r["kind"]:9s} {100 * r["depth_m"]:4.1f} cm at '
                f'{r["at_s"]:.2f} s{_sl(r)}: {verdict} ({past}{fall}; {r["wall_s"]:.0f} s wall)',
                flush=True,
            )
    print('\ntraversed per kind and depth (of the event times x step lengths):')
    for k in a.kinds:
        cells = []
        for d in a.depths:
            rs = [r for r in results if r['kind'] == k and r['depth_m'] == d]
            n = sum(bool(r.get('traversed')) for r in rs)
            cells.append(f'{100 * d:g} cm {n}/{len(rs)}')
        print(f'  {k:9s} ' + '  '.join(cells))
    n_ok = sum(bool(r.get('traversed')) for r in results)
    print(f'total {n_ok}/{len(results)} traversed')
    _print_behaviour(results, a)
    if a.json:
        a.json.write_text(json.dumps({'extra': a.extra, 'results': results}, indent=1))
    return 0 if n_ok == len(results) else 1


if __name__ == '__main__':
    sys.exit(main())
