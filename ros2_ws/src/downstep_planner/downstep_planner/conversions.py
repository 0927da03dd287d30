"""The only module of the planner that knows messages: StepReference <-> PlannerReference,
CassieState -> PlannerObservation, DownstepEvent -> announce arguments."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from downstep_msgs.msg import CassieState, DownstepEvent, PlannerReference
import numpy as np

from downstep_planner.planner import PlannerObservation
from downstep_planner.reference import MODE_STAND, StepReference
from downstep_planner.reference_sample import Leg

_ARRAYS = (
    'swing_bezier_x',
    'swing_bezier_y',
    'swing_bezier_z',
    'knot_tau',
    'z_com',
    'dz_com',
    'grf_stance',
    'dgrf_stance',
    'grf_swing',
    'dgrf_swing',
)
_SCALARS = (
    't_step_start',
    't_ssp',
    't_dsp',
    'heading',
    'velocity_x',
    'velocity_y',
    'ground_height',
    'slope',
    'downstep_depth',
)


def seconds(stamp: Time) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_from_seconds(t_s: float) -> Time:
    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def to_msg(ref: StepReference, frame_id: str = 'world') -> PlannerReference:
    """PlannerReference of a StepReference. MODE_STAND: the CoM-xy Bezier goes in
    swing_bezier_x / swing_bezier_y and swing_bezier_z is empty."""
    m = PlannerReference()
    m.header.stamp = stamp_from_seconds(ref.stamp)
    m.header.frame_id = frame_id
    m.step_index = int(ref.step_index)
    m.stance_leg = int(ref.stance_leg)
    m.mode = int(ref.mode)
    for name in _SCALARS:
        setattr(m, name, float(getattr(ref, name)))
    for name in _ARRAYS:
        setattr(m, name, [float(v) for v in getattr(ref, name)])
    if ref.mode == MODE_STAND:
        xy = np.asarray(ref.p_com_xy_stand, dtype=float).reshape(-1, 2)
        m.swing_bezier_x = [float(v) for v in xy[:, 0]]
        m.swing_bezier_y = [float(v) for v in xy[:, 1]]
        m.swing_bezier_z = []
    m.downstep_status = int(ref.downstep_status)
    m.steps_since_downstep = int(ref.steps_since_downstep)
    return m


def from_msg(m: PlannerReference) -> StepReference:
    """StepReference of a PlannerReference (for the controller)."""
    kw = {name: float(getattr(m, name)) for name in _SCALARS}
    for name in _ARRAYS:
        kw[name] = np.asarray(getattr(m, name), dtype=float)
    ref = StepReference(
        stamp=seconds(m.header.stamp),
        step_index=int(m.step_index),
        stance_leg=Leg(int(m.stance_leg)),
        mode=int(m.mode),
        downstep_status=int(m.downstep_status),
        steps_since_downstep=int(m.steps_since_downstep),
        **kw,
    )
    if ref.mode == MODE_STAND:
        ref.p_com_xy_stand = np.column_stack([kw['swing_bezier_x'], kw['swing_bezier_y']])
        ref.swing_bezier_x = ref.swing_bezier_y = np.zeros(0)
    return ref


def _vec(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z], dtype=float)


def obs_from_state(m: CassieState) -> PlannerObservation:
    """PlannerObservation of a CassieState (world frame, sim time)."""
    return PlannerObservation(
        t_s=seconds(m.header.stamp),
        p_com_in_world=_vec(m.com_position),
        v_com_in_world=_vec(m.com_velocity),
        p_left_foot_in_world=_vec(m.left_foot_position),
        p_right_foot_in_world=_vec(m.right_foot_position),
        left_contact=bool(m.left_contact),
        right_contact=bool(m.right_contact),
        running=int(m.mode) == CassieState.MODE_RUNNING,
        l_com_in_world=_vec(m.angular_momentum),
    )


def announce_args(m: DownstepEvent) -> tuple[float, float, float] | None:
    """(depth, x_start, length) of a planned event, None for other kinds or bad numbers."""
    if int(m.kind) != DownstepEvent.KIND_PLANNED:
        return None
    depth, x0, length = float(m.depth), float(m.x_start), float(m.length)
    if not (depth > 0.0 and math.isfinite(x0)):
        return None
    return depth, x0, length
