"""OSQP's embedded solver (downstep_tsc_core.EmbeddedQP, qp_solver.EmbeddedQPSolver) against the
wheel's DenseQPSolver: same status, iterations and x on random and on the controller's QPs."""

from __future__ import annotations

import importlib.util
from pathlib import Path
import subprocess
import sys

from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import (
    STATUS_EXCEPTION,
    STATUS_MAX_ITER,
    STATUS_SOLVED,
    DenseQPSolver,
    EmbeddedQPSolver,
    RecordingQPSolver,
)
import downstep_tsc_core
import numpy as np
import pytest

N = 10
SIZES = {1: 19, 2: 28}  # n_feet -> m = 10 + 9 n_feet
STATUS_PRIMAL_INFEASIBLE = 3


def settings(p: ControllerParams | None = None) -> dict:
    """The solver keywords TaskSpaceController passes (ControllerParams' osqp_* fields)."""
    p = p or ControllerParams()
    return dict(
        max_iter=p.osqp_max_iter,
        eps_abs=p.osqp_eps_abs,
        eps_rel=p.osqp_eps_rel,
        rho=p.osqp_rho,
        polish=p.osqp_polish,
    )


def random_qp(rng, m):
    """A dense QP with a feasible point: P > 0, box rows around A x0, three equality rows."""
    M = rng.standard_normal((N, N))
    P = M @ M.T + 0.1 * np.eye(N)
    A = rng.standard_normal((m, N))
    q = rng.standard_normal(N)
    x0 = rng.standard_normal(N)
    Ax0 = A @ x0
    lb = Ax0 - rng.uniform(0.0, 1.0, m)
    ub = Ax0 + rng.uniform(0.0, 1.0, m)
    lb[:3] = ub[:3] = Ax0[:3]
    ub[3] = np.inf  # one-sided rows: clipped to OSQP_INFTY
    lb[4] = -1e40
    return P, q, A, lb, ub


def assert_same(ref, emb, what):
    assert emb.status == ref.status, f'{what}: status {emb.status} != {ref.status}'
    assert emb.iterations == ref.iterations, (
        f'{what}: iterations {emb.iterations} != {ref.iterations}'
    )
    assert (emb.x is None) == (ref.x is None), f'{what}: usable differs'
    if ref.x is not None:
        np.testing.assert_allclose(emb.x, ref.x, rtol=0, atol=1e-6, err_msg=what)


@pytest.mark.parametrize('n_feet', [1, 2])
def test_random_qps_match_the_wheel(n_feet):
    m = SIZES[n_feet]
    ref, emb = DenseQPSolver(N, m, **settings()), EmbeddedQPSolver(N, m, **settings())
    rng = np.random.default_rng(n_feet)
    solved = 0
    for k in range(150):
        qp = random_qp(rng, m)
        x_warm = rng.standard_normal(N) if k % 3 == 0 else None  # else: the last usable x
        r, e = ref.solve(*qp, x_warm=x_warm), emb.solve(*qp, x_warm=x_warm)
        assert_same(r, e, f'QP {k}')
        solved += r.status == STATUS_SOLVED
    assert solved > 100  # the comparison covers solved QPs, not only failures


def test_max_iter_and_settings_at_run_time():
    m = SIZES[2]
    kw = settings() | dict(max_iter=5, rho=0.3, eps_abs=1e-7, eps_rel=1e-7)
    ref, emb = DenseQPSolver(N, m, **kw), EmbeddedQPSolver(N, m, **kw)
    qp = random_qp(np.random.default_rng(7), m)
    r, e = ref.solve(*qp), emb.solve(*qp)
    assert r.status == STATUS_MAX_ITER and r.iterations == 5
    assert_same(r, e, 'max_iter 5')
    # back to the defaults on the same workspace: converges, as a fresh wheel solver would
    emb._qp.update_settings(**settings())
    e = emb.solve(*qp)
    assert e.status == STATUS_SOLVED and e.iterations > 5


def record_walk(duration_s: float) -> dict[int, list[tuple]]:
    """Every QP the controller solves in a short walk (n_feet -> calls, DenseQPSolver)."""
    from cassie_mujoco_bridge.params import SimParams
    from downstep_planner.params import PlannerParams
    from downstep_tools.loop import ClosedLoop, LoopParams

    lp = LoopParams(duration_s=duration_s, release_after_s=0.7)
    loop = ClosedLoop.build(lp, PlannerParams(vx_mps=0.6), ControllerParams(), SimParams())
    recorders = {k: RecordingQPSolver(s) for k, s in loop.ctl._solvers.items()}
    loop.ctl._solvers = recorders  # the controller's one solver per number of stance feet
    res = loop.run()
    assert not res.fell
    return {k: r.calls for k, r in recorders.items()}


@pytest.mark.slow
def test_controller_qps_match_the_wheel():
    calls = record_walk(2.6)  # walking from t = 2 s: single and double support
    for n_feet, seq in calls.items():
        assert len(seq) > 200, f'{n_feet} feet: only {len(seq)} QPs'
        m = SIZES[n_feet]
        ref, emb = DenseQPSolver(N, m, **settings()), EmbeddedQPSolver(N, m, **settings())
        for k, (P, q, A, lb, ub, x_warm) in enumerate(seq):
            assert_same(
                ref.solve(P, q, A, lb, ub, x_warm),
                emb.solve(P, q, A, lb, ub, x_warm),
                f'{n_feet} feet, QP {k}',
            )


def test_two_solvers_of_one_size_keep_their_own_state():
    """The generated workspace is one set of C globals; two solvers swap their states in."""
    m = SIZES[1]
    refs = [DenseQPSolver(N, m, **settings()) for _ in range(2)]
    embs = [EmbeddedQPSolver(N, m, **settings()) for _ in range(2)]
    rngs = [np.random.default_rng(11), np.random.default_rng(12)]
    for k in range(40):
        i = (k // 3) % 2  # a few solves on one, then on the other
        qp = random_qp(rngs[i], m)
        assert_same(refs[i].solve(*qp), embs[i].solve(*qp), f'solver {i}, QP {k}')
    assert i == 1
    del embs[1]  # the workspace's owner goes away: the other one still has its own state
    qp = random_qp(rngs[0], m)
    assert_same(refs[0].solve(*qp), embs[0].solve(*qp), 'after the owner was deleted')


def test_infeasible_data_gives_the_infeasible_status():
    m = SIZES[2]
    ref, emb = DenseQPSolver(N, m, **settings()), EmbeddedQPSolver(N, m, **settings())
    P, q, A, lb, ub = random_qp(np.random.default_rng(3), m)
    A[6], lb[6], ub[6] = A[5], ub[5] + 1.0, ub[5] + 2.0  # rows 5 and 6: a x <= b and a x >= b + 1
    r, e = ref.solve(P, q, A, lb, ub), emb.solve(P, q, A, lb, ub)
    assert r.status == STATUS_PRIMAL_INFEASIBLE and r.x is None
    assert_same(r, e, 'inconsistent rows')
    lb[7] = ub[7] + 1.0  # a lower bound above its upper bound: refused before OSQP
    e = emb.solve(P, q, A, lb, ub)
    assert (e.status, e.iterations, e.x) == (STATUS_PRIMAL_INFEASIBLE, 0, None)
    P, q, A, lb, ub = random_qp(np.random.default_rng(4), m)
    for name, arr in (('P', P), ('q', q), ('A', A), ('lb', lb)):
        bad = arr.copy()
        bad.flat[1] = np.nan
        args = {'P': P, 'q': q, 'A': A, 'lb': lb, 'ub': ub} | {name: bad}
        e = emb.solve(**args)
        assert (e.status, e.x) == (STATUS_EXCEPTION, None), name
    # the solver is still fine afterwards
    assert_same(ref.solve(P, q, A, lb, ub), emb.solve(P, q, A, lb, ub), 'after bad data')


def test_bad_shapes_and_settings_raise():
    emb = EmbeddedQPSolver(N, SIZES[1])
    P, q, A, lb, ub = random_qp(np.random.default_rng(5), SIZES[1])
    with pytest.raises(ValueError, match=r'A has shape \(28, 10\), expected \(19, 10\)'):
        emb.solve(P, q, np.ones((28, N)), lb, ub)
    with pytest.raises(ValueError, match=r'q has shape \(9,\), expected \(10,\)'):
        emb.solve(P, q[:9], A, lb, ub)
    with pytest.raises(ValueError, match='x_warm has shape'):
        emb.solve(P, q, A, lb, ub, x_warm=np.zeros(3))
    with pytest.raises(ValueError, match=r'no embedded OSQP workspace for n = 10, m = 37'):
        EmbeddedQPSolver(N, 37)
    with pytest.raises(ValueError, match='no polishing'):
        EmbeddedQPSolver(N, SIZES[1], polish=True)
    core = downstep_tsc_core.load()
    with pytest.raises(ValueError, match='generated with adaptive_rho = true'):
        core.EmbeddedQP(1, adaptive_rho=False)
    with pytest.raises(ValueError, match='max_iter must be >= 1'):
        core.EmbeddedQP(2, max_iter=0)
    with pytest.raises(ValueError, match=r'n_feet = 3 \(generated: 1, 2\)'):
        core.EmbeddedQP(3)


REFUSED_THEN_USED = """
import numpy as np, downstep_tsc_core
from downstep_controller.qp_solver import DenseQPSolver, EmbeddedQPSolver
from test_qp_embedded import N, SIZES, assert_same, random_qp
core = downstep_tsc_core.load()
for bad in (dict(adaptive_rho=False), dict(max_iter=0)):
    try:
        core.EmbeddedQP(1, **bad)
    except ValueError:
        pass
    else:
        raise SystemExit('not refused: ' + repr(bad))
heap = [np.ones(k) for k in range(1, 400)]  # reuse what the refused objects freed
a, b = EmbeddedQPSolver(N, SIZES[1]), EmbeddedQPSolver(N, SIZES[1])
ref = DenseQPSolver(N, SIZES[1])
rng = np.random.default_rng(11)
for k in range(3):
    qp = random_qp(rng, SIZES[1])
    expected = ref.solve(*qp)
    assert_same(expected, a.solve(*qp), f'a, QP {k}')
    assert_same(expected, b.solve(*qp), f'b, QP {k}')
print('ok')
"""


def test_a_refused_construction_leaves_the_workspace_to_the_others():
    """A solver whose settings its constructor refuses never stays the workspace's owner (no
    destructor runs to give it back): solvers of that workspace made after it solve as the
    wheel's. In a child process: the next activation used to save the workspace into the
    refused object's freed state (a segmentation fault, exit -11)."""
    res = subprocess.run(
        [sys.executable, '-c', REFUSED_THEN_USED],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parent,
    )
    assert res.returncode == 0 and res.stdout.strip() == 'ok', (res.returncode, res.stderr)


def test_generator_help_and_refusals(tmp_path):
    tools = Path(__file__).resolve().parents[1] / 'tools'
    gen = str(tools / 'generate_osqp.py')
    ok = subprocess.run([sys.executable, gen, '--help'], capture_output=True, text=True)
    assert ok.returncode == 0 and 'osqp_configure.h' in ok.stdout
    bad = subprocess.run(
        [sys.executable, gen, '--out', str(tmp_path), '--controller-pkg', str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and 'params.py does not exist' in bad.stderr
    # a build-time tool, not an installed module: load it from its file
    spec = importlib.util.spec_from_file_location('generate_osqp', gen)
    generate_osqp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generate_osqp)
    src = 'OSQPInt tsc1_a[2] = {\n  1,\n  2,\n};\nOSQPFloat tsc1_b[3];\n'
    assert generate_osqp.workspace_globals(src, 'tsc1_') == ['tsc1_a', 'tsc1_b']
    with pytest.raises(ValueError, match='unrecognised top-level line'):
        generate_osqp.workspace_globals(src + 'static int hidden = 0;\n', 'tsc1_')
