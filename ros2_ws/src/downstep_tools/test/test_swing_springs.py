"""Active damping of the shin springs (README, "Swing springs" and "Stance springs").

The QP holds the springs rigid, so after lift-off the shin/heel mode (about 22 Hz, model
damping 0.1 N m s/rad) rings through the swing, and the swing-foot feedback, measured across the
spring, pumped it: with a short DSP (the old stance leg unloaded in 30 ms) the swing foot rang
at +-5 m/s and touched down early. `kd_swing_spring` adds kd * shin rate to the swing knee.
"""

from dataclasses import replace

from cassie_description.constants import ACTUATOR_NAMES, SIDES
from downstep_common.reference_sample import Domain
from downstep_controller.controller import TaskSpaceController
from downstep_controller.params import ControllerParams
from downstep_controller.standing import StandingReference
from downstep_planner.params import PlannerParams
from downstep_tools.loop.held_sim import (
    CassieSim,
    HoldParams,
    PlannerReference,
    run,
)
import mujoco
import numpy as np
import pytest


def shin_dofs(model) -> dict:
    joint = mujoco.mjtObj.mjOBJ_JOINT
    return {s: int(model.jnt_dofadr[mujoco.mj_name2id(model, joint, f'{s}-shin')]) for s in SIDES}


def test_damping_torque_is_on_the_knees_with_their_gains(model_path):
    params = replace(ControllerParams(), kd_swing_spring=7.0, kd_stance_spring=3.0)
    ctl = TaskSpaceController(params, model_path)
    dofs = shin_dofs(ctl.dyn.model)
    obs = CassieSim(model_path).observation()
    knee = {side: ACTUATOR_NAMES.index(f'{side}-knee') for side in SIDES}
    for swing, st in (('left', 'right'), ('right', 'left')):
        obs.qvel[:] = 0.0
        obs.qvel[dofs[swing]], obs.qvel[dofs[st]] = -2.5, 1.5
        tau = ctl._spring_damping(obs, swing, (st,))  # SSP; actuator order (ACTUATOR_NAMES)
        assert tau[knee[swing]] == pytest.approx(7.0 * -2.5)
        assert tau[knee[st]] == pytest.approx(3.0 * 1.5)
        assert np.count_nonzero(tau) == 2
        tau = ctl._spring_damping(obs, None, SIDES)  # DSP / STAND: both legs are stance legs
        assert tau[knee[swing]] == pytest.approx(3.0 * -2.5)
        assert tau[knee[st]] == pytest.approx(3.0 * 1.5)
        obs.qvel[dofs[swing]] = obs.qvel[dofs[st]] = 0.0
        assert not np.any(ctl._spring_damping(obs, swing, (st,)))  # springs at rest: no torque


def test_warm_start_is_the_qp_solution_without_the_damping(model_path):
    """OSQP is warm-started from the QP's own last solution; the damping added after the QP
    (which the QP does not know) would start it off its solution (README, "Stance springs")."""
    ctl = TaskSpaceController(ControllerParams(), model_path)
    dofs = shin_dofs(ctl.dyn.model)
    obs = CassieSim(model_path).observation()
    obs.qvel[dofs['left']], obs.qvel[dofs['right']] = 1.5, -2.0
    tau, status = ctl.step(obs, StandingReference()(obs))
    assert not status.fallback_in_use
    damping = ctl._spring_damping(obs, None, SIDES)  # STAND: both legs are stance legs
    assert np.count_nonzero(damping) == 2
    limit = ctl.dyn.idx.torque_limit
    np.testing.assert_allclose(tau, np.clip(ctl._x_warm + damping, -limit, limit))
    assert not np.allclose(ctl._x_warm, tau)


def swing_shin_rates(model_path, kd: float, t_dsp_s: float) -> np.ndarray:
    """Shin-spring rate of the swing leg in every SSP tick after 2.5 s of a 5 s walk."""
    sim = CassieSim(model_path, HoldParams(release_s=0.7))
    ctl = TaskSpaceController(replace(ControllerParams(), kd_swing_spring=kd), model_path)
    pp = PlannerParams(vx_mps=0.6, t_walk_start_s=1.5, t_dsp_s=t_dsp_s)
    dofs = shin_dofs(sim.model)
    rates = []

    def on_tick(o, ref, tau, status):
        if ref.domain == Domain.SSP and o.t_s > 2.5:
            rates.append(o.qvel[dofs[ref.stance_leg.other.side]])

    log = run(sim, ctl, PlannerReference(pp), 5.0, keep_status=False, on_tick=on_tick)
    assert not log.fell
    return np.array(rates)


@pytest.mark.slow
@pytest.mark.parametrize(
    ('t_dsp_s', 'rms_max'),
    # measured (this change, 5 s walks): kd 10: rms 0.34 / 0.99 rad/s; kd 0: 0.71 / 2.73
    [(0.1, 0.5), (0.03, 1.5)],
)
def test_swing_spring_ringing_is_damped(model_path, t_dsp_s, rms_max):
    """Walking at 0.6 m/s with the nominal DSP and with a 30 ms DSP (a sharp lift-off)."""
    rates = swing_shin_rates(model_path, ControllerParams().kd_swing_spring, t_dsp_s)
    assert len(rates) > 2000  # about 2.5 s of single support
    rms = float(np.sqrt(np.mean(rates**2)))
    assert rms < rms_max, f'swing shin-spring rate rms {rms:.2f} rad/s'


def stance_com_vz(model_path, kd_stance: float) -> np.ndarray:
    """Vertical CoM velocity in every tick after 2.5 s of a 5 s walk at 0.6 m/s."""
    sim = CassieSim(model_path, HoldParams(release_s=0.7))
    ctl = TaskSpaceController(replace(ControllerParams(), kd_stance_spring=kd_stance), model_path)
    pp = PlannerParams(vx_mps=0.6, t_walk_start_s=1.5)
    vz = []

    def on_tick(o, ref, tau, status):
        if o.t_s > 2.5:
            vz.append(o.v_com_in_world[2])

    log = run(sim, ctl, PlannerReference(pp), 5.0, keep_status=False, on_tick=on_tick)
    assert not log.fell
    return np.array(vz)


@pytest.mark.slow
def test_stance_spring_bounce_is_damped(model_path):
    """The body no longer bounces on the stance springs (README, "Stance springs").

    Measured (this change, 20 s walks at 0.6 m/s, `scripts/sim_downstep.py --scenario flat`):
    vertical CoM velocity std 0.012 m/s with kd 10, 0.034 m/s with kd 0.
    """
    vz = stance_com_vz(model_path, ControllerParams().kd_stance_spring)
    assert len(vz) > 4000
    std = float(np.std(vz))
    assert std < 0.02, f'vertical CoM velocity std {std:.3f} m/s'
