"""What the one-process loop reports: the facts of a run and its lines (sim_downstep.py)."""

from __future__ import annotations

import math

import numpy as np

from downstep_tools import series

FOOT_RADIUS_M = 0.02  # foot capsule radius: contact point below the capsule centre [m]


def trace_line(st, o) -> str:
    """One line per finished step: timing, target and where the foot is now."""
    swing = o.p_feet_in_world[int(st.swing)]
    return (
        f'  step {st.index:2d} {st.stance.side[0].upper()} n_ds {st.n_ds:2d} '
        f'start {st.t_start:6.3f} ssp {st.t_ssp:.3f} dsp {st.t_dsp:.3f} '
        f'stance x {st.p_stance[0]:6.3f} target x {st.p_target[0]:6.3f} '
        f'z {st.p_target[2]:+.3f} landed x {swing[0]:6.3f} z {swing[2]:+.3f} '
        f'u {st.p_target[0] - st.p_stance[0]:+.3f} vx {o.v_com_in_world[0]:.2f} '
        f'com-x_st {o.p_com_in_world[0] - swing[0]:+.3f} prof {st.profile.name}'
    )


def force_line(o, status=None, ref=None) -> str:
    """One line of --forces: the CoM velocity and, per foot carrying more than 20 N, its Fx, Fz,
    CoM x - foot x and the CoP x relative to the capsule centre (from the contact wrench about
    the centre: x_cop = (r_z F_x - tau_y) / F_z with r_z = -FOOT_RADIUS_M, flat ground), per
    other foot its position x, z (capsule centre) and, in SSP, the swing reference x, z; then
    the controller's domain and, per foot, the QP's vertical GRF with its band [lo, hi]."""
    v, c = o.v_com_in_world, o.p_com_in_world
    out = f'  forces {o.t_s:7.3f} vx {v[0]:+.2f} vz {v[2]:+.2f} z_com {c[2]:.3f}'
    for k, name in enumerate(('L', 'R')):
        w = o.wrench_feet_in_world[k]
        if w[2] > 20.0:
            cop = (-FOOT_RADIUS_M * w[0] - w[4]) / w[2]
            dx = c[0] - o.p_feet_in_world[k, 0]
            out += f' | {name} Fx {w[0]:+5.0f} Fz {w[2]:4.0f} com-foot {dx:+.3f} cop {cop:+.3f}'
        else:
            f = o.p_feet_in_world[k]
            out += f' | {name} below 20 N at x {f[0]:.3f} z {f[2]:+.3f}'
            if ref is not None and int(ref.domain) == 1 and int(ref.stance_leg) != k:
                out += f' (ref {ref.p_swing[0]:.3f} {ref.p_swing[2]:+.3f})'
    if status is not None:
        out += f' || zd {status.z_com_desired:.3f} {("STAND", "SSP", "DSP")[int(status.domain)]}'
        out += ' backup' if status.backup_in_use else ''
        for k, name in enumerate(('L', 'R')):
            g, lo, hi = status.grf_z[k], status.grf_lower[k], status.grf_upper[k]
            if g > 0.0 or np.isfinite(lo):
                out += f' {name} {g:4.0f} [{lo:4.0f},{hi:4.0f}]'
    return out


def summarise(
    s,
    fell_t: float,
    scenario: str,
    height_m: float,
    speed_mps: float,
    at_s: float,
    walk_start_s: float,
) -> dict:
    """The facts of a run (series s, fall time fell_t; NaN: no fall) as sim_downstep's JSON:
    distance, mean speed after the speed ramp, lowest pelvis, the downstep facts
    (`series.downstep_facts`) and the step lengths."""
    t = s.t
    fell = math.isfinite(fell_t)
    t0 = walk_start_s + abs(speed_mps) / 0.5 + 1.0  # after the speed ramp
    m = t >= t0
    speed = (
        float((s.com[m][-1, 0] - s.com[m][0, 0]) / (t[m][-1] - t[m][0]))
        if m.sum() > 2
        else math.nan
    )
    out = {
        'scenario': scenario,
        'height_m': height_m,
        'speed_cmd_mps': speed_mps,
        'at_s': at_s,
        'fell': fell,
        't_fall_s': fell_t if fell else None,
        't_end_s': float(t[-1]),
        'distance_m': float(s.pelvis[-1, 0] - s.pelvis[0, 0]),
        'mean_speed_mps': speed,
        'pelvis_z_min_m': float(s.pelvis[t >= walk_start_s, 2].min()),
    }
    if scenario != 'flat':
        out['downstep'] = series.downstep_facts(s, speed_mps)
    steps = series.step_lengths(s)
    out['step_lengths'] = [(round(tt, 3), round(u, 3), leg) for tt, u, leg in steps]
    return out


def one_line(r: dict) -> str:
    """The one-line result of a run from its facts (`summarise`)."""
    d = r.get('downstep') or {}
    event = (
        ''
        if r['scenario'] == 'flat'
        else f' {100 * r["height_m"]:.1f} cm, event {r["at_s"]:.2f} s,'
    )
    txt = (
        f'[{"FELL" if r["fell"] else "ok"}] {r["scenario"]}{event} at '
        f'{r["speed_cmd_mps"]:.2f} m/s: sim {r["t_end_s"]:.2f} s, '
        f'distance {r["distance_m"]:.2f} m, mean speed {r["mean_speed_mps"]:.3f} m/s'
    )
    if r['fell']:
        txt += f', fell at {r["t_fall_s"]:.2f} s'
    if r['scenario'] != 'flat':
        met = d.get('met')
        if not met:
            txt += '; section NOT MET'
        else:
            txt += (
                f'; met x {met["x_m"]:.3f} m (section [{d["x_start_m"]:.3f}, '
                f'{d["x_end_m"]:.3f}]) t {met["t_s"]:.2f} s, pelvis down '
                f'{100 * d.get("pelvis_drop_m", math.nan):.1f} cm, past '
                f'{d["distance_past_section_m"]:.2f} m'
            )
            det = d.get('detection')
            if det:
                txt += (
                    f', detected {1000 * det["dt_before_touchdown_s"]:.0f} ms before '
                    f'touchdown, depth est {100 * det["depth_estimate_final_m"]:.1f} cm'
                )
            pk, lp = d.get('grf_impact_peak'), d.get('grf_loading_peak')
            if pk:
                txt += f', impact {pk["fz_n"]:.0f} N'
            if lp:
                txt += f', loading {lp["fz_n"]:.0f} N'
    return txt
