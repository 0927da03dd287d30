"""The state mirror: downstep_msgs/CassieState as plain arrays (world frame, sim time).

One type for every reader of the robot state: the controller (every tick), the planner (200 Hz),
the one-process loop and the tools. The CDR codec and the simulator fill it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MODE_HELD = 0  # CassieState.MODE_HELD: the pelvis is held by the bridge [-]
MODE_RUNNING = 1  # CassieState.MODE_RUNNING: the robot is free [-]
MODE_DAMPING = 2  # CassieState.MODE_DAMPING: the bridge's safe mode [-]


@dataclass
class Observation:
    """One state tick (world frame, sim time). Mirrors CassieState."""

    t_s: float  # sim time [s]
    # nq generalized positions [m, rad, quaternion w x y z]
    qpos: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qvel: np.ndarray = field(default_factory=lambda: np.zeros(0))  # nv [m/s, rad/s]
    p_com_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    v_com_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m/s]
    p_left_foot_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    p_right_foot_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    contact: np.ndarray = field(default_factory=lambda: np.ones(2, dtype=bool))  # left, right
    tick: int = 0  # [-]
    mode: int = MODE_RUNNING  # CassieState.mode [-]
    # whole-body angular momentum about the CoM [kg m^2/s]; None: unknown
    l_com_in_world: np.ndarray | None = None

    def foot(self, leg: int) -> np.ndarray:
        """Foot capsule centre of leg 0 (left) or 1 (right) [m]."""
        return self.p_left_foot_in_world if leg == 0 else self.p_right_foot_in_world

    def in_contact(self, leg: int) -> bool:
        """Whether foot 0 (left) or 1 (right) touches the terrain."""
        return bool(self.contact[int(leg)])

    @property
    def running(self) -> bool:
        """The robot is free (MODE_RUNNING), not held or damped."""
        return int(self.mode) == MODE_RUNNING
