"""OSQP 1.x for the dense TSC QP: one workspace per shape, values updated in place.

`DenseQPSolver` drives the osqp wheel's compiled solver from Python; `EmbeddedQPSolver` has the
same interface over OSQP's generated embedded workspace in C++ (downstep_tsc_core.EmbeddedQP).
"""

from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np
import osqp
from scipy import sparse

STATUS_SOLVED = 1  # OSQP_SOLVED
STATUS_SOLVED_INACCURATE = 2
STATUS_PRIMAL_INFEASIBLE = 3
STATUS_MAX_ITER = 7  # OSQP_MAX_ITER_REACHED in OSQP 1.x
STATUS_EXCEPTION = -100  # our own: the formulation or the solver raised


@dataclass
class QPResult:
    x: np.ndarray | None  # solution (None when not usable)
    status: int  # OSQP status_val (1 solved, 2 solved inaccurate, 3 primal infeasible, 7 max iter)
    iterations: int
    solve_time_s: float  # wall time of update + solve [s]
    osqp_solve_time_s: float  # OSQP's own solve time (excludes the refactorisation) [s]

    @property
    def ok(self) -> bool:
        return self.x is not None


class DenseQPSolver:
    """OSQP workspace for a dense QP of fixed size (n variables, m constraint rows).

    The sparsity pattern (upper triangle of P, all of A) is built once with explicit entries,
    so every tick only writes the value arrays (`update(Px=..., Ax=...)`) and warm-starts.
    """

    def __init__(
        self,
        n: int,
        m: int,
        *,
        max_iter=200,
        eps_abs=1e-5,
        eps_rel=1e-5,
        rho=0.1,
        polish=False,
        accept_prim_res=1.0,
    ):
        self.n, self.m = n, m
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC: by column, then row
        self._p_rows, self._p_cols = rows[order], cols[order]
        P0 = sparse.csc_matrix((np.ones(len(order)), (self._p_rows, self._p_cols)), shape=(n, n))
        P0.sort_indices()
        A0 = sparse.csc_matrix(np.ones((m, n)))
        # A max-iter / inaccurate result is used when its primal residual (constraint
        # violation, in N or N m) is below this; otherwise the caller falls back.
        self._accept_prim_res = accept_prim_res
        self._solver = osqp.OSQP()
        self._solver.setup(
            P0 + sparse.identity(n, format='csc'),
            np.zeros(n),
            A0,
            -np.ones(m),
            np.ones(m),
            verbose=False,
            max_iter=int(max_iter),
            eps_abs=eps_abs,
            eps_rel=eps_rel,
            rho=rho,
            polishing=polish,
            warm_starting=True,
            adaptive_rho=True,
            check_termination=5,
        )
        self._x = np.zeros(n)
        self._y = np.zeros(m)
        # The compiled solver behind osqp.OSQP: update/solve through it directly (the Python
        # wrapper's update and solve add ~50 us of checks, copies and a SimpleNamespace per call).
        self._ext = self._solver._solver
        self._infty = float(self._solver.constant('OSQP_INFTY'))
        self._p_flat = self._p_rows * n + self._p_cols  # P.ravel() indices of the CSC values
        self._l = np.empty(m)
        self._u = np.empty(m)

    def solve(self, P, q, A, lb, ub, x_warm: np.ndarray | None = None) -> QPResult:
        """Update the values of min 1/2 x'Px + q'x s.t. lb <= Ax <= ub; warm-start; solve.

        Bounds beyond +-OSQP_INFTY are clipped to it (as osqp.OSQP.update does). A lower bound
        above its upper bound gives status 3 (primal infeasible) without a solve.
        """
        t0 = time.perf_counter()
        Px = np.take(P, self._p_flat)  # upper triangle, CSC order (take flattens in C order)
        Ax = np.asarray(A, dtype=float).ravel(order='F')
        np.maximum(lb, -self._infty, out=self._l)
        np.minimum(ub, self._infty, out=self._u)
        if (self._l > self._u).any():
            # The wheel's update refuses crossed bounds (it prints an error and keeps the
            # previous ones, so the solve would answer another QP): an empty feasible set.
            return QPResult(None, STATUS_PRIMAL_INFEASIBLE, 0, time.perf_counter() - t0, 0.0)
        s = self._ext
        s.update_data_vec(q, self._l, self._u)
        s.update_data_mat(Px, None, Ax, None)
        s.warm_start(self._x if x_warm is None else x_warm, self._y)
        s.solve()
        info = s.info
        dt = time.perf_counter() - t0
        status = int(info.status_val)
        usable = status == STATUS_SOLVED or (
            status in (STATUS_SOLVED_INACCURATE, STATUS_MAX_ITER)
            and info.prim_res < self._accept_prim_res
        )
        sol = s.solution
        x = sol.x
        if usable and np.isfinite(x).all():
            self._x, self._y = x.copy(), sol.y.copy()
            x = self._x.copy()  # the solver's own array is overwritten by the next solve
        else:
            x = None
        return QPResult(x, status, int(info.iter), dt, float(info.solve_time))


class EmbeddedQPSolver:
    """DenseQPSolver's interface over OSQP's embedded workspace (downstep_tsc_core, qp.cpp).

    The workspace was generated from a fresh DenseQPSolver of the same shape, so both run the
    same ADMM on the same data: same status, iterations and x (to rounding) for the same warm
    start. Differences: no polishing (`polish=True` raises ValueError). A lower bound above its
    upper bound gives status 3 (primal infeasible, x None) in both. Raises
    downstep_tsc_core.CoreUnavailableError
    when the compiled core is not built, ValueError for a shape without a generated workspace.
    """

    def __init__(
        self,
        n: int,
        m: int,
        *,
        max_iter=200,
        eps_abs=1e-5,
        eps_rel=1e-5,
        rho=0.1,
        polish=False,
        accept_prim_res=1.0,
    ):
        import downstep_tsc_core

        core = downstep_tsc_core.load()
        sizes = {(nv, nc): k for k, nv, nc in core.embedded_qp_sizes()}
        if (n, m) not in sizes:
            raise ValueError(
                f'no embedded OSQP workspace for n = {n}, m = {m}; generated (n, m): '
                f'{sorted(sizes)} (tools/generate_osqp.py)'
            )
        self.n, self.m = n, m
        self._qp = core.EmbeddedQP(
            sizes[(n, m)],
            max_iter=int(max_iter),
            eps_abs=eps_abs,
            eps_rel=eps_rel,
            rho=rho,
            polish=polish,
            accept_prim_res=accept_prim_res,
        )

    def solve(self, P, q, A, lb, ub, x_warm: np.ndarray | None = None) -> QPResult:
        """As DenseQPSolver.solve; `osqp_solve_time_s` is the C++ update + solve time."""
        t0 = time.perf_counter()
        x, status, iterations, _, t_solve = self._qp.solve(P, q, A, lb, ub, x_warm)
        return QPResult(x, status, iterations, time.perf_counter() - t0, t_solve)


class RecordingQPSolver:
    """A solver of DenseQPSolver's interface that keeps a copy of every QP it is given.

    For replaying a controller's QPs through other solvers (scripts/bench_qp.py, tests): each
    call is (P, q, A, lb, ub, x_warm), in call order.
    """

    def __init__(self, solver):
        self.solver = solver
        self.n, self.m = solver.n, solver.m
        self.calls: list[tuple] = []

    def solve(self, P, q, A, lb, ub, x_warm: np.ndarray | None = None) -> QPResult:
        """Record the data, then solve with the wrapped solver."""
        xw = None if x_warm is None else np.array(x_warm, dtype=float)
        data = (P, q, A, lb, ub)
        self.calls.append(tuple(np.array(a, dtype=float) for a in data) + (xw,))
        return self.solver.solve(P, q, A, lb, ub, x_warm)
