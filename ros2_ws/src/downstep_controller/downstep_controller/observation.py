"""What the controller sees each tick: downstep_msgs/CassieState as plain arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Observation:
    """One state tick (world frame, sim time). Mirrors CassieState; built by conversions/bridge."""

    t_s: float  # sim time [s]
    qpos: np.ndarray  # nq generalized positions [m, rad, quaternion w x y z]
    qvel: np.ndarray  # nv generalized velocities [m/s, rad/s]
    p_com_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    v_com_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m/s]
    p_left_foot_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    p_right_foot_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    contact: np.ndarray = field(default_factory=lambda: np.ones(2, dtype=bool))  # left, right
    tick: int = 0  # [-]

    def foot(self, leg: int) -> np.ndarray:
        """Foot capsule centre of leg 0 (left) or 1 (right) [m]."""
        return self.p_left_foot_in_world if leg == 0 else self.p_right_foot_in_world
