#!/usr/bin/env python3
"""Walk the fitted aSLIP over flat ground or a planned / unplanned downstep (paper Fig. 7).

Run under scripts/env.sh. Simulates downstep_planner.aslip.walker with K(L), D of the aSLIP
fit (default: the package data/aslip_fit.npz), draws the paper's Fig. 7 panels (vertical CoM
desired and actual, forward velocity, GRF with its band, step lengths) with the human data
beside them, and prints (and with --json writes) the change of forward speed over the downstep
for the walker and the human.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from downstep_planner import grf, human_data
from downstep_planner.aslip import walker
from downstep_planner.aslip.fit_file import AslipFit
from downstep_planner.surfaces import HumanSurfaces, default_surfaces_path
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'ros2_ws' / 'src' / 'downstep_planner'
KIND_NAME = {0: 'planned', 1: 'unplanned'}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', choices=walker.SCENARIOS, default='planned')
    ap.add_argument(
        '--height', type=float, default=0.10, help='downstep depth [m] (default 0.10, max 0.125)'
    )
    ap.add_argument(
        '--speed', type=float, default=1.6, help='commanded speed [m/s] (default 1.6, the human)'
    )
    ap.add_argument(
        '--fit',
        type=Path,
        default=PKG / 'data' / 'aslip_fit.npz',
        help='aSLIP fit with K(L), D (default: the package data/aslip_fit.npz)',
    )
    ap.add_argument('--duration', type=float, default=7.0, help='simulated time [s] (default 7)')
    ap.add_argument('--out', type=Path, default=None, help='figure (PNG) to write')
    ap.add_argument('--json', type=Path, default=None, help='metrics (JSON) to write')
    ap.add_argument(
        '--data',
        type=Path,
        default=None,
        help='human data folder (default: $DOWNSTEP_SHARED/data/human-downstep)',
    )
    ap.add_argument(
        '--surfaces',
        type=Path,
        default=None,
        help='surfaces npz (default: the package data/surfaces.npz)',
    )
    args = ap.parse_args(argv)
    if not 0.0 <= args.height <= 0.125:
        ap.error(f'--height must be in [0, 0.125] m (the surfaces), got {args.height}')
    if not 0.3 <= args.speed <= 3.0:
        ap.error(f'--speed must be in [0.3, 3] m/s, got {args.speed}')
    if not args.duration >= 4.5:
        ap.error(
            f'--duration must be >= 4.5 s (the downstep comes after 3 s), got {args.duration}'
        )
    return args


def human_speed(trial: human_data.Trial) -> tuple[np.ndarray, np.ndarray]:
    """(t, x') of a human trial: derivative of a smoothing spline of x_com [s, m/s]."""
    sp = grf.smoothing_spline(trial.t_s, trial.x_com_m)
    return trial.t_s, sp.derivative(1)(trial.t_s)


def human_key(kind: str, depth: float) -> tuple[str, float]:
    """The measured condition nearest to (kind, depth)."""
    d = min(human_data.DEPTHS_M, key=lambda h: abs(h - depth))
    return kind, d


def metrics(res: walker.WalkResult, trials, steps_h) -> dict:
    """The walker's and the human's speed change over the downstep, and the walk's checks."""
    L = res.log
    cfg = res.config
    out: dict = {
        'scenario': cfg.scenario,
        'depth_m': cfg.depth_m,
        'speed_cmd_mps': cfg.speed_mps,
        'fell': res.fell,
        'qp_failures': res.qp_failures,
        'qp_inaccurate': res.qp_inaccurate,
        'z_tracking_rms_mm': float(np.sqrt(np.mean((L['z'] - L['zref']) ** 2)) * 1e3),
        'z_tracking_max_mm': float(np.abs(L['z'] - L['zref']).max() * 1e3),
        'grf_min_n': float(min(L['fz0'].min(), L['fz1'].min())),
        'band_slack_max_nps': float(L['band_slack'].max()),
        'standing_leg_length_m': [
            float(min(L[f'r{j}'][L[f'st{j}'] > 0].min() for j in (0, 1))),
            float(max(L[f'r{j}'][L[f'st{j}'] > 0].max() for j in (0, 1))),
        ],
        'step_lengths_m': [round(s['length'], 4) for s in res.steps],
    }
    full = [w for w in res.windows if math.isfinite(w.get('mean_speed', math.nan))]
    ds = res.downstep_window()
    before = [w for w in full if ds is None or w['t_end'] <= ds['t0'] + 1e-9]
    out['flat_speed_mps'] = float(np.mean([w['mean_speed'] for w in before[1:] or before]))
    flat_h = trials[('planned', 0.0)]
    _, v_flat = human_speed(flat_h)
    out['human_flat'] = {
        'mean_speed_mps': float((flat_h.x_com_m[-1] - flat_h.x_com_m[0]) / flat_h.t_s[-1]),
        'vlo_speed_change_mps': float(v_flat[-1] - v_flat[0]),
    }
    if ds is None:
        return out
    kind = KIND_NAME[ds['kind']]
    after = [w for w in full if w['t0'] > ds['t0']]
    v0 = res.speed_at(ds['t0'])
    v1 = res.speed_at(ds['t_end'])
    out['downstep'] = {
        'kind': kind,
        'depth_m': ds['depth'],
        't_vlo_before_s': ds['t0'],
        't_vlo_after_s': ds['t_end'],
        't_detect_s': ds.get('t_detect'),
        'vlo_speed_before_mps': v0,
        'vlo_speed_after_mps': v1,
        'vlo_speed_change_mps': v1 - v0,
        'window_mean_speed_mps': ds['mean_speed'],
        'window_mean_speed_change_mps': ds['mean_speed'] - out['flat_speed_mps'],
        'next_windows_mean_speed_mps': [w['mean_speed'] for w in after],
    }
    tr = trials[human_key(kind, cfg.depth_m)]
    _, v_h = human_speed(tr)
    mean_h = float((tr.x_com_m[-1] - tr.x_com_m[0]) / tr.t_s[-1])
    out['human'] = {
        'condition': [tr.kind, tr.depth_m],
        'vlo_speed_before_mps': float(v_h[0]),
        'vlo_speed_after_mps': float(v_h[-1]),
        'vlo_speed_change_mps': float(v_h[-1] - v_h[0]),
        'window_mean_speed_mps': mean_h,
        'window_mean_speed_change_mps': mean_h - out['human_flat']['mean_speed_mps'],
        'step_lengths_m': [float(v) for v in steps_h.get(human_key(kind, cfg.depth_m), [])],
    }
    return out


def plot(res: walker.WalkResult, trials, steps_h, m: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    L = res.log
    t = L['t']
    ds = res.downstep_window()
    if ds is not None:
        t_win = ds['t0']
        t0, t1 = ds['t0'] - 0.8, min(ds['t_end'] + 2.0, t[-1])
        kind = KIND_NAME[ds['kind']]
        tr = trials[human_key(kind, res.config.depth_m)]
        title = f'aSLIP, {kind} downstep of {res.config.depth_m * 100:.1f} cm'
    else:
        full = [w for w in res.windows if math.isfinite(w.get('mean_speed', math.nan))]
        t_win = full[-2]['t0'] if len(full) >= 2 else 0.0  # the human drawn from this VLO
        t0, t1 = t_win - 0.8, min(t_win + 2.8, t[-1])
        tr = trials[('planned', 0.0)]
        title = 'aSLIP, flat ground'
    sel = (t >= t0) & (t <= t1)
    fig, ax = plt.subplots(4, 1, figsize=(8.5, 10.5))
    # (a) vertical CoM
    ax[0].plot(t[sel], L['zref'][sel], 'r-', lw=1.2, label='$z^d$ (human surfaces)')
    ax[0].plot(t[sel], L['z'][sel], 'b--', lw=1.2, label='$z$ aSLIP')
    t_h = tr.t_s + (ds['t0'] if ds is not None else t_win)
    ax[0].plot(t_h, tr.z_com_m, 'k:', lw=1.2, label=f'human {tr.kind} {tr.depth_m * 100:g} cm')
    ax[0].set_ylabel('vertical CoM [m]')
    ax[0].set_title(f'{title}: (a) vertical CoM')
    # (b) forward velocity
    ax[1].plot(t[sel], L['xd'][sel], 'b-', lw=1.2, label='$\\dot x$ aSLIP')
    _, v_h = human_speed(tr)
    ax[1].plot(t_h, v_h, 'k:', lw=1.2, label='human')
    ax[1].axhline(res.config.speed_mps, color='0.6', lw=0.8, label='commanded')
    ax[1].set_ylabel('forward velocity [m/s]')
    ax[1].set_title('(b) forward velocity')
    # (c) GRF with its band
    for j, c in ((0, 'tab:blue'), (1, 'tab:red')):
        st = (L[f'st{j}'] > 0) & sel
        fz = np.where(st, L[f'fz{j}'], np.nan)
        ax[2].plot(t, fz, color=c, lw=1.2, label=f'$F_z$ leg {"AB"[j]}')
        ax[2].plot(t, np.where(st, L[f'fd{j}'], np.nan), color=c, lw=0.8, ls=':')
        ax[2].fill_between(
            t,
            np.where(st, np.maximum(L[f'lo{j}'], 0.0), np.nan),
            np.where(st, L[f'hi{j}'], np.nan),
            color=c,
            alpha=0.15,
            lw=0,
        )
    ax[2].set_xlim(t0, t1)
    ax[2].set_ylabel('vertical GRF [N]')
    ax[2].set_title('(c) GRF per leg, $F^d$ dotted, band of Eq. desired_GRF_RoM shaded')
    for a in ax[:3]:
        a.set_xlim(t0, t1)
        a.set_xlabel('t [s]')
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc='best')
    # (d) step lengths
    steps = res.steps
    pit = [i for i, s in enumerate(steps) if s['z_foot'] < -1e-6]
    # step 0: leg B's landing in the drawn window (into the downstep, or the level window)
    k_ref = pit[0] if pit else next(i for i, s in enumerate(steps) if s['t'] > t_win)
    idx = np.arange(len(steps)) - k_ref
    lengths = np.array([s['length'] for s in steps])
    keep = (idx >= -4) & (idx <= 6)
    ax[3].plot(idx[keep], lengths[keep], 'bo-', label='aSLIP')
    hs = steps_h.get((tr.kind, tr.depth_m))
    if hs is not None:
        ax[3].plot(np.arange(len(hs)) - 1, hs, 'ks:', label='human (step 0 = onto the platform)')
    ax[3].set_xlabel(
        'step (0 = the step into the downstep)'
        if pit
        else "step (0 = leg B's landing at the human's)"
    )
    ax[3].set_ylabel('step length [m]')
    ax[3].set_title('(d) step lengths')
    ax[3].grid(alpha=0.3)
    ax[3].legend(fontsize=7)
    if 'downstep' in m:
        d, h = m['downstep'], m['human']
        fig.text(
            0.01,
            0.005,
            f'VLO speed change over the downstep: aSLIP {d["vlo_speed_change_mps"]:+.3f} m/s, '
            f'human {h["vlo_speed_change_mps"]:+.3f} m/s (human flat '
            f'{m["human_flat"]["vlo_speed_change_mps"]:+.3f}); window mean speed aSLIP '
            f'{d["window_mean_speed_mps"]:.3f} (flat {m["flat_speed_mps"]:.3f}), human '
            f'{h["window_mean_speed_mps"]:.3f} m/s',
            fontsize=7,
        )
    fig.tight_layout(rect=(0, 0.015, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        fit = AslipFit.load(args.fit)
    except (FileNotFoundError, ValueError) as e:
        print(f'aslip_walk.py: {e} (give one with --fit FILE)', file=sys.stderr)
        return 2
    try:
        surf = HumanSurfaces.load(args.surfaces or default_surfaces_path())
        trials = human_data.load_mat_trials(args.data)
        steps_h = human_data.load_step_lengths(args.data)
    except FileNotFoundError as e:
        print(f'aslip_walk.py: {e}', file=sys.stderr)
        return 2
    cfg = walker.WalkerConfig(
        scenario=args.scenario,
        depth_m=args.height,
        speed_mps=args.speed,
        duration_s=args.duration,
    )
    res = walker.walk(fit.params, surf, cfg)
    m = metrics(res, trials, steps_h)
    m['fit'] = str(args.fit)
    what = 'flat' if args.scenario == 'flat' else f'{args.scenario} {args.height * 100:.1f} cm'
    print(f'{what} at {args.speed} m/s: fell {res.fell}')
    print(
        f'  flat speed {m["flat_speed_mps"]:.3f} m/s; z tracking RMS {m["z_tracking_rms_mm"]:.2f}'
        f' mm, max {m["z_tracking_max_mm"]:.1f} mm; GRF min {m["grf_min_n"]:.1f} N; standing'
        f' leg {m["standing_leg_length_m"][0]:.3f}-{m["standing_leg_length_m"][1]:.3f} m'
    )
    if 'downstep' in m:
        d, h = m['downstep'], m['human']
        print(
            f'  VLO speed before -> after the downstep: aSLIP {d["vlo_speed_before_mps"]:.3f} -> '
            f'{d["vlo_speed_after_mps"]:.3f} ({d["vlo_speed_change_mps"]:+.3f}) m/s; human '
            f'{h["vlo_speed_before_mps"]:.3f} -> {h["vlo_speed_after_mps"]:.3f} '
            f'({h["vlo_speed_change_mps"]:+.3f}); human flat '
            f'{m["human_flat"]["vlo_speed_change_mps"]:+.3f} m/s'
        )
        print(
            f'  window mean speed: aSLIP {d["window_mean_speed_mps"]:.3f} (flat '
            f'{m["flat_speed_mps"]:.3f}, change {d["window_mean_speed_change_mps"]:+.3f}); human '
            f'{h["window_mean_speed_mps"]:.3f} (flat {m["human_flat"]["mean_speed_mps"]:.3f}, '
            f'change {h["window_mean_speed_change_mps"]:+.3f}) m/s'
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(m, indent=1, default=float) + '\n')
    if args.out:
        plot(res, trials, steps_h, m, args.out)
        print(f'  figure: {args.out}')
    return 0 if res.fell is None else 1


if __name__ == '__main__':
    sys.exit(main())
