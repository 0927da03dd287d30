#!/usr/bin/env python3
"""Fit the human downstep surfaces z_com^d(t, h), F^d(t, h) (smoothstep and aSLIP) and plot them.

Run under scripts/env.sh. Reads the human CoM means (.mat, see
$DOWNSTEP_SHARED/data/human-downstep/README.md) or, with --csv-dir, one
CSV per condition named {planned,unplanned}_{00,25,50,75,100}.csv (format: downstep_planner.
human_data). Writes the smoothstep surfaces (F = m (g + z'') split by a smoothstep, planner
`grf_split: smoothstep`) and, when the aSLIP fit file exists (--aslip-fit, default the
package's data/aslip_fit.npz), the aSLIP ones (the human trials carrying the fit's per-leg
GRFs, `grf_split: aslip`). Prints the human-to-Cassie scaling report (step time, speed, CoM
height, peak GRF) and the downstep leg's peak force per kind and depth from both surfaces.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from downstep_planner import grf, human_data, scaling, surfaces, vertical
from downstep_planner.params import CASSIE_MASS_KG, HUMAN_MASS_KG, PlannerParams
import numpy as np

ROOT = Path(__file__).resolve().parents[1]

PKG = ROOT / 'ros2_ws' / 'src' / 'downstep_planner'


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        '--data',
        type=Path,
        default=None,
        help='human data folder with the .mat files (default: $DOWNSTEP_SHARED/'
        'data/human-downstep or <repo>/../shared/data/human-downstep)',
    )
    ap.add_argument(
        '--csv-dir',
        type=Path,
        default=None,
        help='read {planned,unplanned}_{00,25,50,75,100}.csv from here instead',
    )
    ap.add_argument(
        '--out',
        type=Path,
        default=PKG / 'data' / 'surfaces.npz',
        help='output npz (default: the package data/surfaces.npz)',
    )
    ap.add_argument(
        '--png',
        type=Path,
        default=PKG / 'doc' / 'surfaces.png',
        help="plot like the paper's Fig. 3 (default: package doc/surfaces.png)",
    )
    ap.add_argument(
        '--aslip-fit',
        type=Path,
        default=None,
        help='aSLIP fit file (aslip.fit_file; default: the package data/aslip_fit.npz, '
        'skipped with a note if absent; given and absent: exit 2)',
    )
    ap.add_argument(
        '--aslip-out',
        type=Path,
        default=PKG / 'data' / 'surfaces_aslip.npz',
        help='output npz of the aSLIP surfaces (default: the package data/surfaces_aslip.npz)',
    )
    ap.add_argument(
        '--aslip-png',
        type=Path,
        default=PKG / 'doc' / 'surfaces_aslip.png',
        help='plot of the aSLIP surfaces (default: package doc/surfaces_aslip.png)',
    )
    ap.add_argument(
        '--split-png',
        type=Path,
        default=PKG / 'doc' / 'surfaces_split.png',
        help='F^d of the downstep leg, both splits side by side (default: package '
        'doc/surfaces_split.png)',
    )
    ap.add_argument('--n-phi', type=int, default=21, help='knots per phase (default 21)')
    ap.add_argument(
        '--lam',
        type=float,
        default=1e-6,
        help='smoothing-spline penalty (default 1e-6; <= 0: GCV)',
    )
    ap.add_argument('--human-mass', type=float, default=HUMAN_MASS_KG, help='[kg]')
    ap.add_argument('--cassie-mass', type=float, default=CASSIE_MASS_KG, help='[kg]')
    ap.add_argument(
        '--cassie-vlo-height',
        type=float,
        default=0.85,
        help='Cassie CoM height at VLO, sets Lbar_C [m] (default 0.85)',
    )
    ap.add_argument('--x-roll', type=float, default=0.15, help='foot-roll share (default 0.15)')
    return ap.parse_args(argv)


def load(args):
    if args.csv_dir is None:
        return human_data.load_mat_trials(args.data)
    trials = {}
    for kind in human_data.KINDS:
        for h in human_data.DEPTHS_M:
            path = args.csv_dir / f'{kind}_{human_data.DEPTH_SUFFIX[h]}.csv'
            trials[(kind, h)] = human_data.load_csv_trial(path, kind, h)
    return trials


def plot_split(both: dict, mu: float, bw_c: float, path: Path) -> None:
    """F^d of the downstep leg (Cassie scale) over the episode, per kind, both splits."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=70, sharey=True)
    styles = {'smoothstep': '--', 'aslip': '-'}
    for ax, kind in zip(axes, human_data.KINDS, strict=True):
        ki = surfaces.kind_index(kind == 'planned')
        for h, color in ((0.025, 'tab:blue'), (0.05, 'tab:green'), (0.1, 'tab:red')):
            for split, hs in both.items():
                T = [hs.duration(ki, i, h) for i in range(5)]
                t_end = sum(T)
                tt = np.linspace(0.0, t_end, 300)
                fb = [mu * hs.at_time(ki, t, h)['fb'] / bw_c for t in tt]
                ax.plot(
                    tt, fb, styles[split], color=color, lw=1.2, label=f'{split} {h * 100:g} cm'
                )
            b = np.cumsum([0.0, *T])
            ax.axvspan(b[1], b[2], color='0.9')
            ax.axvspan(b[3], b[4], color='0.9')
        ax.set_title(f'{kind}: F^d of the downstep leg (grey: DSP1, DSP2 at 10 cm)', fontsize=9)
        ax.set_xlabel('t since the first VLO (human time) [s]')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('F_B / BW [-]')
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def planner_dsp1_peak(hs, split: str, kind: int, h: float, z_vlo: float, n: int = 200):
    """The peak of the downstep leg's F^d over DSP1 that the planner commands with its default
    embedding ('relative': W + the human total's difference to the 0 cm walk, shared as the
    split shares it; vertical.relative_sample) [N, Cassie scale]."""
    p = PlannerParams(grf_split=split)
    cs = surfaces.CassieSurfaces.for_cassie(hs, z_vlo, p.mass_kg)
    T = cs.duration(kind, 1, h)
    fb = []
    for phi in np.linspace(0.0, 1.0, n):
        v, v0 = cs.sample_phase(kind, 1, phi, h, T), cs.sample_phase(kind, 1, phi, 0.0, T)
        fb.append(vertical.relative_sample(v, v0, 1, phi, T, p)['fb'])
    return float(max(fb))


def early_landing_share(hs, kind: int, h: float, n: int = 60) -> float:
    """The landing leg's share of the force in the first third of DSP1 (the touchdown on the
    lowered ground): int F_B / int (F_A + F_B) [-]."""
    s = [hs.sample(kind, 1, phi, h) for phi in np.linspace(0.0, 1.0 / 3.0, n)]
    return sum(v['fb'] for v in s) / sum(v['fa'] + v['fb'] for v in s)


def peak_table(both: dict, mu: float, z_vlo: float) -> str:
    """The downstep leg's F^d peaks [N, Cassie scale] per kind and depth, both splits: the
    surfaces' over DSP1 (@ its phase) and over the weight acceptance, the planner's over DSP1
    (its 'relative' embedding), and the leg's share of the early DSP1 force."""
    splits = list(both)
    head = ' | '.join(f'{s}: DSP1 @ phi, accept., planner DSP1, early share' for s in splits)
    lines = [f'| kind | depth | {head} |']
    for kind in human_data.KINDS:
        ki = surfaces.kind_index(kind == 'planned')
        for h in human_data.DEPTHS_M:
            cells = []
            for s in splits:
                pk = surfaces.downstep_leg_peaks(both[s], ki, h)
                cells.append(
                    f'{mu * pk["dsp1_max_n"]:4.0f} @ {pk["dsp1_argmax_phi"]:4.2f}, '
                    f'{mu * pk["acceptance_max_n"]:4.0f}, '
                    f'{planner_dsp1_peak(both[s], s, ki, h, z_vlo):4.0f}, '
                    f'{early_landing_share(both[s], ki, h):4.2f}'
                )
            lines.append(f'| {kind} | {h * 100:4.1f} cm | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def plot(hs: surfaces.HumanSurfaces, path: Path, split: str = 'smoothstep') -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 6), dpi=60)
    hh = np.linspace(0.0, 0.1, 21)
    for col, kind in enumerate(human_data.KINDS):
        ki = surfaces.kind_index(kind == 'planned')
        T_tot = max(sum(hs.duration(ki, i, h) for i in range(5)) for h in hh)
        tt = np.linspace(0.0, T_tot, 120)
        Z = np.zeros((len(hh), len(tt)))
        FB = np.zeros_like(Z)
        for a, h in enumerate(hh):
            t_end = sum(hs.duration(ki, i, h) for i in range(5))
            for b, t in enumerate(tt):
                s = hs.at_time(ki, min(t, t_end), h)
                Z[a, b] = s['z'] / hs.sample(ki, 0, 0.0, h)['z']
                FB[a, b] = s['fb'] / (hs.mass_kg * 9.81)
        Tm, Hm = np.meshgrid(tt, hh * 100)
        for row, (V, lab) in enumerate(((Z, 'z_CoM / z_VLO [-]'), (FB, 'F_B / BW [-]'))):
            ax = fig.add_subplot(2, 2, 1 + col + 2 * row, projection='3d')
            ax.plot_surface(Tm, Hm, V, cmap='viridis', linewidth=0, antialiased=False)
            ax.set_xlabel('t since VLO [s]')
            ax.set_ylabel('h [cm]')
            ax.set_zlabel(lab)
            what = 'z_CoM^d' if row == 0 else f'F^d, downstep leg ({split})'
            ax.set_title(f'{kind}: {what}', fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def aslip_surfaces(args, trials, lam):
    """The surfaces of the trials carrying the aSLIP fit's per-leg GRFs, or None (no fit file
    at the default path)."""
    from downstep_planner.aslip.fit_file import AslipFit

    path = args.aslip_fit or PKG / 'data' / 'aslip_fit.npz'
    if not path.is_file():
        if args.aslip_fit is not None:
            raise SystemExit(f'error: no aSLIP fit file at {path}')
        print(f'no aSLIP fit at {path}: only the smoothstep surfaces written')
        return None
    fit = AslipFit.load(path)
    bad = sorted(k for k, c in fit.conditions.items() if not c.converged)
    if bad:
        print(f'note: the aSLIP fit did not converge for {bad}')
    fitted = grf.trials_with_fitted_grf(trials, fit, args.human_mass)
    hs = surfaces.fit_surfaces(fitted, args.human_mass, n_phi=args.n_phi, lam=lam)
    resid = []
    for key, tr in sorted(fitted.items()):
        sp = grf.smoothing_spline(tr.t_s, tr.z_com_m, lam)
        m = (tr.t_s >= tr.events_s[1]) & (tr.t_s <= tr.events_s[5])
        F, _ = grf.total_vertical_grf(sp, tr.t_s[m], args.human_mass)
        tot = tr.grf_a_n[m] + tr.grf_b_n[m]
        rms = np.sqrt(np.mean((tot - F) ** 2)) / (args.human_mass * 9.81)
        resid.append(f'{key[0][0]}{key[1] * 100:g} {rms:.3f}')
    print(
        f"aSLIP fit {path.name}: the fit's total GRF against m (g + z'') of the human CoM "
        'from DSP1 to DSP2, RMS [BW]: ' + ', '.join(resid)
    )
    return hs


def main(argv=None) -> int:
    args = parse_args(argv)
    trials = load(args)
    lam = None if args.lam <= 0 else args.lam
    hs = surfaces.fit_surfaces(trials, args.human_mass, n_phi=args.n_phi, lam=lam)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    hs.save(args.out)
    print(f'wrote {args.out} ({args.out.stat().st_size / 1024:.1f} kB)')
    plot(hs, args.png)
    print(f'wrote {args.png} ({args.png.stat().st_size / 1024:.1f} kB)')
    both = {'smoothstep': hs}
    hs_aslip = aslip_surfaces(args, trials, lam)
    if hs_aslip is not None:
        args.aslip_out.parent.mkdir(parents=True, exist_ok=True)
        hs_aslip.save(args.aslip_out)
        print(f'wrote {args.aslip_out} ({args.aslip_out.stat().st_size / 1024:.1f} kB)')
        plot(hs_aslip, args.aslip_png, 'aslip')
        print(f'wrote {args.aslip_png} ({args.aslip_png.stat().st_size / 1024:.1f} kB)')
        both['aslip'] = hs_aslip
    hg = scaling.human_gait(trials[('planned', 0.0)])
    sc = scaling.CassieScaling.from_vlo_height(
        hg, args.cassie_vlo_height, args.cassie_mass, args.human_mass
    )
    gait = sc.gait(hg, args.x_roll)
    print(
        f'human: Lbar {hg.leg_mean_m:.3f} m, L_s {hg.leg_vlo_m:.3f} m, step {hg.t_step_s:.3f}'
        f' s (SSP {hg.t_ssp_s:.3f}, DSP {hg.t_dsp_s:.3f}), step length '
        f'{hg.step_length_m:.3f} m, speed {hg.speed_mps:.2f} m/s'
    )
    print(
        f'cassie: Lbar {sc.leg_mean_m:.3f} m, kappa {sc.kappa:.3f}, sigma {sc.sigma:.3f}, '
        f'mu {sc.mu:.4f}; step {gait.t_step_s:.3f} s (SSP {gait.t_ssp_s:.3f}, DSP '
        f'{gait.t_dsp_s:.3f}), step length {gait.step_length_m:.3f} m, speed '
        f'{gait.speed_mps:.2f} m/s'
    )
    for (kind, h), tr in sorted(trials.items()):
        r = scaling.cassie_trial_report(tr, sc, args.human_mass)
        print(
            f'  {kind:9s} {h * 100:5.1f} cm: z_VLO {r["z_vlo_m"]:.3f} m, z_min '
            f'{r["z_min_m"]:.3f} m, peak GRF {r["peak_grf_n"]:.0f} N '
            f'({r["peak_grf_n"] / (args.cassie_mass * 9.81):.2f} BW), window '
            f'{r["duration_s"]:.3f} s'
        )
    print(
        'weight acceptance of the leg that meets the downstep (DSP1 and the first half of '
        'SSP2), Cassie scale [N]:\n  F_z peak in DSP1 / in SSP2 (that leg alone) / that leg '
        'with our split; any split puts its peak between the SSP2 value and the larger one'
    )
    for (kind, h), tr in sorted(trials.items()):
        if h == 0.0:
            continue
        w = grf.weight_acceptance_forces(tr, args.human_mass, lam=lam)
        print(
            f'  {kind:9s} {h * 100:5.1f} cm: {sc.mu * w["dsp1_total_max_n"]:4.0f} / '
            f'{sc.mu * w["ssp2_total_max_n"]:4.0f} / {sc.mu * w["leg_b_max_n"]:4.0f}'
        )
    print(
        'F^d of the downstep leg from the surfaces, Cassie scale [N]: peak over DSP1 (@ its '
        "phase), over the weight acceptance (DSP1 and the first half of SSP2), the planner's "
        'peak over DSP1 (relative embedding) and the share of the force in the first third '
        'of DSP1'
    )
    print(peak_table(both, sc.mu, args.cassie_vlo_height))
    if 'aslip' in both:
        plot_split(both, sc.mu, args.cassie_mass * 9.81, args.split_png)
        print(f'wrote {args.split_png} ({args.split_png.stat().st_size / 1024:.1f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
