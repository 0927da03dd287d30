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

from downstep_tools.loop import SCENARIOS, ClosedLoop, DownstepEvent, LoopParams
from downstep_tools.loop.defs import dataclass_overrides, expected_step_length
from downstep_tools.paths import REPO_ROOT
import numpy as np

FOOT_RADIUS_M = 0.02  # foot capsule radius: contact point below the capsule centre [m]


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
    from cassie_mujoco_bridge.sim import CassieSim
    from downstep_controller.blas_threads import limit_blas_threads
    from downstep_controller.controller import TaskSpaceController
    from downstep_controller.params import ControllerParams
    from downstep_planner.params import PlannerParams
    from downstep_planner.planner import Planner

    limit_blas_threads(1)
    tp = {
        'expected_step_length_m': (
            expected_step_length(args.speed, PlannerParams())
            if args.expected_step_length is None
            else args.expected_step_length
        ),
        **dataclass_overrides(args.terrain_param, TerrainParams),
    }
    sim = CassieSim(SimParams(), replace(TerrainParams(), **tp))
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
    return ClosedLoop(sim, TaskSpaceController(cp, sim.model_path), Planner(pp), params, event)


def trace_line(st, o) -> str:
    """One line per finished step: timing, target and where the foot is now."""
    swing = o.p_feet_in_world[int(st.swing)]
    return (
        f'  step {st.index:2d} {st.stance.side[0].upper()} n_ds {st.n_ds:2d} '
        f'start {st.t_start:6.3f} ssp {st.t_ssp:.3f} dsp {st.t_dsp:.3f} '
        f'stance x {st.p_stance[0]:6.3f} target x {st.p_target[0]:6.3f} '
        f'z {st.p_target[2]:+.3f} landed x {swing[0]:6.3f} z {swing[2]:+.3f} '
        f'u {st.p_target[0] - st.p_stance[0]:+.3f} vx {o.v_com_in_world[0]:.2f} '
        f'com-x_st {o.p_com_in_world[0] - swing[0]:+.3f} prof {st.profile.name}'
    )


def force_line(o, status=None, ref=None) -> str:
    """One line of --forces: the CoM velocity and, per foot carrying more than 20 N, its Fx, Fz,
    CoM x - foot x and the CoP x relative to the capsule centre (from the contact wrench about
    the centre: x_cop = (r_z F_x - tau_y) / F_z with r_z = -FOOT_RADIUS_M, flat ground), per
    other foot its position x, z (capsule centre) and, in SSP, the swing reference x, z; then
    the controller's domain and, per foot, the QP's vertical GRF with its band [lo, hi]."""
    v, c = o.v_com_in_world, o.p_com_in_world
    out = f'  forces {o.t_s:7.3f} vx {v[0]:+.2f} vz {v[2]:+.2f} z_com {c[2]:.3f}'
    for k, name in enumerate(('L', 'R')):
        w = o.wrench_feet_in_world[k]
        if w[2] > 20.0:
            cop = (-FOOT_RADIUS_M * w[0] - w[4]) / w[2]
            dx = c[0] - o.p_feet_in_world[k, 0]
            out += f' | {name} Fx {w[0]:+5.0f} Fz {w[2]:4.0f} com-foot {dx:+.3f} cop {cop:+.3f}'
        else:
            f = o.p_feet_in_world[k]
            out += f' | {name} below 20 N at x {f[0]:.3f} z {f[2]:+.3f}'
            if ref is not None and int(ref.domain) == 1 and int(ref.stance_leg) != k:
                out += f' (ref {ref.p_swing[0]:.3f} {ref.p_swing[2]:+.3f})'
    if status is not None:
        out += f' || zd {status.z_com_desired:.3f} {("STAND", "SSP", "DSP")[int(status.domain)]}'
        out += ' backup' if status.backup_in_use else ''
        for k, name in enumerate(('L', 'R')):
            g, lo, hi = status.grf_z[k], status.grf_lower[k], status.grf_upper[k]
            if g > 0.0 or np.isfinite(lo):
                out += f' {name} {g:4.0f} [{lo:4.0f},{hi:4.0f}]'
    return out


def summarise(s, fell_t: float, args) -> dict:
    from downstep_tools import series as bag_series

    t = s.t
    fell = math.isfinite(fell_t)
    t0 = args.walk_start + abs(args.speed) / 0.5 + 1.0  # after the speed ramp
    m = t >= t0
    speed = (
        float((s.com[m][-1, 0] - s.com[m][0, 0]) / (t[m][-1] - t[m][0]))
        if m.sum() > 2
        else math.nan
    )
    out = {
        'scenario': args.scenario,
        'height_m': args.height,
        'speed_cmd_mps': args.speed,
        'at_s': args.at,
        'fell': fell,
        't_fall_s': fell_t if fell else None,
        't_end_s': float(t[-1]),
        'distance_m': float(s.pelvis[-1, 0] - s.pelvis[0, 0]),
        'mean_speed_mps': speed,
        'pelvis_z_min_m': float(s.pelvis[t >= args.walk_start, 2].min()),
    }
    if args.scenario != 'flat':
        out['downstep'] = bag_series.downstep_facts(s, args.speed)
    steps = bag_series.step_lengths(s)
    out['step_lengths'] = [(round(tt, 3), round(u, 3), leg) for tt, u, leg in steps]
    return out


def one_line(r: dict) -> str:
    d = r.get('downstep') or {}
    event = (
        ''
        if r['scenario'] == 'flat'
        else f' {100 * r["height_m"]:.1f} cm, event {r["at_s"]:.2f} s,'
    )
    txt = (
        f'[{"FELL" if r["fell"] else "ok"}] {r["scenario"]}{event} at '
        f'{r["speed_cmd_mps"]:.2f} m/s: sim {r["t_end_s"]:.2f} s, '
        f'distance {r["distance_m"]:.2f} m, mean speed {r["mean_speed_mps"]:.3f} m/s'
    )
    if r['fell']:
        txt += f', fell at {r["t_fall_s"]:.2f} s'
    if r['scenario'] != 'flat':
        met = d.get('met')
        if not met:
            txt += '; section NOT MET'
        else:
            txt += (
                f'; met x {met["x_m"]:.3f} m (section [{d["x_start_m"]:.3f}, '
                f'{d["x_end_m"]:.3f}]) t {met["t_s"]:.2f} s, pelvis down '
                f'{100 * d.get("pelvis_drop_m", math.nan):.1f} cm, past '
                f'{d["distance_past_section_m"]:.2f} m'
            )
            det = d.get('detection')
            if det:
                txt += (
                    f', detected {1000 * det["dt_before_touchdown_s"]:.0f} ms before '
                    f'touchdown, depth est {100 * det["depth_estimate_final_m"]:.1f} cm'
                )
            pk, lp = d.get('grf_impact_peak'), d.get('grf_loading_peak')
            if pk:
                txt += f', impact {pk["fz_n"]:.0f} N'
            if lp:
                txt += f', loading {lp["fz_n"]:.0f} N'
    return txt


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
    r = summarise(s, res.t_fall_s, args)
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
