"""The one-process closed loop of the downstep graph without ROS: bridge sim + planner + TSC.

What the graph does (the bridge, the planner node and the controller node), in one
deterministic process:
- bridge: `cassie_mujoco_bridge.sim.CassieSim` (terrain, pelvis held until `release_after_s`),
  a downstep event injected at its time exactly as /downstep/inject does it (x_start NaN: the
  terrain places the section at the next touchdown); a placed PLANNED section is announced to
  the planner with the terrain's resolved x_start and length (/downstep/announce); an UNPLANNED
  one drops when the swing foot approaches;
- planner: `downstep_planner.planner.Planner` on the state every 10th tick (200 Hz, the
  bridge's low rate), its references kept in a `ReferenceBuffer` and the active one evaluated
  every tick;
- controller: `TaskSpaceController` every tick, standing (`StandingReference`) before the first
  reference (throughout without a planner), damping on an exception (as the node answers);
  `pipelined`: tick k is stepped with the command of tick k-1 (the bridge's
  command_latency_ticks 1), else with its own;
- a `Push`: a horizontal force on the pelvis over a time window (the push benchmark).
`ClosedLoop.run()` returns the 200 Hz series a bag of the graph holds (`downstep_tools.series
.Series`), so `series.downstep_facts` means what the graph's summary means, the sha256 of qpos
and qvel at every 200 Hz sample (the trace digest) and, when asked, one row per tick
(`records.TickLog`) and the wall time of the reference and of the sim step per tick.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import hashlib
import math
import sys
import time
from types import SimpleNamespace

from downstep_common.cdr import STATE_FLAT, STATE_FLAT_QPOS
from downstep_common.state import Observation
import numpy as np

from downstep_tools.gait import FALL_HEIGHT_M

from .records import TickLog

LOW_RATE_DIVIDER = 10  # planner rate: every 10th 2 kHz tick (bridge low_rate_hz 200) [-]
SCENARIOS = ('flat', 'planned', 'unplanned')


@dataclass(frozen=True)
class DownstepEvent:
    """A /downstep/inject request: its kind, depth and length, and when it is sent."""

    kind: str = 'unplanned'  # 'planned' or 'unplanned' [-]
    depth_m: float = 0.10  # positive = down [m]
    length_m: float = math.nan  # section length; NaN = the terrain's default [m]
    at_s: float = 5.0  # sim time of the request [s]

    def __post_init__(self) -> None:
        if self.kind not in ('planned', 'unplanned'):
            raise ValueError(f"kind must be 'planned' or 'unplanned', got {self.kind!r}")
        if not (math.isfinite(self.depth_m) and 0.0 <= self.depth_m <= 0.3):
            raise ValueError(f'depth_m must be in [0, 0.3] m, got {self.depth_m!r}')
        if not math.isfinite(self.at_s):
            raise ValueError(f'at_s must be finite, got {self.at_s!r}')


@dataclass(frozen=True)
class Push:
    """A force along world x on the pelvis over [t_start_s, t_start_s + duration_s)."""

    force_n: float  # along +x, world [N]
    t_start_s: float  # sim time; after the release of the hold (the hold overrides it) [s]
    duration_s: float  # [s]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.force_n) and math.isfinite(self.t_start_s)):
            raise ValueError(f'force_n and t_start_s must be finite, got {self!r}')
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f'duration_s must be a finite number > 0, got {self.duration_s!r}')

    def active(self, t_s: float) -> bool:
        return self.t_start_s <= t_s < self.t_start_s + self.duration_s


@dataclass(frozen=True)
class LoopParams:
    """How the loop runs: its length, the release of the hold, the command latency, records."""

    duration_s: float  # sim time of the run, from the reset [s]
    release_after_s: float = 1.0  # release the pelvis hold at this sim time; < 0 = never [s]
    pipelined: bool = False  # tick k is stepped with the command of tick k-1 [-]
    fall_height_m: float = FALL_HEIGHT_M  # pelvis below this: fallen, the run ends [m]
    keep_ticks: bool = False  # one TickLog row per tick in LoopResult.ticks [-]
    keep_status: bool = False  # ... with the ControllerStatus of every tick [-]
    time_ticks: bool = False  # wall time of the reference and the sim step per tick [-]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f'duration_s must be a finite number > 0, got {self.duration_s!r}')
        if not math.isfinite(self.release_after_s):
            raise ValueError(f'release_after_s must be finite, got {self.release_after_s!r}')
        if self.keep_status and not self.keep_ticks:
            raise ValueError('keep_status needs keep_ticks')


@dataclass
class LoopResult:
    """What a run gives: the 200 Hz series, the fall, the trace digest, what happened."""

    series: object  # downstep_tools.series.Series at 200 Hz
    t_fall_s: float = math.nan  # sim time the pelvis fell below fall_height_m; NaN: no fall [s]
    state_sha256: str = ''  # sha256 of qpos, qvel (float64) at every 200 Hz sample [-]
    terrain_log: list = field(default_factory=list)  # (t, text): injections, terrain changes
    n_exceptions: int = 0  # controller ticks answered with damping [-]
    ticks: TickLog | None = None  # one row per tick (LoopParams.keep_ticks)
    # wall time per tick (LoopParams.time_ticks): the planner update and the evaluation of the
    # reference; the sim step [s]
    t_reference_s: np.ndarray | None = None
    t_step_s: np.ndarray | None = None

    @property
    def fell(self) -> bool:
        return math.isfinite(self.t_fall_s)


_P_COM, _V_COM = STATE_FLAT['p_com'], STATE_FLAT['v_com']
_FEET0 = STATE_FLAT['feet'].start
_P_LEFT, _P_RIGHT = slice(_FEET0, _FEET0 + 3), slice(_FEET0 + 3, _FEET0 + 6)
_ANGMOM = STATE_FLAT['angmom']
_PELVIS_Z = STATE_FLAT['p_pelvis'].start + 2  # the pelvis height in the flat vector
_W0 = STATE_FLAT['wrench'].start
_FZ = slice(_W0 + 2, _W0 + 12, 6)  # the vertical force of each foot's wrench (left, right)


def observation(o):
    """The state mirror `downstep_common.state.Observation` of a bridge observation: views into
    one copy of its flat vector (nothing is shared with o)."""
    f = o.flat.copy()
    q1 = STATE_FLAT_QPOS + o.nq
    obs = Observation.__new__(Observation)  # the dataclass' fields, in its order
    obs.__dict__ = {
        't_s': o.t_s,
        'qpos': f[STATE_FLAT_QPOS:q1],
        'qvel': f[q1:],
        'p_com_in_world': f[_P_COM],
        'v_com_in_world': f[_V_COM],
        'p_left_foot_in_world': f[_P_LEFT],
        'p_right_foot_in_world': f[_P_RIGHT],
        'contact': np.array(o.contact, dtype=bool),
        'tick': o.tick,
        'mode': int(o.mode),
        'l_com_in_world': f[_ANGMOM],
    }
    return obs


def _terrain_msg(sim) -> SimpleNamespace:
    """/downstep/terrain as the series reads it."""
    st = sim.terrain.status()
    return SimpleNamespace(
        active=st.active,
        kind=st.kind,
        depth=st.depth_m,
        current_depth=st.current_depth_m,
        x_start=st.x_start_m,
        x_end=st.x_end_m,
        drop_time=st.drop_time_s,
    )


class ClosedLoop:
    """Bridge sim + planner (200 Hz) + TSC (2 kHz) in one process; see the module docstring.

    `sim` is a `cassie_mujoco_bridge.sim.CassieSim`, `controller` a `TaskSpaceController` on
    the same model, `planner` a `downstep_planner.planner.Planner` (None: stand throughout).
    """

    def __init__(
        self,
        sim,
        controller,
        planner,
        params: LoopParams,
        event: DownstepEvent | None = None,
        push: Push | None = None,
    ):
        from downstep_common.reference import ReferenceBuffer
        from downstep_controller.standing import StandingReference

        self.sim, self.ctl, self.planner, self.params = sim, controller, planner, params
        self.event, self.push = event, push
        self.buffer = ReferenceBuffer()
        self.standing = StandingReference()

    @classmethod
    def build(
        cls,
        params: LoopParams,
        planner_params=None,
        controller_params=None,
        sim_params=None,
        terrain_params=None,
        event: DownstepEvent | None = None,
        push: Push | None = None,
    ) -> ClosedLoop:
        """The loop from parameter dataclasses: `CassieSim(sim_params, terrain_params)`, the
        TSC on the sim's model (`ControllerParams()` when None) and the planner
        (`Planner(planner_params)`; None: no planner, the robot stands throughout)."""
        from cassie_mujoco_bridge.sim import CassieSim
        from downstep_controller.controller import TaskSpaceController
        from downstep_controller.params import ControllerParams
        from downstep_planner.planner import Planner

        sim = CassieSim(sim_params, terrain_params)
        ctl = TaskSpaceController(controller_params or ControllerParams(), sim.model_path)
        planner = None if planner_params is None else Planner(planner_params)
        return cls(sim, ctl, planner, params, event, push)

    def run(
        self,
        on_tick: Callable | None = None,
        on_step_end: Callable | None = None,
        after_step: Callable | None = None,
    ) -> LoopResult:
        """Run params.duration_s of sim time (less when the pelvis falls); once per loop (the
        sim goes on from where it is).

        on_tick(obs, ref, tau, status): every tick before its step, with the Observation, the
        reference sample, the torque and the controller status (None after an exception).
        on_step_end(step, o): the planner ended `step` at the bridge observation o.
        after_step(o, status, ref): every new bridge observation o after a tick, with that
        tick's controller status and reference sample.
        """
        from cassie_mujoco_bridge.peaks import WindowPeak
        from cassie_mujoco_bridge.terrain import DownstepRequest, Kind
        from downstep_common.reference import evaluate

        from downstep_tools.series import Series

        p, sim, ev, planner, push = self.params, self.sim, self.event, self.planner, self.push
        res = LoopResult(series=None)
        n = int(round(p.duration_s / sim.dt))
        ticks = res.ticks = TickLog() if p.keep_ticks else None
        clock = time.perf_counter if p.time_ticks else None
        t_ref, t_step = np.zeros(n), np.zeros(n)
        pushing, k = False, -1
        rows, st_rows, refs, terrain, announce, inject = [], [], [], [], [], []
        fz_peak, peak_rows = WindowPeak(2), []  # as the bridge's /cassie/foot_force_peak
        peak, peak_max = None, 0.0  # the window's row of the largest GRF, that GRF [N]
        injected = ev is None
        tau_prev = np.zeros(10)
        o = sim.observation()
        digest = hashlib.sha256()
        fall_height = p.fall_height_m
        for k in range(n):
            t = o.t_s
            if sim.held and 0.0 <= p.release_after_s <= t:
                sim.release()
            if not injected and t >= ev.at_s - 1e-9:
                injected = True
                kind = Kind.PLANNED if ev.kind == 'planned' else Kind.UNPLANNED
                d = sim.inject(DownstepRequest(int(kind), ev.depth_m, ev.length_m, math.nan))
                msg = SimpleNamespace(
                    kind=int(kind), depth=ev.depth_m, length=ev.length_m, x_start=math.nan
                )
                inject.append((t, msg))
                res.terrain_log.append((t, f'inject: {d.reason}'))
            fz_peak.add(o.flat[_FZ])
            obs = observation(o)  # one mirror per tick, for the planner and the controller
            phase = o.tick % LOW_RATE_DIVIDER
            if phase == 0:
                peak_rows.append((t, *fz_peak.take()))
                if planner is not None:
                    c0 = clock() if clock else 0.0
                    cur = planner.current_step
                    for ref in planner.update(obs):
                        self.buffer.add(ref)
                        refs.append((t, ref))
                    if clock:
                        t_ref[k] = clock() - c0
                    if on_step_end is not None and cur is not None:
                        if planner.current_step is not cur:
                            on_step_end(cur, o)
                digest.update(np.ascontiguousarray(o.qpos, float).tobytes())
                digest.update(np.ascontiguousarray(o.qvel, float).tobytes())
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
            c0 = clock() if clock else 0.0
            active = self.buffer.active(t)
            ref = self.standing(obs) if active is None else evaluate(active, t)
            if clock:
                t_ref[k] += clock() - c0
            try:
                tau, status = self.ctl.step(obs, ref)
                if not math.isfinite(tau @ tau):  # NaN or inf in tau
                    raise FloatingPointError('non-finite torque')
            except Exception as exc:  # the node answers with damping
                res.n_exceptions += 1
                if res.n_exceptions == 1:
                    print(f'controller exception at {t:.3f} s: {exc!r}', file=sys.stderr)
                tau = -self.ctl.params.fallback_kd * obs.qvel[sim.idx.actuated_dof]
                status = None
            if status is not None:
                # the tick of the largest GRF of the window (max(row[1], row[2]) of the row)
                g_left, g_right = status.grf_z.tolist()
                g_max = max(g_left, g_right)
                if peak is None or g_max > peak_max:
                    peak_max = g_max
                    peak = (
                        t,
                        g_left,
                        g_right,
                        *status.grf_lower.tolist(),
                        *status.grf_upper.tolist(),
                        status.z_com_desired,
                        status.z_com_actual,
                        int(status.domain),
                        status.fallback_in_use,
                        status.backup_in_use,
                    )
            if phase == LOW_RATE_DIVIDER - 1 and peak is not None:
                st_rows.append(peak)
                peak = None
            if on_tick is not None:
                on_tick(obs, ref, tau, status)
            if ticks is not None:
                ticks.add(o, ref, tau, status, p.keep_status)
            if push is not None and (pushing or push.active(t)):
                pushing = push.active(t)
                sim.data.xfrc_applied[sim.idx.pelvis_body, 0] = push.force_n if pushing else 0.0
            c0 = clock() if clock else 0.0
            sim.step(tau_prev if p.pipelined else tau)
            if clock:
                t_step[k] = clock() - c0
            tau_prev = np.asarray(tau, dtype=float)
            for ch in sim.pop_terrain_changes():
                res.terrain_log.append((ch.t_s, f'{ch.what}: {ch.reason}'))
                terrain.append((ch.t_s, _terrain_msg(sim)))
                if ch.what == 'placed' and ch.section.kind is Kind.PLANNED:
                    s = ch.section
                    length = s.x_end_m - s.x_start_m
                    if planner is not None:
                        planner.announce(s.depth_m, s.x_start_m, length)
                    msg = SimpleNamespace(
                        kind=0, depth=s.depth_m, x_start=s.x_start_m, length=length
                    )
                    announce.append((ch.t_s, msg))
            o = sim.observation()
            if after_step is not None:
                after_step(o, status, ref)
            if o.flat[_PELVIS_Z] < fall_height:
                res.t_fall_s = o.t_s
                break
        terrain.append((o.t_s, _terrain_msg(sim)))
        res.state_sha256 = digest.hexdigest()
        if clock:
            res.t_reference_s, res.t_step_s = t_ref[: k + 1], t_step[: k + 1]
        s = res.series = Series()
        R = np.array(rows)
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
        return res
