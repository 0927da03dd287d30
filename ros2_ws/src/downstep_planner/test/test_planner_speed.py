"""Speed tracking when the plant's SSP ends early: touchdown-time estimate and speed integral."""

from downstep_common.reference import MODE_WALK, evaluate
from downstep_common.reference_sample import Domain
from downstep_planner.lip_sim import LipSim
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner
import numpy as np
import pytest

T_SSP, T_EARLY = 0.35, 0.33  # planned SSP; the toy plant's swing foot lands after T_EARLY


class EarlySim(LipSim):
    """LipSim whose swing foot runs ahead of its reference: it lands after T_EARLY, not T_SSP.

    What the robot does at 0.9 m/s (touchdown at phase ~0.93); the planner sees the contact and
    ends the SSP there (early touchdown), the CoM then follows the DSP / next SSP.
    """

    def tick(self, ref):
        super().tick(ref)
        s = evaluate(ref, self.t)
        if ref.mode != MODE_WALK or s.domain != Domain.SSP:
            return
        tau = self.t - ref.t_step_start
        t_ahead = ref.t_step_start + min(tau * T_SSP / T_EARLY, ref.t_ssp - 1e-6)
        sw = s.stance_leg.other
        if self.contact(sw) and s.phase > 0.5:
            return  # landed
        p = evaluate(ref, t_ahead).p_swing.copy()
        p[2] = max(p[2], self.ground(p[0], self.t) + self.foot_h)
        if t_ahead >= ref.t_step_start + ref.t_ssp - 2e-6:
            p[2] = self.ground(p[0], self.t) + self.foot_h  # the end of the swing: contact
        self.feet[sw] = p


def mean_speed(v_mps, t_end=12.0, t_from=7.0, **kw):
    # the toy plant is the H-LIP itself: the paper's deadbeat gain is the right one for it (the
    # damped gain at speed is for the full robot, test_planner_gain.py)
    base = dict(
        t_walk_start_s=1.0,
        vx_mps=v_mps,
        accel_mps2=1.0,
        use_surfaces=False,
        t_ssp_s=T_SSP,
        velocity_gain_scale_fast=1.0,
    )
    base.update(kw)
    planner = Planner(PlannerParams(**base))
    traj = []
    sim = EarlySim(planner)
    sim.run(t_end, on_tick=lambda s: traj.append((s.t, s.com[0])))
    traj = np.array(traj)
    m = traj[:, 0] > t_from
    v = (traj[m][-1, 1] - traj[m][0, 1]) / (traj[m][-1, 0] - traj[m][0, 0])
    return v, planner


@pytest.mark.parametrize('v_mps', [0.9])
def test_early_ssp_plant_biases_the_nominal_hlip(v_mps):
    """Without the mechanisms the loop settles ~18 % slow (the bias this file guards against)."""
    v, planner = mean_speed(v_mps, t_ssp_estimate_gain=0.0, speed_integral_gain=0.0)
    assert [e for e in planner.log if 'early touchdown' in e[1]]
    assert v < 0.9 * v_mps


@pytest.mark.parametrize('v_mps', [0.3, 0.9])
def test_touchdown_time_estimate_removes_the_bias(v_mps):
    """The H-LIP with the estimated actual T_SSP: the speed is the command (no integral)."""
    v, planner = mean_speed(v_mps, speed_integral_gain=0.0)
    # the estimate converged to the plant's SSP (+ up to one 5 ms planner period of detection)
    assert T_EARLY <= planner.placement.t_ssp_est_s <= T_EARLY + 0.006
    assert v == pytest.approx(v_mps, rel=0.03)


def test_speed_integral_alone_removes_the_bias():
    """The outer integral without the estimate (the nominal H-LIP): converges to the command,
    its correction within its bound (here 0.25 m/s: the -18 % bias needs ~0.19 m/s)."""
    v, planner = mean_speed(
        0.9, t_end=16.0, t_from=11.0, t_ssp_estimate_gain=0.0, speed_correction_max_mps=0.25
    )
    assert planner.placement.t_ssp_est_s == T_SSP
    assert 0.1 < planner.placement.dvx_mps < 0.25
    assert v == pytest.approx(0.9, rel=0.03)


def test_speed_correction_is_bounded():
    v, planner = mean_speed(0.9, t_ssp_estimate_gain=0.0, speed_correction_max_mps=0.02)
    assert planner.placement.dvx_mps == pytest.approx(0.02)
    assert v < 0.9 * 0.95  # the bound limits what the integral can do


def test_invalid_speed_loop_params_rejected():
    for kw in (
        dict(t_ssp_estimate_gain=-0.1),
        dict(t_ssp_estimate_gain=1.5),
        dict(speed_integral_gain=2.0),
        dict(speed_correction_max_mps=-0.1),
    ):
        with pytest.raises(ValueError):
            PlannerParams(**kw)


def test_feedback_gain_models():
    """'nominal': K acting on the state at T_est equals the nominal K_db acting on that state
    carried on (H-LIP flow) to the nominal SSP end; 'expected': deadbeat of the T_est H-LIP."""
    from downstep_common.reference_sample import Leg
    from downstep_planner import placement
    from downstep_planner.hlip import propagate_ssp
    from downstep_planner.stepping import Step

    for model in ('nominal', 'expected'):
        planner = Planner(PlannerParams(use_surfaces=False, deadbeat_gain_model=model))
        planner.placement.t_ssp_est_s = T_EARLY
        z = np.zeros(3)
        step = Step(
            index=3,
            stance=Leg.LEFT,
            t_start=0.0,
            t_ssp=T_SSP,
            t_dsp=0.1,
            p_stance=z,
            p_liftoff=z,
            p_target=z,
            z_ground_stance=0.0,
            z_ground_target=0.0,
        )
        hl = placement.hlip_for(step, planner.p, planner.placement)
        assert hl.t_ssp_s == pytest.approx(T_EARLY)
        vx = placement.command_velocity(step.t_ssp_end, planner.t_walk_s, planner.p)[0]
        K = placement.feedback_gain(step, hl, planner.hlip, planner.p, vx)
        if model == 'expected':
            M = hl.A + np.outer(hl.B, K)
            np.testing.assert_allclose(M @ M, 0.0, atol=1e-9)
        else:
            nom = planner.hlip
            for x in np.random.default_rng(0).normal(size=(5, 2)):
                assert K @ x == pytest.approx(
                    nom.K_db @ propagate_ssp(x, nom.lam, T_SSP - T_EARLY), rel=1e-12
                )
        step.touched = True  # a touched step: its own duration, the unmodified H-LIP gain
        assert placement.hlip_for(step, planner.p, planner.placement).t_ssp_s == pytest.approx(
            T_SSP
        )
