"""The planner (pure): stand, then walk with H-LIP stepping over planned and unplanned downsteps.

`Planner(params).update(obs)` is called at the low state rate (200 Hz) and returns the
StepReferences to publish now (often none). This module is the facade and the stand phase;
the jobs live in their modules (README, "Modules"): stepping.py (the step record and the
state machine), placement.py (the H-LIP placement law), episodes.py (downstep episodes),
vertical.py (z_com^d and F^d), terrain_belief.py (sections, ground_at), reference_builder.py
(the published StepReference).
"""

from __future__ import annotations

import math

from downstep_common.reference import StepReference
from downstep_common.state import Observation
import numpy as np

from downstep_planner import episodes, placement, reference_builder
from downstep_planner.detection import PenetrationDetector
from downstep_planner.episodes import Episode
from downstep_planner.hlip import Hlip
from downstep_planner.params import PlannerParams
from downstep_planner.stepping import Step, Stepper
from downstep_planner.surfaces import (
    LEG_FORCES,
    CassieSurfaces,
    HumanSurfaces,
    default_surfaces_path,
)
from downstep_planner.terrain_belief import Section, TerrainBelief


class Planner:
    """Stand, then walk with H-LIP stepping; handles early/late touchdown and downsteps."""

    def __init__(self, params: PlannerParams | None = None, surfaces=None) -> None:
        self.p = params or PlannerParams()
        p = self.p
        if surfaces is None and p.use_surfaces:
            path = p.surfaces_file or default_surfaces_path(p.grf_split)
            human = HumanSurfaces.load(path)
            if human.leg_forces != LEG_FORCES[p.grf_split]:
                raise ValueError(
                    f'grf_split {p.grf_split!r} needs surfaces with {LEG_FORCES[p.grf_split]!r} '
                    f'leg forces; {path} holds {human.leg_forces!r} ones (scripts/'
                    'fit_surfaces.py writes both files)'
                )
            human.h_extrapolate_m = p.surface_extrapolate_m
            surfaces = CassieSurfaces.for_cassie(human, p.z_com_m, p.mass_kg)
        self.surfaces: CassieSurfaces | None = surfaces
        self.terrain = TerrainBelief()
        self.log: list[tuple[float, str]] = []  # (sim time, event) for tests and the node's log
        self.stepper = Stepper(p, surfaces, self.terrain, self.log)
        self._stand_ref: StepReference | None = None
        self._shift_sent = False
        self._t_released = math.nan  # first sim time the robot was free [s]
        self._t_stand_pub = -math.inf  # last time a STAND reference went out [s]

    # ---- state ---------------------------------------------------------------------------

    @property
    def walking(self) -> bool:
        return self.stepper.cur is not None

    @property
    def current_step(self) -> Step | None:
        return self.stepper.cur

    @property
    def next_step(self) -> Step | None:
        """The next step once planned (after the current one's freeze phase), else None."""
        return self.stepper.next

    @property
    def episode(self) -> Episode | None:
        """The current downstep episode, else None."""
        return self.stepper.episode

    @property
    def sections(self) -> list[Section]:
        return self.terrain.sections

    @property
    def detector(self) -> PenetrationDetector:
        return self.stepper.detector

    @property
    def placement(self) -> placement.PlacementState:
        """The placement law's memory (SSP estimate, speed integral, H-LIP per timing)."""
        return self.stepper.placement

    @property
    def hlip(self) -> Hlip:
        """The H-LIP of the nominal durations."""
        return self.stepper.placement.hlip_nominal

    @property
    def t_walk_s(self) -> float:
        """The effective walking start (t_walk_start_s, later after a late release) [s]."""
        return self.stepper.placement.t_walk_s

    # ---- inputs --------------------------------------------------------------------------

    def announce(self, depth_m: float, x_start_m: float, length_m: float = math.nan) -> None:
        """A planned downstep (/downstep/announce): section [x_start, x_start + length).

        length NaN or 0: `default_section_length_m`; inf: a curb.
        """
        if not depth_m > 0.0 or not math.isfinite(x_start_m):
            raise ValueError(
                f'need depth_m > 0 and a finite x_start_m, got {depth_m}, {x_start_m}'
            )
        if not (length_m > 0.0):  # NaN or 0: one step
            length_m = self.p.default_section_length_m
        depth = min(depth_m, self.p.max_depth_m)
        if self.terrain.announce(depth, x_start_m, length_m):
            self.log.append(
                (
                    self.stepper.t_now,
                    f'announce depth {depth:.3f} x [{x_start_m:.3f}, {x_start_m + length_m:.3f})',
                )
            )

    def ground_at(self, x_m: float) -> float:
        """Expected ground height at world x [m] (base ground minus known sections)."""
        return self.terrain.ground_at(x_m)

    def update(self, obs: Observation) -> list[StepReference]:
        """Advance the plan to obs.t_s; return the references to publish now."""
        p, out, t = self.p, [], obs.t_s
        st = self.stepper
        st.t_now = t
        if self.terrain.z_ground0_m is None:
            feet_z = min(obs.p_left_foot_in_world[2], obs.p_right_foot_in_world[2])
            self.terrain.z_ground0_m = float(feet_z - p.foot_height_m)
            self._stand_ref = self._stand(obs, shift=False)
            out.append(self._stand_ref)
        if st.cur is not None:
            st.tick(obs, out)
            return out
        if obs.running and math.isnan(self._t_released):
            self._t_released = t
            st.placement.t_walk_s = max(p.t_walk_start_s, t + p.t_stand_after_release_s)
            if st.placement.t_walk_s > p.t_walk_start_s:
                self.log.append(
                    (t, f'released at {t:.3f} s: walking from {st.placement.t_walk_s:.3f} s')
                )
        if t - self._t_stand_pub >= p.stand_republish_s and not out:
            out.append(self._stand_ref)  # again: a controller that joined late gets it
        if out:
            self._t_stand_pub = t
        if math.isnan(self._t_released):
            return out  # held: stand
        if not self._shift_sent and t >= st.placement.t_walk_s - p.t_stand_shift_s:
            self._stand_ref = self._stand(obs, shift=True)
            self._shift_sent = True
            out.append(self._stand_ref)
        if t >= st.placement.t_walk_s - p.t_publish_ahead_s:
            out.append(st.publish(st.first_step(obs), t))
        return out

    def _stand(self, obs: Observation, shift: bool) -> StepReference:
        return reference_builder.stand_reference(
            obs, self.p, self.terrain.z_ground0_m, self.t_walk_s, self._stand_ref, shift
        )

    # ---- the placement law and the episode timing, for this planner's state ------------

    def hlip_velocity(self, step: Step, obs: Observation) -> np.ndarray:
        """placement.hlip_velocity with this planner's episode [m/s]."""
        return placement.hlip_velocity(step, obs, self.episode, self.p)

    def predicted_pre_impact(self, step: Step, obs: Observation) -> np.ndarray:
        """placement.predicted_pre_impact with this planner's episode and state."""
        return placement.predicted_pre_impact(step, obs, self.episode, self.p, self.placement)

    def ssp2_scale(self, planned: bool, depth_m: float) -> float:
        """episodes.ssp2_scale with this planner's parameters [-]."""
        return episodes.ssp2_scale(planned, depth_m, self.p)

    def velocity_gain_scale(self, v_cmd_mps: float) -> float:
        """placement.velocity_gain_scale with this planner's parameters [-]."""
        return placement.velocity_gain_scale(v_cmd_mps, self.p)


__all__ = ['Episode', 'Planner', 'Section', 'Step']
