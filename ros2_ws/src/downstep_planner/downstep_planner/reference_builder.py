"""Building the published StepReference: STAND references and a step's WALK reference.

A WALK reference carries the swing foot as Bezier control points (swing.py: paper Sec. III-B,
the swing trajectory x_sw(t), y_sw(t), z_sw(t)) and z_com^d, F^d as C1 Hermite knots
(vertical.py); downstep_common.reference evaluates it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from downstep_common.reference import MODE_STAND, MODE_WALK, StepReference, evaluate
from downstep_common.reference_sample import Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner.params import PlannerParams
from downstep_planner.swing import (
    chase_ctrl,
    descent_ctrl,
    swing_horizontal_ctrl,
    swing_vertical_ctrl,
)

if TYPE_CHECKING:
    from downstep_planner.stepping import Step


def stand_reference(
    obs: Observation,
    p: PlannerParams,
    z_ground0_m: float,
    t_walk_s: float,
    previous: StepReference | None,
    shift: bool,
) -> StepReference:
    """STAND references (both feet down, C1 knots).

    hold (shift=False): z_com ramps from its measured value to the walking height over
    t_stand_ramp_s, CoM xy target over the middle of the feet, each foot m g / 2.
    shift (published t_stand_shift_s before walking at t_walk_s): the CoM xy target moves
    (quintic) by stand_shift_m towards the first stance foot and, over the last
    t_weight_shift_s, the GRF moves onto that foot, so that the first SSP starts near the
    H-LIP's P2 orbit; z_com starts from the `previous` reference's value now.
    """
    t0 = obs.t_s
    stance = Leg.LEFT if p.first_stance_leg == 'left' else Leg.RIGHT
    mid = 0.5 * (obs.p_left_foot_in_world[:2] + obs.p_right_foot_in_world[:2])
    z1 = z_ground0_m + p.z_com_m
    W = p.mass_kg * p.g_mps2
    if not shift:
        z0 = float(obs.p_com_in_world[2])
        knots = np.array([0.0, p.t_stand_ramp_s])
        z, gs, gw = np.array([z0, z1]), np.full(2, W / 2), np.full(2, W / 2)
        ctrl, t_ssp = np.array([mid]), p.t_stand_ramp_s
    else:
        to_stance = obs.foot(stance)[:2] - mid
        d = min(p.stand_shift_m, float(np.linalg.norm(to_stance)))
        shifted = mid + to_stance / max(1e-9, float(np.linalg.norm(to_stance))) * d
        D = max(1e-3, t_walk_s - t0)
        t_w0 = max(0.0, D - p.t_weight_shift_s)
        knots = np.array([0.0, t_w0, D]) if t_w0 > 0.0 else np.array([0.0, D])
        n = len(knots)
        z_now = evaluate(previous, t0).z_com if previous else z1
        z = np.array([z_now] + [z1] * (n - 1))
        gs = np.array([W / 2] * (n - 1) + [W])
        gw = np.array([W / 2] * (n - 1) + [0.0])
        ctrl, t_ssp = np.array([mid, mid, mid, shifted, shifted, shifted]), D
    ref = StepReference(
        stamp=t0,
        step_index=0,
        stance_leg=stance,
        mode=MODE_STAND,
        t_step_start=t0,
        t_ssp=t_ssp,
        t_dsp=p.t_dsp_s,
        knot_tau=knots,
        z_com=z,
        dz_com=np.zeros(len(knots)),
        grf_stance=gs,
        dgrf_stance=np.zeros(len(knots)),
        grf_swing=gw,
        dgrf_swing=np.zeros(len(knots)),
        heading=p.heading_rad,
        ground_height=z_ground0_m,
        p_com_xy_stand=np.asarray(ctrl, dtype=float),
    )
    ref.validate()
    return ref


def reference_window(step: Step, p: PlannerParams) -> tuple[float, float]:
    """(t_step_start, t_ssp) of the step's reference: its own, or, while extending (late
    touchdown), re-based at the extension start: a descent window of max_extension_s (the
    SSP that happened once touched)."""
    if step.extending:
        t0 = step.ext_start
        return t0, (max(1e-3, step.t_touch - t0) if step.touched else p.max_extension_s)
    return step.t_start, step.t_ssp


def swing_ctrl(
    step: Step, t: float, p: PlannerParams, z_base_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bezier control points (x, y, z) of the swing foot over the reference's SSP.

    Nominal: lift-off to target (swing.swing_horizontal_ctrl, swing.swing_vertical_ctrl over
    the ground z_base_m + foot_height_m under the lift-off point). Extending: the foot
    descends at descent_speed_mps (swing.descent_ctrl) and the horizontal target is chased
    at its own rate (swing.chase_ctrl); once touched, held at the target."""
    t0, t_ssp_ref = reference_window(step, p)
    if step.extending:
        cz = descent_ctrl(
            step.ext_z0,
            step.ext_vz0,
            p.descent_speed_mps,
            p.max_extension_s,
            p.descent_blend_s,
        )
        if step.touched:  # keep the curve's shape over the (shorter) SSP that happened
            cz = descent_ctrl(
                step.ext_z0, step.ext_vz0, p.descent_speed_mps, t_ssp_ref, p.descent_blend_s
            )
        if step.touched:
            cx = np.array([step.p_target[0]])
            cy = np.array([step.p_target[1]])
        else:  # chase the re-planned target: its position now and its rate
            tau = t - t0
            cx, cy = (
                chase_ctrl(step.p_target[i], step.target_rate[i], tau, t_ssp_ref) for i in (0, 1)
            )
        return cx, cy, cz
    cx = swing_horizontal_ctrl(step.p_liftoff[0], step.p_target[0], step.profile)
    cy = swing_horizontal_ctrl(step.p_liftoff[1], step.p_target[1], step.profile)
    cz = swing_vertical_ctrl(
        step.p_liftoff[2],
        step.p_target[2],
        step.t_ssp,
        p.swing_clearance_m,
        p.v_touchdown_mps,
        step.profile,
        p.step_up_margin_m,
        z_base_m=z_base_m + p.foot_height_m,
    )
    return cx, cy, cz


def step_reference(
    step: Step,
    t: float,
    p: PlannerParams,
    swing: tuple[np.ndarray, np.ndarray, np.ndarray],
    knots: np.ndarray,
    vertical: np.ndarray,
    v_cmd: tuple[float, float],
) -> StepReference:
    """The WALK StepReference of a step as planned at time t: the swing control points,
    the vertical knots and their six channels (vertical.vertical_knots), the commanded
    velocity at the SSP end."""
    t0, t_ssp_ref = reference_window(step, p)
    cx, cy, cz = swing
    z, dz, gs, dgs, gw, dgw = (vertical[:, i].copy() for i in range(6))
    ref = StepReference(
        stamp=t,
        step_index=step.index,
        stance_leg=step.stance,
        mode=MODE_WALK,
        t_step_start=t0,
        t_ssp=t_ssp_ref,
        t_dsp=step.t_dsp,
        swing_bezier_x=cx,
        swing_bezier_y=cy,
        swing_bezier_z=cz,
        knot_tau=knots,
        z_com=z,
        dz_com=dz,
        grf_stance=gs,
        dgrf_stance=dgs,
        grf_swing=gw,
        dgrf_swing=dgw,
        heading=p.heading_rad,
        velocity_x=v_cmd[0],
        velocity_y=v_cmd[1],
        ground_height=step.z_ground_target,
        slope=step.slope_rad,
        downstep_status=step.downstep_status,
        downstep_depth=step.depth_m,
        steps_since_downstep=step.n_ds,
    )
    ref.validate()
    return ref
