#!/usr/bin/env python3
"""One-process closed loop of the downstep graph without ROS: bridge sim + terrain + planner + TSC.

What the graph does (GRAPH.md), in one deterministic process, for fast iteration:
- bridge: `cassie_mujoco_bridge.sim.CassieSim` (terrain.py, pelvis held until --release-after),
  the event injected at --at (sim time) exactly as /downstep/inject does it (x_start NaN: the
  terrain places the section at the next touchdown, `expected_step_length_m` as the run script
  sets it); a placed PLANNED section is announced to the planner with the terrain's resolved
  x_start and length (/downstep/announce); an UNPLANNED one drops when the swing foot approaches;
- planner: `downstep_planner.planner.Planner` on the state every 10th tick (200 Hz), its
  references kept in a `ReferenceBuffer` and the active one evaluated every tick;
- controller: `TaskSpaceController` with config/controller.yaml (standing before the first
  reference, damping on an exception), --pipelined: tick k is stepped with the command of k-1.
The downstep facts come from `bag_series.downstep_facts` on the same 200 Hz series a bag holds,
so they mean what the graph's summary means.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import hashlib
import json
import math
from pathlib import Path
import sys
import time
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'scripts'))
for _pkg in (
    'cassie_description',
    'downstep_common',
    'cassie_mujoco_bridge',
    'downstep_planner',
    'downstep_controller',
):
    sys.path.insert(0, str(ROOT / 'ros2_ws' / 'src' / _pkg))

FALL_HEIGHT_M = 0.55  # run_summary.FALL_HEIGHT_M: pelvis below this: fallen [m]
STEP_PERIOD_S = 0.45  # planner.yaml t_ssp_s + t_dsp_s (run_downstep.STEP_PERIOD_S) [s]
FOOT_RADIUS_M = 0.02  # foot capsule radius: contact point below the capsule centre [m]
LOW_RATE_DIVIDER = 10  # planner rate: every 10th 2 kHz tick (bridge low_rate_hz 200) [-]


def expected_step_length(speed_mps: float) -> float:
    """The run script's terrain.expected_step_length_m (run_downstep.expected_step_length) [m]."""
    return float(min(0.45, max(0.2, abs(speed_mps) * STEP_PERIOD_S)))


def dataclass_overrides(items: list[str], cls, prog: str = 'sim_downstep') -> dict:
    """NAME=VALUE strings -> overrides of a parameter dataclass, each value converted to its
    field's type (float, int, bool: 1/true/yes, else the string); an unknown name or a missing
    '=' ends the script with a clear message."""
    from dataclasses import fields

    kinds = {f.name: f.type for f in fields(cls)}
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name not in kinds:
            raise SystemExit(f'{prog}: unknown parameter {item!r} for {cls.__name__}')
        kind = kinds[name]
        if kind in (float, 'float'):
            out[name] = float(value)
        elif kind in (int, 'int'):
            out[name] = int(value)
        elif kind in (bool, 'bool'):
            out[name] = value.lower() in ('1', 'true', 'yes')
        else:
            out[name] = value
    return out


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/sim_downstep.py',
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument('--scenario', choices=('flat', 'planned', 'unplanned'), default='unplanned')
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


class SimDownstep:
    """The loop; `run()` returns the 200 Hz series (bag_series.Series) and the planner."""

    def __init__(self, args: argparse.Namespace):
        from cassie_mujoco_bridge.params import SimParams, TerrainParams
        from cassie_mujoco_bridge.sim import MODE_RUNNING, CassieSim
        from downstep_common.reference import ReferenceBuffer
        from downstep_controller.blas_threads import limit_blas_threads
        from downstep_controller.controller import TaskSpaceController
        from downstep_controller.params import ControllerParams
        from downstep_controller.standing import StandingReference
        from downstep_planner.params import PlannerParams
        from downstep_planner.planner import Planner

        limit_blas_threads(1)
        self.args = args
        self.MODE_RUNNING = MODE_RUNNING
        tp = {
            'expected_step_length_m': (
                expected_step_length(args.speed)
                if args.expected_step_length is None
                else args.expected_step_length
            ),
            **dataclass_overrides(args.terrain_param, TerrainParams),
        }
        self.sim = CassieSim(SimParams(), replace(TerrainParams(), **tp))
        pp = PlannerParams.from_yaml(ROOT / 'ros2_ws/src/downstep_planner/config/planner.yaml')
        self.planner_params = replace(
            pp,
            vx_mps=args.speed,
            t_walk_start_s=args.walk_start,
            **dataclass_overrides(args.planner_param, PlannerParams),
        )
        self.planner = Planner(self.planner_params)
        cp = ControllerParams.from_yaml(
            ROOT / 'ros2_ws/src/downstep_controller/config/controller.yaml'
        )
        cp = replace(cp, **dataclass_overrides(args.controller_param, ControllerParams))
        if args.no_force_embedding:
            cp = replace(cp, grf_band_enabled=False)
        self.ctl = TaskSpaceController(cp, self.sim.model_path)
        self.buffer = ReferenceBuffer()
        self.standing = StandingReference()
        self.n_exceptions = 0

    def _observation(self, o):
        from downstep_common.state import Observation

        return Observation(
            t_s=o.t_s,
            qpos=o.qpos.copy(),
            qvel=o.qvel.copy(),
            p_com_in_world=o.p_com_in_world.copy(),
            v_com_in_world=o.v_com_in_world.copy(),
            p_left_foot_in_world=o.p_feet_in_world[0].copy(),
            p_right_foot_in_world=o.p_feet_in_world[1].copy(),
            contact=np.array(o.contact, dtype=bool),
            tick=o.tick,
            mode=int(o.mode),
            l_com_in_world=o.l_com_in_world.copy(),
        )

    def _trace(self, st, o) -> None:
        """One line per finished step: timing, target and where the foot is now."""
        swing = o.p_feet_in_world[int(st.swing)]
        print(
            f'  step {st.index:2d} {st.stance.side[0].upper()} n_ds {st.n_ds:2d} '
            f'start {st.t_start:6.3f} ssp {st.t_ssp:.3f} dsp {st.t_dsp:.3f} '
            f'stance x {st.p_stance[0]:6.3f} target x {st.p_target[0]:6.3f} '
            f'z {st.p_target[2]:+.3f} landed x {swing[0]:6.3f} z {swing[2]:+.3f} '
            f'u {st.p_target[0] - st.p_stance[0]:+.3f} vx {o.v_com_in_world[0]:.2f} '
            f'com-x_st {o.p_com_in_world[0] - swing[0]:+.3f} prof {st.profile.name}'
        )

    def _terrain_msg(self):
        st = self.sim.terrain.status()
        return SimpleNamespace(
            active=st.active,
            kind=st.kind,
            depth=st.depth_m,
            current_depth=st.current_depth_m,
            x_start=st.x_start_m,
            x_end=st.x_end_m,
            drop_time=st.drop_time_s,
        )

    def run(self):
        from cassie_mujoco_bridge.peaks import WindowPeak
        from cassie_mujoco_bridge.terrain import DownstepRequest, Kind
        from downstep_common.reference import evaluate
        from downstep_tools.series import Series

        a, sim = self.args, self.sim
        t_end = a.walk_start + a.duration
        n = int(round(t_end / sim.dt))
        rows, st_rows, refs, terrain, announce, inject = [], [], [], [], [], []
        fz_peak, peak_rows = WindowPeak(2), []  # as the bridge's /cassie/foot_force_peak
        self.terrain_log = []
        peak = None
        injected = a.scenario == 'flat'
        tau_prev = np.zeros(10)
        o = sim.observation()
        fell_t = math.nan
        # sha256 over qpos and qvel (float64 bytes) at every 200 Hz sample: the trace digest
        self.state_digest = hashlib.sha256()
        for _ in range(n):
            t = o.t_s
            if sim.held and 0.0 <= a.release_after <= t:
                sim.release()
            if not injected and t >= a.at - 1e-9:
                injected = True
                kind = Kind.PLANNED if a.scenario == 'planned' else Kind.UNPLANNED
                req = DownstepRequest(int(kind), a.height, a.length, math.nan)
                d = sim.inject(req)
                inject.append(
                    (
                        t,
                        SimpleNamespace(
                            kind=int(kind), depth=a.height, length=a.length, x_start=math.nan
                        ),
                    )
                )
                self.terrain_log.append((t, f'inject: {d.reason}'))
            fz_peak.add(o.wrench_feet_in_world[:, 2])
            if o.tick % LOW_RATE_DIVIDER == 0:
                peak_rows.append((t, *fz_peak.take()))
                cur = self.planner.current_step
                for ref in self.planner.update(self._observation(o)):
                    self.buffer.add(ref)
                    refs.append((t, ref))
                if a.trace and cur is not None and self.planner.current_step is not cur:
                    self._trace(cur, o)
                self.state_digest.update(np.ascontiguousarray(o.qpos, float).tobytes())
                self.state_digest.update(np.ascontiguousarray(o.qvel, float).tobytes())
                f = o.flat
                rows.append(
                    np.concatenate(
                        [
                            [t, o.mode],
                            o.p_com_in_world,
                            o.v_com_in_world,
                            o.p_pelvis_in_world,
                            o.p_feet_in_world.ravel(),
                            o.wrench_feet_in_world[:, 2],
                            np.asarray(o.contact, float),
                        ]
                    )
                )
                del f
            obs = self._observation(o)
            active = self.buffer.active(t)
            ref = self.standing(obs) if active is None else evaluate(active, t)
            try:
                tau, status = self.ctl.step(obs, ref)
                if not np.all(np.isfinite(tau)):
                    raise FloatingPointError('non-finite torque')
            except Exception as exc:  # the node answers with damping
                self.n_exceptions += 1
                if self.n_exceptions == 1:
                    print(f'controller exception at {t:.3f} s: {exc!r}', file=sys.stderr)
                tau = -self.ctl.params.fallback_kd * obs.qvel[sim.idx.actuated_dof]
                status = None
            if status is not None:
                row = (
                    t,
                    *status.grf_z,
                    *status.grf_lower,
                    *status.grf_upper,
                    status.z_com_desired,
                    status.z_com_actual,
                    int(status.domain),
                    status.fallback_in_use,
                    status.backup_in_use,
                )
                if peak is None or max(row[1], row[2]) > max(peak[1], peak[2]):
                    peak = row
            if o.tick % LOW_RATE_DIVIDER == LOW_RATE_DIVIDER - 1 and peak is not None:
                st_rows.append(peak)
                peak = None
            sim.step(tau_prev if a.pipelined else tau)
            tau_prev = np.asarray(tau, dtype=float)
            for ch in sim.pop_terrain_changes():
                self.terrain_log.append((ch.t_s, f'{ch.what}: {ch.reason}'))
                terrain.append((ch.t_s, self._terrain_msg()))
                if ch.what == 'placed' and ch.section.kind is Kind.PLANNED:
                    s = ch.section
                    length = s.x_end_m - s.x_start_m
                    self.planner.announce(s.depth_m, s.x_start_m, length)
                    announce.append(
                        (
                            ch.t_s,
                            SimpleNamespace(
                                kind=0, depth=s.depth_m, x_start=s.x_start_m, length=length
                            ),
                        )
                    )
            o = sim.observation()
            if a.forces is not None and a.forces[0] <= o.t_s <= a.forces[1] and o.tick % 20 == 0:
                print(force_line(o, status, ref))
            if o.p_pelvis_in_world[2] < FALL_HEIGHT_M:
                fell_t = o.t_s
                break
        terrain.append((o.t_s, self._terrain_msg()))
        R = np.array(rows)
        s = Series()
        s.t, s.mode = R[:, 0], R[:, 1].astype(int)
        s.com, s.vcom, s.pelvis = R[:, 2:5], R[:, 5:8], R[:, 8:11]
        s.foot = R[:, 11:17].reshape(-1, 2, 3)
        s.fz, s.contact = R[:, 17:19], R[:, 19:21].astype(bool)
        if st_rows:
            S = np.array(st_rows, dtype=float)
            s.st_t, s.st_grf, s.st_lo, s.st_hi = S[:, 0], S[:, 1:3], S[:, 3:5], S[:, 5:7]
            s.st_zd, s.st_za = S[:, 7], S[:, 8]
            s.st_domain = S[:, 9].astype(int)
            s.st_fallback, s.st_backup = S[:, 10].astype(bool), S[:, 11].astype(bool)
        s.st_count = len(st_rows) * LOW_RATE_DIVIDER
        s.refs, s.terrain, s.announce, s.inject = refs, terrain, announce, inject
        P = np.array(peak_rows, dtype=float).reshape(-1, 3)
        s.fz_peak_t, s.fz_peak = P[:, 0], P[:, 1:3]
        return s, fell_t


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
    loop = SimDownstep(args)
    s, fell_t = loop.run()
    r = summarise(s, fell_t, args)
    r['wall_s'] = time.monotonic() - t0
    r['state_sha256'] = loop.state_digest.hexdigest()
    if not args.quiet:
        for tt, txt in loop.terrain_log:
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
        print(f'  wall {r["wall_s"]:.0f} s, controller exceptions {loop.n_exceptions}')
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
