"""Vertical GRF from the CoM trajectory, F = m (g + z''), and its split between the legs.

Whole body (Newton, vertical): F_z(t) = m (g + z_com''(t)). The data's accelerations are not
measurements, so z'' comes from a cubic smoothing spline of z_com(t)
(scipy.interpolate.make_smoothing_spline, penalty `lam` on the integrated squared second
derivative; lam = None picks it by generalised cross-validation).

Leg split (our model until the aSLIP fit of Sec. II-C replaces it): in single support the stance
leg carries everything; in each double support the load moves from the trailing to the leading
leg with the C1 smoothstep w(phi) = 3 phi^2 - 2 phi^3, phi = (t - t_DSP0) / T_DSP:
    F_lead = w(phi) F_z,  F_trail = (1 - w(phi)) F_z,
so F_sw(t0) = 0 and F_st(t_f) = 0 as in the paper's optimisation constraints, with zero slope at
both ends of the DSP (C1 across the SSP/DSP boundaries).
Leg A stands at the first VLO (before the downstep); leg B meets the downstep (leads in DSP1,
trails in DSP2).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_smoothing_spline

from downstep_planner.human_data import Trial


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


def trial_grf_sampler(
    trial: Trial, mass_kg: float, g_mps2: float = 9.81, lam: float | None = 1e-6
):
    """A function ts -> (F_A, dF_A, F_B, dF_B) for a trial: smoothing splines of the measured
    per-leg GRFs if the trial carries them, else F = m (g + z'') split by `leg_split`."""
    if trial.grf_a_n is not None and trial.grf_b_n is not None:
        sa = smoothing_spline(trial.t_s, trial.grf_a_n, lam=None)
        sb = smoothing_spline(trial.t_s, trial.grf_b_n, lam=None)

        def measured(ts):
            return sa(ts), sa.derivative(1)(ts), sb(ts), sb.derivative(1)(ts)

        return measured
    sp = smoothing_spline(trial.t_s, trial.z_com_m, lam)

    def from_com(ts):
        F, dF = total_vertical_grf(sp, ts, mass_kg, g_mps2)
        return leg_split(ts, F, dF, trial.events_s)

    return from_com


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
