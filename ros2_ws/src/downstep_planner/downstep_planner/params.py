"""The planner's parameters: one frozen, validated dataclass, loadable from config/planner.yaml."""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from pathlib import Path

import yaml

#: Cassie's total mass in the reference MJCF (agility_cassie/scene.xml, body_subtreemass[0]).
CASSIE_MASS_KG = 33.312
#: The human subject's mass used by the authors of the data set (data README).
HUMAN_MASS_KG = 66.5138


@dataclass(frozen=True)
class PlannerParams:
    """Gait, stepping, swing and downstep parameters (units in every comment)."""

    # --- robot / model
    mass_kg: float = CASSIE_MASS_KG  # total robot mass [kg]
    g_mps2: float = 9.81  # gravity [m/s^2]
    foot_height_m: float = 0.02  # foot point (capsule centre) above ground at contact [m]

    # --- gait (H-LIP)
    # The velocity of the H-LIP state in single support: 'angular_momentum' = L / (m z0) with L
    # the angular momentum about the stance contact point (the ALIP of Gong and Grizzle; needs
    # PlannerObservation.l_com_in_world, else the CoM velocity is used); 'com' = the CoM
    # velocity (the paper; the default: the ALIP state everywhere loses planned 2.5 / 5 cm
    # downsteps, README "Unplanned downstep") [-]
    hlip_velocity: str = 'com'
    # ... in the steps of a detected unplanned episode (the late step and the two after it):
    # 'same' = hlip_velocity, or 'com' / 'angular_momentum' (README "Unplanned downstep") [-]
    hlip_velocity_unplanned: str = 'angular_momentum'
    z_com_m: float = 0.85  # nominal walking CoM height above the stance ground, H-LIP z0 [m]
    t_ssp_s: float = 0.35  # single-support duration [s]
    t_dsp_s: float = 0.1  # double-support duration [s]
    step_width_m: float = 0.27  # nominal lateral foot distance (P2 orbit) [m]
    vx_mps: float = 0.4  # commanded forward speed (heading frame) [m/s]
    vy_mps: float = 0.0  # commanded lateral speed (heading frame) [m/s]
    heading_rad: float = 0.0  # walking heading, world yaw [rad]
    accel_mps2: float = 0.5  # ramp of the commanded speed from 0 after walking starts [m/s^2]
    max_step_x_m: float = 0.6  # |sagittal step size| limit [m]
    min_width_m: float = 0.04  # lateral foot distance limits (README "Coronal gain") [m]
    max_width_m: float = 0.45  # [m]
    t_ssp_estimate_gain: float = 0.3  # weight of each measured nominal SSP in the running
    #   estimate of the touchdown time that the H-LIP predicts with (0: nominal t_ssp_s) [-]
    speed_integral_gain: float = 0.15  # outer speed loop: correction += gain * (v_cmd - v_2step)
    #   at every touchdown, added to the P1 orbit speed (0: off) [-]
    speed_correction_max_mps: float = 0.15  # |outer speed correction| bound [m/s]
    deadbeat_gain_model: str = 'nominal'  # K of the step size: 'nominal' (K_db of the nominal
    #   H-LIP at the nominal SSP end) or 'expected' (K_db of the expected-duration H-LIP) [-]
    velocity_gain_scale_fast: float = 0.6  # K = K_db diag(1, s): s of the velocity gain at and
    #   above gain_schedule_fast_mps, 1 at and below gain_schedule_slow_mps, linear between (1:
    #   the paper's deadbeat gain at every speed) [-]
    coronal_gain_scale: float = 0.8  # K_y = s_y K_db: the coronal (P2) feedback gain, both
    #   components, scaled (1: the paper's deadbeat gain; README "Coronal gain") [-]
    gain_schedule_slow_mps: float = 0.3  # |commanded speed| up to which s = 1 [m/s]
    gain_schedule_fast_mps: float = 0.9  # |commanded speed| from which s is the fast value [m/s]
    t_dsp_saturated_s: float = 0.05  # DSP of a nominal step whose H-LIP step exceeds
    #   max_step_x_m (push / speed surge recovery: less CoM travel in the DSP); >= t_dsp_s: off [s]

    # --- start-up
    t_walk_start_s: float = 2.0  # sim time walking starts (stand before) [s]; inf: stand
    t_stand_after_release_s: float = 0.8  # ... but at least this long after the release [s]
    first_stance_leg: str = 'left'  # stance leg of the first step: 'left' or 'right'
    t_weight_shift_s: float = 0.3  # STAND: GRF moves onto the first stance leg over this [s]
    stand_shift_m: float = 0.09  # STAND: CoM target shift towards the first stance foot [m]
    t_stand_shift_s: float = 0.8  # ... during the last this long before walking [s]
    t_stand_ramp_s: float = 0.5  # STAND: z_com ramps from its start value to z_com_m [s]
    t_publish_ahead_s: float = 0.15  # publish the first step this long before it starts [s]
    stand_republish_s: float = 0.25  # STAND: re-publish the stand reference this often [s]

    # --- swing foot
    swing_clearance_m: float = 0.1  # apex above the higher end of the swing [m]
    step_up_margin_m: float = 0.03  # extra apex when stepping up [m]
    v_touchdown_mps: float = 0.05  # downward swing-foot speed at touchdown [m/s]
    replan_threshold_m: float = 0.005  # re-publish when the swing target moved this much [m]
    replan_min_interval_s: float = 0.02  # at most one H-LIP re-plan per this [s]
    freeze_phase: float = 0.85  # no horizontal re-plan after this SSP phase [-]

    # --- touchdown handling
    early_touchdown_min_phase: float = 0.5  # swing contact after this SSP phase ends the SSP [-]
    max_extension_s: float = 0.25  # late touchdown: SSP extended at most this long [s]
    extension_max_advance_m: float = 0.03  # late touchdown: the H-LIP target moves at most
    # this far FORWARD (along the heading) from its position at the extension start; the
    # lateral target is free (README "Late touchdown": a one-step section leaves a late foot
    # a few cm before its toe meets the far riser) [m]
    extension_chase_max_speed_mps: float = 2.0  # late touchdown: the horizontal swing
    # reference is the re-planned target moving at its own rate, clipped to this [m/s]
    t_dsp_late_s: float = 0.05  # DSP after a late touchdown (the CoM is over the late foot;
    # a nominal DSP lets it run ahead, README "Late touchdown"); >= t_dsp_s: off [s]
    descent_speed_mps: float = 0.8  # swing foot keeps descending at this speed when late [m/s]
    descent_blend_s: float = 0.03  # blend from the swing velocity to the descent [s]

    # --- downsteps
    penetration_threshold_m: float = 0.015  # unplanned detection: foot below expected ground [m]
    max_depth_m: float = 0.2  # deepest downstep believed [m]
    surface_extrapolate_m: float = 0.125  # surfaces: linear past 10 cm up to this, then clamp [m]
    unplanned_section_length_m: float = 0.2  # assumed length of a detected lowered section [m]
    default_section_length_m: float = 0.35  # planned section length when announced as NaN/0 [m]
    section_margin_m: float = 0.12  # foot point this far inside a planned section, and beyond
    # its far edge for the steps after it (foot half extent 0.10 m + 2 cm) [m]
    detect_blend_s: float = 0.08  # unplanned: blend from the nominal to the surfaces [s]
    knot_spacing_s: float = 0.02  # Hermite knot spacing of the surface parts [s]
    # unplanned: at the late touchdown z_com^d restarts from the measured CoM height and
    # vertical velocity with zero acceleration and rejoins the surfaces by a quintic over this
    # time; F^d gets m times the quintic's acceleration (README "Re-anchoring at the
    # unplanned touchdown"; 0: off) [s]
    touchdown_anchor_s: float = 0.15
    # unplanned: from the detection to the touchdown the stance leg yields, z_com^d falls
    # from the nominal height with this downward acceleration and F^d = m (g - a) on the
    # stance leg, until the fall reaches the human's drop at the touchdown for the current
    # depth estimate (README "The stance leg yields after a detection"; 0: off, z_com^d
    # follows the surfaces at the growing depth estimate) [m/s^2]
    detect_yield_mps2: float = 6.0
    use_surfaces: bool = True  # z_com / GRF from the human surfaces during downsteps [-]
    # The slope theta in the vertical reference (README "Slope theta"): false = theta is
    # published only; true = z_com^d of a step that no surface window shapes follows the H-LIP
    # slope line z = z_stance + z0 + x tan(theta), x the sagittal step advanced linearly over
    # the step (the surfaces already carry the human CoM over the drop) [-]
    slope_in_references: bool = False
    # The per-leg F^d of the surfaces (planner README, "GRF and the leg split"): 'aslip' = the
    # aSLIP fit's leg forces (paper Sec. II-C, scaled by Eq. grf_scaling; data/
    # surfaces_aslip.npz), 'smoothstep' = F = m (g + z'') moved to the landing leg by a
    # smoothstep over each DSP (data/surfaces.npz). In the 'relative' embedding the legs share
    # its total as the chosen split shares the human's [-]
    grf_split: str = 'aslip'
    surfaces_file: str = ''  # path of a surfaces file; '' = the package's one of `grf_split`
    # How the surfaces become an episode's z_com^d and F^d, per kind (planner README,
    # "Embedding the surfaces at 0.6 m/s"): 'human' = the scaled human values as they are;
    # 'relative' = z_com^d is the human downstep MINUS the human's own 0 cm walk at the same
    # phase (its 1.6 m/s vertical oscillation removed) over the flat H-LIP height, F^d = W +
    # the same difference of the total human GRF, carried by the stance leg in SSP and shared
    # in the DSPs as `grf_split` shares the human GRF (smoothstep: moving to the landing leg
    # over the first `episode_dsp_split_fraction` of each episode DSP) [-]
    episode_embedding_planned: str = 'relative'
    episode_embedding_unplanned: str = 'relative'  # [-]
    episode_dsp_split_fraction: float = 1.0  # 'relative', smoothstep: DSP share of transfer [-]
    episode_ssp2_scale_planned: float = 0.8  # SSP2 (the step out of the lowered section)
    # lasts this times the scaled human SSP2 at 0 cm depth, linear in the depth to
    # `episode_ssp2_scale_planned_10cm` at 10 cm (held beyond); the surfaces are time-scaled
    # with it [-]
    episode_ssp2_scale_planned_10cm: float = 0.6  # [-]
    episode_ssp2_scale_unplanned: float = 1.0  # the same for unplanned episodes (0.75 halves
    # the pelvis drop into an unplanned section: 14 -> 3-7 cm at 10 cm) [-]
    episode_ssp2_scale_unplanned_10cm: float = 0.7  # (README "Embedding the surfaces at
    # 0.6 m/s": 0.7 traverses 10 cm with the ALIP state of `hlip_velocity_unplanned`, 1.0
    # runs away) [-]
    episode_end_blend: float = 0.6  # share of the last episode phase (SSP3) over which z_com^d
    # and F^d blend C1 into the nominal reference (0: switch at the window end) [-]

    def __post_init__(self) -> None:
        positive = (
            'mass_kg',
            'g_mps2',
            'z_com_m',
            't_ssp_s',
            'step_width_m',
            'accel_mps2',
            'max_step_x_m',
            'max_width_m',
            't_weight_shift_s',
            't_stand_ramp_s',
            't_stand_shift_s',
            'stand_republish_s',
            'swing_clearance_m',
            'replan_min_interval_s',
            'max_extension_s',
            'descent_speed_mps',
            'extension_chase_max_speed_mps',
            'descent_blend_s',
            'penetration_threshold_m',
            'max_depth_m',
            'surface_extrapolate_m',
            'unplanned_section_length_m',
            'default_section_length_m',
            'detect_blend_s',
            'knot_spacing_s',
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        non_negative = (
            'foot_height_m',
            't_dsp_s',
            't_stand_after_release_s',
            'step_up_margin_m',
            'v_touchdown_mps',
            'replan_threshold_m',
            't_publish_ahead_s',
            'min_width_m',
            'stand_shift_m',
            'section_margin_m',
            'speed_correction_max_mps',
            't_dsp_saturated_s',
            't_dsp_late_s',
            'touchdown_anchor_s',
            'detect_yield_mps2',
        )
        for name in non_negative:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')
        if not (self.t_walk_start_s >= 0.0):  # inf allowed: stand for ever
            raise ValueError(
                f't_walk_start_s must be >= 0 (inf: never walk), got {self.t_walk_start_s!r}'
            )
        for name in ('t_ssp_estimate_gain', 'speed_integral_gain'):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                raise ValueError(f'{name} must be in [0, 1] (0: off), got {v!r}')
        for name in ('freeze_phase', 'early_touchdown_min_phase'):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f'{name} must be in (0, 1], got {v!r}')
        if not (self.detect_yield_mps2 < self.g_mps2):
            raise ValueError(
                'detect_yield_mps2 must be below g_mps2 (F^d = m (g - a) >= 0), got '
                f'{self.detect_yield_mps2!r}'
            )
        if not (0.0 < self.velocity_gain_scale_fast <= 1.0):
            raise ValueError(
                'velocity_gain_scale_fast must be in (0, 1] (1: deadbeat at every speed), got '
                f'{self.velocity_gain_scale_fast!r}'
            )
        if not (0.0 < self.coronal_gain_scale <= 1.0):
            raise ValueError(
                'coronal_gain_scale must be in (0, 1] (1: the deadbeat gain), got '
                f'{self.coronal_gain_scale!r}'
            )
        if not (0.0 <= self.gain_schedule_slow_mps < self.gain_schedule_fast_mps):
            raise ValueError(
                'need 0 <= gain_schedule_slow_mps < gain_schedule_fast_mps, got '
                f'{self.gain_schedule_slow_mps!r} and {self.gain_schedule_fast_mps!r}'
            )
        if self.deadbeat_gain_model not in ('nominal', 'expected'):
            raise ValueError(
                f"deadbeat_gain_model must be 'nominal' or 'expected', got "
                f'{self.deadbeat_gain_model!r}'
            )
        if self.grf_split not in ('aslip', 'smoothstep'):
            raise ValueError(f"grf_split must be 'aslip' or 'smoothstep', got {self.grf_split!r}")
        for name in ('episode_embedding_planned', 'episode_embedding_unplanned'):
            if getattr(self, name) not in ('human', 'relative'):
                raise ValueError(
                    f"{name} must be 'human' or 'relative', got {getattr(self, name)!r}"
                )
        for name in (
            'episode_ssp2_scale_planned',
            'episode_ssp2_scale_planned_10cm',
            'episode_ssp2_scale_unplanned',
            'episode_ssp2_scale_unplanned_10cm',
        ):
            if not 0.3 <= getattr(self, name) <= 1.5:
                raise ValueError(f'{name} must be in [0.3, 1.5], got {getattr(self, name)!r}')
        if not self.extension_max_advance_m >= 0.0:  # NaN fails too; inf = no limit
            raise ValueError(
                'extension_max_advance_m must be >= 0 m (inf: no limit), got '
                f'{self.extension_max_advance_m!r}'
            )
        if self.hlip_velocity not in ('angular_momentum', 'com'):
            raise ValueError(
                f"hlip_velocity must be 'angular_momentum' or 'com', got {self.hlip_velocity!r}"
            )
        if self.hlip_velocity_unplanned not in ('same', 'angular_momentum', 'com'):
            raise ValueError(
                "hlip_velocity_unplanned must be 'same', 'angular_momentum' or 'com', got "
                f'{self.hlip_velocity_unplanned!r}'
            )
        if not 0.0 <= self.episode_end_blend <= 1.0:
            raise ValueError(
                f'episode_end_blend must be in [0, 1], got {self.episode_end_blend!r}'
            )
        if not 0.0 < self.episode_dsp_split_fraction <= 1.0:
            raise ValueError(
                'episode_dsp_split_fraction must be in (0, 1], got '
                f'{self.episode_dsp_split_fraction!r}'
            )
        if not isinstance(self.slope_in_references, bool):
            raise ValueError(
                f'slope_in_references must be true or false, got {self.slope_in_references!r}'
            )
        if self.first_stance_leg not in ('left', 'right'):
            raise ValueError(
                f"first_stance_leg must be 'left' or 'right', got {self.first_stance_leg!r}"
            )
        if self.min_width_m >= self.max_width_m:
            raise ValueError(
                f'min_width_m ({self.min_width_m}) must be < max_width_m ({self.max_width_m})'
            )
        if not self.min_width_m <= self.step_width_m <= self.max_width_m:
            raise ValueError(
                f'step_width_m must lie in [min_width_m, max_width_m], got {self.step_width_m}'
            )
        if not 0.3 <= self.z_com_m <= 1.2:
            raise ValueError(f'z_com_m must be in [0.3, 1.2] m for Cassie, got {self.z_com_m}')

    @classmethod
    def from_dict(cls, values: dict) -> PlannerParams:
        """Build from a mapping; unknown keys are an error naming the accepted ones."""
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(
                f'unknown planner parameters {sorted(unknown)}; accepted: {sorted(known)}'
            )
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: str | Path) -> PlannerParams:
        """Load `planner:` (or the top level) of a YAML file."""
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        for key in ('planner_node', 'planner', '/**'):
            if key in data:
                data = data[key]
                break
        data = dict(data.get('ros__parameters', data))
        data.pop('use_sim_time', None)
        return cls.from_dict(data)
