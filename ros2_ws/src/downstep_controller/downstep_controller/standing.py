"""The reference the controller holds before the planner's first one: stand where it is."""

from __future__ import annotations

from downstep_common.reference_sample import ReferenceSample
from downstep_common.state import Observation


class StandingReference:
    """STAND reference: CoM over the middle of the feet at a fixed height, level pelvis."""

    def __init__(self, z_com: float | None = None, heading: float = 0.0):
        self.z_com = z_com
        self.heading = heading
        self._xy = None

    def __call__(self, obs: Observation) -> ReferenceSample:
        if self._xy is None:
            self._xy = 0.5 * (obs.p_left_foot_in_world[:2] + obs.p_right_foot_in_world[:2])
            if self.z_com is None:
                self.z_com = float(obs.p_com_in_world[2])
        return ReferenceSample(
            t_s=obs.t_s, z_com=self.z_com, xy_com=self._xy.copy(), heading=self.heading
        )
