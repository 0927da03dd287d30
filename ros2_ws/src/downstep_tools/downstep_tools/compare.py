"""Planned against unplanned downsteps from bags: the paper's claims in one figure and a table.

Reads downstep bags (scripts/run_downstep.sh; any mix of kinds and depths, one run per kind and
depth is the usual set) with `downstep_tools.series` alone, aligns each run at the touchdown of
the foot that met the lowered section, and draws:
  (a) that foot's vertical GRF against the time since its touchdown (planned solid, unplanned
      dashed, one colour per depth; the 50 ms impact window shaded);
  (b) the CoM height against its mean over the step before, same alignment: the planned CoM
      goes down before the touchdown, the unplanned one after it;
  (c) the impact (50 ms) and loading (0.2 s) peaks of that foot per depth;
  (d) the CoM lowering before the touchdown per depth.
Prints the same numbers as a table and exits 0; 2 on bad input (a missing bag, a bag without a
downstep or whose foot never met the section).

    scripts/compare_downsteps.py bags/*.mcap --out compare.png
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

import numpy as np

from downstep_tools import series as bag_series
from downstep_tools.bags.recover import bag_problem

DEPTH_COLOURS = {0.025: 'tab:green', 0.05: 'tab:blue', 0.075: 'tab:orange', 0.1: 'tab:red'}
KIND_STYLE = {'planned': '-', 'unplanned': '--'}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/compare_downsteps.py',
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument('bags', nargs='+', type=Path, help='downstep bags (.mcap)')
    p.add_argument(
        '--out',
        type=Path,
        default=None,
        help='figure path (default: compare_downsteps.png beside the first bag)',
    )
    p.add_argument('--json', type=Path, default=None, help='also write the table here')
    return p.parse_args(argv)


def run_record(bag: Path) -> dict:
    """The facts of one bag and its series aligned at the touchdown on the section.

    Raises ValueError when the bag holds no downstep or its foot never met the section."""
    s = bag_series.load(bag)
    if s.t.size < 2:
        raise ValueError(f'{bag}: no /cassie/state/low_rate series')
    f = bag_series.downstep_facts(s, bag_series.commanded_speed(s))
    if not f.get('present'):
        raise ValueError(f'{bag}: no downstep in the bag (a flat run?)')
    met = f.get('met')
    if not met:
        raise ValueError(f'{bag}: no foot met the lowered section')
    leg = 0 if met['leg'] == 'left' else 1
    # the force: the peak hold of every 5 ms when the bag has it (a touchdown spike lasts 2-5
    # ms and falls between state samples), else the 200 Hz state samples
    if s.fz_peak_t.size:
        t_f, fz = s.fz_peak_t, s.fz_peak[:, leg]
    else:
        t_f, fz = s.t, s.fz[:, leg]
    return {
        'bag': str(bag),
        'kind': f['kind'],
        'depth_m': float(f['depth_m']),
        'impact_n': (f.get('grf_impact_peak') or {}).get('fz_n', math.nan),
        'loading_n': (f.get('grf_loading_peak') or {}).get('fz_n', math.nan),
        'com_lowered_m': f.get('com_lowered_before_touchdown_m', math.nan),
        'pelvis_drop_m': f.get('pelvis_drop_m', math.nan),
        'series': {
            't_f': t_f - met['t_s'],
            'fz': fz,
            't': s.t - met['t_s'],
            'dz_com': s.com[:, 2] - f.get('com_z_before_m', math.nan),
        },
    }


def table(records: list[dict]) -> list[dict]:
    """One row per depth: planned and unplanned numbers side by side (NaN where missing)."""
    rows = []
    for d in sorted({r['depth_m'] for r in records}):
        row = {'depth_m': d}
        for kind in ('planned', 'unplanned'):
            rs = [r for r in records if r['depth_m'] == d and r['kind'] == kind]
            for key in ('impact_n', 'loading_n', 'com_lowered_m', 'pelvis_drop_m'):
                row[f'{kind}_{key}'] = float(np.median([r[key] for r in rs])) if rs else math.nan
            row[f'{kind}_runs'] = len(rs)
        rows.append(row)
    return rows


def plot(records: list[dict], rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    ax.axvspan(0.0, bag_series.IMPACT_WINDOW_S, color='0.85', lw=0, label='impact window')
    for r in records:
        c = DEPTH_COLOURS.get(round(r['depth_m'], 3), 'k')
        se = r['series']
        w = (se['t_f'] >= -0.1) & (se['t_f'] <= 0.4)
        ax.plot(
            se['t_f'][w],
            se['fz'][w],
            KIND_STYLE[r['kind']],
            color=c,
            lw=1.3,
            label=f'{r["kind"]} {100 * r["depth_m"]:g} cm',
        )
    ax.set_xlabel('time since the touchdown on the section [s]')
    ax.set_ylabel('vertical GRF of that foot, peak per 5 ms [N]')
    ax.set_title('(a) the foot that meets the downstep', fontsize=10, loc='left')
    ax.legend(fontsize=7, ncol=2, loc='upper left')
    ax = axes[0, 1]
    for r in records:
        c = DEPTH_COLOURS.get(round(r['depth_m'], 3), 'k')
        se = r['series']
        w = (se['t'] >= -0.6) & (se['t'] <= 0.6)
        ax.plot(se['t'][w], 100 * se['dz_com'][w], KIND_STYLE[r['kind']], color=c, lw=1.3)
    ax.axvline(0.0, color='k', lw=0.8)
    ax.set_xlabel('time since the touchdown on the section [s]')
    ax.set_ylabel('CoM height - mean over the step before [cm]')
    ax.set_title('(b) CoM height (planned solid, unplanned dashed)', fontsize=10, loc='left')
    depths = np.array([100 * row['depth_m'] for row in rows])
    ax = axes[1, 0]
    for kind, mk in (('planned', 'o-'), ('unplanned', 's--')):
        ax.plot(
            depths,
            [row[f'{kind}_impact_n'] for row in rows],
            mk,
            color='k',
            label=f'{kind} impact (50 ms)',
        )
        ax.plot(
            depths,
            [row[f'{kind}_loading_n'] for row in rows],
            mk,
            color='0.6',
            mfc='none',
            label=f'{kind} loading (0.2 s)',
        )
    ax.axhline(bag_series.WEIGHT_N, color='0.4', lw=0.8, ls=':', label='body weight')
    ax.set_xlabel('downstep depth [cm]')
    ax.set_ylabel('peak vertical GRF of that foot [N]')
    ax.set_title('(c) impact and loading peaks', fontsize=10, loc='left')
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.45 * (hi - lo))  # room for the legend above the lines
    ax.legend(fontsize=8, ncol=2, loc='upper center')
    ax = axes[1, 1]
    for kind, mk in (('planned', 'o-'), ('unplanned', 's--')):
        ax.plot(
            depths, [100 * row[f'{kind}_com_lowered_m'] for row in rows], mk, color='k', label=kind
        )
    ax.set_xlabel('downstep depth [cm]')
    ax.set_ylabel('CoM lowered before the touchdown [cm]')
    ax.set_title('(d) CoM lowering before the touchdown', fontsize=10, loc='left')
    ax.legend(fontsize=8)
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle('planned against unplanned downsteps', fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    a = parse_args(argv)
    records = []
    for i, bag in enumerate(a.bags, 1):
        problem = bag_problem(bag)
        if problem:
            print(f'error: {problem}', file=sys.stderr)
            return 2
        print(f'[{i}/{len(a.bags)}] reading {bag}', flush=True)
        try:
            records.append(run_record(bag))
        except ValueError as e:
            print(f'error: {e}', file=sys.stderr)
            return 2
    rows = table(records)
    print('depth | impact 50 ms [N] planned / unplanned | loading 0.2 s [N] | CoM lowered [cm]')
    for row in rows:
        print(
            f'{100 * row["depth_m"]:4.1f} cm | {row["planned_impact_n"]:6.0f} / '
            f'{row["unplanned_impact_n"]:6.0f} | {row["planned_loading_n"]:6.0f} / '
            f'{row["unplanned_loading_n"]:6.0f} | {100 * row["planned_com_lowered_m"]:5.1f} / '
            f'{100 * row["unplanned_com_lowered_m"]:5.1f}'
        )
    out = a.out or a.bags[0].parent / 'compare_downsteps.png'
    print(f'figure: {plot(records, rows, out)}')
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
        print(f'table: {a.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
