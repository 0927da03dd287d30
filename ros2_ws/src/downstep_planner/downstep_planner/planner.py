"""The planner core (pure): stand, time-based SSP/DSP stepping with H-LIP placement, downsteps.

`Planner(params).update(obs)` is called at the low state rate (200 Hz) and returns the
StepReferences to publish now (often none). Step k runs SSP [t_k, t_k + T_SSP) on `stance_leg`,
then DSP [.., t_k + T_SSP + T_DSP) moving the weight to the other foot; step k+1 starts at its
end on the other leg. Its reference is published early (when step k's swing passes
`freeze_phase`, again at touchdown) with t_step_start in the future.

- Swing target (Sec. III-B, IV-A): u = u^H-LIP + K_db (x - x^H-LIP) per axis in the heading
  frame, x the pre-impact state predicted from the measured CoM by the H-LIP flow; P1 orbit in
  the sagittal plane, P2 in the coronal plane; re-planned during the SSP until `freeze_phase`.
- Early touchdown: swing contact after `early_touchdown_min_phase` -> the SSP ends now (DSP).
- Late touchdown: no contact at the end of the SSP -> the SSP continues (a re-based reference,
  t_step_start = now) with the swing foot descending at `descent_speed_mps` below the expected
  ground, up to `max_extension_s`; then DSP regardless.
- Downsteps: planned (`announce`) and unplanned (detection.py, swing-foot penetration), see
  README.md; z_com^d and F^d follow the human-derived surfaces (surfaces.py) when enabled.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from downstep_common.bezier import bezier_eval
from downstep_common.reference import (
    DOWNSTEP_DETECTED,
    DOWNSTEP_NONE,
    DOWNSTEP_PLANNED,
    MODE_STAND,
    MODE_WALK,
    StepReference,
    evaluate,
    hermite,
)
from downstep_common.reference_sample import Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner.detection import PenetrationDetector
from downstep_planner.grf import smoothstep
from downstep_planner.hlip import Hlip, slope_from_depth, ssp_transition
from downstep_planner.params import PlannerParams
from downstep_planner.surfaces import (
    CassieSurfaces,
    HumanSurfaces,
    default_surfaces_path,
    kind_index,
)
from downstep_planner.swing import (
    SwingProfile,
    anchor_ctrl,
    chase_ctrl,
    descent_ctrl,
    swing_horizontal_ctrl,
    swing_vertical_ctrl,
)


@dataclass
class Section:
    """A lowered terrain section along world x (planned: announced; unplanned: detected)."""

    x_start_m: float  # [m]
    x_end_m: float  # [m] (inf: a curb)
    depth_m: float  # > 0 down [m]
    planned: bool  # announced in advance [-]


@dataclass
class _Step:
    """Mutable planner bookkeeping of one step (SSP + following DSP)."""

    index: int
    stance: Leg
    t_start: float
    t_ssp: float
    t_dsp: float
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
    ext_z0: float = 0.0
    ext_vz0: float = 0.0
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


@dataclass
class _Episode:
    """One downstep window: from the VLO before the downstep step (n_ds = 0) to the VLO of the
    step n_ds = 2, five phases SSP1 DSP1 SSP2 DSP2 SSP3 as in the human data."""

    planned: bool
    depth_m: float
    k0: int  # step index of the downstep step
    leg_a: Leg  # stance leg at the first VLO (leg B meets the downstep)
    t_vlo: float  # sim time of the first VLO [s]
    durations: np.ndarray  # Cassie phase durations (5,) [s]
    t_td1: float = math.nan  # actual touchdown on the lowered ground [s]
    t_td2: float = math.nan  # actual touchdown of the step n_ds = 1 [s]
    t_detect: float = math.nan  # unplanned: detection time (blend start) [s]
    t_td1_pred: float = math.nan  # unplanned, before touchdown: the extension end [s]
    blend: np.ndarray | None = None  # unplanned: nominal - surface at t_detect (6 channels)
    anchor: np.ndarray | None = None  # unplanned: bezier.anchor_ctrl from t_td1 (6 control points)
    section: Section | None = None  # planned: the announced section
    drop_memo: tuple | None = None  # unplanned: (depth, T_DSP1, D) of `Planner._touchdown_drop`

    def bounds(self, t_now: float = -math.inf) -> np.ndarray:
        """The 6 phase boundary times [s]; an unknown touchdown is predicted (>= t_now)."""
        D = self.durations
        b0 = self.t_vlo
        if math.isfinite(self.t_td1):
            b1 = self.t_td1
        elif math.isfinite(self.t_td1_pred):
            b1 = max(b0 + D[0], self.t_td1_pred)
        else:
            b1 = max(b0 + D[0], t_now + 0.05) if not self.planned else b0 + D[0]
        b2 = b1 + D[1]
        b3 = self.t_td2 if math.isfinite(self.t_td2) else b2 + D[2]
        b4 = b3 + D[3]
        return np.array([b0, b1, b2, b3, b4, b4 + D[4]])


def _rot(heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    return np.array([[c, -s], [s, c]])


class Planner:
    """Stand, then walk with H-LIP stepping; handles early/late touchdown and downsteps."""

    def __init__(self, params: PlannerParams | None = None, surfaces=None) -> None:
        self.p = params or PlannerParams()
        p = self.p
        self.hlip = Hlip(p.z_com_m, p.t_ssp_s, p.t_dsp_s, p.g_mps2)
        self._hlips = {(p.t_ssp_s, p.t_dsp_s): self.hlip}
        if surfaces is None and p.use_surfaces:
            path = p.surfaces_file or default_surfaces_path()
            human = HumanSurfaces.load(path)
            human.h_extrapolate_m = p.surface_extrapolate_m
            surfaces = CassieSurfaces.for_cassie(human, p.z_com_m, p.mass_kg)
        self.surfaces: CassieSurfaces | None = surfaces
        self.detector = PenetrationDetector(p.penetration_threshold_m, p.max_depth_m)
        self.episode: _Episode | None = None
        self._t_now = 0.0
        self.sections: list[Section] = []
        self.log: list[tuple[float, str]] = []  # (sim time, event) for tests and the node's log
        self._z_ground0: float | None = None
        self._prev_step_size = 0.0  # sagittal size of the last completed step [m]
        self._t_ssp_est = p.t_ssp_s  # running estimate of the nominal steps' actual SSP [s]
        self._dvx_mps = 0.0  # outer speed correction added to the P1 orbit speed [m/s]
        self._td_hist: list = []  # (t, CoM xy) at the last nominal touchdowns (speed loop)
        self._stand_ref: StepReference | None = None
        self._shift_sent = False
        self._t_released = math.nan  # first sim time the robot was free [s]
        self._t_walk = p.t_walk_start_s  # effective walking start [s]
        self._t_stand_pub = -math.inf  # last time a STAND reference went out [s]
        self._cur: _Step | None = None
        self._next: _Step | None = None
        self._R = _rot(p.heading_rad)
        self._weight = p.mass_kg * p.g_mps2

    # ---- public API -------------------------------------------------------------------------

    @property
    def walking(self) -> bool:
        return self._cur is not None

    @property
    def current_step(self) -> _Step | None:
        return self._cur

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
        for sec in self.sections:
            if sec.planned and abs(sec.x_start_m - x_start_m) < 1e-6:
                return  # transient_local re-delivery of the same event
        self.sections.append(Section(x_start_m, x_start_m + length_m, depth, planned=True))
        self.log.append(
            (
                self._t_now,
                f'announce depth {depth:.3f} x [{x_start_m:.3f}, {x_start_m + length_m:.3f})',
            )
        )

    def ground_at(self, x_m: float) -> float:
        """Expected ground height at world x [m] (base ground minus known sections)."""
        z = self._z_ground0 if self._z_ground0 is not None else 0.0
        for s in self.sections:
            if s.x_start_m <= x_m < s.x_end_m:
                return z - s.depth_m
        return z

    def _section_at(self, x_m: float) -> Section | None:
        for s in self.sections:
            if s.x_start_m <= x_m < s.x_end_m:
                return s
        return None

    def update(self, obs: Observation) -> list[StepReference]:
        """Advance the plan to obs.t_s; return the references to publish now."""
        out: list[StepReference] = []
        t = obs.t_s
        self._t_now = t
        if self._z_ground0 is None:
            feet_z = min(obs.p_left_foot_in_world[2], obs.p_right_foot_in_world[2])
            self._z_ground0 = float(feet_z - self.p.foot_height_m)
            self._stand_ref = self._make_stand_ref(obs, shift=False)
            out.append(self._stand_ref)
        if self._cur is None:
            if obs.running and math.isnan(self._t_released):
                self._t_released = t
                self._t_walk = max(self.p.t_walk_start_s, t + self.p.t_stand_after_release_s)
                if self._t_walk > self.p.t_walk_start_s:
                    self.log.append(
                        (t, f'released at {t:.3f} s: walking from {self._t_walk:.3f} s')
                    )
            if t - self._t_stand_pub >= self.p.stand_republish_s and not out:
                out.append(self._stand_ref)  # again: a controller that joined late gets it
            if out:
                self._t_stand_pub = t
            if math.isnan(self._t_released):
                return out  # held: stand
            if not self._shift_sent and t >= self._t_walk - self.p.t_stand_shift_s:
                self._stand_ref = self._make_stand_ref(obs, shift=True)
                self._shift_sent = True
                out.append(self._stand_ref)
            if t >= self._t_walk - self.p.t_publish_ahead_s:
                self._cur = self._first_step(obs)
                out.append(self._publish(self._cur, t))
            return out
        cur = self._cur
        if t < cur.t_start:
            return out
        if t >= cur.t_end and cur.touched:
            self._advance(obs)
            cur = self._cur
            out.append(self._publish(cur, t))  # fresh measured stance/lift-off positions
        self._step_logic(cur, obs, out)
        return out

    # ---- step logic -------------------------------------------------------------------------

    def _step_logic(self, cur: _Step, obs: Observation, out: list) -> None:
        p, t = self.p, obs.t_s
        if cur.touched:
            if self._next is not None:
                self._replan_target(self._next, obs)
                if self._target_moved(self._next, t):
                    out.append(self._publish(self._next, t))
            return
        swing_contact = obs.in_contact(cur.swing)
        if self._detect(cur, obs, out):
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
                    self._touchdown(cur, obs, out)
                    return
                if phase < p.freeze_phase:
                    self._replan_target(cur, obs)
                    if self._target_moved(cur, t):
                        out.append(self._publish(cur, t))
                elif self._next is None:
                    self._next = self._plan_next(cur, obs, preliminary=True)
                    out.append(self._publish(self._next, t))
                return
            if swing_contact:
                self._touchdown(cur, obs, out)
                return
            self._start_extension(cur, obs)
            out.append(self._publish(cur, t))
            self._push_next(cur, t, out)
            self.log.append((t, f'step {cur.index}: late touchdown, SSP extended'))
        # extending: wait for contact, up to max_extension_s after the nominal SSP end; the
        # horizontal target follows the H-LIP for an impact now (the "reflex" of the late step)
        if not swing_contact:
            self._replan_target(cur, obs)
            self._limit_extension_advance(cur)
            self._update_target_rate(cur, t)
            if self._target_moved(cur, t, min_interval=0.0):  # every tick while falling
                out.append(self._publish(cur, t))
        if swing_contact:
            cur.t_ssp = t - cur.t_start
            self._touchdown(cur, obs, out)
        elif t - cur.ext_start >= p.max_extension_s:
            self.log.append((t, f'step {cur.index}: no touchdown after the extension; DSP anyway'))
            cur.t_ssp = t - cur.t_start
            self._touchdown(cur, obs, out)

    def _limit_extension_advance(self, cur: _Step) -> None:
        """While extending, the horizontal target moves at most `extension_max_advance_m`
        forward (along the heading) from where it was when the extension started; sideways it
        follows the H-LIP (README, "Unplanned 10 cm: where the speed comes from": unlimited, the
        H-LIP target follows the growing speed and the toe of a late step into a one-step
        section strikes its far riser; "Session 8": the lateral target is what keeps the robot
        from falling sideways after the late step)."""
        lim = self.p.extension_max_advance_m
        if not math.isfinite(lim):
            return
        d = self._R.T @ (cur.p_target[:2] - cur.ext_target0)
        if d[0] > lim:
            d[0] = lim
            cur.p_target[:2] = cur.ext_target0 + self._R @ d

    def _update_target_rate(self, cur: _Step, t: float) -> None:
        """The rate of the re-planned target while extending: the finite difference over the
        last re-plan, averaged with the previous estimate (the re-plans come every planner tick,
        5 ms), each axis clipped to `extension_chase_max_speed_mps`."""
        xy = cur.p_target[:2].copy()
        prev = cur.target_rate_at
        cur.target_rate_at = (t, xy)
        if prev is None or t - prev[0] <= 1e-6:
            return
        vmax = self.p.extension_chase_max_speed_mps
        v = np.clip((xy - prev[1]) / (t - prev[0]), -vmax, vmax)
        cur.target_rate = 0.5 * (cur.target_rate + v)

    def _push_next(self, cur: _Step, t: float, out: list) -> None:
        """The current SSP lasts longer: the next step must not start meanwhile."""
        if self._next is not None:
            self._next.t_start = max(self._next.t_start, t + self.p.max_extension_s + cur.t_dsp)
            out.append(self._publish(self._next, t))

    def _detect(self, cur: _Step, obs: Observation, out: list) -> bool:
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
                self._start_extension(cur, obs)
                self._push_next(cur, t, out)
            cur.downstep_status, cur.n_ds = DOWNSTEP_DETECTED, 0
            self._set_detected_depth(cur, st.depth_m)
            self._start_episode(cur, planned=False, t_detect=t)
            self.episode.t_td1_pred = cur.ext_start + p.max_extension_s
            out.append(self._publish(cur, t))
            return True
        # against the depth last used (published), not last tick's: the estimate grows by
        # about descent_speed / 200 Hz = 4 mm per tick, less than the 5 mm threshold; and no
        # re-plan interval (the extension's horizontal re-plan publishes every tick, which
        # kept the depth at its first 1.6 cm until contact)
        changed = abs(st.depth_m - cur.depth_m) > 0.005
        if st.final:
            self._set_detected_depth(cur, st.depth_m)
            self.log.append(
                (
                    t,
                    f'step {cur.index}: touchdown on the downstep, measured depth '
                    f'{st.depth_m:.3f} m',
                )
            )
            cur.t_ssp = t - cur.t_start
            self._touchdown(cur, obs, out)
            return True
        if changed:
            self._set_detected_depth(cur, st.depth_m)
            out.append(self._publish(cur, t))
        return False

    def _set_detected_depth(self, cur: _Step, depth: float) -> None:
        p = self.p
        cur.depth_m = depth
        base = self._z_ground0
        x = float(cur.p_target[0])
        sec = next(
            (s for s in self.sections if not s.planned and s.x_start_m <= x < s.x_end_m), None
        )
        if sec is None:
            half = 0.5 * p.unplanned_section_length_m
            sec = Section(x - half, x + half, depth, planned=False)
            self.sections.append(sec)
        sec.depth_m = depth
        cur.z_ground_target = base - depth
        cur.p_target[2] = cur.z_ground_target + p.foot_height_m
        cur.slope_rad = slope_from_depth(
            depth, float(np.hypot(*(cur.p_target[:2] - cur.p_stance[:2])))
        )
        if self.episode is not None and self.episode.k0 == cur.index:
            self.episode.depth_m = depth
            self.episode.durations = self._durations(False, depth)

    def _touchdown(self, cur: _Step, obs: Observation, out: list) -> None:
        cur.touched = True
        cur.t_touch = obs.t_s
        self._measure_step(cur, obs)
        ep = self.episode
        if ep is not None:
            if cur.index == ep.k0:
                ep.t_td1 = obs.t_s
                cur.t_dsp = float(ep.durations[1])
            elif cur.index == ep.k0 + 1:
                ep.t_td2 = obs.t_s
                cur.t_dsp = float(ep.durations[3])
        if cur.extending:
            # the CoM is over the late foot and keeps its speed: a nominal DSP lets it run
            # ahead of the foot that must catch it (README "Session 8")
            cur.t_dsp = min(cur.t_dsp, self.p.t_dsp_late_s)
            if ep is not None and cur.index == ep.k0:
                ep.durations[1] = cur.t_dsp  # the surfaces' DSP1 stays aligned with the step
        if ep is not None and cur.index == ep.k0:
            self._anchor_at_touchdown(cur, obs, ep)
        out.append(self._publish(cur, obs.t_s))
        self._next = self._plan_next(cur, obs, preliminary=False)
        out.append(self._publish(self._next, obs.t_s))

    def _anchor_at_touchdown(self, cur: _Step, obs: Observation, ep: _Episode) -> None:
        """Touchdown re-anchoring (planner README, "Session 10"): the offsets of the measured CoM
        height and vertical velocity from the surfaces' z_com^d at the late touchdown, and the
        offset that makes the reference's acceleration zero there (the surfaces' own is
        (F^d_total - W) / m)."""
        ep.anchor = None
        p = self.p
        if ep.planned or p.touchdown_anchor_s <= 0.0 or not self._in_window(cur, obs.t_s):
            return
        z, dz, fs, _dfs, fw, _dfw = self._surface_vertical(cur, obs.t_s, ep)
        a = (fs + fw - self._weight) / p.mass_kg
        de, dv = float(obs.p_com_in_world[2]) - z, float(obs.v_com_in_world[2]) - dz
        ep.anchor = anchor_ctrl(de, dv, -a, p.touchdown_anchor_s)
        self.log.append(
            (obs.t_s, f'touchdown anchor: CoM {100 * de:+.1f} cm, {dv:+.2f} m/s from z_com^d')
        )

    def _advance(self, obs: Observation) -> None:
        cur = self._cur
        self._prev_step_size = float(abs((self._R.T @ (cur.p_target[:2] - cur.p_stance[:2]))[0]))
        nxt = self._next if self._next is not None else self._plan_next(cur, obs, False)
        ep = self.episode
        if ep is not None and ep.planned and ep.k0 == nxt.index:
            ep.t_vlo = nxt.t_start + 0.5 * self.p.t_ssp_s  # the actual start of the step
        # measured positions at the start of the SSP
        nxt.p_stance = obs.foot(nxt.stance)
        nxt.p_liftoff = obs.foot(nxt.swing)
        # the terrain model (announced / measured sections), not the noisy foot height
        nxt.z_ground_stance = self.ground_at(float(nxt.p_stance[0]))
        self.detector.reset()
        self._replan_target(nxt, obs)
        self._cur, self._next = nxt, None
        if self.episode is not None and nxt.index > self.episode.k0 + 2:
            self.log.append((obs.t_s, f'downstep episode of step {self.episode.k0} done'))
            self.episode = None

    def _first_step(self, obs: Observation) -> _Step:
        p = self.p
        stance = Leg.LEFT if p.first_stance_leg == 'left' else Leg.RIGHT
        t0 = max(self._t_walk, obs.t_s)
        step = _Step(
            index=0,
            stance=stance,
            t_start=t0,
            t_ssp=p.t_ssp_s,
            t_dsp=p.t_dsp_s,
            p_stance=obs.foot(stance),
            p_liftoff=obs.foot(stance.other),
            p_target=obs.foot(stance.other),
            z_ground_stance=self._z_ground0,
            z_ground_target=self._z_ground0,
        )
        self._replan_target(step, obs)
        self.log.append((obs.t_s, f'walking starts at {t0:.3f} s on the {stance.side} leg'))
        return step

    def _plan_next(self, cur: _Step, obs: Observation, preliminary: bool) -> _Step:
        p = self.p
        stance = cur.swing
        p_stance = cur.p_target.copy() if preliminary else obs.foot(stance)
        nxt = _Step(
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
        ep = self.episode
        if ep is not None and ep.k0 < nxt.index <= ep.k0 + 2:
            nxt.n_ds = nxt.index - ep.k0
            nxt.downstep_status = DOWNSTEP_PLANNED if ep.planned else DOWNSTEP_DETECTED
            nxt.depth_m = ep.depth_m
            b = ep.bounds(obs.t_s)
            nxt.t_start = cur.t_end
            if nxt.n_ds == 1:
                nxt.t_ssp, nxt.t_dsp = float(ep.durations[2]), float(ep.durations[3])
            else:
                nxt.t_ssp = max(0.05, float(b[5] - nxt.t_start) + 0.5 * p.t_ssp_s)
        self._replan_target(nxt, obs)
        return nxt

    # ---- downstep episodes ------------------------------------------------------------------

    def _durations(self, planned: bool, depth: float) -> np.ndarray:
        p = self.p
        if self.surfaces is None:  # no surfaces: nominal timing
            return np.array([0.5 * p.t_ssp_s, p.t_dsp_s, p.t_ssp_s, p.t_dsp_s, 0.5 * p.t_ssp_s])
        D = self.surfaces.phase_durations(kind_index(planned), depth)
        D[2] *= self.ssp2_scale(planned, depth)
        return D

    def ssp2_scale(self, planned: bool, depth_m: float) -> float:
        """The SSP2 scale (README, "Embedding the surfaces at 0.6 m/s"): linear in the depth
        from `episode_ssp2_scale_<kind>` at 0 cm to `episode_ssp2_scale_<kind>_10cm` at 10 cm,
        held beyond (a deeper drop gains more speed over the foot in the section)."""
        p = self.p
        if planned:
            s0, s10 = p.episode_ssp2_scale_planned, p.episode_ssp2_scale_planned_10cm
        else:
            s0, s10 = p.episode_ssp2_scale_unplanned, p.episode_ssp2_scale_unplanned_10cm
        f = min(max(depth_m, 0.0) / 0.1, 1.0)
        return float(s0 + (s10 - s0) * f)

    def _start_episode(self, step: _Step, planned: bool, t_detect: float = math.nan) -> None:
        p = self.p
        ep = _Episode(
            planned=planned,
            depth_m=step.depth_m,
            k0=step.index,
            leg_a=step.stance,
            t_vlo=step.t_start + 0.5 * p.t_ssp_s,
            durations=self._durations(planned, step.depth_m),
            t_detect=t_detect,
        )
        self.episode = ep
        if not planned and self.surfaces is not None:
            ep.blend = None
            nominal = np.array(self._nominal_vertical(step, t_detect))
            surf = np.array(self._surface_vertical(step, t_detect, ep))
            ep.blend = nominal - surf
        self.log.append(
            (
                self._t_now,
                f'downstep episode ({"planned" if planned else "unplanned"}'
                f', {step.depth_m:.3f} m) on step {step.index}',
            )
        )

    def _maybe_planned_downstep(self, step: _Step) -> None:
        """Designate `step` as the planned downstep step (n_ds = 0) if its target is in an
        announced section; decided before its VLO, the target is then kept inside the section
        and its SSP/DSP take the scaled human timing. Only a forward step from the near level
        (stance foot before the section) is a downstep: a robot that stalled beyond the section
        and steps back into it gets the nominal reference (the surfaces are forward walking)."""
        p = self.p
        ep = self.episode
        if ep is not None:
            if ep.planned and ep.k0 == step.index and step.n_ds < 0:  # a re-made step object
                self._designate(step, ep.section, ep)
            return
        if step.n_ds >= 0:
            return
        x_stance, x_target = float(step.p_stance[0]), float(step.p_target[0])
        for sec in self.sections:
            if (
                sec.planned
                and sec.x_start_m - p.section_margin_m <= x_target < sec.x_end_m
                and x_stance < sec.x_start_m  # from the near level (README: re-entry)
                and x_target > x_stance  # a forward step: the surfaces are forward downsteps
            ):
                self._designate(step, sec, None)
                self.log.append(
                    (self._t_now, f'step {step.index}: planned downstep of {sec.depth_m:.3f} m')
                )
                return

    def _designate(self, step: _Step, sec: Section, ep: _Episode | None) -> None:
        step.n_ds, step.downstep_status, step.depth_m = 0, DOWNSTEP_PLANNED, sec.depth_m
        step.section = sec
        D = self._durations(True, sec.depth_m)
        step.t_ssp = 0.5 * self.p.t_ssp_s + float(D[0])
        step.t_dsp = float(D[1])
        if ep is None:
            self._start_episode(step, planned=True)
            self.episode.section = sec

    # ---- H-LIP placement --------------------------------------------------------------------

    def _hlip_for(self, step: _Step) -> Hlip:
        """The H-LIP of the step's expected durations (`_expected_t_ssp`, its T_DSP)."""
        key = (round(self._expected_t_ssp(step), 4), round(step.t_dsp, 4))
        h = self._hlips.get(key)
        if h is None:
            h = Hlip(self.p.z_com_m, max(0.05, key[0]), max(0.0, key[1]), self.p.g_mps2)
            if len(self._hlips) > 64:
                self._hlips.clear()
            self._hlips[key] = h
        return h

    @staticmethod
    def _nominal(step: _Step) -> bool:
        """A flat-ground step with the nominal timing (no downstep role)."""
        return step.n_ds < 0 and step.downstep_status == DOWNSTEP_NONE

    def _expected_t_ssp(self, step: _Step) -> float:
        """The SSP duration the H-LIP predicts with [s].

        A touched or extending step: its own (the impact has happened / is "now"). A nominal
        step not yet touched down: the running estimate of the actual SSP of nominal steps
        (`_measure_step`), so that the pre-impact state is predicted at the expected touchdown
        and (A, B, K_db, orbits) are those of the step durations that actually happen. Any
        other step (downstep timing): its planned T_SSP.
        """
        if step.touched or step.extending or not self._nominal(step):
            return step.t_ssp
        if abs(step.t_ssp - self.p.t_ssp_s) > 1e-9:
            return step.t_ssp
        return self._t_ssp_est

    def _gain_for(self, step: _Step, hl: Hlip, sagittal: bool = True) -> np.ndarray:
        """The feedback gain K of u = u^H-LIP + K (x - x^H-LIP) for a step.

        `deadbeat_gain_model` 'expected': K_db of `hl` (the H-LIP of the expected durations).
        'nominal': the nominal H-LIP's K_db acting on the state carried on to the nominal SSP
        end, K = K_db,nominal e^{A_SSP (T_SSP - T_expected)}; the feedback is then the one of
        the planner without the estimate (its stability margins on the robot), while the orbit
        (x^H-LIP, u^H-LIP) and the prediction are those of the expected durations, so the fixed
        point (the speed) is unbiased. Equal to hl.K_db when T_expected = T_SSP.

        The sagittal K is then scaled by the speed schedule `velocity_gain_scale` (README: the
        H-LIP's deadbeat velocity gain over-corrects the full robot at speed); the coronal K
        (P2) by `coronal_gain_scale`, both components (README, "Coronal gain": the deadbeat
        coronal step over-corrected the lateral velocity after the short SSP of a pit step).
        """
        if sagittal:
            scale = np.array([1.0, self.velocity_gain_scale(self._v_cmd(step.t_ssp_end)[0])])
        else:
            scale = np.full(2, self.p.coronal_gain_scale)
        if self.p.deadbeat_gain_model == 'expected' or not self._nominal(step):
            return hl.K_db * scale
        dt = self.p.t_ssp_s - hl.t_ssp_s
        if abs(dt) < 1e-9:
            return self.hlip.K_db * scale
        return (self.hlip.K_db @ ssp_transition(self.hlip.lam, dt)) * scale

    def velocity_gain_scale(self, v_cmd_mps: float) -> float:
        """s of K = K_db diag(1, s): 1 up to gain_schedule_slow_mps of |commanded speed|, then
        linear down to velocity_gain_scale_fast at gain_schedule_fast_mps, constant beyond."""
        p = self.p
        return float(
            np.interp(
                abs(v_cmd_mps),
                [p.gain_schedule_slow_mps, p.gain_schedule_fast_mps],
                [1.0, p.velocity_gain_scale_fast],
            )
        )

    def _measure_step(self, cur: _Step, obs: Observation) -> None:
        """At a touchdown: update the SSP estimate and the bounded outer speed integral.

        SSP estimate: T_est += g (T_measured - T_est) over nominal steps (index >= 1), T_measured
        clipped to [early_touchdown_min_phase T_SSP, T_SSP + max_extension_s].
        Speed loop: v_2step = CoM displacement along the heading between the touchdowns of
        steps k-2 and k over their time (one full gait cycle, insensitive to a period-2
        oscillation); after the command ramp, dv += k_i (v_cmd - v_2step), |dv| <= bound.
        Model differences that the H-LIP does not capture (the w of x_{k+1} = A x_k + B u_k +
        w: non-constant height, CoM velocity not constant in the DSP, foot placement errors)
        shift the speed of the closed loop; the integral removes that bias.
        """
        p = self.p
        if not self._nominal(cur) or cur.index < 1 or self.episode is not None or cur.saturated:
            self._td_hist.clear()
            return
        t_meas = float(
            np.clip(
                obs.t_s - cur.t_start,
                p.early_touchdown_min_phase * p.t_ssp_s,
                p.t_ssp_s + p.max_extension_s,
            )
        )
        self._t_ssp_est += p.t_ssp_estimate_gain * (t_meas - self._t_ssp_est)
        self._td_hist = (
            self._td_hist + [(obs.t_s, np.asarray(obs.p_com_in_world[:2], dtype=float).copy())]
        )[-3:]
        if len(self._td_hist) < 3 or p.speed_integral_gain <= 0.0:
            return
        (t0, c0), _, (t2, c2) = self._td_hist
        vx_cmd = self._v_cmd(t0)[0]
        if vx_cmd != p.vx_mps or t2 - t0 <= 0.0:
            return  # still ramping
        v_meas = float((self._R.T @ (c2 - c0))[0]) / (t2 - t0)
        b = p.speed_correction_max_mps
        self._dvx_mps = float(
            np.clip(self._dvx_mps + p.speed_integral_gain * (vx_cmd - v_meas), -b, b)
        )

    def _v_cmd(self, t: float) -> tuple[float, float]:
        """Commanded (vx, vy) in the heading frame, ramped up from 0 at the walking start."""
        p = self.p
        ramp = max(0.0, t - self._t_walk) * p.accel_mps2
        vx = math.copysign(min(abs(p.vx_mps), ramp), p.vx_mps)
        vy = math.copysign(min(abs(p.vy_mps), ramp), p.vy_mps)
        return vx, vy

    def hlip_velocity(self, step: _Step, obs: Observation) -> np.ndarray:
        """The velocity (world x, y) of the H-LIP state in the SSP of `step` [m/s].

        'angular_momentum' (`hlip_velocity`): v = (L_y, -L_x) / (m z0), with L = L_com + m (c -
        p_c) x v_com the angular momentum about the stance contact point p_c (the foot point
        `foot_height_m` lower); for the LIP, L = m z0 v_com, and unlike the CoM velocity it
        changes only by the gravity torque m g (c - p_c) (the ALIP of Gong and Grizzle), so the
        swing leg's motion (the CoM velocity swings +-0.1-0.2 m/s with it) does not enter the
        prediction. 'com', or no angular momentum observed: the CoM velocity (the paper). The
        steps of a detected unplanned episode use `hlip_velocity_unplanned` unless it is 'same'.
        """
        v = np.asarray(obs.v_com_in_world, dtype=float)
        L = obs.l_com_in_world
        mode = self.p.hlip_velocity
        ep = self._episode_of(step)
        if (
            self.p.hlip_velocity_unplanned != 'same'
            and ep is not None
            and not ep.planned
            and math.isfinite(ep.t_detect)
        ):
            mode = self.p.hlip_velocity_unplanned
        if mode == 'com' or L is None or not np.all(np.isfinite(L)):
            return v[:2].copy()
        m, z0 = self.p.mass_kg, self.p.z_com_m
        r = np.asarray(obs.p_com_in_world, dtype=float) - step.p_stance
        r[2] += self.p.foot_height_m
        Lc = np.asarray(L, dtype=float) + m * np.cross(r, v)
        return np.array([Lc[1], -Lc[0]]) / (m * z0)

    def predicted_pre_impact(self, step: _Step, obs: Observation) -> np.ndarray:
        """H-LIP prediction of [[p_x, v_x], [p_y, v_y]] (heading frame) at the SSP end (in the
        SSP the velocity is `hlip_velocity`; before it, in the DSP, the CoM velocity)."""
        R = self._R
        rel = R.T @ (np.asarray(obs.p_com_in_world[:2]) - step.p_stance[:2])
        t = obs.t_s
        if t < step.t_start:  # the DSP before this step: constant velocity
            vel = R.T @ np.asarray(obs.v_com_in_world[:2])
            rel = rel + vel * (step.t_start - t)
            t_rem = self._expected_t_ssp(step)
        else:
            vel = R.T @ self.hlip_velocity(step, obs)
            t_rem = max(0.0, step.t_start + self._expected_t_ssp(step) - t)
        hl = self._hlip_for(step)
        return np.array([hl.predict_pre_impact([rel[i], vel[i]], t_rem) for i in (0, 1)])

    def _replan_target(self, step: _Step, obs: Observation) -> None:
        """u = u^H-LIP + K_db (x - x^H-LIP) per axis (P1 sagittal, P2 coronal)."""
        p = self.p
        # (while extending, the SSP end has passed: the prediction is "impact now")
        x_pre = self.predicted_pre_impact(step, obs)
        hl = self._hlip_for(step)
        vx, vy = self._v_cmd(step.t_ssp_end)
        o1 = hl.orbit_p1(vx + self._dvx_mps if self._nominal(step) else vx)
        K = self._gain_for(step, hl)
        K_y = self._gain_for(step, hl, sagittal=False)
        ux = hl.step_size(x_pre[0], o1.x_pre, o1.u_m, K)
        t_dsp_sat = min(p.t_dsp_saturated_s, p.t_dsp_s)
        if (
            self._nominal(step)
            and not step.touched
            and not step.saturated
            and t_dsp_sat < step.t_dsp
            and abs(ux) > p.max_step_x_m
        ):
            # saturated step (push / speed surge): the CoM travels v T_DSP in the DSP (0.15 m
            # at 1.5 m/s), which a capped step cannot make up; shorten this step's DSP
            # (latched until its touchdown) and place it with the H-LIP of that timing
            step.t_dsp = t_dsp_sat
            step.saturated = True
            self.log.append((self._t_now, f'step {step.index}: saturated, DSP {t_dsp_sat:g} s'))
            return self._replan_target(step, obs)
        ux = float(np.clip(ux, -p.max_step_x_m, p.max_step_x_m))
        o2 = hl.orbit_p2(vy, p.step_width_m)
        if step.stance == Leg.RIGHT:  # the left foot lands: u = y_left - y_right > 0
            uy = hl.step_size(x_pre[1], o2.x_pre_stance_right, o2.u_left_m, K_y)
            uy = float(np.clip(uy, p.min_width_m, p.max_width_m))
        else:
            uy = hl.step_size(x_pre[1], o2.x_pre_stance_left, o2.u_right_m, K_y)
            uy = float(np.clip(uy, -p.max_width_m, -p.min_width_m))
        xy = step.p_stance[:2] + self._R @ np.array([ux, uy])
        step.p_target = np.array([xy[0], xy[1], step.p_target[2]])
        if (
            step.index == 0
            or step.t_start > self._t_now
            or (self._t_now < step.t_start + 0.5 * step.t_ssp)
        ):
            self._maybe_planned_downstep(step)  # decided before the VLO at the latest
        sec = step.section
        if step.n_ds == 0 and step.downstep_status == DOWNSTEP_PLANNED and sec is not None:
            lo = sec.x_start_m + p.section_margin_m
            hi = sec.x_end_m - p.section_margin_m
            if lo < hi:
                step.p_target[0] = float(np.clip(step.p_target[0], lo, hi))
            else:
                step.p_target[0] = 0.5 * (sec.x_start_m + sec.x_end_m)
        elif step.n_ds >= 1 or step.downstep_status == DOWNSTEP_NONE:
            self._clear_far_edges(step)
        if step.extending:
            return  # the foot keeps descending; the expected ground is known or being measured
        self._set_vertical_target(step)

    def _clear_far_edges(self, step: _Step) -> None:
        """A foot must not land on the far edge of a known lowered section (half on each
        level): a target within section_margin_m of x_end moves to x_end + section_margin_m
        (the step back up lands on the level ground beyond it, as in the human trials). Without
        this the target of the step after a one-step section crossed the edge back and forth
        with every H-LIP re-plan, and its expected ground (and swing profile) with it."""
        m = self.p.section_margin_m
        x = float(step.p_target[0])
        for sec in self.sections:
            if math.isfinite(sec.x_end_m) and sec.x_end_m - m <= x < sec.x_end_m + m:
                step.p_target[0] = sec.x_end_m + m
                return

    def _set_vertical_target(self, step: _Step) -> None:
        """Expected ground at the target, slope theta, swing profile."""
        p = self.p
        # the ground under the lift-off point from the terrain model (the measured foot may
        # already be rising when the step starts: on flat ground 1-3 cm, which made the step
        # a DOWNSTEP profile); the lower of the two when the foot stands on an edge
        z_lift = min(step.p_liftoff[2] - p.foot_height_m, self.ground_at(step.p_liftoff[0]))
        z_ground = self.ground_at(step.p_target[0])
        if step.downstep_status == DOWNSTEP_DETECTED and step.n_ds == 0:
            z_ground = min(z_ground, step.z_ground_target)  # keep the measured depth
        step.z_ground_target = z_ground
        step.p_target[2] = z_ground + p.foot_height_m
        rise = z_ground - z_lift
        if rise < -0.01:
            step.profile = SwingProfile.DOWNSTEP
        elif rise > 0.01:
            step.profile = SwingProfile.STEP_UP
        elif step.n_ds == 1:
            step.profile = SwingProfile.AFTER_DOWNSTEP
        else:
            step.profile = SwingProfile.NOMINAL
        if abs(rise) > 0.01:
            if step.n_ds == 0 and step.downstep_status == DOWNSTEP_PLANNED:
                # planned: theta from the PREVIOUS step size and the known depth (Sec. III-B)
                u = (
                    self._prev_step_size
                    if self._prev_step_size > 0
                    else self.p.vx_mps * (self.p.t_ssp_s + self.p.t_dsp_s)
                )
            else:
                u = float(np.hypot(*(step.p_target[:2] - step.p_stance[:2])))
            step.slope_rad = slope_from_depth(-rise, u)
        else:
            step.slope_rad = 0.0

    def _target_moved(self, step: _Step, t: float, min_interval: float | None = None) -> bool:
        dt_min = self.p.replan_min_interval_s if min_interval is None else min_interval
        if t - step.last_pub_t < dt_min:
            return False
        d = np.abs(step.p_target - step.last_pub_target)
        return bool(np.any(~np.isfinite(d)) or np.max(d) > self.p.replan_threshold_m)

    # ---- late touchdown ----------------------------------------------------------------------

    def _start_extension(self, cur: _Step, obs: Observation) -> None:
        ref = cur.ref
        z_end = cur.p_target[2]
        vz_end = -self.p.v_touchdown_mps
        if ref is not None:
            s = evaluate(replace(ref), obs.t_s)
            if s.domain == 1:
                z_end, vz_end = float(s.p_swing[2]), float(s.v_swing[2])
        cur.ext_start = obs.t_s
        cur.ext_target0 = cur.p_target[:2].copy()
        cur.target_rate, cur.target_rate_at = np.zeros(2), None
        # from the foot when it is below the reference (a foot 8 mm low at the SSP end was
        # pulled back up 6 mm before it descended: 40 ms lost, README "Session 8")
        z_end = min(z_end, float(obs.foot(cur.swing)[2]))
        cur.ext_z0, cur.ext_vz0 = z_end, min(vz_end, 0.0)

    # ---- vertical references (z_com^d, F^d) -----------------------------------------------

    def _nominal_vertical(self, step: _Step, t: float):
        """Flat H-LIP height over the stance ground; F = m g in SSP, smoothstep in the DSP."""
        W = self._weight
        z = step.z_ground_stance + self.p.z_com_m
        t_td = step.t_start + step.t_ssp
        if step.extending and not step.touched:
            t_td = step.ext_start + self.p.max_extension_s
        if t < t_td or step.t_dsp <= 0.0:
            return z, 0.0, W, 0.0, 0.0, 0.0
        w, dw = smoothstep((t - t_td) / step.t_dsp)
        dw /= step.t_dsp
        return z, 0.0, W * (1 - w), -W * dw, W * w, W * dw

    def _surface_vertical(self, step: _Step, t: float, ep: _Episode):
        """z_com^d and F^d from the Cassie-scaled surfaces at time t of the episode."""
        b = ep.bounds(self._t_now)
        i = int(np.clip(np.searchsorted(b, t, side='right') - 1, 0, 4))
        T = max(1e-3, b[i + 1] - b[i])
        phi = float(np.clip((t - b[i]) / T, 0.0, 1.0))
        v = self._episode_sample(ep, i, phi, T)
        z = self._z_ground0 + self.p.z_com_m + v['dz_offset']
        if step.stance == ep.leg_a:
            fs, dfs, fw, dfw = v['fa'], v['dfa'], v['fb'], v['dfb']
        else:
            fs, dfs, fw, dfw = v['fb'], v['dfb'], v['fa'], v['dfa']
        out = np.array([z, v['ddz_offset'], fs, dfs, fw, dfw])
        r = self.p.episode_end_blend
        if i == 4 and r > 0.0 and phi > 1.0 - r:
            # C1 hand-over to the nominal at the window end: the human surfaces end at the VLO
            # with the CoM still rising (0.1-0.2 m/s), the nominal reference has rate 0
            w, dw = smoothstep((phi - (1.0 - r)) / r)
            dw /= r * T
            nom = np.array(self._nominal_vertical(step, t))
            out[1::2] = out[1::2] * (1 - w) + nom[1::2] * w + (nom[0::2] - out[0::2]) * dw
            out[0::2] = out[0::2] * (1 - w) + nom[0::2] * w
        if ep.blend is not None and math.isfinite(ep.t_detect) and t >= ep.t_detect:
            Tb = self.p.detect_blend_s
            w, dw = smoothstep((t - ep.t_detect) / Tb)
            w, dw = 1 - w, -dw / Tb
            out[0::2] += ep.blend[0::2] * w
            out[1::2] += ep.blend[1::2] * w + ep.blend[0::2] * dw
        Ta = self.p.touchdown_anchor_s
        if ep.anchor is not None and ep.t_td1 <= t < ep.t_td1 + Ta:
            e, de, dde, ddde = (
                d / Ta**k for k, d in enumerate(bezier_eval(ep.anchor, (t - ep.t_td1) / Ta, 4))
            )
            out[0] += e
            out[1] += de
            f = np.maximum(out[2::2], 0.0)  # the stance and swing legs' F^d
            share = f / f.sum() if f.sum() > 0.0 else np.array([1.0, 0.0])
            out[2::2] += self.p.mass_kg * dde * share
            out[3::2] += self.p.mass_kg * ddde * share  # (the share's own rate left out)
        return tuple(out)

    def _episode_sample(self, ep: _Episode, i: int, phi: float, T: float) -> dict:
        """The surfaces at (phase i, phi) of the episode's kind and depth, in its embedding
        (`episode_embedding_*`), with rates for the phase duration T."""
        kind = kind_index(ep.planned)
        v = self.surfaces.sample_phase(kind, i, phi, ep.depth_m, T)
        embedding = (
            self.p.episode_embedding_planned if ep.planned else self.p.episode_embedding_unplanned
        )
        if embedding == 'relative':
            v0 = self.surfaces.sample_phase(kind, i, phi, 0.0, T)  # the human 0 cm walk
            v = self._relative_sample(v, v0, i, phi, T)
        return v

    def _relative_sample(self, v: dict, v0: dict, i: int, phi: float, T: float) -> dict:
        """`episode_embedding_*` 'relative': the downstep surface minus the 0 cm walk at the same
        phase, dz_offset = dz(h) - dz(0), F_total = W + F_H,tot(h) - F_H,tot(0) (both scaled:
        the total GRF difference is m_C times the difference of the vertical accelerations, so
        F^d stays consistent with z_com^d); leg A carries it in SSP1 and SSP3, leg B in SSP2;
        in DSP1 (B lands) and DSP2 (A lands) the load moves to the landing leg by a smoothstep
        over the first `episode_dsp_split_fraction` of the phase."""
        total = self._weight + (v['fa'] + v['fb']) - (v0['fa'] + v0['fb'])
        dtotal = (v['dfa'] + v['dfb']) - (v0['dfa'] + v0['dfb'])
        out = dict(v)
        out['dz_offset'] = v['dz_offset'] - v0['dz_offset']
        out['ddz_offset'] = v['ddz_offset'] - v0['ddz_offset']
        if i in (0, 2, 4):
            a_share, da_share = float(i != 2), 0.0
        else:
            r = self.p.episode_dsp_split_fraction
            w, dw = smoothstep(phi / r)  # share of the landing leg
            dw /= r * T
            a_share, da_share = (1.0 - w, -dw) if i == 1 else (w, dw)
        out['fa'] = total * a_share
        out['dfa'] = dtotal * a_share + total * da_share
        out['fb'] = total * (1.0 - a_share)
        out['dfb'] = dtotal * (1.0 - a_share) - total * da_share
        return out

    def _episode_of(self, step: _Step) -> _Episode | None:
        """The current episode if `step` is one of its three steps (n_ds = 0, 1, 2), else None."""
        ep = self.episode
        return ep if ep is not None and ep.k0 <= step.index <= ep.k0 + 2 else None

    def _in_window(self, step: _Step, t: float) -> bool:
        ep = self._episode_of(step)
        if ep is None or self.surfaces is None:
            return False
        if not ep.planned and not (math.isfinite(ep.t_detect) and t >= ep.t_detect):
            return False
        b = ep.bounds(self._t_now)
        return bool(b[0] <= t <= b[5])

    def _vertical_knots(self, step: _Step, t0: float, t_ssp_ref: float):
        """Knots (step clock from t0) and the six channels for a step's reference."""
        T = t_ssp_ref + step.t_dsp
        taus = {0.0, t_ssp_ref, T}
        if self.episode is not None and self._in_window_any(step, t0, t0 + T):
            b = self.episode.bounds(self._t_now)
            lo = max(t0, b[0], self.episode.t_detect if not self.episode.planned else -math.inf)
            hi = min(t0 + T, b[5])
            n = max(2, int(math.ceil((hi - lo) / self.p.knot_spacing_s)) + 1)
            taus.update(float(v - t0) for v in np.linspace(lo, hi, n))
            taus.update(float(v - t0) for v in b if t0 <= v <= t0 + T)
            if self.episode.anchor is not None:
                t_a = self.episode.t_td1 + self.p.touchdown_anchor_s
                if t0 <= t_a <= t0 + T:
                    taus.add(float(t_a - t0))
        knots = np.array(sorted(taus))
        knots = knots[np.concatenate([[True], np.diff(knots) > 1e-4])]
        vals = np.array([self._vertical(step, t0 + k) for k in knots])
        return knots, vals

    def _in_window_any(self, step: _Step, ta: float, tb: float) -> bool:
        """The episode's surface window overlaps [ta, tb] for this step."""
        ep = self._episode_of(step)
        if ep is None or self.surfaces is None:
            return False
        b = ep.bounds(self._t_now)
        lo = b[0] if ep.planned else max(b[0], ep.t_detect)
        return bool(math.isfinite(lo) and lo <= tb and ta <= b[5])

    def _vertical(self, step: _Step, t: float):
        if self._in_window(step, t):
            ep = self.episode
            if self._yielding(step, t, ep):
                return self._yield_vertical(step, t, ep)
            return self._surface_vertical(step, t, ep)
        return self._nominal_vertical(step, t)

    def _yielding(self, step: _Step, t: float, ep: _Episode) -> bool:
        """`detect_yield_mps2` > 0: the downstep step of an unplanned episode between the
        detection and the touchdown."""
        return (
            self.p.detect_yield_mps2 > 0.0
            and not ep.planned
            and step.index == ep.k0
            and ep.t_detect <= t
            and not (math.isfinite(ep.t_td1) and t >= ep.t_td1)
        )

    def _yield_vertical(self, step: _Step, t: float, ep: _Episode):
        """The stance leg yields (planner README, "Session 11"): from the detection z_com^d
        falls from the nominal height with the constant acceleration a = `detect_yield_mps2`,
        z_com^d = z_nom - a tau^2 / 2, and F^d = m (g - a) on the stance leg (the swing leg's
        is 0), consistent with it; the fall stops at the drop D(h) of the human surfaces at the
        touchdown (DSP1 start) for the current depth estimate h, where z_com^d holds with
        F^d = W. The paper: "the change in vertical CoM height during [an unplanned] downstep
        is predominantly caused by the passive pendulum properties of the stance leg"."""
        p, W = self.p, self._weight
        z_nom = step.z_ground_stance + p.z_com_m
        tau, a = t - ep.t_detect, p.detect_yield_mps2
        fall = 0.5 * a * tau * tau
        cap = self._touchdown_drop(ep)
        if fall >= cap:
            return z_nom - cap, 0.0, W, 0.0, 0.0, 0.0
        return z_nom - fall, -a * tau, p.mass_kg * (p.g_mps2 - a), 0.0, 0.0, 0.0

    def _touchdown_drop(self, ep: _Episode) -> float:
        """D(h) >= 0: how far z_com^d of the episode's embedding is below the flat height at
        the start of DSP1 (the human's touchdown on the lowered ground) at depth h. Memoized
        per (depth, T_DSP1): `_yield_vertical` asks for it at every knot of every re-publish
        (up to 36 times in a 5 ms planner tick), while the depth estimate changes per tick."""
        T1 = max(1e-3, float(ep.durations[1]))
        memo = ep.drop_memo
        if memo is None or memo[0] != ep.depth_m or memo[1] != T1:
            v = self._episode_sample(ep, 1, 0.0, T1)
            memo = ep.drop_memo = (ep.depth_m, T1, max(0.0, -float(v['dz_offset'])))
        return memo[2]

    # ---- references --------------------------------------------------------------------------

    def _make_stand_ref(self, obs: Observation, shift: bool) -> StepReference:
        """STAND references (both feet down, C1 knots).

        hold (shift=False): z_com ramps from its measured value to the walking height over
        t_stand_ramp_s, CoM xy target over the middle of the feet, each foot m g / 2.
        shift (published t_stand_shift_s before walking): the CoM xy target moves (quintic) by
        stand_shift_m towards the first stance foot and, over the last t_weight_shift_s, the GRF
        moves onto that foot, so that the first SSP starts near the H-LIP's P2 orbit.
        """
        p = self.p
        t0 = obs.t_s
        stance = Leg.LEFT if p.first_stance_leg == 'left' else Leg.RIGHT
        mid = 0.5 * (obs.p_left_foot_in_world[:2] + obs.p_right_foot_in_world[:2])
        z1 = self._z_ground0 + p.z_com_m
        W = self._weight
        if not shift:
            z0 = float(obs.p_com_in_world[2])
            knots = np.array([0.0, p.t_stand_ramp_s])
            z, gs, gw = np.array([z0, z1]), np.full(2, W / 2), np.full(2, W / 2)
            ctrl, t_ssp = np.array([mid]), p.t_stand_ramp_s
        else:
            to_stance = obs.foot(stance)[:2] - mid
            d = min(p.stand_shift_m, float(np.linalg.norm(to_stance)))
            shifted = mid + to_stance / max(1e-9, float(np.linalg.norm(to_stance))) * d
            D = max(1e-3, self._t_walk - t0)
            t_w0 = max(0.0, D - p.t_weight_shift_s)
            knots = np.array([0.0, t_w0, D]) if t_w0 > 0.0 else np.array([0.0, D])
            n = len(knots)
            z_now = evaluate(self._stand_ref, t0).z_com if self._stand_ref else z1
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
            ground_height=self._z_ground0,
            p_com_xy_stand=np.asarray(ctrl, dtype=float),
        )
        ref.validate()
        return ref

    def _publish(self, step: _Step, t: float) -> StepReference:
        """Build the StepReference of a step as planned now (and remember what was sent)."""
        p = self.p
        if step.extending:  # re-based at the extension start: a descent window
            t0 = step.ext_start
            t_ssp_ref = max(1e-3, step.t_touch - t0) if step.touched else p.max_extension_s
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
                    chase_ctrl(step.p_target[i], step.target_rate[i], tau, t_ssp_ref)
                    for i in (0, 1)
                )
        else:
            t0 = step.t_start
            t_ssp_ref = step.t_ssp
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
                z_base_m=self.ground_at(step.p_liftoff[0]) + p.foot_height_m,
            )
        knots, V = self._vertical_knots(step, t0, t_ssp_ref)
        z, dz, gs, dgs, gw, dgw = (V[:, i].copy() for i in range(6))
        vx, vy = self._v_cmd(step.t_ssp_end)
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
            velocity_x=vx,
            velocity_y=vy,
            ground_height=step.z_ground_target,
            slope=step.slope_rad,
            downstep_status=step.downstep_status,
            downstep_depth=step.depth_m,
            steps_since_downstep=step.n_ds,
        )
        ref.validate()
        step.ref = ref
        step.last_pub_t = t
        step.last_pub_target = step.p_target.copy()
        return ref


__all__ = ['Planner', 'Section', 'hermite']
