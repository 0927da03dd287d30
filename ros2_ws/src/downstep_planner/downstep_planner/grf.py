"""Vertical GRF per leg for the surfaces: F = m (g + z'') split by a smoothstep, or per-leg forces
(the aSLIP fit of Sec. II-C, or a CSV trial's measured ones) as C1 contact splines.

Whole body (Newton, vertical): F_z(t) = m (g + z_com''(t)). The data's accelerations are not
measurements, so z'' comes from a cubic smoothing spline of z_com(t)
(scipy.interpolate.make_smoothing_spline, penalty `lam` on the integrated squared second
derivative; lam = None picks it by generalised cross-validation).

Smoothstep split (`leg_split`, planner `grf_split: smoothstep`): in single support the stance
leg carries everything; in each double support the load moves from the trailing to the leading
leg with the C1 smoothstep w(phi) = 3 phi^2 - 2 phi^3, phi = (t - t_DSP0) / T_DSP:
    F_lead = w(phi) F_z,  F_trail = (1 - w(phi)) F_z,
so F_sw(t0) = 0 and F_st(t_f) = 0 as in the paper's optimisation constraints (Eq.
direct_collocation), with zero slope at both ends of the DSP (C1 across the SSP/DSP boundaries).

Per-leg forces (`per_leg_sampler`, planner `grf_split: aslip` with the fit's forces carried
by the Trials, `trials_with_fitted_grf`): each leg's force is a smoothing spline of its samples
per phase of contact and 0 in the air; at its touchdown and lift-off the value and the rate are
0 (the paper's F_sw(t0) = 0 and F_st(t_f) = 0, and C1 against the zero force of the leg in the
air), at the other phase boundaries the mean of the two sides (C1).

Leg A stands at the first VLO (before the downstep); leg B meets the downstep (leads in DSP1,
trails in DSP2). Contacts among the 7 events (human_data.PHASE_EVENTS): leg A [e0, e2] and
[e4, e6], leg B [e1, e5].
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.interpolate import make_interp_spline, make_smoothing_spline

from downstep_planner.human_data import DEPTH_SUFFIX, KINDS, Trial

#: The legs in contact in each phase (human_data.PHASE_NAMES): SSP1 A, DSP1 A and B (B lands),
#: SSP2 B, DSP2 A and B (A lands), SSP3 A.
PHASE_LEGS = ({'a'}, {'a', 'b'}, {'b'}, {'a', 'b'}, {'a'})
#: The smoothing of per-leg force samples (`per_leg_sampler`): light, the forces of a fit are
#: smooth inside a phase and a measured one is a mean of trials [-].
LAM_PER_LEG = 1e-8
#: The aSLIP fit file's condition key of each (kind, depth) (aslip.fit_file).
_PREFIX = {'planned': 'exp', 'unplanned': 'unexp'}


def smoothing_spline(t_s: np.ndarray, z_m: np.ndarray, lam: float | None = 1e-6):
    """Cubic smoothing spline z(t) (a scipy BSpline); .derivative(k) gives z^(k)."""
    return make_smoothing_spline(np.asarray(t_s, float), np.asarray(z_m, float), lam=lam)


def total_vertical_grf(spline, t_s, mass_kg: float, g_mps2: float = 9.81):
    """(F_z, dF_z/dt) = (m (g + z''), m z''') on t_s [N, N/s]."""
    t = np.asarray(t_s, float)
    return mass_kg * (g_mps2 + spline.derivative(2)(t)), mass_kg * spline.derivative(3)(t)


def smoothstep(phi):
    """w = 3 phi^2 - 2 phi^3 on [0, 1] (clipped), and dw/dphi."""
    p = np.clip(phi, 0.0, 1.0)
    return 3 * p**2 - 2 * p**3, 6 * p - 6 * p**2


def leg_split(t_s, F, dF, events_s):
    """(F_A, dF_A, F_B, dF_B): the split of F_z between legs A and B over the 5 phases.

    events_s: the trial's 7 events (human_data.PHASE_EVENTS); before event 1 and after event 5
    leg A stands, between events 2 and 4 leg B stands.
    """
    t = np.asarray(t_s, float)
    e = np.asarray(events_s, float)
    wA = np.ones_like(t)
    dwA = np.zeros_like(t)
    # DSP1: A -> B
    m = (t >= e[1]) & (t < e[2])
    w, dw = smoothstep((t[m] - e[1]) / (e[2] - e[1]))
    wA[m], dwA[m] = 1 - w, -dw / (e[2] - e[1])
    # SSP2: B
    m = (t >= e[2]) & (t < e[4])
    wA[m], dwA[m] = 0.0, 0.0
    # DSP2: B -> A
    m = (t >= e[4]) & (t < e[5])
    w, dw = smoothstep((t[m] - e[4]) / (e[5] - e[4]))
    wA[m], dwA[m] = w, dw / (e[5] - e[4])
    FA = wA * F
    dFA = dwA * F + wA * dF
    return FA, dFA, F - FA, dF - dFA


def per_leg_sampler(t_s, fa_n, fb_n, events_s, lam: float | None = LAM_PER_LEG):
    """(ts, phase=None) -> (F_A, dF_A, F_B, dF_B) from per-leg force samples on t_s: one cubic
    smoothing spline per leg and phase of contact (PHASE_LEGS; a touchdown or a lift-off is a
    kink of the force, so no spline crosses a phase boundary), 0 in the air. At a phase
    boundary, the value and the rate of each leg are the mean of its two sides for a leg in
    contact on both, and exactly (0, 0) at its touchdown and lift-off (the paper's F_sw(t0) =
    0 and F_st(t_f) = 0, C1 against the leg in the air); samples of both phases therefore
    share the boundary's value and rate. `phase` (an index of PHASE_NAMES) says which phase's
    spline serves ts; None: the phase each t lies in."""
    t = np.asarray(t_s, float)
    e = np.asarray(events_s, float)
    bounds = e[[0, 1, 2, 4, 5, 6]]
    forces = {'a': np.asarray(fa_n, float), 'b': np.asarray(fb_n, float)}
    splines = []
    for i, legs in enumerate(PHASE_LEGS):
        lo = -np.inf if i == 0 else bounds[i] - 1e-9  # the window's edges: samples beyond
        hi = np.inf if i == 4 else bounds[i + 1] + 1e-9  # e0 / e6 belong to SSP1 / SSP3
        m = (t >= lo) & (t <= hi)
        if np.count_nonzero(m) < 5:
            raise ValueError(
                f'phase {i} [{bounds[i]:.3f}, {bounds[i + 1]:.3f}] s holds '
                f'{np.count_nonzero(m)} force samples: need at least 5'
            )
        splines.append({leg: smoothing_spline(t[m], forces[leg][m], lam=lam) for leg in legs})
    edge = {}  # (boundary index 1..4, leg) -> (value, rate)
    for k in range(1, 5):
        tb = bounds[k]
        for leg in ('a', 'b'):
            before, after = splines[k - 1].get(leg), splines[k].get(leg)
            if before is not None and after is not None:
                edge[(k, leg)] = (
                    0.5 * float(before(tb) + after(tb)),
                    0.5 * float(before.derivative(1)(tb) + after.derivative(1)(tb)),
                )
            else:
                edge[(k, leg)] = (0.0, 0.0)

    def sample(ts, phase: int | None = None):
        ts = np.atleast_1d(np.asarray(ts, float))
        if phase is None:
            idx = np.clip(np.searchsorted(bounds, ts, side='right') - 1, 0, 4)
        else:
            idx = np.full(ts.shape, int(phase))
        out = {leg: (np.zeros_like(ts), np.zeros_like(ts)) for leg in ('a', 'b')}
        for i in np.unique(idx):
            m = idx == i
            for leg, sp in splines[i].items():
                out[leg][0][m], out[leg][1][m] = sp(ts[m]), sp.derivative(1)(ts[m])
        for k in range(1, 5):
            m = np.abs(ts - bounds[k]) < 1e-12
            if np.any(m):
                for leg in ('a', 'b'):
                    out[leg][0][m], out[leg][1][m] = edge[(k, leg)]
        return (*out['a'], *out['b'])

    return sample


def trial_grf_sampler(
    trial: Trial, mass_kg: float, g_mps2: float = 9.81, lam: float | None = 1e-6
):
    """A function (ts, phase=None) -> (F_A, dF_A, F_B, dF_B) for a trial: the per-leg forces it
    carries (grf_a_n, grf_b_n: measured, or the aSLIP fit's) by `per_leg_sampler`, else F =
    m (g + z'') split by `leg_split` (phase unused)."""
    if trial.grf_a_n is not None and trial.grf_b_n is not None:
        return per_leg_sampler(trial.t_s, trial.grf_a_n, trial.grf_b_n, trial.events_s)
    sp = smoothing_spline(trial.t_s, trial.z_com_m, lam)

    def from_com(ts, phase=None):
        F, dF = total_vertical_grf(sp, ts, mass_kg, g_mps2)
        return leg_split(ts, F, dF, trial.events_s)

    return from_com


def fit_condition_key(kind: str, depth_m: float) -> str:
    """The aSLIP fit file's key of a condition: 'exp00' ... 'unexp100'."""
    return _PREFIX[kind] + DEPTH_SUFFIX[depth_m]


def trials_with_fitted_grf(
    trials: dict[tuple[str, float], Trial], fit, mass_kg: float, tol_bw: float = 0.02
) -> dict[tuple[str, float], Trial]:
    """The human trials carrying the aSLIP fit's per-leg vertical GRFs (`fit`: an
    aslip.fit_file.AslipFit) on their own time samples, for the surfaces of
    `grf_split: aslip` (the paper's F^d, Sec. II-C; Cassie gets them by Eq. grf_scaling).

    The fit's time maps onto the trial's linearly in each phase (PHASE_EVENTS; the fit's
    soft step durations may differ from the human's), and its forces are
    interpolated onto the trial's samples by a cubic interpolating spline per phase (the
    fit's samples of that phase; exact where the grids coincide). Refused
    with a ValueError naming the condition: a missing condition, a fit of another mass (Eq.
    grf_scaling needs the mass the forces belong to), events not increasing, a fit that does
    not span the window, a leg with more than tol_bw of body weight while it is in the air
    (legs swapped or the constraints F_sw(t0) = 0, F_st(t_f) = 0 not met)."""
    if abs(fit.params.mass_kg - mass_kg) > 1e-6 * mass_kg:
        raise ValueError(
            f'the aSLIP fit is of a {fit.params.mass_kg} kg point mass, the surfaces use the '
            f'human mass {mass_kg} kg: Eq. grf_scaling (m_C / m_H) needs the same mass'
        )
    bw = mass_kg * 9.81
    out = {}
    for (kind, h), tr in trials.items():
        if kind not in KINDS:
            raise ValueError(f'unknown kind {kind!r}')
        key = fit_condition_key(kind, h)
        c = fit.conditions.get(key)
        if c is None:
            raise ValueError(
                f'the aSLIP fit has no condition {key!r} ({kind} {h * 100:g} cm); it has '
                f'{sorted(fit.conditions)}'
            )
        ef = np.asarray(c.events_s, float)
        if ef.shape != (7,) or np.any(np.diff(ef) <= 0):
            raise ValueError(f'{key}: need 7 increasing events in the fit, got {ef}')
        t = np.asarray(c.t_s, float)
        fa, fb = np.asarray(c.grf_a_n, float), np.asarray(c.grf_b_n, float)
        if not (t.shape == fa.shape == fb.shape and t.ndim == 1):
            raise ValueError(f'{key}: t_s, grf_a_n, grf_b_n differ in shape')
        if not (np.all(np.isfinite(fa)) and np.all(np.isfinite(fb))):
            raise ValueError(f'{key}: the fitted GRFs are not finite')
        if t.min() > ef[0] + 1e-3 or t.max() < ef[6] - 1e-3:
            raise ValueError(
                f'{key}: the fit spans [{t.min():.3f}, {t.max():.3f}] s, the window is '
                f'[{ef[0]:.3f}, {ef[6]:.3f}] s'
            )
        bf = ef[[0, 1, 2, 4, 5, 6]]
        for leg, f in (('A', fa), ('B', fb)):
            air = np.zeros_like(t, dtype=bool)
            for i, legs in enumerate(PHASE_LEGS):
                if leg.lower() not in legs:
                    air |= (t > bf[i] + 1e-9) & (t < bf[i + 1] - 1e-9)
            if np.any(air) and np.max(np.abs(f[air])) > tol_bw * bw:
                raise ValueError(
                    f'{key}: leg {leg} carries {np.max(np.abs(f[air])):.0f} N while in the air '
                    f'(more than {tol_bw:g} BW): legs swapped, or F_sw(t0) = 0 / '
                    'F_st(t_f) = 0 not met'
                )
        e = np.asarray(tr.events_s, float)
        bh = e[[0, 1, 2, 4, 5, 6]]
        tw = np.interp(t, bf, bh)  # the fit's time on the trial's phases
        ga, gb = np.zeros_like(tr.t_s), np.zeros_like(tr.t_s)
        for i in range(5):
            m = (tw >= bh[i] - 1e-9) & (tw <= bh[i + 1] + 1e-9)
            u, first = np.unique(tw[m], return_index=True)
            if len(u) < 2:
                raise ValueError(f'{key}: the fit has {len(u)} samples in phase {i}')
            k = 3 if len(u) >= 4 else 1
            q = (tr.t_s >= (-np.inf if i == 0 else bh[i] - 1e-9)) & (
                tr.t_s <= (np.inf if i == 4 else bh[i + 1] + 1e-9)
            )
            for g, f in ((ga, fa), (gb, fb)):
                g[q] = make_interp_spline(u, f[m][first], k=k)(np.clip(tr.t_s[q], u[0], u[-1]))
        out[(kind, h)] = replace(tr, grf_a_n=ga, grf_b_n=gb)
    return out


def weight_acceptance_forces(
    trial: Trial, mass_kg: float, g_mps2: float = 9.81, lam: float | None = 1e-6, n: int = 200
) -> dict[str, float]:
    """What the CoM data fix about the force on leg B (the leg that meets the downstep) while it
    takes the weight: DSP1 and the first half of SSP2 (up to midstance) [N, human scale].

    - dsp1_total_max_n: the peak of F_z = m (g + z'') over DSP1 (both legs);
    - ssp2_total_max_n: its peak over the first half of SSP2, which leg B carries alone;
    - leg_b_max_n: leg B's peak over both with `leg_split` (our smoothstep).
    Any split with 0 <= F_B <= F_z in the DSP puts leg B's peak in
    [ssp2_total_max_n, max(dsp1_total_max_n, ssp2_total_max_n)], whatever the split model.
    """
    sp = smoothing_spline(trial.t_s, trial.z_com_m, lam)
    e = np.asarray(trial.events_s, float)
    t1 = np.linspace(e[1], e[2], n)
    t2 = np.linspace(e[2], 0.5 * (e[2] + e[4]), n)
    t = np.concatenate([t1, t2])
    f, df = total_vertical_grf(sp, t, mass_kg, g_mps2)
    _fa, _dfa, fb, _dfb = leg_split(t, f, df, e)
    return {
        'dsp1_total_max_n': float(f[:n].max()),
        'ssp2_total_max_n': float(f[n:].max()),
        'leg_b_max_n': float(fb.max()),
    }
