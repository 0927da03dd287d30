"""The reference contract on the wire: StepReference <-> downstep_msgs/PlannerReference, and the
stamp <-> seconds conversions (message types only, no rclpy)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from downstep_msgs.msg import PlannerReference
import numpy as np

from downstep_common.reference import MODE_STAND, StepReference
from downstep_common.reference_sample import Leg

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
