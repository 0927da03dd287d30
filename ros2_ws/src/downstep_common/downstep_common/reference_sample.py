"""The contract between planner and controller: desired outputs at one instant (pure Python).

The planner publishes trajectory parameters per step (downstep_msgs/PlannerReference, mirrored
by `downstep_common.reference.StepReference`); the controller evaluates them every 2 kHz tick
into a `ReferenceSample`, the desired values and derivatives of the paper's outputs y^d
(Sec. IV-A) and the desired vertical GRFs F^d of the force embedding (Sec. IV-B).
Frames: world. Time: float seconds of sim time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class Domain(IntEnum):
    """Contact domain of the time-based switching (values match ControllerStatus.DOMAIN_*)."""

    STAND = 0  # both feet down, CoM held over the support (start-up)
    SSP = 1  # single support on `stance_leg`
    DSP = 2  # double support, weight moving from `stance_leg` to the other foot


class Leg(IntEnum):
    """Leg index (values match PlannerReference.LEG_*)."""

    LEFT = 0
    RIGHT = 1

    @property
    def other(self) -> Leg:
        return Leg(1 - self)

    @property
    def side(self) -> str:
        return ('left', 'right')[self]


def _zeros3() -> np.ndarray:
    return np.zeros(3)


@dataclass
class ReferenceSample:
    """Desired outputs and their first two time derivatives at sim time `t_s`."""

    t_s: float = 0.0  # sim time [s]
    domain: Domain = Domain.STAND
    stance_leg: Leg = Leg.LEFT
    phase: float = 0.0  # progress through the current domain, 0..1 [-]

    # z_com^d and derivatives, world frame [m, m/s, m/s^2]
    z_com: float = 0.0
    dz_com: float = 0.0
    ddz_com: float = 0.0

    # Horizontal CoM target, used only in STAND (CoM over the support) [m]
    xy_com: np.ndarray = field(default_factory=lambda: np.zeros(2))

    # Swing foot position and derivatives, world frame [m, m/s, m/s^2] (SSP only)
    p_swing: np.ndarray = field(default_factory=_zeros3)
    v_swing: np.ndarray = field(default_factory=_zeros3)
    a_swing: np.ndarray = field(default_factory=_zeros3)

    # Pelvis roll, pitch (desired 0) and the heading for pelvis, stance and swing hip yaw [rad]
    pelvis_roll: float = 0.0
    pelvis_pitch: float = 0.0
    heading: float = 0.0
    swing_foot_pitch: float = 0.0  # alpha_sw, foot pitch relative to level ground [rad]

    # Desired vertical GRF per leg for the force embedding [N]; NaN = no band on that leg
    grf_z: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))

    # Expected ground height under the swing foot [m]
    ground_height: float = 0.0
