"""One-process closed loop of the downstep graph without ROS: bridge sim + terrain + planner + TSC.

A command line over `downstep_tools.loop.ClosedLoop` (the bridge's `CassieSim`, pelvis held
until --release-after, the event injected at --at as /downstep/inject does it with the run
script's `expected_step_length_m`; the planner at 200 Hz; the TSC with config/controller.yaml,
--pipelined: tick k is stepped with the command of k-1). The downstep facts come from
`downstep_tools.series.downstep_facts` on the same 200 Hz series a bag holds, so they mean what
the graph's summary means.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import math
from pathlib import Path
import sys
import time

from downstep_tools.gait import expected_step_length
from downstep_tools.loop import SCENARIOS, ClosedLoop, DownstepEvent, LoopParams
from downstep_tools.loop.report import force_line, one_line, summarise, trace_line
from downstep_tools.params_cli import dataclass_overrides
from downstep_tools.paths import REPO_ROOT
import numpy as np


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/sim_downstep.py',
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument('--scenario', choices=SCENARIOS, default='unplanned')
    p.add_argument('--height', type=float, default=0.10, help='depth, positive = down [m]')
    p.add_argument('--speed', type=float, default=0.6, help='commanded forward speed [m/s]')
    p.add_argument('--at', type=float, default=5.0, help='sim time of the event [s]')
    p.add_argument(
        '--duration', type=float, default=10.0, help='sim seconds after walking starts [s]'
    )
    p.add_argument(
        '--length', type=float, default=math.nan, help='section length; NaN = the default [m]'
    )
    p.add_argument('--release-after', type=float, default=1.0, help='pelvis hold time [s]')
    p.add_argument('--walk-start', type=float, default=2.0, help='walking starts [s]')
    p.add_argument('--pipelined', action='store_true', help='tick k uses the command of k-1')
    p.add_argument('--no-force-embedding', action='store_true', help='GRF band off')
    p.add_argument(
        '--expected-step-length',
        type=float,
        default=None,
        help="terrain.expected_step_length_m (default: the run script's 0.45 s x speed) [m]",
    )
    p.add_argument(
        '--planner-param', action='append', default=[], metavar='NAME=VALUE', help='repeatable'
    )
    p.add_argument(
        '--controller-param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='repeatable',
    )
    p.add_argument(
        '--terrain-param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='bridge TerrainParams field, repeatable (e.g. default_length_m=0.4)',
    )
    p.add_argument('--json', type=Path, default=None, help='write the facts here')
    p.add_argument('--npz', type=Path, default=None, help='write the 200 Hz series here')
    p.add_argument('--log', action='store_true', help='print the planner log')
    p.add_argument('--trace', action='store_true', help='print every step the planner ends')
    p.add_argument('--quiet', action='store_true', help='only the one-line result')
    p.add_argument(
        '--forces',
        type=float,
        nargs=2,
        default=None,
        metavar=('T0', 'T1'),
        help='print the ground forces every 10 ms in [T0, T1] s: CoM velocity, per loaded foot '
        'Fx, Fz, CoM x - foot x and the centre of pressure x relative to the foot [N, m]',
    )
    args = p.parse_args(argv)
    for name in ('planner_param', 'controller_param', 'terrain_param'):
        for item in getattr(args, name):
            k, sep, _ = item.partition('=')
            if not sep or not k:
                p.error(f'--{name.replace("_", "-")} needs NAME=VALUE, got {item!r}')
    if not 0.0 <= args.height <= 0.3:
        p.error(f'--height must be in [0, 0.3] m, got {args.height}')
    return args


def build_loop(args: argparse.Namespace) -> ClosedLoop:
    """The loop the flags describe (config/planner.yaml and config/controller.yaml, overrides)."""
    from cassie_mujoco_bridge.params import SimParams, TerrainParams
    from downstep_controller.blas_threads import limit_blas_threads
    from downstep_controller.params import ControllerParams
    from downstep_planner.params import PlannerParams

    limit_blas_threads(1)
    tp = {
        'expected_step_length_m': (
            expected_step_length(args.speed, PlannerParams())
            if args.expected_step_length is None
            else args.expected_step_length
        ),
        **dataclass_overrides(args.terrain_param, TerrainParams),
    }
    src = REPO_ROOT / 'ros2_ws' / 'src'
    pp = PlannerParams.from_yaml(src / 'downstep_planner' / 'config' / 'planner.yaml')
    pp = replace(
        pp,
        vx_mps=args.speed,
        t_walk_start_s=args.walk_start,
        **dataclass_overrides(args.planner_param, PlannerParams),
    )
    cp = ControllerParams.from_yaml(src / 'downstep_controller' / 'config' / 'controller.yaml')
    cp = replace(cp, **dataclass_overrides(args.controller_param, ControllerParams))
    if args.no_force_embedding:
        cp = replace(cp, grf_band_enabled=False)
    event = None
    if args.scenario != 'flat':
        event = DownstepEvent(args.scenario, args.height, args.length, args.at)
    params = LoopParams(
        duration_s=args.walk_start + args.duration,
        release_after_s=args.release_after,
        pipelined=args.pipelined,
    )
    terrain = replace(TerrainParams(), **tp)
    return ClosedLoop.build(params, pp, cp, SimParams(), terrain, event)


def main(argv=None) -> int:
    args = parse_args(argv)
    t0 = time.monotonic()
    loop = build_loop(args)
    forces = None
    if args.forces is not None:
        t_a, t_b = args.forces

        def forces(o, status, ref):
            if t_a <= o.t_s <= t_b and o.tick % 20 == 0:
                print(force_line(o, status, ref))

    res = loop.run(
        on_step_end=(lambda st, o: print(trace_line(st, o))) if args.trace else None,
        after_step=forces,
    )
    s = res.series
    r = summarise(
        s, res.t_fall_s, args.scenario, args.height, args.speed, args.at, args.walk_start
    )
    r['wall_s'] = time.monotonic() - t0
    r['state_sha256'] = res.state_sha256
    if not args.quiet:
        for tt, txt in res.terrain_log:
            print(f'  terrain {tt:7.3f} {txt}')
        if args.log:
            for tt, txt in loop.planner.log:
                print(f'  planner {tt:7.3f} {txt}')
        d = r.get('downstep') or {}
        met = d.get('met')
        if met:
            st = [x for x in r['step_lengths'] if met['t_s'] - 2.0 <= x[0] <= met['t_s'] + 3.0]
            print(
                '  steps around the downstep (t, x step, leg): '
                + ', '.join(f'({a:.2f} {b:+.3f} {"LR"[c]})' for a, b, c in st)
            )
            # forward speed per step after meeting the section
            tds = [x[0] for x in r['step_lengths'] if x[0] >= met['t_s'] - 1.0]
            v = []
            for ta, tb in zip(tds[:-1], tds[1:], strict=False):
                mm = (s.t >= ta) & (s.t < tb)
                if mm.any():
                    v.append(float(np.mean(s.vcom[mm, 0])))
            print(
                '  mean forward speed per step from 1 s before: ' + ' '.join(f'{x:.2f}' for x in v)
            )
            if 'recovery' in d:
                print(f'  recovery: {d["recovery"]}')
        print(f'  wall {r["wall_s"]:.0f} s, controller exceptions {res.n_exceptions}')
        print(f'  state sha256 {r["state_sha256"]}')
    print(one_line(r), flush=True)
    if args.json:
        args.json.write_text(json.dumps(r, indent=1, default=str))
    if args.npz:
        np.savez(
            args.npz,
            t=s.t,
            com=s.com,
            vcom=s.vcom,
            pelvis=s.pelvis,
            foot=s.foot,
            fz=s.fz,
            st_t=s.st_t,
            st_zd=s.st_zd,
            st_za=s.st_za,
            st_grf=s.st_grf,
            st_lo=s.st_lo,
            st_hi=s.st_hi,
        )
    return 3 if r['fell'] else 0


if __name__ == '__main__':
    sys.exit(main())
