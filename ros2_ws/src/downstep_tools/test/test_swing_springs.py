"""Active damping of the shin springs (downstep_controller README, "Spring damping on the
knees"), in the controller and in the closed loop.

The QP holds the springs rigid, so after lift-off the shin/heel mode (about 22 Hz, model
damping 0.1 N m s/rad) rings through the swing, and the swing-foot feedback, measured across the
spring, pumps it: without the damping, with a short DSP (the old stance leg unloaded in 30 ms)
the swing foot rings at +-5 m/s and touches down early. `kd_swing_spring` adds kd * shin rate
to the swing knee, `kd_stance_spring` the same to the stance knees.
"""

from dataclasses import replace

from cassie_description import model_paths
from cassie_description.constants import ACTUATOR_NAMES, SIDES
from cassie_mujoco_bridge.sim import CassieSim
from downstep_common.reference_sample import Domain
from downstep_controller.controller import TaskSpaceController
from downstep_controller.params import ControllerParams
from downstep_controller.standing import StandingReference
from downstep_planner.params import PlannerParams
from downstep_tools.loop import ClosedLoop, LoopParams, observation
import mujoco
import numpy as np
import pytest


def shin_dofs(model) -> dict:
    joint = mujoco.mjtObj.mjOBJ_JOINT
    return {s: int(model.jnt_dofadr[mujoco.mj_name2id(model, joint, f'{s}-shin')]) for s in SIDES}


def held_start() -> tuple:
    """The bridge's sim at its held start: its model and the Observation there."""
    sim = CassieSim()
    return sim.model_path, observation(sim.observation())


def ssp_tick() -> tuple:
    """A single-support tick of a walk at 0.6 m/s: its Observation and reference sample."""
    got = []

    def on_tick(obs, ref, tau, status):
        if not got and obs.t_s > 2.2 and ref.domain == status.domain == Domain.SSP:
            got.append((obs, ref))

    params = LoopParams(duration_s=2.5, release_after_s=0.7)
    ClosedLoop.build(params, PlannerParams(vx_mps=0.6, t_walk_start_s=1.5)).run(on_tick=on_tick)
    return got[0]


def damping_of(params: ControllerParams, model_path: str, obs, ref, ticks: int = 1):
    """Torque of a controller with `params` minus that of one without spring damping (both
    fresh, the same ticks on obs, ref), and the status of the first: the damping term."""
    undamped = replace(params, kd_swing_spring=0.0, kd_stance_spring=0.0)
    a = TaskSpaceController(params, model_path)
    b = TaskSpaceController(undamped, model_path)
    for _ in range(ticks):
        tau_a, status = a.step(obs, ref)
        tau_b, status_b = b.step(obs, ref)
    assert not status.fallback_in_use and not status_b.fallback_in_use
    assert status.domain == status_b.domain == ref.domain and not status.backup_in_use
    limit = a.dyn.idx.torque_limit
    assert np.all(np.abs(tau_a) < limit) and np.all(np.abs(tau_b) < limit)  # none clipped
    return tau_a - tau_b, a


def test_damping_torque_is_on_the_knees_with_their_gains():
    """Swing knee: kd_swing_spring x its shin rate; stance knees: kd_stance_spring x theirs;
    nothing else, and nothing with the springs at rest (the QP does not see the gains)."""
    model_path, stand_obs = held_start()
    params = replace(ControllerParams(), kd_swing_spring=7.0, kd_stance_spring=3.0)
    dofs = shin_dofs(model_paths.load_model('project'))
    knee = {side: ACTUATOR_NAMES.index(f'{side}-knee') for side in SIDES}
    obs, ref = ssp_tick()
    swing, st = ref.stance_leg.other.side, ref.stance_leg.side
    obs.qvel[dofs[swing]], obs.qvel[dofs[st]] = -2.5, 1.5
    tau, _ = damping_of(params, model_path, obs, ref)  # SSP; actuator order (ACTUATOR_NAMES)
    assert tau[knee[swing]] == pytest.approx(7.0 * -2.5)
    assert tau[knee[st]] == pytest.approx(3.0 * 1.5)
    assert np.count_nonzero(tau) == 2
    obs.qvel[dofs[swing]] = obs.qvel[dofs[st]] = 0.0
    assert not np.any(damping_of(params, model_path, obs, ref)[0])  # springs at rest
    obs = stand_obs  # STAND: both legs are stance legs
    obs.qvel[dofs['left']], obs.qvel[dofs['right']] = -2.5, 1.5
    tau, _ = damping_of(params, model_path, obs, StandingReference()(obs))
    assert tau[knee['left']] == pytest.approx(3.0 * -2.5)
    assert tau[knee['right']] == pytest.approx(3.0 * 1.5)
    assert np.count_nonzero(tau) == 2


def test_warm_start_is_the_qp_solution_without_the_damping():
    """OSQP is warm-started from the QP's own last solution; the damping added after the QP
    (which the QP does not know) would start it off its solution (controller README, "Spring
    damping on the knees"): on the second tick the damped controller's QP answers exactly as
    the undamped one's, so the torques still differ by the damping alone."""
    model_path, obs = held_start()
    dofs = shin_dofs(model_paths.load_model('project'))
    obs.qvel[dofs['left']], obs.qvel[dofs['right']] = 1.5, -2.0
    params = ControllerParams()
    ref = StandingReference()(obs)
    first, _ = damping_of(params, model_path, obs, ref, ticks=1)
    assert np.count_nonzero(first) == 2  # STAND: both knees
    second, _ = damping_of(params, model_path, obs, ref, ticks=2)
    np.testing.assert_allclose(second, first, rtol=0.0, atol=1e-9)


def walk_5s(cp: ControllerParams, pp: PlannerParams, on_tick) -> None:
    """5 s of the closed loop (released at 0.7 s), on_tick(obs, ref, tau, status) every tick."""
    params = LoopParams(duration_s=5.0, release_after_s=0.7)
    loop = ClosedLoop.build(params, planner_params=pp, controller_params=cp)
    res = loop.run(on_tick=on_tick)
    assert not res.fell and res.n_exceptions == 0


def swing_shin_rates(kd: float, t_dsp_s: float) -> np.ndarray:
    """Shin-spring rate of the swing leg in every SSP tick after 2.5 s of a 5 s walk."""
    cp = replace(ControllerParams(), kd_swing_spring=kd)
    pp = PlannerParams(vx_mps=0.6, t_walk_start_s=1.5, t_dsp_s=t_dsp_s)
    dofs = shin_dofs(model_paths.load_model('project'))
    rates = []

    def on_tick(o, ref, tau, status):
        if ref.domain == Domain.SSP and o.t_s > 2.5:
            rates.append(o.qvel[dofs[ref.stance_leg.other.side]])

    walk_5s(cp, pp, on_tick)
    return np.array(rates)


@pytest.mark.slow
@pytest.mark.parametrize(
    ('t_dsp_s', 'rms_max'),
    # measured (5 s walks in the closed loop): kd 10: rms 0.46 / 0.98 rad/s; kd 0: 1.54 / 3.57
    [(0.1, 0.5), (0.03, 1.5)],
)
def test_swing_spring_ringing_is_damped(t_dsp_s, rms_max):
    """Walking at 0.6 m/s with the nominal DSP and with a 30 ms DSP (a sharp lift-off)."""
    rates = swing_shin_rates(ControllerParams().kd_swing_spring, t_dsp_s)
    assert len(rates) > 2000  # about 2.5 s of single support
    rms = float(np.sqrt(np.mean(rates**2)))
    assert rms < rms_max, f'swing shin-spring rate rms {rms:.2f} rad/s'


def stance_com_vz(kd_stance: float) -> np.ndarray:
    """Vertical CoM velocity in every tick after 2.5 s of a 5 s walk at 0.6 m/s."""
    cp = replace(ControllerParams(), kd_stance_spring=kd_stance)
    pp = PlannerParams(vx_mps=0.6, t_walk_start_s=1.5)
    vz = []

    def on_tick(o, ref, tau, status):
        if o.t_s > 2.5:
            vz.append(o.v_com_in_world[2])

    walk_5s(cp, pp, on_tick)
    return np.array(vz)


@pytest.mark.slow
def test_stance_spring_bounce_is_damped():
    """The body does not bounce on the stance springs (controller README, "Spring damping on
    the knees").

    Measured (20 s walks at 0.6 m/s, `scripts/sim_downstep.py --scenario flat`):
    vertical CoM velocity std 0.012 m/s with kd 10, 0.034 m/s with kd 0.
    """
    vz = stance_com_vz(ControllerParams().kd_stance_spring)
    assert len(vz) > 4000
    std = float(np.std(vz))
    assert std < 0.02, f'vertical CoM velocity std {std:.3f} m/s'
