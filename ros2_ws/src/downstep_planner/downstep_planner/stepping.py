"""The step record and the stepping state machine: SSP/DSP timing, touchdown, advance, extension.

Step k runs SSP [t_k, t_k + T_SSP) on `stance`, then DSP [.., t_k + T_SSP + T_DSP) moving the
weight to the other foot; step k+1 starts at its end on the other leg. Its reference is
published early (when step k's swing passes `freeze_phase`, again at touchdown) with
t_step_start in the future.

- Early touchdown: swing contact after `early_touchdown_min_phase` -> the SSP ends now (DSP).
- Late touchdown: no contact at the end of the SSP -> the SSP continues (a re-based reference,
  t_step_start = now) with the swing foot descending at `descent_speed_mps` below the expected
  ground, up to `max_extension_s`; then DSP regardless.
- Unplanned downsteps: swing-foot penetration (detection.py) starts an episode (episodes.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from downstep_common.reference import (
    DOWNSTEP_DETECTED,
    DOWNSTEP_NONE,
    DOWNSTEP_PLANNED,
    StepReference,
    evaluate,
)
from downstep_common.reference_sample import Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner import episodes, placement, reference_builder, vertical
from downstep_planner.detection import PenetrationDetector
from downstep_planner.episodes import Episode
from downstep_planner.params import PlannerParams
from downstep_planner.surfaces import CassieSurfaces
from downstep_planner.swing import SwingProfile
from downstep_planner.terrain_belief import Section, TerrainBelief


@dataclass
class Step:
    """The planner's record of one step (SSP + following DSP)."""

    index: int
    stance: Leg
    t_start: float  # [s]
    t_ssp: float  # [s]
    t_dsp: float  # [s]
    p_stance: np.ndarray  # stance foot point [m]
    p_liftoff: np.ndarray  # swing foot point at lift-off [m]
    p_target: np.ndarray  # swing foot touchdown target (foot point) [m]
    z_ground_stance: float  # ground under the stance foot [m]
    z_ground_target: float  # expected ground under the swing target [m]
    profile: SwingProfile = SwingProfile.NOMINAL
    n_ds: int = -1  # steps since the downstep step (0 = the downstep itself), -1 none
    slope_rad: float = 0.0
    downstep_status: int = DOWNSTEP_NONE
    depth_m: float = 0.0
    touched: bool = False
    t_touch: float = math.nan
    ext_start: float = math.nan  # sim time the late-touchdown extension started [s]
    ext_z0: float = 0.0  # swing foot height then [m]
    ext_vz0: float = 0.0  # its vertical velocity then (<= 0) [m/s]
    ext_target0: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))  # target then
    target_rate: np.ndarray = field(default_factory=lambda: np.zeros(2))  # while extending [m/s]
    target_rate_at: tuple | None = None  # (t, target xy) of the last rate update
    last_pub_t: float = -math.inf
    last_pub_target: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    ref: StepReference | None = None
    section: Section | None = None  # the planned section this step lands in (n_ds = 0)
    saturated: bool = False  # its H-LIP step exceeded max_step_x_m (DSP t_dsp_saturated_s)

    @property
    def swing(self) -> Leg:
        return self.stance.other

    @property
    def t_ssp_end(self) -> float:
        return self.t_start + self.t_ssp

    @property
    def t_end(self) -> float:
        return self.t_start + self.t_ssp + self.t_dsp

    @property
    def extending(self) -> bool:
        return not math.isnan(self.ext_start)


def target_moved(step: Step, t: float, p: PlannerParams, min_interval: float | None = None):
    """The target moved more than replan_threshold_m since the last publication (and at
    least `min_interval`, default replan_min_interval_s, has passed)."""
    dt_min = p.replan_min_interval_s if min_interval is None else min_interval
    if t - step.last_pub_t < dt_min:
        return False
    d = np.abs(step.p_target - step.last_pub_target)
    return bool(np.any(~np.isfinite(d)) or np.max(d) > p.replan_threshold_m)


def start_extension(cur: Step, obs: Observation, p: PlannerParams) -> None:
    """Late touchdown: the SSP continues from now, the foot descending from where the
    reference (or, if lower, the foot) is, with its vertical velocity (<= 0)."""
    ref = cur.ref
    z_end = cur.p_target[2]
    vz_end = -p.v_touchdown_mps
    if ref is not None:
        s = evaluate(replace(ref), obs.t_s)
        if s.domain == 1:
            z_end, vz_end = float(s.p_swing[2]), float(s.v_swing[2])
    cur.ext_start = obs.t_s
    cur.ext_target0 = cur.p_target[:2].copy()
    cur.target_rate, cur.target_rate_at = np.zeros(2), None
    # from the foot when it is below the reference (a foot 8 mm low at the SSP end would be
    # pulled back up before it descends)
    z_end = min(z_end, float(obs.foot(cur.swing)[2]))
    cur.ext_z0, cur.ext_vz0 = z_end, min(vz_end, 0.0)


def limit_extension_advance(cur: Step, p: PlannerParams) -> None:
    """While extending, the horizontal target moves at most `extension_max_advance_m`
    forward (along the heading) from where it was when the extension started; sideways it
    follows the H-LIP (README, "Late touchdown"): unlimited, the H-LIP target follows the
    growing speed and the toe of a late step into a one-step section strikes its far riser;
    the lateral target is what keeps the robot from falling sideways after the late step."""
    lim = p.extension_max_advance_m
    if not math.isfinite(lim):
        return
    R = placement.rot(p.heading_rad)
    d = R.T @ (cur.p_target[:2] - cur.ext_target0)
    if d[0] > lim:
        d[0] = lim
        cur.p_target[:2] = cur.ext_target0 + R @ d


def update_target_rate(cur: Step, t: float, p: PlannerParams) -> None:
    """The rate of the re-planned target while extending: the finite difference over the
    last re-plan, averaged with the previous estimate (the re-plans come every planner tick,
    5 ms), each axis clipped to `extension_chase_max_speed_mps`."""
    xy = cur.p_target[:2].copy()
    prev = cur.target_rate_at
    cur.target_rate_at = (t, xy)
    if prev is None or t - prev[0] <= 1e-6:
        return
    vmax = p.extension_chase_max_speed_mps
    v = np.clip((xy - prev[1]) / (t - prev[0]), -vmax, vmax)
    cur.target_rate = 0.5 * (cur.target_rate + v)


class Stepper:
    """The walking state machine: the current and next step, the downstep episode, detection."""

    def __init__(
        self,
        p: PlannerParams,
        surfaces: CassieSurfaces | None,
        terrain: TerrainBelief,
        log: list[tuple[float, str]],
    ) -> None:
        self.p = p
        self.surfaces = surfaces
        self.terrain = terrain
        self.log = log
        self.placement = placement.PlacementState.initial(p)
        self.detector = PenetrationDetector(p.penetration_threshold_m, p.max_depth_m)
        self.episode: Episode | None = None
        self.cur: Step | None = None
        self.next: Step | None = None
        self.t_now = 0.0
        self._z_expected0 = 0.0  # expected swing-foot height of the detection [m]

    # ---- the references ------------------------------------------------------------------

    def publish(self, step: Step, t: float) -> StepReference:
        """Build the StepReference of a step as planned now (and remember what was sent)."""
        p = self.p
        swing = reference_builder.swing_ctrl(step, t, p, self.terrain.ground_at(step.p_liftoff[0]))
        t0, t_ssp_ref = reference_builder.reference_window(step, p)
        knots, V = vertical.vertical_knots(
            step,
            self.episode,
            t0,
            t_ssp_ref,
            p,
            self.surfaces,
            self.terrain.z_ground0_m,
            self.t_now,
        )
        v_cmd = placement.command_velocity(step.t_ssp_end, self.placement.t_walk_s, p)
        ref = reference_builder.step_reference(step, t, p, swing, knots, V, v_cmd)
        step.ref = ref
        step.last_pub_t = t
        step.last_pub_target = step.p_target.copy()
        return ref

    # ---- the state machine ---------------------------------------------------------------

    def first_step(self, obs: Observation) -> Step:
        p = self.p
        stance = Leg.LEFT if p.first_stance_leg == 'left' else Leg.RIGHT
        t0 = max(self.placement.t_walk_s, obs.t_s)
        z0 = self.terrain.z_ground0_m
        step = Step(
            index=0,
            stance=stance,
            t_start=t0,
            t_ssp=p.t_ssp_s,
            t_dsp=p.t_dsp_s,
            p_stance=obs.foot(stance),
            p_liftoff=obs.foot(stance.other),
            p_target=obs.foot(stance.other),
            z_ground_stance=z0,
            z_ground_target=z0,
        )
        self.replan_target(step, obs)
        self.log.append((obs.t_s, f'walking starts at {t0:.3f} s on the {stance.side} leg'))
        self.cur = step
        return step

    def tick(self, obs: Observation, out: list) -> None:
        """One planner tick while walking: append the references to publish now to `out`."""
        t = obs.t_s
        cur = self.cur
        if t < cur.t_start:
            return
        if t >= cur.t_end and cur.touched:
            self.advance(obs)
            cur = self.cur
            out.append(self.publish(cur, t))  # fresh measured stance/lift-off positions
        self.step_logic(cur, obs, out)

    def step_logic(self, cur: Step, obs: Observation, out: list) -> None:
        p, t = self.p, obs.t_s
        if cur.touched:
            if self.next is not None:
                self.replan_target(self.next, obs)
                if target_moved(self.next, t, p):
                    out.append(self.publish(self.next, t))
            return
        swing_contact = obs.in_contact(cur.swing)
        if self.detect(cur, obs, out):
            return
        if not cur.extending:
            phase = (t - cur.t_start) / cur.t_ssp
            if t < cur.t_ssp_end:
                if swing_contact and phase >= p.early_touchdown_min_phase:
                    if cur.t_ssp_end - t > 0.006:  # more than about one planner period early
                        self.log.append(
                            (t, f'step {cur.index}: early touchdown at phase {phase:.2f}')
                        )
                    cur.t_ssp = t - cur.t_start
                    self.touchdown(cur, obs, out)
                    return
                if phase < p.freeze_phase:
                    self.replan_target(cur, obs)
                    if target_moved(cur, t, p):
                        out.append(self.publish(cur, t))
                elif self.next is None:
                    self.next = self.plan_next(cur, obs, preliminary=True)
                    out.append(self.publish(self.next, t))
                return
            if swing_contact:
                self.touchdown(cur, obs, out)
                return
            start_extension(cur, obs, p)
            out.append(self.publish(cur, t))
            self.push_next(cur, t, out)
            self.log.append((t, f'step {cur.index}: late touchdown, SSP extended'))
        # extending: wait for contact, up to max_extension_s after the nominal SSP end; the
        # horizontal target follows the H-LIP for an impact now (the "reflex" of the late step)
        if not swing_contact:
            self.replan_target(cur, obs)
            limit_extension_advance(cur, p)
            update_target_rate(cur, t, p)
            if target_moved(cur, t, p, min_interval=0.0):  # every tick while falling
                out.append(self.publish(cur, t))
        if swing_contact:
            cur.t_ssp = t - cur.t_start
            self.touchdown(cur, obs, out)
        elif t - cur.ext_start >= p.max_extension_s:
            self.log.append((t, f'step {cur.index}: no touchdown after the extension; DSP anyway'))
            cur.t_ssp = t - cur.t_start
            self.touchdown(cur, obs, out)

    def push_next(self, cur: Step, t: float, out: list) -> None:
        """The current SSP lasts longer: the next step must not start meanwhile."""
        if self.next is not None:
            self.next.t_start = max(self.next.t_start, t + self.p.max_extension_s + cur.t_dsp)
            out.append(self.publish(self.next, t))

    def detect(self, cur: Step, obs: Observation, out: list) -> bool:
        """Unplanned-downstep detection on the swing foot (detection.py); True if handled."""
        p, t = self.p, obs.t_s
        if cur.downstep_status == DOWNSTEP_PLANNED:
            return False
        was = self.detector.state.detected
        if not was:
            if self.episode is not None:  # one episode at a time; late touchdown still works
                return False
            if not cur.extending and t < cur.t_start + 0.5 * cur.t_ssp:
                return False  # only in the descending half of the swing
            # the foot may be as low as the lower of lift-off and target ground
            self._z_expected0 = min(cur.p_target[2], cur.p_liftoff[2])
        u = float(np.hypot(*(cur.p_target[:2] - cur.p_stance[:2])))
        z_foot = float(obs.foot(cur.swing)[2])
        contact = obs.in_contact(cur.swing)
        st = self.detector.update(t, z_foot, self._z_expected0, contact, u)
        if not st.detected:
            return False
        if not was:
            self.log.append(
                (t, f'step {cur.index}: unplanned downstep detected, depth {st.depth_m:.3f} m')
            )
            if not cur.extending:
                start_extension(cur, obs, p)
                self.push_next(cur, t, out)
            cur.downstep_status, cur.n_ds = DOWNSTEP_DETECTED, 0
            self.set_detected_depth(cur, st.depth_m)
            self.start_episode(cur, planned=False, t_detect=t)
            self.episode.t_td1_pred = cur.ext_start + p.max_extension_s
            out.append(self.publish(cur, t))
            return True
        # against the depth last used (published), not last tick's: the estimate grows by
        # about descent_speed / 200 Hz = 4 mm per tick, less than the 5 mm threshold; and no
        # re-plan interval (the extension's horizontal re-plan publishes every tick, which
        # would keep the depth at its first estimate until contact)
        changed = abs(st.depth_m - cur.depth_m) > 0.005
        if st.final:
            self.set_detected_depth(cur, st.depth_m)
            self.log.append(
                (
                    t,
                    f'step {cur.index}: touchdown on the downstep, measured depth '
                    f'{st.depth_m:.3f} m',
                )
            )
            cur.t_ssp = t - cur.t_start
            self.touchdown(cur, obs, out)
            return True
        if changed:
            self.set_detected_depth(cur, st.depth_m)
            out.append(self.publish(cur, t))
        return False

    def set_detected_depth(self, cur: Step, depth_m: float) -> None:
        episodes.set_detected_depth(
            cur, depth_m, self.episode, self.terrain, self.p, self.surfaces
        )

    def start_episode(self, step: Step, planned: bool, t_detect: float = math.nan) -> None:
        self.episode = episodes.start_episode(
            step, planned, t_detect, self.p, self.surfaces, self.terrain.z_ground0_m, self.t_now
        )
        self.log.append(
            (
                self.t_now,
                f'downstep episode ({"planned" if planned else "unplanned"}'
                f', {step.depth_m:.3f} m) on step {step.index}',
            )
        )

    def touchdown(self, cur: Step, obs: Observation, out: list) -> None:
        p, ep = self.p, self.episode
        cur.touched = True
        cur.t_touch = obs.t_s
        placement.measure_step(cur, obs, ep, p, self.placement)
        # after a late touchdown the CoM is over the late foot and keeps its speed: a nominal
        # DSP lets it run ahead of the foot that must catch it
        episodes.on_touchdown(cur, obs.t_s, ep, p.t_dsp_late_s if cur.extending else None)
        if ep is not None and cur.index == ep.k0:
            off = episodes.anchor_at_touchdown(
                cur, obs, ep, p, self.surfaces, self.terrain.z_ground0_m, self.t_now
            )
            if off is not None:
                self.log.append(
                    (
                        obs.t_s,
                        f'touchdown anchor: CoM {100 * off[0]:+.1f} cm, {off[1]:+.2f} m/s '
                        'from z_com^d',
                    )
                )
        out.append(self.publish(cur, obs.t_s))
        self.next = self.plan_next(cur, obs, preliminary=False)
        out.append(self.publish(self.next, obs.t_s))

    def advance(self, obs: Observation) -> None:
        cur = self.cur
        R = placement.rot(self.p.heading_rad)
        self.placement.prev_step_size_m = float(
            abs((R.T @ (cur.p_target[:2] - cur.p_stance[:2]))[0])
        )
        nxt = self.next if self.next is not None else self.plan_next(cur, obs, False)
        ep = self.episode
        if ep is not None and ep.planned and ep.k0 == nxt.index:
            ep.t_vlo = nxt.t_start + 0.5 * self.p.t_ssp_s  # the actual start of the step
        # measured positions at the start of the SSP
        nxt.p_stance = obs.foot(nxt.stance)
        nxt.p_liftoff = obs.foot(nxt.swing)
        # the terrain model (announced / measured sections), not the noisy foot height
        nxt.z_ground_stance = self.terrain.ground_at(float(nxt.p_stance[0]))
        self.detector.reset()
        self.replan_target(nxt, obs)
        self.cur, self.next = nxt, None
        if self.episode is not None and nxt.index > self.episode.k0 + 2:
            self.log.append((obs.t_s, f'downstep episode of step {self.episode.k0} done'))
            self.episode = None

    def plan_next(self, cur: Step, obs: Observation, preliminary: bool) -> Step:
        p = self.p
        stance = cur.swing
        p_stance = cur.p_target.copy() if preliminary else obs.foot(stance)
        nxt = Step(
            index=cur.index + 1,
            stance=stance,
            t_start=cur.t_end,
            t_ssp=p.t_ssp_s,
            t_dsp=p.t_dsp_s,
            p_stance=p_stance,
            p_liftoff=obs.foot(cur.stance),
            p_target=obs.foot(cur.stance),
            z_ground_stance=cur.z_ground_target,
            z_ground_target=cur.z_ground_target,
        )
        episodes.shape_next_step(nxt, self.episode, obs.t_s, p)
        self.replan_target(nxt, obs)
        return nxt

    # ---- the swing target ----------------------------------------------------------------

    def replan_target(self, step: Step, obs: Observation) -> None:
        """The H-LIP target (placement.target_xy), the planned-downstep designation, the
        section rules, the expected ground (placement.set_ground_target)."""
        p = self.p
        xy, saturated = placement.target_xy(step, obs, self.episode, p, self.placement)
        if saturated:
            t_dsp = min(p.t_dsp_saturated_s, p.t_dsp_s)
            self.log.append((self.t_now, f'step {step.index}: saturated, DSP {t_dsp:g} s'))
        step.p_target = np.array([xy[0], xy[1], step.p_target[2]])
        if (
            step.index == 0
            or step.t_start > self.t_now
            or (self.t_now < step.t_start + 0.5 * step.t_ssp)
        ):
            self.maybe_planned_downstep(step)  # decided before the VLO at the latest
        if step.n_ds == 0 and step.downstep_status == DOWNSTEP_PLANNED and step.section:
            episodes.clip_into_section(step, p)
        elif step.n_ds >= 1 or step.downstep_status == DOWNSTEP_NONE:
            # the step back up lands on the level ground beyond a section's far edge
            step.p_target[0] = self.terrain.clear_far_edge(
                float(step.p_target[0]), p.section_margin_m
            )
        if step.extending:
            return  # the foot keeps descending; the expected ground is known or being measured
        placement.set_ground_target(step, self.terrain, p, self.placement.prev_step_size_m)

    def maybe_planned_downstep(self, step: Step) -> None:
        """Designate `step` as the planned downstep step (n_ds = 0) if its target is in an
        announced section; decided before its VLO, the target is then kept inside the section
        and its SSP/DSP take the scaled human timing. Only a forward step from the near level
        (stance foot before the section) is a downstep: a robot that stalled beyond the section
        and steps back into it gets the nominal reference (the surfaces are forward walking)."""
        p, ep = self.p, self.episode
        if ep is not None:
            if ep.planned and ep.k0 == step.index and step.n_ds < 0:  # a re-made step object
                episodes.designate(step, ep.section, p, self.surfaces)
            return
        if step.n_ds >= 0:
            return
        sec = self.terrain.planned_downstep_section(
            float(step.p_stance[0]), float(step.p_target[0]), p.section_margin_m
        )
        if sec is not None:
            episodes.designate(step, sec, p, self.surfaces)
            self.start_episode(step, planned=True)
            self.episode.section = sec
            self.log.append(
                (self.t_now, f'step {step.index}: planned downstep of {sec.depth_m:.3f} m')
            )
