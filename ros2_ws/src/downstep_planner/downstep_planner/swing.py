"""The swing-foot profiles (paper Sec. IV-A): Bezier control points of x_sw, y_sw, z_sw.

The swing foot follows x_sw(s), y_sw(s), z_sw(s) with s = tau / t_ssp; time derivatives are
d/dt = (1 / t_ssp) d/ds. The curve algebra is downstep_common.bezier.
"""

from __future__ import annotations

from enum import IntEnum

from downstep_common.bezier import bezier_fit
import numpy as np


class SwingProfile(IntEnum):
    """Vertical swing profile (Sec. IV-A: own profiles for the steps after a downstep)."""

    NOMINAL = 0  # flat ground: apex `clearance` above the higher end
    DOWNSTEP = 1  # onto a known lower ground (planned n_ds = 0): long descent
    AFTER_DOWNSTEP = 2  # n_ds = 1: the other foot passes over the lowered section
    STEP_UP = 3  # n_ds = 2 (or any rise): from the lowered ground back up, late apex, extra margin


def swing_horizontal_ctrl(
    p0: float, pf: float, profile: SwingProfile = SwingProfile.NOMINAL
) -> np.ndarray:
    """Quintic [p0, p0, p0, pf, pf, pf]: zero velocity and acceleration at both ends.

    STEP_UP: sextic [p0, p0, p0, p0, pf, pf, pf] (zero velocity, acceleration and jerk at
    lift-off): the foot first rises and moves forward late (7 % of the way at s = 0.3 against
    16 % for the quintic), so that a foot standing next to the riser of a
    one-step section does not catch its toe on the corner when it steps back up.
    """
    if profile == SwingProfile.STEP_UP:
        return np.array([p0, p0, p0, p0, pf, pf, pf], dtype=float)
    return np.array([p0, p0, p0, pf, pf, pf], dtype=float)


def swing_vertical_ctrl(
    z0_m: float,
    zf_m: float,
    t_ssp_s: float,
    clearance_m: float,
    v_touchdown_mps: float = 0.0,
    profile: SwingProfile = SwingProfile.NOMINAL,
    step_up_margin_m: float = 0.03,
    z_base_m: float | None = None,
) -> np.ndarray:
    """Quintic z: z(0)=z0, z'(0)=0, apex z_a with z'=0 at s_a, z(1)=zf, zdot(1)=-v_td.

    The apex heights below are measured from min(z0, z_base_m) when z_base_m is given: the
    lift-off height over the ground the foot stood on (a foot that has already risen when the
    step is planned, e.g. after an early lift-off in the DSP, must not raise the apex with it).

    v_touchdown_mps >= 0 is the downward speed at touchdown [m/s]. Profile choices:
    NOMINAL s_a = 0.5, z_a = max(z0, zf) + clearance; DOWNSTEP s_a = 0.45, z_a = z0 + clearance
    (a long descent to the lower ground that stays above the lift-off level until s ~ 0.75, when
    the foot is ~90 % of the way, past the edge); AFTER_DOWNSTEP s_a = 0.5, z_a = max +
    clearance + step_up_margin / 2 (the other foot passes over the edge with the CoM lowered);
    STEP_UP s_a = 0.6, z_a = max + clearance + step_up_margin (with the late horizontal
    profile of `swing_horizontal_ctrl`: up first, then forward).
    """
    if not t_ssp_s > 0.0:
        raise ValueError(f't_ssp_s must be > 0, got {t_ssp_s}')
    base = z0_m if z_base_m is None else min(z0_m, z_base_m)
    top = max(base, zf_m)
    if profile == SwingProfile.DOWNSTEP:
        s_a, z_a = 0.45, base + clearance_m
    elif profile == SwingProfile.AFTER_DOWNSTEP:
        s_a, z_a = 0.5, top + clearance_m + 0.5 * step_up_margin_m
    elif profile == SwingProfile.STEP_UP:
        s_a, z_a = 0.6, top + clearance_m + step_up_margin_m
    else:
        s_a, z_a = 0.5, top + clearance_m
    dz_ds_end = -v_touchdown_mps * t_ssp_s
    return bezier_fit(
        5,
        [
            (0.0, 0, z0_m),
            (0.0, 1, 0.0),
            (s_a, 0, z_a),
            (s_a, 1, 0.0),
            (1.0, 0, zf_m),
            (1.0, 1, dz_ds_end),
        ],
    )


def descent_ctrl(
    z_now_m: float,
    vz_now_mps: float,
    descent_speed_mps: float,
    t_window_s: float,
    t_blend_s: float = 0.05,
) -> np.ndarray:
    """Quintic z over a window T from (z, vz) now into a steady descent at `descent_speed_mps`.

    Used when the swing foot has not touched down at the end of the SSP (late touchdown or an
    unplanned downstep): the foot keeps going down below the expected ground instead of stopping.
    Constraints (s = tau / T): z(0) = z_now, zdot(0) = vz_now, zddot(0) = 0; at s = 1 the foot is
    where a blend over t_blend_s followed by the steady descent would be, with zdot = -speed and
    zddot = 0.
    """
    T = t_window_s
    if not T > 0.0:
        raise ValueError(f't_window_s must be > 0, got {T}')
    v_end = -abs(descent_speed_mps)
    tb = min(t_blend_s, T)
    z_end = z_now_m + 0.5 * (vz_now_mps + v_end) * tb + v_end * (T - tb)
    return bezier_fit(
        5,
        [
            (0.0, 0, z_now_m),
            (0.0, 1, vz_now_mps * T),
            (0.0, 2, 0.0),
            (1.0, 0, z_end),
            (1.0, 1, v_end * T),
            (1.0, 2, 0.0),
        ],
    )


def anchor_ctrl(dz_m: float, dvz_mps: float, daz_mps2: float, t_window_s: float) -> np.ndarray:
    """Quintic offset of the touchdown re-anchoring (README, "Re-anchoring at the unplanned
    touchdown") over a window T: (e, de/dt, d2e/dt2) = (dz, dvz, daz) at s = 0 and (0, 0, 0)
    at s = 1, s = tau / T."""
    T = t_window_s
    if not T > 0.0:
        raise ValueError(f't_window_s must be > 0, got {T}')
    return bezier_fit(
        5,
        [
            (0.0, 0, dz_m),
            (0.0, 1, dvz_mps * T),
            (0.0, 2, daz_mps2 * T * T),
            (1.0, 0, 0.0),
            (1.0, 1, 0.0),
            (1.0, 2, 0.0),
        ],
    )


def chase_ctrl(p_m: float, v_mps: float, tau_s: float, t_window_s: float) -> np.ndarray:
    """Linear (degree 1) horizontal swing of a late-touchdown extension: the re-planned target
    p and its rate v, as a curve over the window [0, T] of the step clock that passes p at tau
    with slope v (control points [p - v tau, p + v (T - tau)]).

    The swing task then drives the foot toward where the target is, at the target's speed
    (README, "Late touchdown"); a curve that ends at rest on the target (the quintic reach before)
    commands a deceleration while the foot is still 5-10 cm behind a target that moves at
    1-2 m/s.
    """
    if not t_window_s > 0.0:
        raise ValueError(f't_window_s must be > 0, got {t_window_s}')
    return np.array([p_m - v_mps * tau_s, p_m + v_mps * (t_window_s - tau_s)], dtype=float)
