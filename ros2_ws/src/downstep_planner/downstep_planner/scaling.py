"""Human-to-Cassie gait scaling (Sec. IV-A): step time, CoM displacement, leg length, speed, GRF.

Equations (our reading where the printed ones are ambiguous; README "Scaling"):
- step_time_scaling:  T_C = kappa T_H,  kappa = sqrt(Lbar_C / g) / sqrt(Lbar_H / g).
- leg length relation: the paper prints L_s,C = (L_s,H - Lbar_H) / Lbar_H * Lbar_C, a fractional
  change; we keep the same fractional change, L_s,C = Lbar_C (1 + (L_s,H - Lbar_H) / Lbar_H)
  = Lbar_C L_s,H / Lbar_H, so lengths scale by sigma = Lbar_C / Lbar_H (= kappa^2).
- xcom_scaling: x_C = (1 - xbar_roll) (L_s,C / L_s,H) x_H (the printed 1/L_s,H alone is not
  dimensionless; L_s,C / L_s,H = sigma); the roll time xbar_roll T_step,H is removed from the
  human DSP before scaling it by kappa.
- velocity: xdot_C = (x_C(t_f) - x_C(t_0)) / T_S,C = (1 - xbar_roll) sqrt(sigma) xdot_H.
- grf_scaling: F_C = (m_C / m_H) F_H. Vertical offsets scale by sigma and time by kappa, so
  accelerations are unchanged (sigma / kappa^2 = 1) and F_C = m_C (g + z_C'') stays consistent.
Lbar (average virtual leg length over the stance phases: |CoM - stance foot|, the stance foot
taken under the CoM at each VLO) and L_s (leg length at VLO = CoM height there) come from the
level-ground trial. Lbar_C is the decision variable; `CassieScaling.from_vlo_height` sets it
from the desired Cassie CoM height at VLO (the planner's z_com_m). `CassieScaling` is the one
implementation of these equations: `surfaces.CassieSurfaces` applies it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol

import numpy as np

from downstep_planner.grf import smoothing_spline, total_vertical_grf
from downstep_planner.human_data import Trial


@dataclass(frozen=True)
class HumanGait:
    """Level-ground numbers of the human trial."""

    leg_mean_m: float  # Lbar_H [m]
    leg_vlo_m: float  # L_s,H (CoM height at VLO) [m]
    t_step_s: float  # mean step time (VLO to VLO) [s]
    t_ssp_s: float  # mean SSP [s]
    t_dsp_s: float  # mean DSP [s]
    step_length_m: float  # mean CoM advance per step [m]
    speed_mps: float  # mean forward speed [m/s]


def human_gait(flat: Trial) -> HumanGait:
    """Lbar_H, L_s,H and the timing of the level-ground trial (feet under the CoM at VLOs)."""
    e = flat.events_s
    t, x, z = flat.t_s, flat.x_com_m, flat.z_com_m
    foot_a0, foot_b, foot_a1 = (float(np.interp(e[k], t, x)) for k in (0, 3, 6))
    lengths, weights = [], []
    for (t0, t1), xf in (((e[0], e[1]), foot_a0), ((e[2], e[4]), foot_b), ((e[5], e[6]), foot_a1)):
        m = (t >= t0) & (t <= t1)
        lengths.append(np.mean(np.hypot(z[m], x[m] - xf)))
        weights.append(t1 - t0)
    leg_mean = float(np.average(lengths, weights=weights))
    t_step = float((e[6] - e[0]) / 2)
    t_ssp = float(((e[1] - e[0]) + (e[4] - e[2]) + (e[6] - e[5])) / 2)
    t_dsp = float(((e[2] - e[1]) + (e[5] - e[4])) / 2)
    dx = float(np.interp(e[6], t, x) - np.interp(e[0], t, x))
    return HumanGait(
        leg_mean_m=leg_mean,
        leg_vlo_m=float(np.interp(e[0], t, z)),
        t_step_s=t_step,
        t_ssp_s=t_ssp,
        t_dsp_s=t_dsp,
        step_length_m=dx / 2,
        speed_mps=dx / (e[6] - e[0]),
    )


class HumanLegs(Protocol):
    """The human leg lengths the scaling needs (HumanGait, surfaces.HumanSurfaces)."""

    leg_mean_m: float  # Lbar_H [m]
    leg_vlo_m: float  # L_s,H [m]


@dataclass(frozen=True)
class CassieGait:
    """The nominal Cassie gait the scaled human level-ground walk gives."""

    x_roll: float  # foot-roll share of the step removed [-]
    t_step_s: float  # Cassie step time [s]
    t_ssp_s: float  # Cassie SSP [s]
    t_dsp_s: float  # Cassie DSP (roll time removed) [s]
    step_length_m: float  # [m]
    speed_mps: float  # [m/s]


@dataclass(frozen=True)
class CassieScaling:
    """The human-to-Cassie factors: the one implementation of the paper's scaling equations
    (the planner's surfaces use it through surfaces.CassieSurfaces).

    kappa = sqrt(Lbar_C / Lbar_H) (paper Eq. step_time_scaling: T_C = kappa T_H);
    sigma = Lbar_C / Lbar_H (the leg-length equation read as the same fractional change:
    L_s,C = sigma L_s,H, and heights z_C - z_C,VLO = sigma (z_H - z_H,VLO));
    (1 - xbar_roll) sigma (paper Eq. xcom_scaling, `gait`);
    mu = m_C / m_H (paper Eq. grf_scaling: F_C = mu F_H).
    """

    leg_mean_m: float  # Lbar_C, the decision variable [m]
    leg_vlo_m: float  # L_s,C = CoM height at VLO [m]
    kappa: float  # time scale T_C / T_H [-]
    sigma: float  # length scale Lbar_C / Lbar_H [-]
    mu: float  # force scale m_C / m_H [-]

    @classmethod
    def _from_sigma(
        cls, human: HumanLegs, sigma: float, mass_c_kg: float, mass_h_kg: float
    ) -> CassieScaling:
        """Eqs. step_time_scaling (kappa = sqrt(sigma)), leg-length equation, grf_scaling."""
        return cls(
            leg_mean_m=sigma * human.leg_mean_m,
            leg_vlo_m=sigma * human.leg_vlo_m,
            kappa=math.sqrt(sigma),
            sigma=sigma,
            mu=mass_c_kg / mass_h_kg,
        )

    @classmethod
    def from_leg_length(
        cls, human: HumanLegs, leg_mean_c_m: float, mass_c_kg: float, mass_h_kg: float
    ) -> CassieScaling:
        """The factors for Cassie's average leg length Lbar_C = leg_mean_c_m."""
        if not leg_mean_c_m > 0.0:
            raise ValueError(f'leg_mean_c_m must be > 0, got {leg_mean_c_m}')
        return cls._from_sigma(human, leg_mean_c_m / human.leg_mean_m, mass_c_kg, mass_h_kg)

    @classmethod
    def from_vlo_height(
        cls, human: HumanLegs, z_vlo_c_m: float, mass_c_kg: float, mass_h_kg: float
    ) -> CassieScaling:
        """The factors with Lbar_C chosen so that Cassie's CoM height at VLO is z_vlo_c_m
        (sigma = z_vlo_c_m / L_s,H)."""
        if not math.isfinite(human.leg_vlo_m):
            raise ValueError('the human data lack leg_vlo_m: re-run scripts/fit_surfaces.py')
        if not z_vlo_c_m > 0.0:
            raise ValueError(f'z_vlo_c_m must be > 0, got {z_vlo_c_m}')
        return cls._from_sigma(human, z_vlo_c_m / human.leg_vlo_m, mass_c_kg, mass_h_kg)

    def gait(self, human: HumanGait, x_roll: float = 0.15) -> CassieGait:
        """The scaled level-ground gait: T_SSP,C = kappa T_SSP,H, T_DSP,C = kappa (T_DSP,H -
        xbar_roll T_step,H) (Eq. step_time_scaling, the roll time removed), step length
        (1 - xbar_roll) sigma x_H (Eq. xcom_scaling) and speed = step length / T_step,C."""
        if not 0.0 <= x_roll < 1.0:
            raise ValueError(f'x_roll must be in [0, 1), got {x_roll}')
        t_roll = x_roll * human.t_step_s
        t_dsp = self.kappa * max(0.0, human.t_dsp_s - t_roll)
        t_ssp = self.kappa * human.t_ssp_s
        step = (1.0 - x_roll) * self.sigma * human.step_length_m
        return CassieGait(
            x_roll=x_roll,
            t_step_s=t_ssp + t_dsp,
            t_ssp_s=t_ssp,
            t_dsp_s=t_dsp,
            step_length_m=step,
            speed_mps=step / (t_ssp + t_dsp),
        )


def cassie_trial_report(
    trial: Trial, sc: CassieScaling, mass_h_kg: float, g_mps2: float = 9.81
) -> dict[str, float]:
    """Scaled CoM heights and peak GRF of one human trial [m, N]."""
    sp = smoothing_spline(trial.t_s, trial.z_com_m)
    F, _ = total_vertical_grf(sp, trial.t_s, mass_h_kg, g_mps2)
    z_vlo = float(trial.z_com_m[0])
    dz = sc.sigma * (trial.z_com_m - z_vlo)
    return {
        'z_vlo_m': sc.leg_vlo_m,
        'z_min_m': sc.leg_vlo_m + float(dz.min()),
        'peak_grf_n': sc.mu * float(F.max()),
        'duration_s': sc.kappa * float(trial.t_s[-1]),
    }
