#!/usr/bin/env python3
"""Fit the aSLIP to the human downstep data (paper Eq. direct_collocation) for all ten conditions.

Run under scripts/env.sh. K(L) and D are fitted once on flat-ground walking (exp00), then held
while L'' is fitted for every condition (exp00 ... exp100, unexp00 ... unexp100); exp00 is
always solved first, also when --conditions names a subset. Prints K(L), D and per condition
the solver's verdict, cost, CoM height RMS error, durations, per-leg forces at the phase
boundaries and the fitted total force against m (g + z'') of the data (quadratic
Savitzky-Golay derivatives, 11 samples = 44 ms). Writes data/aslip_fit.npz (AslipFit), the
stiffness figure and the z / GRF figure (package doc/), and with --json a summary.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

from downstep_planner import human_data
from downstep_planner.aslip import fit
from downstep_planner.aslip.fit_file import AslipFit
from downstep_planner.aslip.model import GRAVITY_MPS2, HUMAN_MASS_KG, stiffness
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'ros2_ws' / 'src' / 'downstep_planner'
KEYS = tuple(
    ('exp' if kind == 'planned' else 'unexp') + human_data.DEPTH_SUFFIX[h]
    for kind in human_data.KINDS
    for h in human_data.DEPTHS_M
)
BW = HUMAN_MASS_KG * GRAVITY_MPS2
SG_WINDOW = 11
#: Samples at each end left out of the 'inner' force comparison (32 ms: the free ends).
EDGE = 8


def parse_args(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog='Example: scripts/fit_aslip.py --conditions exp00,unexp100 --json /tmp/fit.json '
        '--out /tmp/fit.npz --doc-dir /tmp',
    )
    ap.add_argument(
        '--data-dir',
        type=Path,
        default=None,
        help='human data folder with humanDataCoM.mat and timeEvents.mat (default: '
        '$DOWNSTEP_SHARED/data/human-downstep or <repo>/../shared/data/human-downstep)',
    )
    ap.add_argument(
        '--conditions',
        default=','.join(KEYS),
        help='comma-separated subset of ' + ', '.join(KEYS) + ' (default: all ten; exp00 is '
        'always fitted, it gives K and D)',
    )
    ap.add_argument(
        '--out',
        type=Path,
        default=PKG / 'data' / 'aslip_fit.npz',
        help='fit file (default: the package data/aslip_fit.npz)',
    )
    ap.add_argument(
        '--doc-dir',
        type=Path,
        default=PKG / 'doc',
        help='folder for aslip_stiffness.png and aslip_fit.png (default: package doc/); '
        "'none' draws no figures",
    )
    ap.add_argument('--json', type=Path, default=None, help='also write a JSON summary here')
    ap.add_argument(
        '--w-input',
        type=float,
        default=fit.W_INPUT,
        help=f"weight w of the L'' cost (default {fit.W_INPUT:g})",
    )
    args = ap.parse_args(argv)
    wanted = [c.strip() for c in args.conditions.split(',') if c.strip()]
    bad = [c for c in wanted if c not in KEYS]
    if bad or not wanted:
        ap.error(f'unknown condition(s) {bad or wanted}; choose from {", ".join(KEYS)}')
    args.keys = [k for k in KEYS if k == 'exp00' or k in wanted]
    if str(args.doc_dir).lower() == 'none':
        args.doc_dir = None
    return args


def trial_of(trials, key):
    kind = 'planned' if key.startswith('exp') else 'unplanned'
    suffix = key[3:] if kind == 'planned' else key[5:]
    depth = next(h for h, s in human_data.DEPTH_SUFFIX.items() if s == suffix)
    return trials[(kind, depth)]


def report(r: fit.ConditionFit, trial) -> dict:
    """Print one condition's figures; return its JSON entry."""
    n = len(r.t_s)
    total = r.grf_a_n + r.grf_b_n
    f_z = fit.data_total_force(trial, n, HUMAN_MASS_KG, 'z', SG_WINDOW)
    f_dz = fit.data_total_force(trial, n, HUMAN_MASS_KG, 'dz', SG_WINDOW)
    b = r.boundary_nodes
    after = slice(b[1], None)
    dur = np.diff(r.events_s) - np.diff(r.data_events_s)
    bnd = {
        f'e{e}': [float(r.grf_a_n[k] / BW), float(r.grf_b_n[k] / BW)]
        for e, k in zip((1, 2, 4, 5), b[1:5], strict=True)
    }
    entry = {
        'converged': bool(r.converged),
        'status': r.status,
        'iterations': r.iterations,
        'cost': r.cost,
        'z_rms_error_m': r.z_rms_error_m,
        'z_max_error_m': float(np.max(np.abs(r.state[:, 1] - r.z_data_m))),
        'x_rms_error_m': float(np.sqrt(np.mean((r.state[:, 0] - trial.x_com_m[:n]) ** 2))),
        'peak_grf_bw': {
            'leg_a': float(r.grf_a_n.max() / BW),
            'leg_b': float(r.grf_b_n.max() / BW),
        },
        'segment_duration_change_s': [float(v) for v in dur],
        'boundary_grf_bw': bnd,
        'total_force_after_touchdown_peak_bw': {
            'fit': float(total[after].max() / BW),
            'data_sg_z': float(f_z[after].max() / BW),
            'data_sg_dz': float(f_dz[after].max() / BW),
        },
        'total_force_rms_diff_bw': float(np.sqrt(np.mean((total - f_z) ** 2)) / BW),
        'total_force_rms_diff_inner_bw': float(
            np.sqrt(np.mean((total - f_z)[EDGE:-EDGE] ** 2)) / BW
        ),
    }
    p = entry['total_force_after_touchdown_peak_bw']
    print(
        f'  {r.key:9s} {r.status} ({r.iterations} it, {r.solve_s:.1f} s)  cost {r.cost:.4f}  '
        f'z RMS {1e3 * r.z_rms_error_m:.3f} mm (max {1e3 * entry["z_max_error_m"]:.3f})  '
        f'x RMS {1e3 * entry["x_rms_error_m"]:.1f} mm  '
        f'peak A {entry["peak_grf_bw"]["leg_a"]:.2f} B {entry["peak_grf_bw"]["leg_b"]:.2f} BW'
    )
    print(
        f'            segment durations - data [ms] {" ".join(f"{1e3 * v:+.1f}" for v in dur)}  '
        'F_z (A, B) at events 1/2/4/5 [BW] '
        + '  '.join(f'{a:.2f},{bb:.2f}' for a, bb in bnd.values())
    )
    print(
        f"            total F after event 1: fit {p['fit']:.2f}, data SG(z'') "
        f"{p['data_sg_z']:.2f}, data SG(dz') {p['data_sg_dz']:.2f} BW; RMS fit - SG(z'') "
        f'{entry["total_force_rms_diff_bw"]:.3f} BW ({entry["total_force_rms_diff_inner_bw"]:.3f} '
        f'without {EDGE} samples at each end)'
    )
    return entry


def draw(results, trials, doc_dir: Path, leg_range):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    params = results['exp00'].params
    fig, ax = plt.subplots(figsize=(5, 3.4))
    L = np.linspace(leg_range[0] - 0.02, leg_range[1] + 0.02, 200)
    ax.plot(L, stiffness(params, L) / 1e3, 'k-')
    ax.axvspan(*leg_range, color='0.9', label='L over the flat-ground fit')
    k0, k1, k2 = params.stiffness_poly
    ax.set_title(
        f'K(L) = {k0:.4g} {k1:+.4g} L {k2:+.4g} L$^2$ N/m,  D = {params.damping:.0f} N s/m',
        fontsize=8,
    )
    ax.set_ylim(0.0, 1.3 * float(np.max(stiffness(params, L))) / 1e3)
    ax.set_xlabel('rest length L [m]')
    ax.set_ylabel('K [kN/m]')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(doc_dir / 'aslip_stiffness.png', dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, sharey='row')
    for col, prefix in enumerate(('exp', 'unexp')):
        keys = [k for k in results if k.startswith(prefix) and k[len(prefix)].isdigit()]
        for i, key in enumerate(keys):
            r = results[key]
            tr = trial_of(trials, key)
            depth = r.depth_m
            shade = plt.cm.viridis(depth / 0.12)
            n = len(r.t_s)
            a = axes[0, col]
            a.plot(tr.t_s[:n], tr.z_com_m[:n], '.', ms=2, color=shade)
            a.plot(r.t_s, r.state[:, 1], '-', lw=1, color=shade, label=f'{100 * depth:g} cm')
            a = axes[1, col]
            f_z = fit.data_total_force(tr, n, HUMAN_MASS_KG, 'z', SG_WINDOW)
            a.plot(tr.t_s[:n], f_z / BW, ':', lw=1, color=shade)
            a.plot(r.t_s, r.grf_a_n / BW, '-', lw=1, color=shade)
            a.plot(r.t_s, r.grf_b_n / BW, '--', lw=1, color=shade)
            if i == 0:
                for e in r.events_s[[1, 2, 4, 5]]:
                    for row in (0, 1):
                        axes[row, col].axvline(e, color='0.85', lw=0.8, zorder=0)
        kind = 'planned' if prefix == 'exp' else 'unplanned'
        axes[0, col].set_title(f'{kind}: CoM height, fit (lines), data (dots)', fontsize=9)
        axes[1, col].set_title(
            f"{kind}: F_z leg A (solid), leg B (dashed); data m(g+z'') (dotted)", fontsize=9
        )
        axes[1, col].set_xlabel('time from the first VLO [s]; grey: events 1, 2, 4, 5 at 0 cm')
        axes[0, col].legend(fontsize=7)
    axes[0, 0].set_ylabel('z [m]')
    axes[1, 0].set_ylabel('F_z [BW]')
    fig.tight_layout()
    fig.savefig(doc_dir / 'aslip_fit.png', dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        trials = human_data.load_mat_trials(args.data_dir)
    except (FileNotFoundError, ValueError) as e:
        print(f'fit_aslip: {e}', file=sys.stderr)
        return 2
    results, summary = {}, {}
    t_start = time.perf_counter()
    params = None
    for i, key in enumerate(args.keys):
        trial = trial_of(trials, key)
        what = "K(L), D and L''" if params is None else "L'' (K, D held)"
        print(f'[{i + 1}/{len(args.keys)}] {key}: fitting {what}', flush=True)
        r = fit.fit_condition(trial, key, params=params, w_input=args.w_input)
        if params is None:
            if not r.converged:
                print(f'fit_aslip: the flat-ground fit failed ({r.status})', file=sys.stderr)
                return 1
            params = r.params
            k0, k1, k2 = params.stiffness_poly
            la, lb = r.rest_a[:, 0], r.rest_b[:, 0]
            legs = np.concatenate([la[~np.isnan(la)], lb[~np.isnan(lb)]])
            leg_range = (float(legs.min()), float(legs.max()))
            k_lo, k_hi = (stiffness(params, v) for v in leg_range)
            print(
                f'  K(L) = {k0:.6g} {k1:+.6g} L {k2:+.6g} L^2 N/m (K {k_lo:.0f} .. {k_hi:.0f} '
                f'N/m over L {leg_range[0]:.4f} .. '
                f'{leg_range[1]:.4f} m), D = {params.damping:.2f} N s/m'
            )
        results[key] = r
        summary[key] = report(r, trial)
    fit_file = AslipFit(
        params=params,
        leg_length_range=leg_range,
        conditions={k: r.to_fitted() for k, r in results.items()},
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fit_file.save(args.out)
    print(f'wrote {args.out}')
    if args.doc_dir is not None:
        args.doc_dir.mkdir(parents=True, exist_ok=True)
        draw(results, trials, args.doc_dir, leg_range)
        print(f'wrote {args.doc_dir / "aslip_stiffness.png"}, {args.doc_dir / "aslip_fit.png"}')
    n_ok = sum(r.converged for r in results.values())
    print(f'{n_ok}/{len(results)} converged in {time.perf_counter() - t_start:.1f} s')
    if args.json is not None:
        doc = {
            'stiffness_poly': list(params.stiffness_poly),
            'damping': params.damping,
            'mass_kg': params.mass_kg,
            'leg_length_range': list(leg_range),
            'w_input': args.w_input,
            'sg_window_samples': SG_WINDOW,
            'conditions': summary,
        }
        args.json.write_text(json.dumps(doc, indent=2) + '\n')
        print(f'wrote {args.json}')
    return 0 if n_ok == len(results) else 1


if __name__ == '__main__':
    sys.exit(main())
