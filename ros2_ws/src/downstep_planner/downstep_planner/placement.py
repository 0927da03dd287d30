"""The H-LIP placement law: where the swing foot lands (paper Sec. III-B, IV-A).

u = u^H-LIP + K (x - x^H-LIP) per axis in the heading frame (paper Eq. hlip_stepping), x the
pre-impact state predicted from the measured CoM by the H-LIP flow (paper Eq.
HLIP_propagation); the P1 orbit in the sagittal plane, P2 in the coronal plane. Pure functions
of (step, episode, observation, params, PlacementState); PlacementState is what the law keeps
between steps (the H-LIP per timing, the SSP estimate, the outer speed integral).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import TYPE_CHECKING

from downstep_common.reference import DOWNSTEP_DETECTED, DOWNSTEP_NONE, DOWNSTEP_PLANNED
from downstep_common.reference_sample import Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner.hlip import Hlip, slope_from_depth, ssp_transition
from downstep_planner.params import PlannerParams
from downstep_planner.swing import SwingProfile
from downstep_planner.terrain_belief import TerrainBelief

if TYPE_CHECKING:
    from downstep_planner.episodes import Episode
    from downstep_planner.stepping import Step


def rot(heading_rad: float) -> np.ndarray:
    """R_heading_to_world (2 x 2)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return np.array([[c, -s], [s, c]])


@dataclass
class PlacementState:
    """What the placement law keeps between steps."""

    hlip_nominal: Hlip  # the H-LIP of the nominal durations
    t_walk_s: float  # effective walking start (the command ramps from it) [s]
    t_ssp_est_s: float  # running estimate of the nominal steps' actual SSP [s]
    dvx_mps: float = 0.0  # outer speed correction added to the P1 orbit speed [m/s]
    td_hist: list = field(default_factory=list)  # (t, CoM xy) at the last nominal touchdowns
    prev_step_size_m: float = 0.0  # sagittal size of the last completed step [m]
    hlips: dict = field(default_factory=dict)  # (T_SSP, T_DSP) -> Hlip

    @classmethod
    def initial(cls, p: PlannerParams) -> PlacementState:
        hl = Hlip(p.z_com_m, p.t_ssp_s, p.t_dsp_s, p.g_mps2)
        return cls(hl, p.t_walk_start_s, p.t_ssp_s, hlips={(p.t_ssp_s, p.t_dsp_s): hl})


def is_nominal(step: Step) -> bool:
    """A flat-ground step with the nominal timing (no downstep role)."""
    return step.n_ds < 0 and step.downstep_status == DOWNSTEP_NONE


def command_velocity(t: float, t_walk_s: float, p: PlannerParams) -> tuple[float, float]:
    """Commanded (vx, vy) in the heading frame, ramped up from 0 at the walking start."""
    ramp = max(0.0, t - t_walk_s) * p.accel_mps2
    vx = math.copysign(min(abs(p.vx_mps), ramp), p.vx_mps)
    vy = math.copysign(min(abs(p.vy_mps), ramp), p.vy_mps)
    return vx, vy


def expected_t_ssp(step: Step, p: PlannerParams, t_ssp_est_s: float) -> float:
    """The SSP duration the H-LIP predicts with [s].

    A touched or extending step: its own (the impact has happened / is "now"). A nominal
    step not yet touched down: the running estimate of the actual SSP of nominal steps
    (`measure_step`), so that the pre-impact state is predicted at the expected touchdown
    and (A, B, K_db, orbits) are those of the step durations that actually happen. Any
    other step (downstep timing): its planned T_SSP.
    """
    if step.touched or step.extending or not is_nominal(step):
        return step.t_ssp
    if abs(step.t_ssp - p.t_ssp_s) > 1e-9:
        return step.t_ssp
    return t_ssp_est_s


def hlip_for(step: Step, p: PlannerParams, st: PlacementState) -> Hlip:
    """The H-LIP of the step's expected durations (`expected_t_ssp`, its T_DSP), cached."""
    key = (round(expected_t_ssp(step, p, st.t_ssp_est_s), 4), round(step.t_dsp, 4))
    h = st.hlips.get(key)
    if h is None:
        h = Hlip(p.z_com_m, max(0.05, key[0]), max(0.0, key[1]), p.g_mps2)
        if len(st.hlips) > 64:
            st.hlips.clear()
        st.hlips[key] = h
    return h


def velocity_gain_scale(v_cmd_mps: float, p: PlannerParams) -> float:
    """s of K = K_db diag(1, s): 1 up to gain_schedule_slow_mps of |commanded speed|, then
    linear down to velocity_gain_scale_fast at gain_schedule_fast_mps, constant beyond."""
    return float(
        np.interp(
            abs(v_cmd_mps),
            [p.gain_schedule_slow_mps, p.gain_schedule_fast_mps],
            [1.0, p.velocity_gain_scale_fast],
        )
    )


def feedback_gain(
    step: Step,
    hl: Hlip,
    hl_nominal: Hlip,
    p: PlannerParams,
    vx_cmd_mps: float,
    sagittal: bool = True,
) -> np.ndarray:
    """The feedback gain K of u = u^H-LIP + K (x - x^H-LIP) (paper Eq. hlip_stepping).

    `deadbeat_gain_model` 'expected': K_db of `hl` (the H-LIP of the expected durations).
    'nominal': the nominal H-LIP's K_db acting on the state carried on to the nominal SSP
    end, K = K_db,nominal e^{A_SSP (T_SSP - T_expected)}; the feedback is then the one of
    the planner without the estimate (its stability margins on the robot), while the orbit
    (x^H-LIP, u^H-LIP) and the prediction are those of the expected durations, so the fixed
    point (the speed) is unbiased. Equal to hl.K_db when T_expected = T_SSP.

    The sagittal K is then scaled by the speed schedule `velocity_gain_scale` of the commanded
    speed vx_cmd_mps at the step's SSP end (README, "Gain schedule"); the coronal K (P2) by
    `coronal_gain_scale`, both components (README, "Coronal gain").
    """
    if sagittal:
        scale = np.array([1.0, velocity_gain_scale(vx_cmd_mps, p)])
    else:
        scale = np.full(2, p.coronal_gain_scale)
    if p.deadbeat_gain_model == 'expected' or not is_nominal(step):
        return hl.K_db * scale
    dt = p.t_ssp_s - hl.t_ssp_s
    if abs(dt) < 1e-9:
        return hl_nominal.K_db * scale
    return (hl_nominal.K_db @ ssp_transition(hl_nominal.lam, dt)) * scale


def hlip_velocity(
    step: Step, obs: Observation, ep: Episode | None, p: PlannerParams
) -> np.ndarray:
    """The velocity (world x, y) of the H-LIP state in the SSP of `step` [m/s].

    'angular_momentum' (`hlip_velocity`): v = (L_y, -L_x) / (m z0), with L = L_com + m (c -
    p_c) x v_com the angular momentum about the stance contact point p_c (the foot point
    `foot_height_m` lower); for the LIP, L = m z0 v_com, and unlike the CoM velocity it
    changes only by the gravity torque m g (c - p_c) (the ALIP of Gong and Grizzle), so the
    swing leg's motion (the CoM velocity swings +-0.1-0.2 m/s with it) does not enter the
    prediction. 'com', or no angular momentum observed: the CoM velocity (the paper). The
    steps of a detected unplanned episode (`ep`) use `hlip_velocity_unplanned` unless 'same'.
    """
    v = np.asarray(obs.v_com_in_world, dtype=float)
    L = obs.l_com_in_world
    mode = p.hlip_velocity
    if (
        p.hlip_velocity_unplanned != 'same'
        and ep is not None
        and ep.covers(step.index)
        and not ep.planned
        and math.isfinite(ep.t_detect)
    ):
        mode = p.hlip_velocity_unplanned
    if mode == 'com' or L is None or not np.all(np.isfinite(L)):
        return v[:2].copy()
    m, z0 = p.mass_kg, p.z_com_m
    r = np.asarray(obs.p_com_in_world, dtype=float) - step.p_stance
    r[2] += p.foot_height_m
    Lc = np.asarray(L, dtype=float) + m * np.cross(r, v)
    return np.array([Lc[1], -Lc[0]]) / (m * z0)


def predicted_pre_impact(
    step: Step, obs: Observation, ep: Episode | None, p: PlannerParams, st: PlacementState
) -> np.ndarray:
    """H-LIP prediction (paper Eq. HLIP_propagation) of [[p_x, v_x], [p_y, v_y]] (heading
    frame) at the SSP end (in the SSP the velocity is `hlip_velocity`; before it, in the DSP,
    the CoM velocity)."""
    R = rot(p.heading_rad)
    rel = R.T @ (np.asarray(obs.p_com_in_world[:2]) - step.p_stance[:2])
    t = obs.t_s
    if t < step.t_start:  # the DSP before this step: constant velocity
        vel = R.T @ np.asarray(obs.v_com_in_world[:2])
        rel = rel + vel * (step.t_start - t)
        t_rem = expected_t_ssp(step, p, st.t_ssp_est_s)
    else:
        vel = R.T @ hlip_velocity(step, obs, ep, p)
        t_rem = max(0.0, step.t_start + expected_t_ssp(step, p, st.t_ssp_est_s) - t)
    hl = hlip_for(step, p, st)
    return np.array([hl.predict_pre_impact([rel[i], vel[i]], t_rem) for i in (0, 1)])


def target_xy(
    step: Step, obs: Observation, ep: Episode | None, p: PlannerParams, st: PlacementState
) -> tuple[np.ndarray, bool]:
    """The swing target (world x, y) of `step`: u = u^H-LIP + K (x - x^H-LIP) per axis (paper
    Eq. hlip_stepping; P1 sagittal with the outer speed correction on nominal steps, P2
    coronal), clipped to `max_step_x_m` and [min_width_m, max_width_m]. A nominal step whose
    H-LIP step exceeds max_step_x_m (push / speed surge: the CoM travels v T_DSP in the DSP,
    which a capped step cannot make up) gets the DSP `t_dsp_saturated_s` (latched until its
    touchdown) and is placed with the H-LIP of that timing; the bool says it saturated now."""
    saturated_now = False
    while True:
        # (while extending, the SSP end has passed: the prediction is "impact now")
        x_pre = predicted_pre_impact(step, obs, ep, p, st)
        hl = hlip_for(step, p, st)
        vx, vy = command_velocity(step.t_ssp_end, st.t_walk_s, p)
        o1 = hl.orbit_p1(vx + st.dvx_mps if is_nominal(step) else vx)
        K = feedback_gain(step, hl, st.hlip_nominal, p, vx)
        K_y = feedback_gain(step, hl, st.hlip_nominal, p, vx, sagittal=False)
        ux = hl.step_size(x_pre[0], o1.x_pre, o1.u_m, K)
        t_dsp_sat = min(p.t_dsp_saturated_s, p.t_dsp_s)
        if (
            is_nominal(step)
            and not step.touched
            and not step.saturated
            and t_dsp_sat < step.t_dsp
            and abs(ux) > p.max_step_x_m
        ):
            step.t_dsp = t_dsp_sat
            step.saturated = True
            saturated_now = True
            continue
        break
    ux = float(np.clip(ux, -p.max_step_x_m, p.max_step_x_m))
    o2 = hl.orbit_p2(vy, p.step_width_m)
    if step.stance == Leg.RIGHT:  # the left foot lands: u = y_left - y_right > 0
        uy = hl.step_size(x_pre[1], o2.x_pre_stance_right, o2.u_left_m, K_y)
        uy = float(np.clip(uy, p.min_width_m, p.max_width_m))
    else:
        uy = hl.step_size(x_pre[1], o2.x_pre_stance_left, o2.u_right_m, K_y)
        uy = float(np.clip(uy, -p.max_width_m, -p.min_width_m))
    return step.p_stance[:2] + rot(p.heading_rad) @ np.array([ux, uy]), saturated_now


def measure_step(
    cur: Step, obs: Observation, ep: Episode | None, p: PlannerParams, st: PlacementState
) -> None:
    """At a touchdown: update the SSP estimate and the bounded outer speed integral.

    SSP estimate: T_est += g (T_measured - T_est) over nominal steps (index >= 1), T_measured
    clipped to [early_touchdown_min_phase T_SSP, T_SSP + max_extension_s].
    Speed loop: v_2step = CoM displacement along the heading between the touchdowns of
    steps k-2 and k over their time (one full gait cycle, insensitive to a period-2
    oscillation); after the command ramp, dv += k_i (v_cmd - v_2step), |dv| <= bound.
    Model differences that the H-LIP does not capture (the w of x_{k+1} = A x_k + B u_k +
    w: non-constant height, CoM velocity not constant in the DSP, foot placement errors)
    shift the speed of the closed loop; the integral removes that bias.
    """
    if not is_nominal(cur) or cur.index < 1 or ep is not None or cur.saturated:
        st.td_hist.clear()
        return
    t_meas = float(
        np.clip(
            obs.t_s - cur.t_start,
            p.early_touchdown_min_phase * p.t_ssp_s,
            p.t_ssp_s + p.max_extension_s,
        )
    )
    st.t_ssp_est_s += p.t_ssp_estimate_gain * (t_meas - st.t_ssp_est_s)
    st.td_hist = (
        st.td_hist + [(obs.t_s, np.asarray(obs.p_com_in_world[:2], dtype=float).copy())]
    )[-3:]
    if len(st.td_hist) < 3 or p.speed_integral_gain <= 0.0:
        return
    (t0, c0), _, (t2, c2) = st.td_hist
    vx_cmd = command_velocity(t0, st.t_walk_s, p)[0]
    if vx_cmd != p.vx_mps or t2 - t0 <= 0.0:
        return  # still ramping
    v_meas = float((rot(p.heading_rad).T @ (c2 - c0))[0]) / (t2 - t0)
    b = p.speed_correction_max_mps
    st.dvx_mps = float(np.clip(st.dvx_mps + p.speed_integral_gain * (vx_cmd - v_meas), -b, b))


def set_ground_target(step: Step, terrain: TerrainBelief, p: PlannerParams, prev_step_m: float):
    """The vertical part of the swing target: the expected ground under it (terrain belief;
    a detected depth is kept), the swing profile (rise vs the ground under the lift-off point)
    and the slope theta (paper Sec. III-B: theta = atan(depth / step size), the planned
    downstep step with the PREVIOUS step size `prev_step_m` and the known depth)."""
    # the ground under the lift-off point from the terrain model (the measured foot may
    # already be rising when the step starts: on flat ground 1-3 cm, which made the step
    # a DOWNSTEP profile); the lower of the two when the foot stands on an edge
    z_lift = min(step.p_liftoff[2] - p.foot_height_m, terrain.ground_at(step.p_liftoff[0]))
    z_ground = terrain.ground_at(step.p_target[0])
    if step.downstep_status == DOWNSTEP_DETECTED and step.n_ds == 0:
        z_ground = min(z_ground, step.z_ground_target)  # keep the measured depth
    step.z_ground_target = z_ground
    step.p_target[2] = z_ground + p.foot_height_m
    rise = z_ground - z_lift
    if rise < -0.01:
        step.profile = SwingProfile.DOWNSTEP
    elif rise > 0.01:
        step.profile = SwingProfile.STEP_UP
    elif step.n_ds == 1:
        step.profile = SwingProfile.AFTER_DOWNSTEP
    else:
        step.profile = SwingProfile.NOMINAL
    if abs(rise) > 0.01:
        if step.n_ds == 0 and step.downstep_status == DOWNSTEP_PLANNED:
            u = prev_step_m if prev_step_m > 0 else p.vx_mps * (p.t_ssp_s + p.t_dsp_s)
        else:
            u = float(np.hypot(*(step.p_target[:2] - step.p_stance[:2])))
        step.slope_rad = slope_from_depth(-rise, u)
    else:
        step.slope_rad = 0.0
