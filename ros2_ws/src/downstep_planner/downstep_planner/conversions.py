"""The planner's message conversions: CassieState -> Observation, DownstepEvent -> announce
arguments (the reference itself goes through downstep_common.reference_msg)."""

from __future__ import annotations

import math

from downstep_common.reference_msg import seconds
from downstep_common.state import Observation
from downstep_msgs.msg import CassieState, DownstepEvent
import numpy as np


def _vec(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z], dtype=float)


def obs_from_state(m: CassieState) -> Observation:
    """The planner's Observation of a CassieState (world frame, sim time)."""
    return Observation(
        t_s=seconds(m.header.stamp),
        p_com_in_world=_vec(m.com_position),
        v_com_in_world=_vec(m.com_velocity),
        p_left_foot_in_world=_vec(m.left_foot_position),
        p_right_foot_in_world=_vec(m.right_foot_position),
        contact=np.array([bool(m.left_contact), bool(m.right_contact)]),
        tick=int(m.tick),
        mode=int(m.mode),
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
