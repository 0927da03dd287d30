"""The TSC QP (formulation + OSQP) on random states: EOM, holonomic, cone, limits, GRF band."""

from cassie_description.constants import SIDES
from downstep_common.reference_sample import Domain, Leg, ReferenceSample
from downstep_controller import tsc
from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import STATUS_SOLVED, DenseQPSolver
import mujoco
import numpy as np
import pytest

# Tolerances of the checks below (OSQP eps 1e-5 on a problem scaled in N, N m).
TOL_EOM = 1e-6  # [N m]: exact by construction of the elimination
TOL_HOL = 1e-6  # [m/s^2]
TOL_INEQ = 0.5  # [N or N m]: inequality rows met by OSQP to this


def random_state(dyn, rng):
    m = dyn.model
    q = m.key_qpos[0].copy()
    mujoco.mj_integratePos(m, q, rng.normal(size=m.nv) * 0.02, 1.0)
    return q, rng.normal(size=m.nv) * 0.2


def reference(dyn, domain, stance, rng, grf):
    com = dyn.com()[0]
    r = ReferenceSample(domain=domain, stance_leg=stance, z_com=com[2] + rng.normal() * 0.01)
    r.xy_com = com[:2] + rng.normal(size=2) * 0.01
    if domain == Domain.SSP:
        sw = stance.other.side
        r.p_swing = dyn.foot_center(sw) + np.array([0.05, 0.0, 0.05])
    r.grf_z = np.asarray(grf, dtype=float)
    return r


def build(dyn, p, domain, stance, ref):
    ob = tsc.OutputBuilder()
    tsc.pelvis_outputs(ob, dyn, ref, p)
    tsc.com_outputs(ob, dyn, ref, p, ref.xy_com if domain == Domain.STAND else None)
    sides = SIDES if domain != Domain.SSP else (stance.side,)
    if domain == Domain.SSP:
        tsc.swing_outputs(ob, dyn, ref, stance.other.side, p)
    grf = [ref.grf_z[0 if s == 'left' else 1] for s in sides]
    return tsc.formulate(dyn, ob.build(), sides, grf, p), sides


def check_solution(dyn, p, qp, sides, tau):
    J, jd, n_int = dyn.holonomic(sides)
    qdd = qp.a0 + qp.A_tau @ tau
    F = qp.f0 + qp.F_tau @ tau
    # (EOM) D qdd + C = J_h^T F_h + B tau
    assert np.abs(dyn.D @ qdd + dyn.C - J.T @ F - dyn.B @ tau).max() < TOL_EOM
    # (holonomic) J_h qdd + Jdot_h qd = b (b: contact stabilisation, zero on chains/springs)
    b = tsc.contact_stabilisation(dyn, J, n_int, sides, p)
    assert np.abs(J @ qdd + jd - b).max() < TOL_HOL
    assert np.all(b[:n_int] == 0.0)
    # torque limits
    assert np.all(np.abs(tau) <= dyn.idx.torque_limit + TOL_INEQ)
    Fc = qp.contact_forces(tau)
    for k in range(len(sides)):
        f = Fc[k]
        fz = f[tsc.F1_Z] + f[tsc.F2_Z]
        assert f[tsc.F1_Z] >= p.fz_min - TOL_INEQ and f[tsc.F2_Z] >= p.fz_min - TOL_INEQ
        assert abs(f[tsc.F1_LINE]) <= p.mu * fz + TOL_INEQ  # friction pyramid
        assert abs(f[tsc.F1_LAT]) <= p.mu * f[tsc.F1_Z] + TOL_INEQ
        assert abs(f[tsc.F2_LAT]) <= p.mu * f[tsc.F2_Z] + TOL_INEQ
        lo, hi = qp.grf_bounds[k]
        assert lo - TOL_INEQ <= fz <= hi + TOL_INEQ  # force embedding


def test_elimination_is_exact_for_any_torque(dyn):
    """Without a solver: for random tau, (qdd, F_h) from the maps satisfy EOM and holonomic."""
    rng = np.random.default_rng(10)
    p = ControllerParams()
    for domain, stance in [(Domain.DSP, Leg.LEFT), (Domain.SSP, Leg.RIGHT)]:
        q, v = random_state(dyn, rng)
        dyn.update(q, v)
        ref = reference(dyn, domain, stance, rng, [np.nan, np.nan])
        qp, sides = build(dyn, p, domain, stance, ref)
        tau = rng.uniform(-1, 1, 10) * dyn.idx.torque_limit
        J, jd, n_int = dyn.holonomic(sides)
        qdd, F = qp.a0 + qp.A_tau @ tau, qp.f0 + qp.F_tau @ tau
        assert np.abs(dyn.D @ qdd + dyn.C - J.T @ F - dyn.B @ tau).max() < TOL_EOM
        b = tsc.contact_stabilisation(dyn, J, n_int, sides, p)
        assert np.abs(J @ qdd + jd - b).max() < TOL_HOL
        # the cost is the output-acceleration error: G tau + h = J_y qdd + Jdot_y qd
        o = qp.outputs
        np.testing.assert_allclose(qp.G @ tau + qp.h, o.J @ qdd + o.jdot_qdot, atol=1e-8)
        assert qp.A.shape == (10 + tsc.ROWS_PER_FOOT * len(sides), 10)


@pytest.mark.parametrize(
    'domain,stance,grf',
    [
        (Domain.STAND, Leg.LEFT, [163.0, 163.0]),
        (Domain.DSP, Leg.LEFT, [220.0, 110.0]),
        (Domain.SSP, Leg.LEFT, [327.0, np.nan]),
        (Domain.SSP, Leg.RIGHT, [np.nan, 327.0]),
    ],
)
def test_qp_solutions_satisfy_constraints_on_random_states(dyn, domain, stance, grf):
    rng = np.random.default_rng(11)
    p = ControllerParams()
    solvers = {}
    solved = 0
    for _ in range(8):
        q, v = random_state(dyn, rng)
        dyn.update(q, v)
        ref = reference(dyn, domain, stance, rng, grf)
        qp, sides = build(dyn, p, domain, stance, ref)
        s = solvers.setdefault(len(sides), DenseQPSolver(10, qp.A.shape[0], max_iter=4000))
        res = s.solve(qp.P, qp.q, qp.A, qp.lb, qp.ub)
        if res.status != STATUS_SOLVED:
            continue  # a random state may make the band + cone infeasible; counted below
        solved += 1
        check_solution(dyn, p, qp, sides, res.x)
    assert solved >= 6


def test_grf_band_widens_and_switches_off():
    p = ControllerParams(grf_c=0.2, grf_delta_f=10.0)
    assert tsc.grf_band(100.0, p) == pytest.approx((70.0, 130.0))
    lo, hi = tsc.grf_band(0.0, p)
    assert lo < 0.0 < hi  # nontrivial at the DSP boundary
    assert tsc.grf_band(np.nan, p) == (-np.inf, np.inf)
    # a negative F^d (Hermite undershoot) is 0, never an empty band
    assert tsc.grf_band(-3000.0, p) == tsc.grf_band(0.0, p)
    off = ControllerParams(grf_band_enabled=False)
    assert tsc.grf_band(100.0, off) == (-np.inf, np.inf)


def test_contact_selection_rows():
    S = tsc.contact_selection(2, 0.5)
    f = np.array([10.0, -3.0, 100.0, 4.0, 50.0, 0, 0, 20.0, 0, 20.0])
    r = S @ f
    assert r[8] == pytest.approx(150.0) and r[17] == pytest.approx(40.0)
    assert r[2] == pytest.approx(10.0 - 75.0) and r[4] == pytest.approx(-3.0 - 50.0)


def test_quadratic_form_is_the_stated_cost(dyn):
    """1/2 tau'P tau + q'tau equals the paper's cost plus the regularisation, up to a constant."""
    rng = np.random.default_rng(12)
    p = ControllerParams(w_force=1e-5, w_cop=1e-4)
    q_, v_ = random_state(dyn, rng)
    dyn.update(q_, v_)
    ref = reference(dyn, Domain.SSP, Leg.LEFT, rng, [327.0, np.nan])
    ob = tsc.OutputBuilder()
    tsc.pelvis_outputs(ob, dyn, ref, p)
    tsc.com_outputs(ob, dyn, ref, p, None)
    tsc.swing_outputs(ob, dyn, ref, 'right', p)
    o = ob.build()
    extra = {4: 0.7}
    qp = tsc.formulate(dyn, o, ('left',), [327.0], p, extra, 2e-4)

    def cost(tau):
        e = qp.G @ tau + qp.h - o.ydd_cmd
        fc = qp.contact_forces(tau)[0]
        return (
            np.sum(o.w * e**2)
            + p.w_torque * tau @ tau
            + 0.7 * tau[4] ** 2
            + p.w_force * fc @ fc
            + 2e-4 * (fc[tsc.F1_Z] - fc[tsc.F2_Z]) ** 2
        )

    def quad(tau):
        return 0.5 * tau @ qp.P @ tau + qp.q @ tau

    t1, t2 = rng.normal(size=10) * 20, rng.normal(size=10) * 20
    assert quad(t1) - quad(t2) == pytest.approx(cost(t1) - cost(t2), rel=1e-9)
    np.testing.assert_allclose(qp.P, qp.P.T, atol=1e-9)
