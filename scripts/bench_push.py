#!/usr/bin/env python3
"""Push recovery on flat ground (no ROS): the one-process loop (downstep_tools.loop), a push.

The downsteps turn into forward speed surges (0.6 -> 1.0-1.4 m/s at the downstep's touchdown); this
benchmark isolates that: Cassie walks at --speed, a horizontal force --force N acts on the pelvis
for --push-time s from --at, and the run shows whether the H-LIP stepping brings the speed back.
Prints the steps after the push (time unloaded before the touchdown, step length, CoM behind the
new foot, speed at touchdown) and the mean speed per 0.5 s. Exit 0: recovered (no fall, mean speed
over the last second within --tolerance of the command), 3: fell, 1: walks but not recovered.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

WALK_START_S = 2.0  # planner t_walk_start_s [s]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/bench_push.py',
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('--speed', type=float, default=0.6, help='commanded speed [m/s]')
    p.add_argument('--force', type=float, default=150.0, help='push along +x (world) [N]')
    p.add_argument('--push-time', type=float, default=0.1, help='push duration [s]')
    p.add_argument('--at', type=float, default=8.0, help='push start, sim time [s]')
    p.add_argument('--duration', type=float, default=13.0, help='sim time of the run [s]')
    p.add_argument('--tolerance', type=float, default=0.15, help='recovered: speed error [-]')
    for what in ('planner', 'controller'):
        p.add_argument(
            f'--{what}-param',
            action='append',
            default=[],
            metavar='NAME=VALUE',
            help=f'{what} parameter override (repeatable)',
        )
    args = p.parse_args(argv)
    if not args.at > WALK_START_S + 1.0 or not args.duration > args.at + 1.0:
        p.error(f'need --at > {WALK_START_S + 1.0} s and --duration > --at + 1 s')
    if not args.push_time > 0.0:
        p.error('--push-time must be > 0')
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    from downstep_controller.params import ControllerParams
    from downstep_planner.params import PlannerParams
    from downstep_tools.loop import ClosedLoop, LoopParams, Push, tick_touchdowns
    from downstep_tools.params_cli import dataclass_overrides

    t0, force = args.at, args.force
    pp = PlannerParams(
        vx_mps=args.speed,
        t_walk_start_s=WALK_START_S,
        **dataclass_overrides(args.planner_param, PlannerParams, 'bench_push'),
    )
    cp = ControllerParams(
        **dataclass_overrides(args.controller_param, ControllerParams, 'bench_push')
    )
    print(
        f'bench_push: {args.speed} m/s, {force:g} N for {args.push_time:g} s at {t0:g} s '
        f'(impulse {force * args.push_time:.1f} N s, about '
        f'{force * args.push_time / pp.mass_kg:+.2f} m/s); {args.duration:g} s of sim ...',
        flush=True,
    )
    lp = LoopParams(duration_s=args.duration, release_after_s=0.7, keep_ticks=True)
    push = Push(force_n=force, t_start_s=t0, duration_s=args.push_time)
    res = ClosedLoop.build(lp, pp, cp, push=push).run()
    log = res.ticks.arrays()
    t, feet = log['t_s'], log['feet'][:, :, 0]
    x, vx = log['com'][:, 0], log['com_vel'][:, 0]
    print(' touchdown   leg  swing s  step m  CoM behind new foot m  vx at touchdown m/s')
    for td, leg, i, swing_s in tick_touchdowns(log, t0 - 1.0):
        print(
            f' {td:9.3f}   {"LR"[leg]}    {swing_s:6.3f}  {feet[i, leg] - feet[i, 1 - leg]:+6.3f}'
            f'  {x[i] - feet[i, leg]:+21.3f}  {vx[i]:19.2f}'
        )
    speeds = []
    for ta in np.arange(t0 - 1.0, t[-1] - 0.5 + 1e-9, 0.5):
        i, j = np.searchsorted(t, [ta, ta + 0.5])
        j = min(j, len(t) - 1)
        if j > i:
            speeds.append(f'{ta:.1f}:{(x[j] - x[i]) / (t[j] - t[i]):.2f}')
    print(' mean speed per 0.5 s (start:m/s):', ' '.join(speeds))
    if res.fell:
        print(f'[FELL] at {res.t_fall_s:.2f} s')
        return 3
    last = t >= t[-1] - 1.0
    v_end = float((x[last][-1] - x[last][0]) / (t[last][-1] - t[last][0]))
    ok = abs(v_end - args.speed) <= args.tolerance * abs(args.speed)
    print(f'[{"recovered" if ok else "NOT recovered"}] speed over the last second {v_end:.2f} m/s')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
