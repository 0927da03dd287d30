#!/usr/bin/env python3
"""Benchmark the TSC QP's solvers on the same recorded QPs: the wheel's OSQP (DenseQPSolver)
against OSQP's embedded workspace in C++ (EmbeddedQPSolver); no ROS.

Records every QP the controller solves in a closed-loop walk (`downstep_tools.loop.ClosedLoop`,
the planner walking from t = 2 s), then replays each sequence through fresh solvers of both
kinds, with the recorded warm starts, --repeat times (alternating the solvers), and prints the
wall time per call (median / p99), the embedded solver's own C++ update + solve time and
whether status, iterations and x agree.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

from cassie_mujoco_bridge.params import SimParams
from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import DenseQPSolver, EmbeddedQPSolver, RecordingQPSolver
from downstep_planner.params import PlannerParams
from downstep_tools.loop import ClosedLoop, LoopParams
import numpy as np


def record(model: str, speed: float, duration: float, params: ControllerParams):
    """n_feet -> [(P, q, A, lb, ub, x_warm)] of every QP of a closed-loop walk."""
    lp = LoopParams(duration_s=duration, release_after_s=0.7)
    loop = ClosedLoop.build(lp, PlannerParams(vx_mps=speed), params, SimParams(model_path=model))
    recorders = {k: RecordingQPSolver(s) for k, s in loop.ctl._solvers.items()}
    loop.ctl._solvers = recorders  # the controller's one solver per number of stance feet
    res = loop.run()
    return {k: r.calls for k, r in recorders.items()}, res


def replay(cls, calls, kw):
    """Wall time per call [s], the results, for one fresh solver per size."""
    times, results = [], []
    for seq in calls.values():
        P0, _, A0 = seq[0][:3]
        solver = cls(P0.shape[0], A0.shape[0], **kw)
        for P, q, A, lb, ub, x_warm in seq:
            t0 = time.perf_counter()
            r = solver.solve(P, q, A, lb, ub, x_warm)
            times.append(time.perf_counter() - t0)
            results.append(r)
    return np.array(times), results


def stats_us(x) -> dict:
    x = np.asarray(x) * 1e6
    return {'median_us': float(np.median(x)), 'p99_us': float(np.percentile(x, 99))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        '--model',
        default='reference',
        help="MJCF scene: 'project', 'reference' or a path (default: %(default)s)",
    )
    ap.add_argument('--params', default=None, help='controller YAML (default: built-in values)')
    ap.add_argument('--speed', type=float, default=0.6, help='walking speed [m/s]')
    ap.add_argument('--duration', type=float, default=4.0, help='sim time of the walk [s]')
    ap.add_argument('--repeat', type=int, default=3, help='replays per solver (default: 3)')
    ap.add_argument('--json', default=None, help='also write the figures to this JSON file')
    args = ap.parse_args(argv)
    if args.repeat < 1 or not args.duration > 2.0:
        ap.error('--repeat must be >= 1 and --duration > 2 (the walk starts at t = 2 s)')
    params = ControllerParams.from_yaml(args.params) if args.params else ControllerParams()
    kw = dict(
        max_iter=params.osqp_max_iter,
        eps_abs=params.osqp_eps_abs,
        eps_rel=params.osqp_eps_rel,
        rho=params.osqp_rho,
        polish=params.osqp_polish,
    )
    calls, res = record(args.model, args.speed, args.duration, params)
    counts = {k: len(v) for k, v in calls.items()}
    load0 = os.getloadavg()[0]
    wall = {'dense': [], 'embedded': []}
    inner = []
    for _ in range(args.repeat):
        t_d, r_d = replay(DenseQPSolver, calls, kw)
        t_e, r_e = replay(EmbeddedQPSolver, calls, kw)
        wall['dense'].append(t_d)
        wall['embedded'].append(t_e)
        inner.append([r.osqp_solve_time_s for r in r_e])
    same_status = sum(a.status == b.status for a, b in zip(r_d, r_e, strict=True))
    same_iter = sum(a.iterations == b.iterations for a, b in zip(r_d, r_e, strict=True))
    dx = [
        float(np.abs(a.x - b.x).max())
        for a, b in zip(r_d, r_e, strict=True)
        if a.x is not None and b.x is not None
    ]
    iters = np.array([r.iterations for r in r_d])
    n = len(r_d)
    out = {
        'qps': counts,
        'fell_at_s': res.t_fall_s if res.fell else None,
        'dense_call': stats_us(np.concatenate(wall['dense'])),
        'embedded_call': stats_us(np.concatenate(wall['embedded'])),
        'embedded_cpp_update_solve': stats_us(np.concatenate(inner)),
        'iterations': {'median': float(np.median(iters)), 'p99': float(np.percentile(iters, 99))},
        'same_status': same_status / n,
        'same_iterations': same_iter / n,
        'max_abs_dx': max(dx) if dx else None,
        'load_average': [load0, os.getloadavg()[0]],
    }
    print(
        f'{n} QPs of a {args.duration:.1f} s walk at {args.speed} m/s (per n_feet: {counts}), '
        f'{args.repeat} replays each; load average {out["load_average"][0]:.2f} -> '
        f'{out["load_average"][1]:.2f} on {os.cpu_count()} cores'
    )
    for k, label in (
        ('dense_call', "wheel's OSQP from Python (DenseQPSolver.solve)"),
        ('embedded_call', 'embedded OSQP in C++ (EmbeddedQPSolver.solve)'),
        ('embedded_cpp_update_solve', '  of which C++ update + solve'),
    ):
        print(
            f'  {label:50s} median {out[k]["median_us"]:7.1f} us   p99 {out[k]["p99_us"]:7.1f} us'
        )
    print(
        f'  iterations median {out["iterations"]["median"]:.0f} p99 '
        f'{out["iterations"]["p99"]:.0f}; same status {out["same_status"]:.4f}, same iterations '
        f'{out["same_iterations"]:.4f}, max |dx| {out["max_abs_dx"]:.2e} N m'
    )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
