#!/usr/bin/env python3
"""The flat-walking acceptance run: stand, then walk 60 s at several speeds through the ROS graph.

Calls scripts/run_downstep.sh once per case (separate processes, as a user would), reads each
JSON summary (computed from the bag's ground truth, never the controller's belief) and checks:
no fall, mean speed within --tolerance of the command, heading kept. Prints a table; exits 1
when any case misses a criterion.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument('--speeds', type=float, nargs='+', default=[0.3, 0.6, 0.9], help='[m/s]')
    p.add_argument('--duration', type=float, default=60.0, help='walking time per run [s]')
    p.add_argument('--stand', type=float, default=5.0, help='standing run length; 0 = none [s]')
    p.add_argument('--tolerance', type=float, default=0.15, help='relative speed error allowed')
    p.add_argument('--max-heading-deg', type=float, default=10.0, help='heading change allowed')
    p.add_argument('--out', type=Path, default=ROOT / 'runs' / 'bench_flat_walk', help='folder')
    p.add_argument('--pipelined', action='store_true', help='pass --pipelined to the runs')
    return p.parse_args(argv)


def run_case(args, name: str, extra: list[str]) -> dict:
    bag = args.out / name / f'{name}.mcap'
    if bag.exists():
        bag.unlink()
    bag.parent.mkdir(parents=True, exist_ok=True)
    cmd = [
        'bash',
        str(ROOT / 'scripts' / 'run_downstep.sh'),
        '--scenario',
        'flat',
        '--bag',
        str(bag),
        *extra,
    ] + (['--pipelined'] if args.pipelined else [])
    print(f'[bench_flat_walk] {name}: {" ".join(cmd[2:])}', flush=True)
    t0 = time.monotonic()
    res = subprocess.run(cmd, capture_output=True, text=True)
    summary_path = bag.with_suffix('.json')
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    summary['exit_code'] = res.returncode
    summary['bench_wall_s'] = time.monotonic() - t0
    if res.returncode not in (0, 3):
        print(res.stdout[-2000:], res.stderr[-2000:], file=sys.stderr)
    return summary


def main(argv=None) -> int:
    args = parse_args(argv)
    rows, ok_all = [], True
    if args.stand > 0:
        s = run_case(args, 'stand', ['--stand', '--duration', str(args.stand)])
        ok = s.get('exit_code') == 0 and not s.get('fell', True)
        ok = ok and s.get('pelvis_height_min_m', 0.0) > 0.85
        rows.append(('stand', 0.0, s, ok))
        ok_all &= ok
    for v in args.speeds:
        s = run_case(args, f'walk_{v:.2f}', ['--speed', str(v), '--duration', str(args.duration)])
        speed = s.get('mean_speed_mps', math.nan)
        ok = s.get('exit_code') == 0 and not s.get('fell', True)
        ok = ok and abs(speed - v) <= args.tolerance * abs(v)
        ok = (
            ok and abs(math.degrees(s.get('heading_change_rad', math.inf))) <= args.max_heading_deg
        )
        rows.append((f'walk {v:.2f}', v, s, ok))
        ok_all &= ok
    print(
        f'\n{"case":<11}{"fell":>6}{"sim s":>8}{"RTF":>6}{"dist m":>8}{"speed":>7}{"err %":>7}'
        f'{"head deg":>9}{"zmin m":>8}{"TSC med/p99 us":>16}{"QPfail":>7}{"ok":>4}'
    )
    for name, v, s, ok in rows:
        speed = s.get('mean_speed_mps', math.nan)
        err = 100.0 * (speed - v) / v if v else math.nan
        print(
            f'{name:<11}{str(s.get("fell")):>6}{s.get("sim_time_s", math.nan):>8.1f}'
            f'{s.get("real_time_factor", math.nan):>6.2f}{s.get("distance_m", math.nan):>8.2f}'
            f'{speed:>7.3f}{err:>7.1f}'
            f'{math.degrees(s.get("heading_change_rad", math.nan)):>9.2f}'
            f'{s.get("pelvis_height_min_m", math.nan):>8.3f}'
            f'{s.get("tsc_tick_time_median_us", math.nan):>8.0f}/'
            f'{s.get("tsc_tick_time_p99_us", math.nan):<7.0f}'
            f'{s.get("qp_failures", -1):>7}{"yes" if ok else "NO":>4}'
        )
    print(f'\nsummaries under {args.out}')
    return 0 if ok_all else 1


if __name__ == '__main__':
    sys.exit(main())
