"""DenseQPSolver (the wheel's OSQP): solutions of a small QP, and crossed bounds refused."""

from downstep_controller.qp_solver import STATUS_PRIMAL_INFEASIBLE, STATUS_SOLVED, DenseQPSolver
import numpy as np
import pytest


def _box_qp(n=3, m=4):
    """min 1/2 |x - c|^2 with rows x_i in [-1, 1] and one sum row."""
    rng = np.random.default_rng(3)
    c = rng.uniform(-2.0, 2.0, n)
    A = np.vstack([np.eye(n), np.ones((m - n, n))])
    lb = np.r_[-np.ones(n), -10.0 * np.ones(m - n)]
    ub = np.r_[np.ones(n), 10.0 * np.ones(m - n)]
    return np.eye(n), -c, A, lb, ub, c


def test_solves_a_box_qp():
    P, q, A, lb, ub, c = _box_qp()
    res = DenseQPSolver(3, 4, eps_abs=1e-9, eps_rel=1e-9, max_iter=4000).solve(P, q, A, lb, ub)
    assert res.status == STATUS_SOLVED
    np.testing.assert_allclose(res.x, np.clip(c, -1.0, 1.0), atol=1e-6)


def test_crossed_bounds_are_infeasible_not_the_previous_qp():
    """The wheel refuses crossed bounds and would solve the previous ones (status 1)."""
    P, q, A, lb, ub, _ = _box_qp()
    solver = DenseQPSolver(3, 4)
    assert solver.solve(P, q, A, lb, ub).ok
    lb2, ub2 = lb.copy(), ub.copy()
    lb2[0], ub2[0] = 0.5, 0.2
    res = solver.solve(P, q, A, lb2, ub2)
    assert res.status == STATUS_PRIMAL_INFEASIBLE
    assert res.x is None
    # the workspace is untouched: the next good QP solves as before
    assert solver.solve(P, q, A, lb, ub).status == STATUS_SOLVED


@pytest.mark.parametrize('bad', ['lower', 'upper'])
def test_bounds_beyond_infinity_are_clipped(bad):
    P, q, A, lb, ub, c = _box_qp()
    if bad == 'lower':
        lb[3] = -1e40
    else:
        ub[3] = 1e40
    res = DenseQPSolver(3, 4).solve(P, q, A, lb, ub)
    assert res.ok
