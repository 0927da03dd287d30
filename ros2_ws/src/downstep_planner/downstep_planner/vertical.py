"""The vertical embedding: z_com^d and F^d of a step (nominal, human surfaces, yield, anchor).

Pure functions of (step, episode, t, params, surfaces, base ground, planner time). `ep` is the
planner's current downstep episode or None; it shapes a step only if the step is one of its
three steps (`Episode.covers`). The surfaces (paper Sec. II-B, Fig. 3, scaled by paper Eqs.
step_time_scaling, xcom_scaling and grf_scaling, surfaces.CassieSurfaces) give z_com^d(t, h) and
F^d(t, h) of the five episode phases SSP1 DSP1 SSP2 DSP2 SSP3.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from downstep_common.bezier import bezier_eval
import numpy as np

from downstep_planner.grf import smoothstep
from downstep_planner.params import PlannerParams
from downstep_planner.surfaces import CassieSurfaces, kind_index

if TYPE_CHECKING:
    from downstep_planner.episodes import Episode
    from downstep_planner.stepping import Step

Vertical = tuple  # (z, dz, F_stance, dF_stance, F_swing, dF_swing) [m, m/s, N, N/s, N, N/s]


def weight(p: PlannerParams) -> float:
    """The robot's weight m g [N]."""
    return p.mass_kg * p.g_mps2


def nominal_vertical(step: Step, t: float, p: PlannerParams) -> Vertical:
    """Flat H-LIP height over the stance ground; F = m g in SSP, smoothstep in the DSP."""
    W = weight(p)
    z = step.z_ground_stance + p.z_com_m
    t_td = step.t_start + step.t_ssp
    if step.extending and not step.touched:
        t_td = step.ext_start + p.max_extension_s
    if t < t_td or step.t_dsp <= 0.0:
        return z, 0.0, W, 0.0, 0.0, 0.0
    w, dw = smoothstep((t - t_td) / step.t_dsp)
    dw /= step.t_dsp
    return z, 0.0, W * (1 - w), -W * dw, W * w, W * dw


def slope_vertical(step: Step, t: float, p: PlannerParams) -> Vertical:
    """The nominal reference on the slope theta of the step (`slope_in_references`): the H-LIP
    on a slope moves its CoM on the line z = z_stance + z0 + x tan(theta) (README "Slope
    theta"), x the horizontal advance along the heading, taken as the step's sagittal size u
    times tau / (T_SSP + T_DSP) (rate u tan(theta) / (T_SSP + T_DSP) inside the step); F^d is
    the nominal one (the line has no acceleration inside the step)."""
    z, dz, fs, dfs, fw, dfw = nominal_vertical(step, t, p)
    T = step.t_ssp + step.t_dsp
    c, s = math.cos(p.heading_rad), math.sin(p.heading_rad)
    d = step.p_target - step.p_stance
    rise = math.tan(step.slope_rad) * float(c * d[0] + s * d[1])
    tau = t - step.t_start
    if T <= 0.0 or tau >= T:
        return z + rise, dz, fs, dfs, fw, dfw
    if tau <= 0.0:
        return z, dz, fs, dfs, fw, dfw
    return z + rise * tau / T, dz + rise / T, fs, dfs, fw, dfw


def episode_sample(
    ep: Episode, i: int, phi: float, T: float, p: PlannerParams, surfaces: CassieSurfaces
) -> dict:
    """The surfaces at (phase i, phi) of the episode's kind and depth, in its embedding
    (`episode_embedding_*`), with rates for the phase duration T."""
    kind = kind_index(ep.planned)
    v = surfaces.sample_phase(kind, i, phi, ep.depth_m, T)
    embedding = p.episode_embedding_planned if ep.planned else p.episode_embedding_unplanned
    if embedding == 'relative':
        v0 = surfaces.sample_phase(kind, i, phi, 0.0, T)  # the human 0 cm walk
        v = relative_sample(v, v0, i, phi, T, p)
    return v


def relative_sample(v: dict, v0: dict, i: int, phi: float, T: float, p: PlannerParams) -> dict:
    """`episode_embedding_*` 'relative': the downstep surface minus the 0 cm walk at the same
    phase, dz_offset = dz(h) - dz(0), F_total = W + F_H,tot(h) - F_H,tot(0) (both scaled by
    paper Eq. grf_scaling: the total GRF difference is m_C times the difference of the vertical
    accelerations, so F^d stays consistent with z_com^d; per-leg surfaces carry that total as
    `fz`, their fa + fb being the aSLIP's); leg A carries it in SSP1 and SSP3,
    leg B in SSP2; in DSP1 (B lands) and DSP2 (A lands) the legs share it as the surfaces at
    depth h share theirs (`grf_split` 'aslip': the aSLIP fit's leg forces, paper Sec. II-C) or
    by a smoothstep to the landing leg over the first `episode_dsp_split_fraction` of the
    phase ('smoothstep')."""
    if 'fz' in v:  # per-leg surfaces: the total from the CoM, F = m (g + z'')
        total = weight(p) + v['fz'] - v0['fz']
        dtotal = v['dfz'] - v0['dfz']
    else:
        total = weight(p) + (v['fa'] + v['fb']) - (v0['fa'] + v0['fb'])
        dtotal = (v['dfa'] + v['dfb']) - (v0['dfa'] + v0['dfb'])
    out = dict(v)
    out['dz_offset'] = v['dz_offset'] - v0['dz_offset']
    out['ddz_offset'] = v['ddz_offset'] - v0['ddz_offset']
    if i in (0, 2, 4):
        a_share, da_share = float(i != 2), 0.0
    elif p.grf_split == 'aslip':
        a_share, da_share = leg_a_share(v, i)
    else:
        r = p.episode_dsp_split_fraction
        w, dw = smoothstep(phi / r)  # share of the landing leg
        dw /= r * T
        a_share, da_share = (1.0 - w, -dw) if i == 1 else (w, dw)
    out['fa'] = total * a_share
    out['dfa'] = dtotal * a_share + total * da_share
    out['fb'] = total * (1.0 - a_share)
    out['dfb'] = dtotal * (1.0 - a_share) - total * da_share
    return out


def leg_a_share(v: dict, i: int) -> tuple[float, float]:
    """(s, ds/dt): leg A's share F_A / (F_A + F_B) of the surfaces' forces in DSP i (1 or 2),
    clipped to [0, 1]; at a total of zero the trailing leg's 1."""
    fa, fb = max(0.0, v['fa']), max(0.0, v['fb'])
    tot = fa + fb
    if tot <= 1e-9:
        return float(i == 1), 0.0
    dfa = v['dfa'] if v['fa'] > 0.0 else 0.0
    dfb = v['dfb'] if v['fb'] > 0.0 else 0.0
    return fa / tot, (dfa * tot - fa * (dfa + dfb)) / tot**2


def surface_vertical(
    step: Step,
    ep: Episode,
    t: float,
    p: PlannerParams,
    surfaces: CassieSurfaces,
    z_ground0_m: float,
    t_now_s: float = -math.inf,
) -> Vertical:
    """z_com^d and F^d from the Cassie-scaled surfaces (paper Sec. II-B, Eqs. xcom_scaling and
    grf_scaling) at time t of the episode, with the C1 hand-over to the nominal at its end, the
    blend from the nominal at an unplanned detection and the touchdown re-anchoring."""
    b = ep.bounds(t_now_s)
    i = int(np.clip(np.searchsorted(b, t, side='right') - 1, 0, 4))
    T = max(1e-3, b[i + 1] - b[i])
    phi = float(np.clip((t - b[i]) / T, 0.0, 1.0))
    v = episode_sample(ep, i, phi, T, p, surfaces)
    z = z_ground0_m + p.z_com_m + v['dz_offset']
    if step.stance == ep.leg_a:
        fs, dfs, fw, dfw = v['fa'], v['dfa'], v['fb'], v['dfb']
    else:
        fs, dfs, fw, dfw = v['fb'], v['dfb'], v['fa'], v['dfa']
    out = np.array([z, v['ddz_offset'], fs, dfs, fw, dfw])
    r = p.episode_end_blend
    if i == 4 and r > 0.0 and phi > 1.0 - r:
        # C1 hand-over to the nominal at the window end: the human surfaces end at the VLO
        # with the CoM still rising (0.1-0.2 m/s), the nominal reference has rate 0
        w, dw = smoothstep((phi - (1.0 - r)) / r)
        dw /= r * T
        nom = np.array(nominal_vertical(step, t, p))
        out[1::2] = out[1::2] * (1 - w) + nom[1::2] * w + (nom[0::2] - out[0::2]) * dw
        out[0::2] = out[0::2] * (1 - w) + nom[0::2] * w
    if ep.blend is not None and math.isfinite(ep.t_detect) and t >= ep.t_detect:
        Tb = p.detect_blend_s
        w, dw = smoothstep((t - ep.t_detect) / Tb)
        w, dw = 1 - w, -dw / Tb
        out[0::2] += ep.blend[0::2] * w
        out[1::2] += ep.blend[1::2] * w + ep.blend[0::2] * dw
    Ta = p.touchdown_anchor_s
    if ep.anchor is not None and ep.t_td1 <= t < ep.t_td1 + Ta:
        e, de, dde, ddde = (
            d / Ta**k for k, d in enumerate(bezier_eval(ep.anchor, (t - ep.t_td1) / Ta, 4))
        )
        out[0] += e
        out[1] += de
        f = np.maximum(out[2::2], 0.0)  # the stance and swing legs' F^d
        share = f / f.sum() if f.sum() > 0.0 else np.array([1.0, 0.0])
        out[2::2] += p.mass_kg * dde * share
        out[3::2] += p.mass_kg * ddde * share  # (the share's own rate left out)
    return tuple(out)


def in_window(
    step: Step, ep: Episode | None, t: float, surfaces: CassieSurfaces | None, t_now_s: float
) -> bool:
    """t lies in the surface window of the episode `step` belongs to (unplanned: from the
    detection on)."""
    if ep is None or not ep.covers(step.index) or surfaces is None:
        return False
    if not ep.planned and not (math.isfinite(ep.t_detect) and t >= ep.t_detect):
        return False
    b = ep.bounds(t_now_s)
    return bool(b[0] <= t <= b[5])


def in_window_any(
    step: Step,
    ep: Episode | None,
    ta: float,
    tb: float,
    surfaces: CassieSurfaces | None,
    t_now_s: float,
) -> bool:
    """The episode's surface window overlaps [ta, tb] for this step."""
    if ep is None or not ep.covers(step.index) or surfaces is None:
        return False
    b = ep.bounds(t_now_s)
    lo = b[0] if ep.planned else max(b[0], ep.t_detect)
    return bool(math.isfinite(lo) and lo <= tb and ta <= b[5])


def yielding(step: Step, ep: Episode, t: float, p: PlannerParams) -> bool:
    """`detect_yield_mps2` > 0: the downstep step of an unplanned episode between the
    detection and the touchdown."""
    return (
        p.detect_yield_mps2 > 0.0
        and not ep.planned
        and step.index == ep.k0
        and ep.t_detect <= t
        and not (math.isfinite(ep.t_td1) and t >= ep.t_td1)
    )


def touchdown_drop(ep: Episode, p: PlannerParams, surfaces: CassieSurfaces) -> float:
    """D(h) >= 0: how far z_com^d of the episode's embedding is below the flat height at
    the start of DSP1 (the human's touchdown on the lowered ground) at depth h. Memoized
    per (depth, T_DSP1) in the episode: `yield_vertical` asks for it at every knot of every
    re-publish (up to 36 times in a 5 ms planner tick), while the depth estimate changes per
    tick."""
    T1 = max(1e-3, float(ep.durations[1]))
    memo = ep.drop_memo
    if memo is None or memo[0] != ep.depth_m or memo[1] != T1:
        v = episode_sample(ep, 1, 0.0, T1, p, surfaces)
        memo = ep.drop_memo = (ep.depth_m, T1, max(0.0, -float(v['dz_offset'])))
    return memo[2]


def yield_vertical(
    step: Step, ep: Episode, t: float, p: PlannerParams, surfaces: CassieSurfaces
) -> Vertical:
    """The stance leg yields (README, "The stance leg yields after a detection"): from the
    detection z_com^d falls from the nominal height with the constant acceleration a =
    `detect_yield_mps2`, z_com^d = z_nom - a tau^2 / 2, and F^d = m (g - a) on the stance leg
    (the swing leg's is 0), consistent with it; the fall stops at the drop D(h) of the human
    surfaces at the touchdown (DSP1 start) for the current depth estimate h, where z_com^d
    holds with F^d = W. The paper: "the change in vertical CoM height during [an unplanned]
    downstep is predominantly caused by the passive pendulum properties of the stance leg"."""
    W = weight(p)
    z_nom = step.z_ground_stance + p.z_com_m
    tau, a = t - ep.t_detect, p.detect_yield_mps2
    fall = 0.5 * a * tau * tau
    cap = touchdown_drop(ep, p, surfaces)
    if fall >= cap:
        return z_nom - cap, 0.0, W, 0.0, 0.0, 0.0
    return z_nom - fall, -a * tau, p.mass_kg * (p.g_mps2 - a), 0.0, 0.0, 0.0


def vertical(
    step: Step,
    ep: Episode | None,
    t: float,
    p: PlannerParams,
    surfaces: CassieSurfaces | None,
    z_ground0_m: float,
    t_now_s: float,
) -> Vertical:
    """z_com^d and F^d of `step` at time t: the surfaces in the episode window (the yield
    between an unplanned detection and the touchdown), else the nominal (`slope_in_references`
    and a slope: the slope line, for a step that no surface window shapes)."""
    if in_window(step, ep, t, surfaces, t_now_s):
        if yielding(step, ep, t, p):
            return yield_vertical(step, ep, t, p, surfaces)
        return surface_vertical(step, ep, t, p, surfaces, z_ground0_m, t_now_s)
    if (
        p.slope_in_references
        and step.slope_rad != 0.0
        and not in_window_any(step, ep, step.t_start, step.t_end, surfaces, t_now_s)
    ):
        return slope_vertical(step, t, p)
    return nominal_vertical(step, t, p)


def vertical_knots(
    step: Step,
    ep: Episode | None,
    t0: float,
    t_ssp_ref: float,
    p: PlannerParams,
    surfaces: CassieSurfaces | None,
    z_ground0_m: float,
    t_now_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Knots (step clock from t0) and the six channels (rows) for a step's reference: the
    SSP/DSP boundaries, plus `knot_spacing_s` knots and the phase boundaries inside the episode
    window and the end of the touchdown anchor."""
    T = t_ssp_ref + step.t_dsp
    taus = {0.0, t_ssp_ref, T}
    if ep is not None and in_window_any(step, ep, t0, t0 + T, surfaces, t_now_s):
        b = ep.bounds(t_now_s)
        lo = max(t0, b[0], ep.t_detect if not ep.planned else -math.inf)
        hi = min(t0 + T, b[5])
        n = max(2, int(math.ceil((hi - lo) / p.knot_spacing_s)) + 1)
        taus.update(float(v - t0) for v in np.linspace(lo, hi, n))
        taus.update(float(v - t0) for v in b if t0 <= v <= t0 + T)
        if ep.anchor is not None:
            t_a = ep.t_td1 + p.touchdown_anchor_s
            if t0 <= t_a <= t0 + T:
                taus.add(float(t_a - t0))
    knots = np.array(sorted(taus))
    knots = knots[np.concatenate([[True], np.diff(knots) > 1e-4])]
    vals = np.array([vertical(step, ep, t0 + k, p, surfaces, z_ground0_m, t_now_s) for k in knots])
    return knots, vals
