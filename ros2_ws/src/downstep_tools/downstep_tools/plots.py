"""The paper's Fig. 7/8 panels from a run's MCAP bag alone, as PNG files beside the bag.

The panels: CoM height, forward speed, vertical GRF with its band, step lengths. Reads the bag
with the `mcap` reader and `mcap_ros2` decoding (schemas in the bag) through
`downstep_tools.series`. Writes
  <bag stem>_downstep.png  the window around the downstep (or the whole run without one)
  <bag stem>_overview.png  the whole run
Usage: scripts/plot_bag.py BAG [--window BEFORE AFTER] [--out-dir DIR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

import matplotlib

from downstep_tools import series as bag_series

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

LEG_COLOURS = ('tab:blue', 'tab:red')  # left, right
LEG_NAMES = ('left', 'right')


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog='scripts/plot_bag.py',
        description="Plot the paper's Fig. 7/8 panels from a downstep run's MCAP bag: (a) "
        'vertical CoM desired and actual, (b) forward CoM velocity, (c) vertical GRF per foot '
        'with the force-embedding band, (d) step lengths; the downstep is marked. PNGs are '
        'written beside the bag.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument('bag', type=Path, help='MCAP file written by scripts/run_downstep.sh')
    p.add_argument(
        '--window',
        type=float,
        nargs=2,
        default=(1.5, 3.0),
        metavar=('BEFORE', 'AFTER'),
        help='sim seconds shown before / after the foot meets the downstep [s]',
    )
    p.add_argument(
        '--out-dir',
        type=Path,
        default=None,
        help='directory for the PNGs (default: beside the bag)',
    )
    args = p.parse_args(argv)
    if not args.bag.is_file():
        p.error(f'{args.bag} is not a file')
    if not (args.window[0] >= 0 and args.window[1] > 0):
        p.error('--window BEFORE AFTER must be >= 0 and > 0')
    return args


def _marks(ax, facts: dict, t0: float, t1: float) -> None:
    """Vertical lines: announce / drop / detection / touchdown on the downstep."""
    if not facts.get('present'):
        return
    items = []
    for t in facts.get('announce_times_s', []):
        items.append((t, 'tab:green', 'announced'))
    if math.isfinite(facts.get('drop_time_s', math.nan)):
        items.append((facts['drop_time_s'], 'tab:orange', 'section drops'))
    det = facts.get('detection')
    if det:
        items.append((det['t_s'], 'tab:purple', 'detected'))
    met = facts.get('met')
    if met:
        items.append((met['t_s'], 'k', 'foot meets downstep'))
    for t, c, label in items:
        if t0 <= t <= t1:
            ax.axvline(t, color=c, lw=1.0, ls='--', label=label)


def plot(s: bag_series.Series, facts: dict, t0: float, t1: float, title: str, path: Path):
    fig, axes = plt.subplots(
        4, 1, figsize=(9, 10.5), sharex=True, gridspec_kw={'height_ratios': [1.2, 1, 1.4, 0.9]}
    )
    w = (s.t >= t0) & (s.t <= t1)
    ws = (s.st_t >= t0) & (s.st_t <= t1)
    # (a) vertical CoM
    ax = axes[0]
    ax.plot(s.st_t[ws], s.st_zd[ws], color='tab:red', lw=1.5, label='desired $z^d_{CoM}$')
    ax.plot(s.t[w], s.com[w, 2], color='tab:blue', lw=1.5, label='actual $z_{CoM}$ (sim)')
    if facts.get('present'):
        sec_x = (facts['x_start_m'], facts['x_end_m'])
        inside = (s.com[w, 0] >= sec_x[0]) & (s.com[w, 0] < sec_x[1])
        if inside.any():
            ax.fill_between(
                s.t[w],
                ax.get_ylim()[0],
                ax.get_ylim()[1],
                where=inside,
                color='tab:red',
                alpha=0.08,
                lw=0,
                label='CoM above section',
            )
    _marks(ax, facts, t0, t1)
    ax.set_ylabel('CoM height [m]')
    ax.legend(loc='lower left', fontsize=8, ncol=3)
    ax.set_title('(a) vertical CoM, desired and actual', fontsize=10, loc='left')
    # (b) forward velocity
    ax = axes[1]
    ax.plot(s.t[w], s.vcom[w, 0], color='tab:blue', lw=1.2, label='CoM $\\dot x$')
    cmd = [
        (t, m.velocity_x) for t, m in s.refs if t0 <= t <= t1 and m.mode == bag_series.MODE_WALK
    ]
    if cmd:
        ax.step(
            [c[0] for c in cmd],
            [c[1] for c in cmd],
            where='post',
            color='gray',
            lw=1.0,
            ls=':',
            label='commanded',
        )
    _marks(ax, facts, t0, t1)
    ax.set_ylabel('forward speed [m/s]')
    ax.legend(loc='lower left', fontsize=8, ncol=2)
    ax.set_title('(b) forward CoM velocity', fontsize=10, loc='left')
    # (c) vertical GRF with band
    ax = axes[2]
    for leg in (0, 1):
        c = LEG_COLOURS[leg]
        lo, hi = s.st_lo[ws, leg], s.st_hi[ws, leg]
        ax.fill_between(
            s.st_t[ws],
            lo,
            hi,
            where=np.isfinite(lo) & np.isfinite(hi),
            color=c,
            alpha=0.15,
            lw=0,
            label=f'band {LEG_NAMES[leg]}',
        )
        ax.plot(s.t[w], s.fz[w, leg], color=c, lw=1.2, label=f'$F_z$ {LEG_NAMES[leg]} (sim)')
    _marks(ax, facts, t0, t1)
    for key, marker, name in (
        ('grf_impact_peak', 'kv', 'impact'),
        ('grf_loading_peak', 'k^', 'loading'),
    ):
        pk = facts.get(key)
        if pk and t0 <= pk['t_s'] <= t1:
            ax.plot(
                pk['t_s'],
                pk['fz_n'],
                marker,
                mfc='none' if name == 'loading' else 'k',
                ms=7,
                label=f'{name} peak {pk["fz_n"]:.0f} N ({1000 * pk["window_s"]:.0f} ms)',
            )
    ax.set_ylabel('vertical GRF [N]')
    top = np.nanmax(s.fz[w]) if w.any() else 1.0
    cap = 4.0 * bag_series.WEIGHT_N  # falls and trips reach several kN: keep impacts readable
    ax.set_ylim(-20, max(min(1.1 * top, cap), 100))
    if top > cap:
        ax.text(
            0.99,
            0.97,
            f'clipped: max {top:.0f} N',
            transform=ax.transAxes,
            ha='right',
            va='top',
            fontsize=8,
        )
    ax.legend(loc='upper left', fontsize=8, ncol=3)
    ax.set_title(
        '(c) vertical GRF and its band $(1\\mp c)F^d \\mp \\Delta_F$', fontsize=10, loc='left'
    )
    # (d) step lengths
    ax = axes[3]
    sl = [r for r in bag_series.step_lengths(s) if t0 <= r[0] <= t1]
    for leg in (0, 1):
        pts = [(t, u) for t, u, lg in sl if lg == leg]
        if pts:
            ax.plot(
                [p[0] for p in pts],
                [p[1] for p in pts],
                'o',
                color=LEG_COLOURS[leg],
                label=f'{LEG_NAMES[leg]} foot lands',
            )
    met = facts.get('met') if facts.get('present') else None
    if met:
        hit = [r for r in sl if abs(r[0] - met['t_s']) < 1e-6]
        if hit:
            ax.plot(
                hit[0][0], hit[0][1], 's', mfc='none', mec='k', ms=11, label='onto the downstep'
            )
    _marks(ax, facts, t0, t1)
    ax.set_ylabel('step length [m]')
    ax.set_xlabel('sim time [s]')
    ax.legend(loc='lower left', fontsize=8, ncol=3)
    ax.set_title('(d) step length (x from the other foot at touchdown)', fontsize=10, loc='left')
    for a in axes:
        a.grid(alpha=0.3)
    axes[-1].set_xlim(t0, t1)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(
    bag: Path, window: tuple = (1.5, 3.0), out_dir: Path | None = None
) -> list[Path]:
    """Write <stem>_downstep.png and <stem>_overview.png for a bag; returns their paths.

    Raises ValueError when the bag holds no /cassie/state/low_rate series.
    """
    s = bag_series.load(bag)
    if s.t.size < 2:
        raise ValueError(f'no /cassie/state/low_rate in {bag}')
    speed = bag_series.commanded_speed(s)
    facts = bag_series.downstep_facts(s, speed)
    out_dir = out_dir or bag.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = bag.stem
    if facts.get('present'):
        what = f'{facts["kind"]} downstep of {100 * facts["depth_m"]:.1f} cm'
        met = facts.get('met')
        pk = facts.get('grf_impact_peak')
        lp = facts.get('grf_loading_peak')
        if met:
            what += f', met at x = {met["x_m"]:.2f} m'
            if pk:
                what += (
                    f'\nfoot on it: impact $F_z$ {pk["fz_n"]:.0f} N ({pk["body_weights"]:.2f} '
                    f'BW) within {1000 * pk["window_s"]:.0f} ms'
                )
            if lp:
                what += f', loading {lp["fz_n"]:.0f} N within {lp["window_s"]:g} s'
    else:
        what = 'no downstep'
    title = f'{stem} (cmd {speed:.2f} m/s)\n{what}'
    written = []
    t_first, t_last = float(s.t[0]), float(s.t[-1])
    met = facts.get('met') if facts.get('present') else None
    if met:
        t0 = max(t_first, met['t_s'] - window[0])
        t1 = min(t_last, met['t_s'] + window[1])
    else:
        t0, t1 = t_first, t_last
    written.append(plot(s, facts, t0, t1, title, out_dir / f'{stem}_downstep.png'))
    written.append(plot(s, facts, t_first, t_last, title, out_dir / f'{stem}_overview.png'))
    return [Path(p) for p in written]


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        written = write_figures(args.bag, tuple(args.window), args.out_dir)
    except ValueError as exc:
        print(f'plot_bag: {exc}', file=sys.stderr)
        return 1
    for p in written:
        print(p)
    return 0


if __name__ == '__main__':
    sys.exit(main())
