"""The step-size feedback gain K = K_db diag(1, s(v)): deadbeat at low speed, damped at speed."""

from types import SimpleNamespace

from downstep_common.reference import DOWNSTEP_NONE
from downstep_planner import placement
from downstep_planner.hlip import Hlip
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner
import numpy as np
import pytest


def planner(**kw) -> Planner:
    return Planner(PlannerParams(use_surfaces=False, **kw))


def test_schedule_is_one_when_slow_the_fast_value_when_fast_and_monotone():
    p = planner(
        velocity_gain_scale_fast=0.6, gain_schedule_slow_mps=0.3, gain_schedule_fast_mps=0.9
    )
    assert p.velocity_gain_scale(0.0) == 1.0
    assert p.velocity_gain_scale(0.3) == 1.0
    assert p.velocity_gain_scale(-0.9) == pytest.approx(0.6)  # |v|: walking backwards too
    assert p.velocity_gain_scale(1.5) == pytest.approx(0.6)
    assert p.velocity_gain_scale(0.6) == pytest.approx(0.8)
    s = [p.velocity_gain_scale(v) for v in np.linspace(0.0, 1.5, 61)]
    assert np.all(np.diff(s) <= 1e-12)


def nominal_step(t_ssp_end_s: float) -> SimpleNamespace:
    """What placement.feedback_gain reads of a flat-ground step (no downstep role)."""
    return SimpleNamespace(t_ssp_end=t_ssp_end_s, n_ds=-1, downstep_status=DOWNSTEP_NONE)


def gain(p: Planner, t_ssp_end_s: float, sagittal: bool = True) -> np.ndarray:
    """The planner's K for a nominal step of the nominal timing ending at t_ssp_end_s, with
    the commanded speed then."""
    vx = placement.command_velocity(t_ssp_end_s, p.t_walk_s, p.p)[0]
    return placement.feedback_gain(nominal_step(t_ssp_end_s), p.hlip, p.hlip, p.p, vx, sagittal)


@pytest.mark.parametrize('v_mps', [0.3, 0.9])
def test_scale_one_is_the_papers_deadbeat_gain(v_mps):
    """velocity_gain_scale_fast = 1: the planner's K is K_db, (A + B K)^2 = 0."""
    p = planner(velocity_gain_scale_fast=1.0, vx_mps=v_mps, t_walk_start_s=0.0)
    K = gain(p, 10.0)
    M = p.hlip.A + np.outer(p.hlip.B, K)
    assert np.allclose(M @ M, 0.0, atol=1e-9)


def test_planner_gain_follows_the_schedule_of_the_commanded_speed():
    """At 0.9 m/s only the velocity component of K is scaled; during the speed ramp (t just
    after the walking start, small command) K is still the deadbeat one."""
    p = planner(vx_mps=0.9, t_walk_start_s=0.0, accel_mps2=0.5)
    K_fast = gain(p, 10.0)
    K_ramp = gain(p, 0.2)  # commanded 0.1 m/s then
    assert K_fast[0] == pytest.approx(p.hlip.K_db[0])
    assert K_fast[1] == pytest.approx(p.p.velocity_gain_scale_fast * p.hlip.K_db[1])
    assert np.allclose(K_ramp, p.hlip.K_db)


@pytest.mark.parametrize('v_mps', [0.0, 0.3, 0.6, 0.9, 1.2])
def test_scaled_gain_keeps_the_hlip_step_to_step_loop_stable(v_mps):
    """The damped gain must not destabilise the model it is designed on: spectral radius < 1
    (0.92 at s = 0.6: slow on the H-LIP itself, whose deadbeat gain is exact; on the robot the
    deadbeat gain is the one that rings), and 0 (deadbeat) where the schedule does not damp."""
    pp = PlannerParams(use_surfaces=False, vx_mps=v_mps)
    p = Planner(pp)
    hl = Hlip(pp.z_com_m, pp.t_ssp_s, pp.t_dsp_s, pp.g_mps2)
    s = p.velocity_gain_scale(v_mps)
    M = hl.A + np.outer(hl.B, hl.K_db * np.array([1.0, s]))
    rho = max(abs(np.linalg.eigvals(M)))
    assert rho < 0.95
    if v_mps <= pp.gain_schedule_slow_mps:
        assert rho < 1e-4
    else:
        assert rho > 1e-3


@pytest.mark.parametrize(
    'kw',
    [
        dict(velocity_gain_scale_fast=0.0),
        dict(velocity_gain_scale_fast=1.2),
        dict(gain_schedule_slow_mps=0.9, gain_schedule_fast_mps=0.9),
        dict(gain_schedule_slow_mps=-0.1),
    ],
)
def test_bad_schedule_is_refused(kw):
    with pytest.raises(ValueError, match='gain'):
        PlannerParams(**kw)


def test_coronal_gain_is_the_scaled_deadbeat_gain_at_every_speed():
    """The speed schedule damps the sagittal velocity gain only; the coronal (P2) K is
    coronal_gain_scale K_db (both components), and K_db itself with the scale 1."""
    for v_mps in (0.3, 0.9):
        p = planner(vx_mps=v_mps, t_walk_start_s=0.0, coronal_gain_scale=0.7)
        K_y = gain(p, 10.0, sagittal=False)
        assert np.allclose(K_y, 0.7 * p.hlip.K_db)
        p = planner(vx_mps=v_mps, t_walk_start_s=0.0, coronal_gain_scale=1.0)
        K_y = gain(p, 10.0, sagittal=False)
        assert np.allclose(K_y, p.hlip.K_db)


def test_scaled_coronal_gain_keeps_the_hlip_step_to_step_loop_stable():
    """On the H-LIP the scaled coronal gain converges (spectral radius 0.45 at s = 0.8), slower
    than the deadbeat one (which is exact there). Scaling both components loses that margin
    fast: 0.89 at s = 0.7, unstable below s = 0.66 (README, "Coronal gain")."""
    pp = PlannerParams(use_surfaces=False)
    hl = Hlip(pp.z_com_m, pp.t_ssp_s, pp.t_dsp_s, pp.g_mps2)
    M = hl.A + np.outer(hl.B, pp.coronal_gain_scale * hl.K_db)
    rho = max(abs(np.linalg.eigvals(M)))
    assert 1e-3 < rho < 0.6


@pytest.mark.parametrize('s', [0.0, -0.5, 1.01, float('nan')])
def test_bad_coronal_gain_scale_is_refused(s):
    with pytest.raises(ValueError, match='coronal_gain_scale'):
        PlannerParams(coronal_gain_scale=s)
