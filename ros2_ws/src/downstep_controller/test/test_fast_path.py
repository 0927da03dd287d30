"""The fast path (CassieDynamics' point table, tsc.formulate) gives the plain reference's QP."""

from downstep_common.reference_sample import Domain, Leg, ReferenceSample
from downstep_controller import tsc
from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import STATUS_SOLVED, DenseQPSolver
import mujoco
import numpy as np
import pytest
from reference_tsc import reference_qp

REL_TOL = 1e-10  # QP data: max |fast - reference| / max(1, max |reference|) per matrix
TAU_TOL = 1e-6  # [N m]: torques of the same OSQP run on both QPs

# (domain, stance sides, swing side, stance leg of the reference, F^d per leg [N])
PLANS = [
    (Domain.STAND, ('left', 'right'), None, Leg.LEFT, [163.0, 163.0]),
    (Domain.DSP, ('left', 'right'), None, Leg.LEFT, [220.0, 110.0]),
    (Domain.SSP, ('left',), 'right', Leg.LEFT, [327.0, np.nan]),
    (Domain.SSP, ('right',), 'left', Leg.RIGHT, [np.nan, 327.0]),
]


def reference_sample(dyn, rng, domain, leg, grf, swing) -> ReferenceSample:
    """A reference for the state in `dyn` (updated): the CoM 1 cm above its height, the swing
    foot 5 cm off its centre when there is one (its pitch 0.1 rad, plus rng noise if `rng`)."""
    com = dyn.com()[0]
    ref = ReferenceSample(domain=domain, stance_leg=leg, z_com=com[2] + 0.01, heading=0.2)
    ref.dz_com, ref.ddz_com, ref.pelvis_roll, ref.pelvis_pitch = 0.05, -0.3, 0.02, -0.03
    ref.grf_z = np.asarray(grf, dtype=float)
    if swing is not None:
        ref.p_swing = dyn.foot_center(swing) + np.array([0.05, 0.01, 0.05])
        ref.v_swing, ref.a_swing = np.array([0.3, 0.0, 0.1]), np.array([1.0, 0.0, -2.0])
        ref.swing_foot_pitch = 0.1 + (0.0 if rng is None else rng.normal() * 0.05)
    return ref


def random_state(dyn, rng):
    m = dyn.model
    q = m.key_qpos[0].copy()
    mujoco.mj_integratePos(m, q, rng.normal(size=m.nv) * 0.03, 1.0)
    return q, rng.normal(size=m.nv) * 0.3


def fast_qp(dyn, p, domain, stance, swing, ref, xy, extra, w_cop):
    ob = tsc.OutputBuilder()
    tsc.pelvis_outputs(ob, dyn, ref, p)
    tsc.com_outputs(ob, dyn, ref, p, xy, constant_xy_velocity=domain == Domain.DSP)
    if swing is not None:
        tsc.swing_outputs(ob, dyn, ref, swing, p)
    grf = [ref.grf_z[0 if s == 'left' else 1] for s in stance]
    return tsc.formulate(dyn, ob.build(), stance, grf, p, extra, w_cop)


def assert_close(name, x, y):
    x, y = np.asarray(x), np.asarray(y)
    finite = np.isfinite(y)
    assert np.array_equal(finite, np.isfinite(x)), f'{name}: infinite entries differ'
    scale = max(1.0, np.abs(y[finite]).max())
    err = np.abs(x[finite] - y[finite]).max() / scale
    assert err < REL_TOL, f'{name}: relative difference {err:.2e}'


@pytest.mark.parametrize('domain,stance,swing,leg,grf', PLANS)
def test_fast_qp_equals_reference_qp_on_random_states(dyn, domain, stance, swing, leg, grf):
    rng = np.random.default_rng(21)
    p = ControllerParams(w_dsp_com_acc=0.3)  # every output row in use
    extra = {2: 0.7} if domain == Domain.SSP else None
    w_cop = p.w_cop_ssp + 2e-4 if domain == Domain.SSP else None
    solvers = [DenseQPSolver(10, 10 + tsc.ROWS_PER_FOOT * len(stance), max_iter=4000)]
    solvers.append(DenseQPSolver(10, 10 + tsc.ROWS_PER_FOOT * len(stance), max_iter=4000))
    compared = 0
    for _ in range(6):
        q, v = random_state(dyn, rng)
        dyn.update(q, v)
        com = dyn.com()[0]
        ref = reference_sample(dyn, None, domain, leg, grf, swing)
        xy = com[:2] + 0.01 if domain == Domain.STAND else None
        fast = fast_qp(dyn, p, domain, stance, swing, ref, xy, extra, w_cop)
        slow = reference_qp(dyn, q, v, ref, domain.name, stance, swing, p, xy, extra, w_cop)
        J, jd, _ = dyn.holonomic(stance)
        assert_close('J_h', J, slow.J_h)
        assert_close('Jdot_h qd', jd, slow.jd_h)
        for name in ('P', 'q', 'A', 'lb', 'ub'):
            assert_close(name, getattr(fast, name), getattr(slow, name))
        res = [
            s.solve(qp.P, qp.q, qp.A, qp.lb, qp.ub)
            for s, qp in zip(solvers, (fast, slow), strict=True)
        ]
        if res[0].status == STATUS_SOLVED and res[1].status == STATUS_SOLVED:
            np.testing.assert_allclose(res[0].x, res[1].x, atol=TAU_TOL)
            compared += 1
    assert compared >= 4


def test_backup_plan_reuses_the_state_and_matches_a_fresh_update(dyn):
    """A second formulate on the same state (the backup QP) equals one after a fresh update."""
    rng = np.random.default_rng(22)
    p = ControllerParams()
    q, v = random_state(dyn, rng)
    dyn.update(q, v)
    ref = ReferenceSample(domain=Domain.SSP, z_com=dyn.com()[0][2])
    ref.p_swing = dyn.foot_center('left')
    first = fast_qp(dyn, p, Domain.DSP, ('left', 'right'), None, ref, None, None, None)
    backup = fast_qp(dyn, p, Domain.SSP, ('right',), 'left', ref, None, None, None)
    dyn.update(q, v)
    fresh = fast_qp(dyn, p, Domain.SSP, ('right',), 'left', ref, None, None, None)
    for name in ('P', 'q', 'A', 'lb', 'ub'):
        np.testing.assert_array_equal(getattr(backup, name), getattr(fresh, name))
    assert first.A.shape[0] == 10 + 2 * tsc.ROWS_PER_FOOT
