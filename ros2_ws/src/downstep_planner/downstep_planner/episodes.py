"""Downstep episodes: the five-phase window of a planned or detected downstep and its timing.

An episode runs from the VLO before the downstep step (n_ds = 0) to the VLO of the step
n_ds = 2: SSP1 DSP1 SSP2 DSP2 SSP3 as in the human data (paper Sec. II-B), with the phase
durations of the Cassie-scaled surfaces (paper Eq. step_time_scaling, surfaces.CassieSurfaces).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import TYPE_CHECKING

from downstep_common.reference import DOWNSTEP_DETECTED, DOWNSTEP_PLANNED
from downstep_common.reference_sample import Leg
from downstep_common.state import Observation
import numpy as np

from downstep_planner import vertical
from downstep_planner.hlip import slope_from_depth
from downstep_planner.params import PlannerParams
from downstep_planner.surfaces import CassieSurfaces, kind_index
from downstep_planner.swing import anchor_ctrl
from downstep_planner.terrain_belief import Section, TerrainBelief

if TYPE_CHECKING:
    from downstep_planner.stepping import Step


@dataclass
class Episode:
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
    drop_memo: tuple | None = None  # unplanned: (depth, T_DSP1, D) of `vertical.touchdown_drop`

    def covers(self, step_index: int) -> bool:
        """The step is one of the episode's three steps (n_ds = 0, 1, 2)."""
        return self.k0 <= step_index <= self.k0 + 2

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


def ssp2_scale(planned: bool, depth_m: float, p: PlannerParams) -> float:
    """The SSP2 scale (README, "Embedding the surfaces at 0.6 m/s"): linear in the depth
    from `episode_ssp2_scale_<kind>` at 0 cm to `episode_ssp2_scale_<kind>_10cm` at 10 cm,
    held beyond (a deeper drop gains more speed over the foot in the section)."""
    if planned:
        s0, s10 = p.episode_ssp2_scale_planned, p.episode_ssp2_scale_planned_10cm
    else:
        s0, s10 = p.episode_ssp2_scale_unplanned, p.episode_ssp2_scale_unplanned_10cm
    f = min(max(depth_m, 0.0) / 0.1, 1.0)
    return float(s0 + (s10 - s0) * f)


def durations(
    planned: bool, depth_m: float, p: PlannerParams, surfaces: CassieSurfaces | None
) -> np.ndarray:
    """The five phase durations of an episode [s]: the Cassie-scaled human ones (paper Eq.
    step_time_scaling) with SSP2 times `ssp2_scale`; the nominal timing without surfaces."""
    if surfaces is None:
        return np.array([0.5 * p.t_ssp_s, p.t_dsp_s, p.t_ssp_s, p.t_dsp_s, 0.5 * p.t_ssp_s])
    D = surfaces.phase_durations(kind_index(planned), depth_m)
    D[2] *= ssp2_scale(planned, depth_m, p)
    return D


def start_episode(
    step: Step,
    planned: bool,
    t_detect: float,
    p: PlannerParams,
    surfaces: CassieSurfaces | None,
    z_ground0_m: float,
    t_now_s: float,
) -> Episode:
    """The episode whose downstep step is `step` (its first VLO at the middle of its nominal
    SSP); unplanned: with the blend from the nominal reference at the detection."""
    ep = Episode(
        planned=planned,
        depth_m=step.depth_m,
        k0=step.index,
        leg_a=step.stance,
        t_vlo=step.t_start + 0.5 * p.t_ssp_s,
        durations=durations(planned, step.depth_m, p, surfaces),
        t_detect=t_detect,
    )
    if not planned and surfaces is not None:
        nominal = np.array(vertical.nominal_vertical(step, t_detect, p))
        surf = np.array(
            vertical.surface_vertical(step, ep, t_detect, p, surfaces, z_ground0_m, t_now_s)
        )
        ep.blend = nominal - surf
    return ep


def designate(step: Step, sec: Section, p: PlannerParams, surfaces: CassieSurfaces | None) -> None:
    """Make `step` the planned downstep step (n_ds = 0) into `sec`: its SSP/DSP take the scaled
    human timing (it starts half a nominal SSP before the first VLO)."""
    step.n_ds, step.downstep_status, step.depth_m = 0, DOWNSTEP_PLANNED, sec.depth_m
    step.section = sec
    D = durations(True, sec.depth_m, p, surfaces)
    step.t_ssp = 0.5 * p.t_ssp_s + float(D[0])
    step.t_dsp = float(D[1])


def clip_into_section(step: Step, p: PlannerParams) -> None:
    """The planned downstep step's target stays `section_margin_m` inside its section (the
    middle of a section shorter than two margins)."""
    sec = step.section
    lo = sec.x_start_m + p.section_margin_m
    hi = sec.x_end_m - p.section_margin_m
    if lo < hi:
        step.p_target[0] = float(np.clip(step.p_target[0], lo, hi))
    else:
        step.p_target[0] = 0.5 * (sec.x_start_m + sec.x_end_m)


def set_detected_depth(
    cur: Step,
    depth_m: float,
    ep: Episode | None,
    terrain: TerrainBelief,
    p: PlannerParams,
    surfaces: CassieSurfaces | None,
) -> None:
    """An unplanned downstep of depth_m under the swing target of `cur`: the section in the
    terrain belief, the step's expected ground and slope, and the episode's depth and timing."""
    cur.depth_m = depth_m
    base = terrain.z_ground0_m
    terrain.detected(float(cur.p_target[0]), depth_m, p.unplanned_section_length_m)
    cur.z_ground_target = base - depth_m
    cur.p_target[2] = cur.z_ground_target + p.foot_height_m
    cur.slope_rad = slope_from_depth(
        depth_m, float(np.hypot(*(cur.p_target[:2] - cur.p_stance[:2])))
    )
    if ep is not None and ep.k0 == cur.index:
        ep.depth_m = depth_m
        ep.durations = durations(False, depth_m, p, surfaces)


def on_touchdown(cur: Step, t: float, ep: Episode | None, late_dsp_s: float | None) -> None:
    """A touchdown of one of the episode's first two steps: record it, and give the step the
    episode's DSP1 / DSP2 (`late_dsp_s`: the shorter DSP after a late touchdown, which the
    surfaces' DSP1 then follows)."""
    if ep is not None:
        if cur.index == ep.k0:
            ep.t_td1 = t
            cur.t_dsp = float(ep.durations[1])
        elif cur.index == ep.k0 + 1:
            ep.t_td2 = t
            cur.t_dsp = float(ep.durations[3])
    if late_dsp_s is not None:
        cur.t_dsp = min(cur.t_dsp, late_dsp_s)
        if ep is not None and cur.index == ep.k0:
            ep.durations[1] = cur.t_dsp  # the surfaces' DSP1 stays aligned with the step


def anchor_at_touchdown(
    cur: Step,
    obs: Observation,
    ep: Episode,
    p: PlannerParams,
    surfaces: CassieSurfaces | None,
    z_ground0_m: float,
    t_now_s: float,
) -> tuple[float, float] | None:
    """Touchdown re-anchoring (README, "Re-anchoring at the unplanned touchdown"): sets
    `ep.anchor` from the offsets of the measured CoM height and vertical velocity from the
    surfaces' z_com^d at the late touchdown, and the offset that makes the reference's
    acceleration zero there (the surfaces' own is (F^d_total - W) / m); returns the two offsets
    (or None: no anchor)."""
    ep.anchor = None
    if (
        ep.planned
        or p.touchdown_anchor_s <= 0.0
        or not vertical.in_window(cur, ep, obs.t_s, surfaces, t_now_s)
    ):
        return None
    z, dz, fs, _dfs, fw, _dfw = vertical.surface_vertical(
        cur, ep, obs.t_s, p, surfaces, z_ground0_m, t_now_s
    )
    a = (fs + fw - vertical.weight(p)) / p.mass_kg
    de, dv = float(obs.p_com_in_world[2]) - z, float(obs.v_com_in_world[2]) - dz
    ep.anchor = anchor_ctrl(de, dv, -a, p.touchdown_anchor_s)
    return de, dv


def shape_next_step(nxt: Step, ep: Episode | None, t_now_s: float, p: PlannerParams) -> None:
    """The steps n_ds = 1, 2 of an episode: status, depth and timing (SSP2 / DSP2; the step
    n_ds = 2 lasts to half a nominal SSP past the window end)."""
    if ep is not None and ep.k0 < nxt.index <= ep.k0 + 2:
        nxt.n_ds = nxt.index - ep.k0
        nxt.downstep_status = DOWNSTEP_PLANNED if ep.planned else DOWNSTEP_DETECTED
        nxt.depth_m = ep.depth_m
        b = ep.bounds(t_now_s)
        if nxt.n_ds == 1:
            nxt.t_ssp, nxt.t_dsp = float(ep.durations[2]), float(ep.durations[3])
        else:
            nxt.t_ssp = max(0.05, float(b[5] - nxt.t_start) + 0.5 * p.t_ssp_s)
