"""The TSC bench: per-tick time split (dynamics, assembly, OSQP) and the closed-loop RTF; no ROS.

Runs `downstep_tools.loop.ClosedLoop` (the bridge's sim released at 0.7 s, the TSC each tick on
the same tick's state, the planner at 200 Hz for scenario 'walk') and times its parts.
`measure()` returns the figures, `report()` their text; `scripts/bench_tsc.py` is `main()`, and
`scripts/bench_loop.py` measures its one-process figures with `measure()`.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
from pathlib import Path
import sys
import time

from cassie_mujoco_bridge.params import SimParams
from downstep_controller.params import TSC_BACKENDS, ControllerParams
import numpy as np

from downstep_tools.loop import ClosedLoop, LoopParams

DESCRIPTION = """\
Benchmark the TSC: per-tick time split (dynamics, assembly, OSQP), closed-loop RTF; no ROS.

Runs `downstep_tools.loop.ClosedLoop` (the bridge's sim released at 0.7 s, the TSC each tick on
the same tick's state, the planner at 200 Hz for --scenario walk) and times its parts.
"""
SPLIT_KEYS = (
    'dynamics',
    'assembly',
    'osqp_update_solve',
    'controller_tick',
    'reference',
    'mj_step',
)


def measure(
    scenario: str = 'stand',
    speed: float = 0.4,
    duration_s: float = 3.0,
    tsc_backend: str | None = None,
    model: str = 'reference',
    params_path: str | None = None,
) -> dict:
    """One closed-loop run of `duration_s` sim seconds, timed per tick: the time split
    (median and p99 in us), the OSQP iterations, the solved fraction and the real-time factor
    (sim time over the wall time of `ClosedLoop.run`, the per-tick timing included).

    `scenario` 'stand' (the standing reference throughout) or 'walk' (the planner at `speed`
    m/s, walking from its default t_walk_start_s); `tsc_backend` None keeps the controller
    parameters' value; `params_path` a controller YAML (None: the built-in values)."""
    params = ControllerParams.from_yaml(params_path) if params_path else ControllerParams()
    if tsc_backend is not None:
        params = replace(params, tsc_backend=tsc_backend)
    pp = None  # stand: no planner, the standing reference throughout
    if scenario == 'walk':
        from downstep_planner.params import PlannerParams

        pp = PlannerParams(vx_mps=speed)
    lp = LoopParams(duration_s=duration_s, release_after_s=0.7, time_ticks=True)
    loop = ClosedLoop.build(lp, pp, params, SimParams(model_path=model))
    keys = ('t_dynamics_s', 't_assembly_s', 'qp_solve_time_s', 'tick_time_s')
    rows = []  # per tick: the status timings, OSQP iterations and status (NaN: exception)

    def on_tick(obs, ref, tau, st):
        if st is None:
            rows.append([np.nan] * (len(keys) + 2))
        else:
            rows.append([*(getattr(st, k) for k in keys), st.qp_iterations, st.qp_status])

    load0 = os.getloadavg()[0]
    wall0 = time.perf_counter()
    res = loop.run(on_tick=on_tick)
    wall = time.perf_counter() - wall0
    n = len(rows)
    sim_time = n * loop.sim.dt
    fell_at = res.t_fall_s if res.fell else None
    R = np.array(rows, dtype=float)
    rec = {k: R[:, j] for j, k in enumerate(keys)}
    iters, status = R[:, len(keys)], R[:, len(keys) + 1]
    t_ref, t_sim = res.t_reference_s, res.t_step_s

    def stats(x):
        x = x[:n] * 1e6
        return {'median_us': float(np.nanmedian(x)), 'p99_us': float(np.nanpercentile(x, 99))}

    return {
        'scenario': scenario,
        'tsc_backend': params.tsc_backend,
        'sim_time_s': sim_time,
        'wall_time_s': wall,
        'real_time_factor': sim_time / wall,
        'fell_at_s': fell_at,
        'ticks': n,
        'dynamics': stats(rec['t_dynamics_s']),
        'assembly': stats(rec['t_assembly_s']),
        'osqp_update_solve': stats(rec['qp_solve_time_s']),
        'controller_tick': stats(rec['tick_time_s']),
        'reference': stats(t_ref),
        'mj_step': stats(t_sim),
        'osqp_iterations': {
            'median': float(np.nanmedian(iters[:n])),
            'p99': float(np.nanpercentile(iters[:n], 99)),
        },
        'qp_solved_fraction': float(np.mean(status[:n] == 1)),
        'load_average': [load0, os.getloadavg()[0]],
    }


def report(out: dict) -> str:
    """The text of one `measure()`: the time split and the closed loop's real-time factor."""
    fell_at = out['fell_at_s']
    lines = [
        f'TSC time split over {out["ticks"]} ticks ({out["scenario"]}, {out["tsc_backend"]} '
        f'formulation, {out["sim_time_s"]:.2f} s sim; load average '
        f'{out["load_average"][0]:.2f} -> {out["load_average"][1]:.2f} on {os.cpu_count()} '
        'cores):'
    ]
    for k in SPLIT_KEYS:
        lines.append(
            f'  {k:18s} median {out[k]["median_us"]:8.1f} us   p99 {out[k]["p99_us"]:8.1f} us'
        )
    lines.append(
        f'  OSQP iterations median {out["osqp_iterations"]["median"]:.0f} '
        f'p99 {out["osqp_iterations"]["p99"]:.0f}; solved {out["qp_solved_fraction"]:.4f}'
    )
    lines.append(
        f'closed loop (MuJoCo + controller + reference, one process, no middleware): '
        f'real-time factor {out["real_time_factor"]:.3f}'
        + (f'; FELL at {fell_at:.2f} s' if fell_at is not None else '')
    )
    return '\n'.join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog='scripts/bench_tsc.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        '--model',
        default='reference',
        help="MJCF scene: 'project', 'reference' (the Menagerie model under $DOWNSTEP_SHARED) "
        'or a path (default: %(default)s)',
    )
    ap.add_argument('--params', default=None, help='controller YAML (default: built-in values)')
    ap.add_argument(
        '--scenario',
        choices=('stand', 'walk'),
        default='stand',
        help='standing reference or the planner (walks from t = 2 s)',
    )
    ap.add_argument('--speed', type=float, default=0.4, help='walking speed [m/s] (walk only)')
    ap.add_argument('--duration', type=float, default=3.0, help='sim time [s]')
    ap.add_argument(
        '--tsc-backend',
        choices=TSC_BACKENDS,
        default=None,
        help="the TSC formulation: 'compiled' (C++) or 'python' (default: the params' value)",
    )
    ap.add_argument('--json', default=None, help='also write the figures to this JSON file')
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    out = measure(
        scenario=args.scenario,
        speed=args.speed,
        duration_s=args.duration,
        tsc_backend=args.tsc_backend,
        model=args.model,
        params_path=args.params,
    )
    print(report(out))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
