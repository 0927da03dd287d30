"""The compiled formulation (downstep_tsc_core) gives the plain reference's QP on random states.

Same checks as test_fast_path.py (QP data to 1e-10 relative to the largest entry, OSQP torques
to 1e-6 N m) for every plan, called directly and through TaskSpaceController's own plan glue
(the backup plans' swing references included). The extension must be built: a missing one is
a failure here, not a skip.
"""

from dataclasses import replace

from cassie_description.constants import SIDES
from downstep_common.reference_sample import Domain, Leg, ReferenceSample
from downstep_controller import tsc
from downstep_controller.cassie_dynamics import CassieDynamics
from downstep_controller.compiled_tsc import (
    COM_XY_NONE,
    COM_XY_TARGET,
    COM_XY_ZERO_ACC,
    FORMULATION_PARAMS,
    CompiledFormulation,
)
from downstep_controller.controller import TaskSpaceController, _Plan
from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import STATUS_SOLVED, DenseQPSolver
import downstep_tsc_core
import mujoco
import numpy as np
import pytest
from reference_tsc import ReferenceModel, reference_qp
from test_fast_path import (
    PLANS,
    REL_TOL,
    TAU_TOL,
    assert_close,
    fast_qp,
    random_state,
    reference_sample,
)

CORE = downstep_tsc_core.load()  # CoreUnavailableError (a failure) when not built
PARAMS = ControllerParams(w_dsp_com_acc=0.3)  # every output row in use
COM_XY = {Domain.STAND: COM_XY_TARGET, Domain.DSP: COM_XY_ZERO_ACC, Domain.SSP: COM_XY_NONE}


@pytest.fixture(scope='module')
def compiled(model_path) -> CompiledFormulation:
    """A CompiledFormulation on its own CassieDynamics (PARAMS)."""
    return CompiledFormulation(CassieDynamics(model_path), PARAMS, CORE)


def solve_both(qps, n_feet):
    """OSQP on each QP (own workspaces, tight tolerances so that the comparison of the torques
    measures the data, not OSQP's stopping point); the solutions when both solved, else None."""
    m = 10 + tsc.ROWS_PER_FOOT * n_feet
    res = []
    for qp in qps:
        s = DenseQPSolver(10, m, max_iter=20000, eps_abs=1e-10, eps_rel=1e-10, polish=True)
        res.append(s.solve(qp.P, qp.q, qp.A, qp.lb, qp.ub))
    if all(r.status == STATUS_SOLVED for r in res):
        return [r.x for r in res]
    return None


@pytest.mark.parametrize('domain,stance,swing,leg,grf', PLANS)
def test_compiled_qp_equals_reference_qp_on_random_states(
    compiled, domain, stance, swing, leg, grf
):
    rng = np.random.default_rng(31)
    dyn = compiled.dyn
    extra = {2: 0.7} if domain == Domain.SSP else None
    w_cop = PARAMS.w_cop_ssp + 2e-4 if domain == Domain.SSP else None
    compared = 0
    for _ in range(6):
        q, v = random_state(dyn, rng)
        compiled.update(q, v)
        ref = reference_sample(dyn, rng, domain, leg, grf, swing)
        xy = dyn.data.subtree_com[dyn.idx.pelvis_body, :2] + 0.01
        xy = xy if domain == Domain.STAND else None
        grf_d = [ref.grf_z[0 if s == 'left' else 1] for s in stance]
        fast = compiled.formulate(
            stance, swing, COM_XY[domain], xy, grf_d, ref, None, extra, w_cop
        )
        slow = reference_qp(dyn, q, v, ref, domain.name, stance, swing, PARAMS, xy, extra, w_cop)
        # the terms the core wrote into the CassieDynamics' arrays
        J, jd, _ = dyn.holonomic(stance)
        assert_close('J_h', J, slow.J_h)
        assert_close('Jdot_h qd', jd, slow.jd_h)
        for name in ('P', 'q', 'A', 'lb', 'ub'):
            assert_close(name, getattr(fast, name), getattr(slow, name))
        assert fast.A.flags.f_contiguous  # OSQP's CSC values without a copy
        x = solve_both((fast, slow), len(stance))
        if x is not None:
            np.testing.assert_allclose(x[0], x[1], atol=TAU_TOL)
            compared += 1
    assert compared >= 4


@pytest.mark.parametrize('domain,stance,swing,leg,grf', PLANS)
def test_compiled_maps_equal_the_python_formulation(compiled, domain, stance, swing, leg, grf):
    """a0, A_tau, f0, F_tau, G, h, the band and the outputs equal tsc.formulate's on the same
    state (the Python fast path, itself checked against the reference in test_fast_path)."""
    rng = np.random.default_rng(32)
    dyn = compiled.dyn
    py_dyn = CassieDynamics(dyn.model)
    for _ in range(3):
        q, v = random_state(dyn, rng)
        compiled.update(q, v)
        py_dyn.update(q, v)
        ref = reference_sample(py_dyn, rng, domain, leg, grf, swing)
        xy = py_dyn.com()[0][:2] + 0.01 if domain == Domain.STAND else None
        grf_d = [ref.grf_z[0 if s == 'left' else 1] for s in stance]
        fast = compiled.formulate(stance, swing, COM_XY[domain], xy, grf_d, ref, None, None, None)
        slow = fast_qp(py_dyn, PARAMS, domain, stance, swing, ref, xy, None, None)
        for name in ('a0', 'A_tau', 'f0', 'F_tau', 'G', 'h', 'grf_bounds'):
            assert_close(name, getattr(fast, name), getattr(slow, name))
        assert fast.n_internal == slow.n_internal and fast.stance_sides == slow.stance_sides
        o, so = compiled.outputs(), slow.outputs
        for name in ('J', 'jdot_qdot', 'y_err', 'dy_err', 'ydd_d', 'kp', 'kd', 'w'):
            assert_close(f'outputs.{name}', getattr(o, name), getattr(so, name))
        tau = rng.normal(size=10) * 20.0
        assert_close('contact forces', fast.contact_forces(tau), slow.contact_forces(tau))
        # the CoM and the caches of the CassieDynamics the core wrote into
        for a, b in zip(compiled.com(), py_dyn.com(), strict=True):
            assert_close('com', a, b)
        for a, b in zip(dyn.com(), py_dyn.com(), strict=True):
            assert_close('dyn.com after a compiled update', a, b)
        np.testing.assert_array_equal(dyn.foot_center('left'), py_dyn.foot_center('left'))


def test_controller_plans_and_backup_swing_references_equal_the_reference(model_path):
    """TaskSpaceController's compiled glue for every plan of a DSP tick (the DSP QP and both
    single-support backups), a STAND and an SSP tick: the same QP as the reference built from
    independently computed swing references (backup: the held foot centre from geom_xpos, or
    the last SSP target pressed onto the expected ground; zero velocity and acceleration)."""
    p = replace(PARAMS, tsc_backend='compiled')
    ctl = TaskSpaceController(p, model_path)
    dyn = ctl.dyn
    assert ctl._compiled is not None
    rng = np.random.default_rng(33)
    checked = 0
    for trial in range(4):
        q, v = random_state(dyn, rng)
        ctl._compiled.update(q, v)
        leg = Leg(trial % 2)
        st, other = leg.side, leg.other.side
        ref = reference_sample(dyn, rng, Domain.DSP, leg, [220.0, 110.0], None)
        ref.ground_height = -0.02
        last_target = dyn.foot_center(other) + np.array([0.3, 0.02, 0.1])
        ctl._last_swing = {other: last_target.copy()}
        centre = {s: ReferenceModel(dyn, q, v).foot_points(s)[2] for s in SIDES}
        pressed = last_target.copy()
        pressed[2] = ref.ground_height + dyn.foot_radius[other] - 0.01
        ctl._xy_target = dyn.data.subtree_com[dyn.idx.pelvis_body, :2] + 0.01
        cases = [
            (_Plan(Domain.DSP, ('left', 'right'), None, False), ref, None),
            (_Plan(Domain.SSP, (other,), st, True), ref, centre[st]),  # early lift-off
            (_Plan(Domain.SSP, (st,), other, True), ref, pressed),  # delayed impact
            (_Plan(Domain.STAND, ('left', 'right'), None, False), replace(ref), None),
        ]
        grf_ssp = [327.0, np.nan] if leg == Leg.LEFT else [np.nan, 327.0]
        ssp = reference_sample(dyn, rng, Domain.SSP, leg, grf_ssp, other)
        cases.append((_Plan(Domain.SSP, (st,), other, False), ssp, ssp.p_swing))
        for plan, r, p_swing in cases:
            r = replace(r, domain=plan.domain)
            qp = ctl._formulate(plan, r)
            sr = replace(r)
            if plan.swing is not None and plan.backup:
                sr.p_swing, sr.v_swing, sr.a_swing = p_swing, np.zeros(3), np.zeros(3)
            extra, w_cop = None, None
            if plan.domain == Domain.SSP:
                extra = {ctl._foot_actuator[plan.stance[0]]: p.w_stance_ankle}
                w_cop = p.w_cop_ssp
            xy = ctl._xy_target if plan.domain == Domain.STAND else None
            slow = reference_qp(
                dyn, q, v, sr, plan.domain.name, plan.stance, plan.swing, p, xy, extra, w_cop
            )
            for name in ('P', 'q', 'A', 'lb', 'ub'):
                assert_close(f'{plan} {name}', getattr(qp, name), getattr(slow, name))
            x = solve_both((qp, slow), len(plan.stance))
            if x is not None:
                np.testing.assert_allclose(x[0], x[1], atol=TAU_TOL)
                checked += 1
    assert checked >= 12


def test_the_comparison_catches_a_small_error(model_path):
    """A gain off by 1e-6 (relative) in the compiled formulation fails the 1e-10 check."""
    off = CompiledFormulation(
        CassieDynamics(model_path), replace(PARAMS, kd_swing_pos=20.0 * (1 + 1e-6)), CORE
    )
    rng = np.random.default_rng(34)
    q, v = random_state(off.dyn, rng)
    off.update(q, v)
    ref = reference_sample(off.dyn, rng, Domain.SSP, Leg.LEFT, [327.0, np.nan], 'right')
    fast = off.formulate(('left',), 'right', COM_XY_NONE, None, [327.0], ref)
    slow = reference_qp(off.dyn, q, v, ref, 'SSP', ('left',), 'right', PARAMS, None)
    with pytest.raises(AssertionError, match='relative difference'):
        assert_close('q', fast.q, slow.q)
    assert np.abs(fast.q - slow.q).max() / np.abs(slow.q).max() > 100 * REL_TOL


def test_update_leaves_this_ticks_state_in_the_mjdata(compiled):
    """Python code reading dyn.data after a compiled update sees this tick's state."""
    dyn = compiled.dyn
    rng = np.random.default_rng(35)
    q, v = random_state(dyn, rng)
    compiled.update(q, v)
    d = mujoco.MjData(dyn.model)
    d.qpos[:], d.qvel[:] = q, v
    mujoco.mj_forward(dyn.model, d)
    np.testing.assert_array_equal(dyn.data.qpos, q)
    np.testing.assert_allclose(dyn.data.subtree_com, d.subtree_com, atol=1e-12)
    np.testing.assert_allclose(dyn.D, ReferenceModel(dyn, q, v).D, atol=1e-12)


def test_bad_input_is_a_clear_error(model_path, compiled):
    dyn = CassieDynamics(model_path)
    fresh = CompiledFormulation(dyn, PARAMS, CORE)
    ref = ReferenceSample()
    with pytest.raises(RuntimeError, match='before the first update'):
        fresh.formulate(('left',), 'right', COM_XY_NONE, None, [1.0], ref)
    with pytest.raises(ValueError, match='qpos must have nq'):
        fresh.update(np.zeros(3), np.zeros(dyn.nv))
    q, v = random_state(dyn, np.random.default_rng(36))
    fresh.update(q, v)
    with pytest.raises(ValueError, match='one F\\^d per stance foot'):
        fresh.formulate(('left', 'right'), None, COM_XY_NONE, None, [1.0], ref)
    with pytest.raises(ValueError, match='one extra torque weight'):
        fresh.formulate(('left',), 'right', COM_XY_NONE, None, [1.0], ref, None, {1: 1, 2: 1})
    # a non-finite state: the Schur complement is not positive definite (the controller
    # catches this ValueError and tries the next plan or the fallback)
    fresh.update(np.full(dyn.model.nq, np.nan), v)
    with pytest.raises(ValueError, match='rank deficient'):
        fresh.formulate(('left',), 'right', COM_XY_NONE, None, [1.0], ref)
    buffers = {**dyn.state_arrays(), 'pt_p': np.zeros((2, 3))}
    params = {k: getattr(PARAMS, k) for k in FORMULATION_PARAMS}
    with pytest.raises(ValueError, match='buffer pt_p must be .* shape 14 x 3'):
        CORE.Formulation(dyn.model, dyn.data, dyn.index_tables(), params, buffers)
    single = {**dyn.state_arrays(), 'C': np.zeros(32, dtype=np.float32)}
    with pytest.raises(ValueError, match='buffer C must be a float64'):
        CORE.Formulation(dyn.model, dyn.data, dyn.index_tables(), params, single)
    with pytest.raises(ValueError, match='missing entry kd_contact'):
        del params['kd_contact']
        CORE.Formulation(dyn.model, dyn.data, dyn.index_tables(), params, dyn.state_arrays())
