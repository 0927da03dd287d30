"""The aSLIP walker (paper Sec. III, Fig. 7): 2-D walking over planned and unplanned downsteps.

A point mass on two massless legs (aslip.model, K(L) and D of the fit) walks with
- vertical: z_com^d(t, h) and the per-leg F^d(t, h) of the human surfaces (surfaces.py) tracked
  by the BBF-QP (aslip.bbf_qp: the backstepping CLF of Eqs. strict_feedback_1/2 and the GRF
  band of Eq. desired_GRF_RoM), one QP per integration step (RK4, input held);
- horizontal: H-LIP stepping (hlip.py, Eq. HLIP_propagation) with the deadbeat gain,
  u = u^H-LIP + K_db (x - x^H-LIP) (`AslipWalker._step_size`).

Gait. Legs 0 (A) and 1 (B) as in the surfaces: a *window* is the surfaces' two steps from a VLO
of leg 0 to the next (SSP1 on 0, DSP1, SSP2 on 1, DSP2, SSP3 on 0) with the human durations
T_i(h). Flat walking repeats the level (h = 0) window; a downstep replaces one window by the
planned or unplanned surfaces. A DSP ends by the clock (the trailing leg lifts off); an SSP ends
when the swing foot meets the ground: the massless foot reaches its target height at the
expected touchdown and descends on at `descent_speed_mps` until it meets the ground. At
touchdown the leg's rest length is its length and its rest rate its rate (F = 0). The reference
follows the phases, phi = (t - t_phase) / T_i(h), held at phi = 1 while a late touchdown waits.

Closure and anchors (ours). The human windows are not periodic (the level window ends with the
CoM rising at 0.13 m/s where it starts falling at 0.04 m/s): a quintic blend over DSP2 + SSP3
takes a window's end (value, rate) to the level start, and over SSP1 a downstep window's start
to it; after a change of phase at a touchdown (`anchor_s`) or of surfaces at an unplanned
detection (`detect_anchor_s`) a quintic takes the new reference from the old one's (value,
rate) back to itself. Each adds m c'' to F^d, split in proportion to the legs' F^d (clipped at
0). So z^d is C1 throughout and F^d consistent with it.

Step placement. The H-LIP of the step's timing (the DSP after the landing and the SSP after it,
from the surfaces) gives the orbit and K_db at the orbit speed; the pre-impact state is
predicted by `reference_pendulum` (the mass pushed by F^d along the legs at the height z^d,
which the BBF-QP tracks); the model difference w of x_k+1 = A x_k + B u_k + w (Sec. III-B) is
taken into account with the same predictor over the next DSP and SSP (`w_feedforward`, in a
downstep window and the one after: on level ground alone it left the period-2 gait irregular). A
speed loop corrects the orbit speed once per window (`speed_integral_gain`): the aSLIP's orbit
is not the H-LIP's. After the expected touchdown the foot follows the H-LIP target for an impact
now; a foot below the level stops at the pit's far wall. Steps are clipped to `step_range_m`.

Slope (planner README "Slope theta", paper Sec. III-B). Planned: theta = atan(-h / u_prev) from
the previous step size and the known depth, set at the VLO of the downstep window; the swing
foot aims at the slope line's height at u_prev, u_prev tan(theta) = -h, the known floor. (Aimed
at u tan(theta) under the new target, 5 cm below the floor for the 1.10 m step, the foot landed
49 ms early and the walker fell, 10 cm, the package fit.) Unplanned: theta = atan(-d / u) from
the current step size and the penetration d of the swing foot below the expected ground, updated
every step until the touchdown; the foot descends on where it is. The H-LIP map (A, B), orbit
and K_db do not depend on theta (hlip.py).

Unplanned detection: d > `detect_threshold_m` while leg 1 swings in a level window. From there
to the touchdown the reference is the deepest unplanned trial (10 cm) sampled in time: before
their touchdowns the unplanned trials agree within 1 cm in time (the human does not know the
depth yet either); the touchdown fixes the depth and the reference continues with the
unplanned surfaces at it from DSP1.

Terrain: a pit [x_start, x_end) of depth h, created at the first window start at or after
`pit_time_s`, centred on leg 1's target at that VLO (the human experiments' platform under the
foot that meets it); planned, the walker is told at that VLO. `run` starts from `calibrate`,
the state at a VLO after five level windows from the H-LIP orbit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np

from downstep_planner import hlip
from downstep_planner.aslip.bbf_qp import BbfGains, BbfQp, band
from downstep_planner.aslip.model import (
    AslipParams,
    dynamics,
    leg_kinematics,
    stiffness,
)
from downstep_planner.surfaces import HumanSurfaces

SCENARIOS = ('flat', 'planned', 'unplanned')
SSP_PHASES = (0, 2, 4)
#: stance legs per window phase (SSP1, DSP1, SSP2, DSP2, SSP3)
PHASE_STANCE = ((True, False), (True, True), (False, True), (True, True), (True, False))


@dataclass(frozen=True)
class WalkerConfig:
    """The walker's settings (the BBF gains in `gains`)."""

    scenario: str = 'flat'  # flat | planned | unplanned
    depth_m: float = 0.10  # pit depth [m]
    speed_mps: float = 1.6  # H-LIP orbit speed [m/s]
    duration_s: float = 8.0  # simulated time [s]
    dt_s: float = 0.001  # integration step, one QP each [s]
    pit_time_s: float = 3.0  # the pit comes under the first leg-1 landing of a window after this
    pit_length_m: float = 0.4  # [m]
    descent_speed_mps: float = 1.0  # swing foot descent at and after the expected touchdown
    speed_integral_gain: float = 0.5  # orbit speed correction per window [-]
    step_range_m: tuple[float, float] = (0.3, 1.2)  # the H-LIP step size is clipped to it [m]
    w_feedforward: bool = True
    anchor_s: float = 0.1  # re-anchoring of the reference at a touchdown [s]
    detect_anchor_s: float = 0.25  # ... at an unplanned detection (a larger rate change) [s]
    detect_threshold_m: float = 0.015  # unplanned detection: penetration below expected ground
    gains: BbfGains = field(default_factory=BbfGains)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f'scenario must be one of {SCENARIOS}, got {self.scenario!r}')
        if not 0.0 <= self.depth_m <= 0.125:
            raise ValueError(f'depth_m must be in [0, 0.125] m (the surfaces), got {self.depth_m}')
        if not 0.3 <= self.speed_mps <= 3.0:
            raise ValueError(f'speed_mps must be in [0.3, 3] m/s, got {self.speed_mps}')
        if not 0.0 < self.dt_s <= 0.005:
            raise ValueError(f'dt_s must be in (0, 0.005] s, got {self.dt_s}')
        if not self.duration_s > 0.0:
            raise ValueError(f'duration_s must be > 0, got {self.duration_s}')


@dataclass(frozen=True)
class Terrain:
    """Level ground at 0 with a pit [x_start, x_end) at -depth."""

    x_start_m: float = math.inf
    x_end_m: float = math.inf
    depth_m: float = 0.0

    def ground(self, x: float) -> float:
        return -self.depth_m if self.x_start_m <= x < self.x_end_m else 0.0


def _blend(dz: float, dv: float, T: float, tau: float, rising: bool):
    """(c, c', c'', c''') of the quintic on [0, T] from (0, 0, 0) to (dz, dv, 0) in (value,
    rate, acceleration) (rising), or from (dz, dv, 0) to (0, 0, 0) (falling); tau clipped."""
    s = min(max(tau, 0.0), T)
    if not rising:  # mirror: the rising blend to (dz, -dv) at T - s
        c, c1, c2, c3 = _blend(dz, -dv, T, T - s, True)
        return c, -c1, c2, -c3
    x = s / T
    h = (
        10 * x**3 - 15 * x**4 + 6 * x**5,
        30 * x**2 - 60 * x**3 + 30 * x**4,
        60 * x - 180 * x**2 + 120 * x**3,
        60 - 360 * x + 360 * x**2,
    )
    q = (
        -4 * x**3 + 7 * x**4 - 3 * x**5,
        -12 * x**2 + 28 * x**3 - 15 * x**4,
        -24 * x + 84 * x**2 - 60 * x**3,
        -24 + 168 * x - 180 * x**2,
    )
    return (
        dz * h[0] + dv * T * q[0],
        dz * h[1] / T + dv * q[1],
        dz * h[2] / T**2 + dv * q[2] / T,
        dz * h[3] / T**3 + dv * q[3] / T**2,
    )


class Window:
    """The two-step reference of one window: surfaces (kind, depth), phase clock, closure."""

    def __init__(
        self,
        surfaces: HumanSurfaces,
        kind: int,
        depth_m: float,
        t0: float,
        level_start: tuple[float, float],
        downstep: bool,
    ) -> None:
        self.s, self.kind, self.depth_m, self.t0 = surfaces, kind, depth_m, t0
        self.level_start = level_start
        self.downstep = downstep
        self.descent = False  # unplanned, between the detection and the touchdown
        self.recovery = False  # the window after a downstep window
        self.anchor: tuple[float, float, float, float] | None = None  # t, T, dz, dv
        self._dur_key = self._ends_key = None
        self.phase = 0
        self.t_phase = t0  # start of the current phase
        # the walker's expected end of the current SSP (fixed at its start: an unplanned
        # switch of the surfaces does not move the swing foot's schedule)
        self.swing_end = t0 + self.durations()[0]

    def durations(self) -> list[float]:
        key = (self.kind, self.depth_m)
        if self._dur_key != key:
            self._dur = [self.s.duration(self.kind, i, self.depth_m) for i in range(5)]
            self._dur_key = key
        return self._dur

    def _ends(self) -> tuple[dict, dict]:
        """The surfaces' samples at the window's end and start (cached per kind, depth)."""
        key = (self.kind, self.depth_m)
        if self._ends_key != key:
            self._ends_val = (
                self.s.sample(self.kind, 4, 1.0, self.depth_m),
                self.s.sample(self.kind, 0, 0.0, self.depth_m),
            )
            self._ends_key = key
        return self._ends_val

    def reanchor(self, t: float, before: dict, duration_s: float) -> None:
        """After a change of the surfaces or the phase at t: a cubic that takes the new
        reference from the old one's (z, z') at t back to itself over duration_s, F^d with
        its m c'' (module docstring, Anchor)."""
        self.anchor = None
        after = self.sample(t)
        self.anchor = (t, duration_s, before['z'] - after['z'], before['dz'] - after['dz'])

    def phase_end(self) -> float:
        """Nominal end of the current phase [s]."""
        return self.t_phase + self.durations()[self.phase]

    def advance(self, t: float) -> None:
        self.phase += 1
        self.t_phase = t
        if self.phase in SSP_PHASES:
            self.swing_end = t + self.durations()[self.phase]

    def sample(self, t: float) -> dict:
        """z^d (value and three derivatives) and per-leg F^d (value, rate) at t."""
        T_i = self.durations()[self.phase]
        phi = min(max((t - self.t_phase) / T_i, 0.0), 1.0)
        held = t - self.t_phase > T_i + 1e-3  # a late touchdown waits at the phase end
        anchor = None
        if self.anchor is not None and t - self.anchor[0] < self.anchor[1]:
            ta, Ta, az, av = self.anchor
            anchor = _blend(az, av, Ta, t - ta, False)
        return self.at_phase(self.phase, phi, held, anchor)

    def at_phase(self, phase: int, phi: float, held: bool = False, anchor=None) -> dict:
        """The reference at (phase, phi) of this window with its closure blends (the walker's
        predictions sample the phases ahead with this)."""
        T = self.durations()
        raw = self.s.sample(self.kind, phase, phi, self.depth_m)
        m, g = self.s.mass_kg, 9.81
        rate = 0.0 if held else 1.0
        fa, fb = raw['fa'], raw['fb']
        dfa, dfb = raw['dfa'] * rate, raw['dfb'] * rate
        z, dz = raw['z'], raw['dz'] * rate
        ddz = (fa + fb) / m - g if not held else 0.0
        dddz = (dfa + dfb) / m
        # closure: the end blend over DSP2 + SSP3, the start blend over SSP1 (downstep)
        ends, start = self._ends()
        zc, vc = self.level_start
        s_in = phi * T[phase]
        c = (0.0, 0.0, 0.0, 0.0)
        if phase >= 3:
            s_end = s_in + (T[3] if phase == 4 else 0.0)
            c = _blend(zc - ends['z'], vc - ends['dz'], T[3] + T[4], s_end, rising=True)
        elif phase == 0 and self.downstep:
            c = _blend(zc - start['z'], vc - start['dz'], T[0], s_in, rising=False)
        c = tuple(v * rate for v in c)
        if anchor is not None:
            c = tuple(a + b for a, b in zip(c, anchor, strict=True))
        z += c[0]
        dz += c[1]
        ddz += c[2]
        dddz += c[3]
        tot = fa + fb
        wa = fa / tot if tot > 1e-6 else 0.5
        fc, dfc = m * c[2], m * c[3]
        return {
            'z': z,
            'dz': dz,
            'ddz': ddz,
            'dddz': dddz,
            # F^d >= 0 per leg: an anchor may ask for more than free fall (the CLF gives way)
            'fd': (
                _nonneg(fa + wa * fc, dfa + wa * dfc),
                _nonneg(fb + (1 - wa) * fc, dfb + (1 - wa) * dfc),
            ),
        }


def _nonneg(f: float, df: float) -> tuple[float, float]:
    return (f, df) if f > 0.0 else (0.0, 0.0)


def static_rest_length(params: AslipParams, r: float, force_n: float) -> float:
    """L with K(L) (L - r) = force (s' = 0): Newton from L = r + force / K(r) [m]."""
    L = r + force_n / stiffness(params, r)
    for _ in range(30):
        f = stiffness(params, L) * (L - r) - force_n
        k0, k1, k2 = params.stiffness_poly
        df = (k1 + 2 * k2 * L) * (L - r) + stiffness(params, L)
        L -= f / df
    return float(L)


@dataclass(frozen=True)
class StartState:
    """The walker at a VLO of leg 0 (leg 0 standing at x = -p, leg 1 in the air)."""

    p_m: float  # CoM ahead of the stance foot [m]
    xd_mps: float
    z_m: float
    zd_mps: float
    rest_m: float  # leg 0's rest length L [m]
    rest_rate_mps: float  # L' [m/s]
    dv_orbit_mps: float  # the speed loop's correction of the orbit speed [m/s]
    u_prev_m: float  # the last step size [m]

    @classmethod
    def from_orbit(cls, walker: AslipWalker) -> StartState:
        """The H-LIP's VLO state of the level gait at the commanded speed, the force F^d."""
        s, p = walker.s, walker.p
        orbit = walker.hlip.orbit_p1(walker.cfg.speed_mps)
        x_vlo = hlip.propagate_ssp(orbit.x_pre, walker.hlip.lam, -s.duration(0, 0, 0.0))
        ref = Window(s, 0, 0.0, 0.0, walker.level_start, downstep=False).sample(0.0)
        leg = leg_kinematics(0.0, ref['z'], float(x_vlo[1]), ref['dz'], -float(x_vlo[0]), 0.0)
        rest = static_rest_length(p, leg.length, ref['fd'][0][0] / leg.ez)
        return cls(
            float(x_vlo[0]), float(x_vlo[1]), ref['z'], ref['dz'], rest, leg.rate, 0.0, orbit.u_m
        )


@dataclass
class WalkResult:
    """Logs of one walk (arrays over the integration steps) and its events."""

    config: WalkerConfig
    terrain: Terrain
    log: dict[str, np.ndarray]
    steps: list[dict]  # per touchdown: t, leg, x_foot, z_foot, length (step length u)
    windows: list[dict]  # per window: t0, t_end, kind, depth, downstep, vlo speed at start
    fell: str | None  # reason the walk stopped early, None if it ran the whole duration
    qp_failures: int  # QPs without a usable solution (L'' = 0 applied)
    qp_inaccurate: int  # QPs solved inaccurately or stopped at the iteration limit (used)

    def speed_at(self, t: float) -> float:
        return float(np.interp(t, self.log['t'], self.log['xd']))

    def downstep_window(self) -> dict | None:
        for w in self.windows:
            if w['downstep']:
                return w
        return None


class AslipWalker:
    """Simulate the aSLIP walker (module docstring) with `params` (K(L), D, m)."""

    def __init__(self, params: AslipParams, surfaces: HumanSurfaces, config: WalkerConfig) -> None:
        self.p, self.s, self.cfg = params, surfaces, config
        self.qp = BbfQp(params, config.gains)
        T = surfaces.durations_s[0, :, 0]  # level durations
        t_ssp = 0.5 * ((T[4] + T[0]) + T[2])
        t_dsp = 0.5 * (T[1] + T[3])
        zs = surfaces.z[0, :, 0, :]
        self.z0_m = float(np.mean(zs))
        self.hlip = hlip.Hlip(self.z0_m, t_ssp, t_dsp, params.g_mps2)
        self.v_orbit = config.speed_mps
        self._hlips: dict[tuple[float, float], hlip.Hlip] = {}
        lv = surfaces.sample(0, 0, 0.0, 0.0)
        self.level_start = (lv['z'], lv['dz'])
        self._level = Window(surfaces, 0, 0.0, 0.0, self.level_start, downstep=False)

    # ---- helpers ---------------------------------------------------------------------------

    def step_hlip(self, t_ssp: float, t_dsp: float) -> hlip.Hlip:
        """The H-LIP of one step's timing (its SSP and the DSP after its landing)."""
        key = (round(t_ssp, 4), round(t_dsp, 4))
        h = self._hlips.get(key)
        if h is None:
            h = self._hlips[key] = hlip.Hlip(self.z0_m, key[0], key[1], self.p.g_mps2)
        return h

    def next_segments(self, win: Window) -> list[tuple[Window, int, float]]:
        """The reference segments (window, phase, duration) from the swinging leg's landing to
        the end of the SSP that follows it (the DSP, then the stance; the next window taken
        level)."""
        T = win.durations()
        lv, Tl = self._level, self._level.durations()
        if win.phase == 0:
            return [(win, 1, T[1]), (win, 2, T[2])]
        if win.phase == 2:
            return [(win, 3, T[3]), (win, 4, T[4]), (lv, 0, Tl[0])]
        return [(lv, 1, Tl[1]), (lv, 2, Tl[2])]

    def step_timing(self, win: Window) -> tuple[float, float]:
        """(T_SSP, T_DSP) of Eq. HLIP_propagation for the step the swing leg makes now: the DSP
        after its landing and the SSP that follows it."""
        seg = self.next_segments(win)
        return sum(x[2] for x in seg[1:]), seg[0][2]

    def next_step_timing(self, win: Window) -> tuple[float, float]:
        """(T_SSP, T_DSP) of the step after the one the swing leg makes now."""
        T = win.durations()
        lv = self.s.durations_s[0, :, 0]
        if win.phase == 0:
            return T[4] + lv[0], T[3]
        if win.phase == 2:
            return lv[2], lv[1]
        return lv[4] + lv[0], lv[3]

    def reference_pendulum(self, x0, xd0, segments, feet, t_offset=0.0, dt=0.02):
        """(x, x') after the segments for a point mass whose legs push with the references'
        vertical GRFs F^d_j along the legs at the reference height z^d (the BBF-QP tracks
        both): x'' = sum_j F^d_j (x - x_j) / (z^d - z_j) / m, j over the segment's standing
        legs (hlip.variable_height_lip_rhs for one leg, the two-leg DSP otherwise).
        segments: (window, phase, T), sampled with Window.at_phase (closures included, the
        anchors left out); feet: ((x_0, z_0), (x_1, z_1)) or None for a leg in the air;
        t_offset: time already spent in the first segment (RK4, steps of about dt)."""
        m = self.s.mass_kg
        x, v = float(x0), float(xd0)

        def acc(win, phase, phi, x_):
            r = win.at_phase(phase, phi)
            a = 0.0
            for j in (0, 1):
                if feet[j] is not None and PHASE_STANCE[phase][j]:
                    a += r['fd'][j][0] * (x_ - feet[j][0]) / (r['z'] - feet[j][1])
            return a / m

        for i, (win, phase, T) in enumerate(segments):
            t0 = t_offset if i == 0 else 0.0
            span = T - t0
            if span <= 0.0:
                continue
            n = max(1, int(math.ceil(span / dt)))
            h = span / n
            for q in range(n):
                ta = (t0 + q * h) / T
                tm = (t0 + (q + 0.5) * h) / T
                tb = (t0 + (q + 1) * h) / T
                k1x, k1v = v, acc(win, phase, ta, x)
                k2x, k2v = v + 0.5 * h * k1v, acc(win, phase, tm, x + 0.5 * h * k1x)
                k3x, k3v = v + 0.5 * h * k2v, acc(win, phase, tm, x + 0.5 * h * k2x)
                k4x, k4v = v + h * k3v, acc(win, phase, tb, x + h * k3x)
                x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
                v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return x, v

    def _ssp_remaining(self, win: Window, t: float) -> float:
        """Time to the expected touchdown of the swinging leg (across a window end)."""
        rem = max(win.swing_end - t, 0.0)
        if win.phase == 4:  # leg 1 swings on into the next window's SSP1 (level)
            rem += self.s.duration(0, 0, 0.0)
        return rem

    def _step_size(
        self, win: Window, t: float, state, feet, swing: int, z_land: float, t_rem: float
    ) -> float:
        """The step size u of the swinging leg (paper Sec. III-B).

        H-LIP deadbeat, u = u^H-LIP + K_db (x_pre - x^H-LIP), with the H-LIP of the step's
        timing (`step_timing`), x_pre the pre-impact state predicted by `reference_pendulum`
        along the current stance's references. The model difference w of Eq. x_k+1 = A x_k +
        B u_k + w (the aSLIP's variable height and two-leg DSP) is then taken into account
        with the same predictor (`cfg.w_feedforward`): u is moved so that the predicted next
        pre-impact error e_k+1(u) lies in the null space of N = A + B K_db of the next step's
        H-LIP, whose deadbeat step then brings the error to zero (N^2 = 0); a secant search.
        """
        st = 1 - swing
        x, xd = float(state[0]), float(state[2])
        h = self.step_hlip(*self.step_timing(win))
        orbit = h.orbit_p1(self.v_orbit)
        cur = [(win, win.phase, win.durations()[win.phase])]
        if win.phase == 4:
            cur.append((self._level, 0, self._level.durations()[0]))
        legs = [None, None]
        legs[st] = tuple(feet[st])
        if t_rem > 0.0:
            xe, ve = self.reference_pendulum(x, xd, cur, legs, t_offset=max(t - win.t_phase, 0.0))
        else:
            xe, ve = x, xd
        x_pre = np.array([xe - feet[st][0], ve])
        u = h.step_size(x_pre, orbit.x_pre, orbit.u_m)
        lo, hi = self.cfg.step_range_m
        if self.cfg.w_feedforward and (win.downstep or win.recovery) and t_rem > 0.0:
            h2 = self.step_hlip(*self.next_step_timing(win))
            orbit2 = h2.orbit_p1(self.v_orbit)
            N = h2.A + np.outer(h2.B, h2.K_db)
            c = N[int(np.argmax(np.abs(N).sum(axis=1)))]
            segs = self.next_segments(win)

            def resid(u_):
                fl = [None, None]
                fl[st] = tuple(feet[st])
                fl[swing] = (feet[st][0] + u_, z_land)
                xn, vn = self.reference_pendulum(xe, ve, segs, fl)
                return float(c @ (np.array([xn - fl[swing][0], vn]) - orbit2.x_pre))

            u0, u1 = u, u + 0.05
            r0, r1 = resid(u0), resid(u1)
            for _ in range(3):
                if abs(r1 - r0) < 1e-12:
                    break
                u0, u1, r0 = u1, min(max(u1 - r1 * (u1 - u0) / (r1 - r0), lo), hi), r1
                if abs(u1 - u0) < 1e-4:
                    break
                r1 = resid(u1)
            u = u1
        return min(max(u, lo), hi)

    # ---- simulation ------------------------------------------------------------------------

    def calibrate(self, n_windows: int = 5) -> StartState:
        """The level gait's state at a VLO of leg 0 after n_windows of flat walking from the
        H-LIP orbit, with the speed loop's correction (the start of `run`)."""
        cfg = replace(
            self.cfg,
            scenario='flat',
            duration_s=n_windows * self.s.durations_s[0, :, 0].sum() + 0.5 * self.cfg.dt_s,
            step_range_m=(0.0, 2.0),
        )
        res = AslipWalker(self.p, self.s, cfg).run(StartState.from_orbit(self))
        if res.fell:
            raise RuntimeError(f'the flat start-up walk fell: {res.fell}')
        return res.windows[-1]['start']

    def run(self, start: StartState | None = None) -> WalkResult:
        """Walk from `start` (default: `calibrate()`, the level gait's VLO)."""
        cfg, p = self.cfg, self.p
        dt = cfg.dt_s
        if start is None:
            start = self.calibrate()
        win = Window(self.s, 0, 0.0, 0.0, self.level_start, downstep=False)
        feet = [[-start.p_m, 0.0], [0.0, 0.0]]
        stance = [True, False]
        state = np.array(
            [
                0.0,
                start.z_m,
                start.xd_mps,
                start.zd_mps,
                start.rest_m,
                start.rest_rate_mps,
                0.9,
                0.0,
            ]
        )
        terrain = Terrain()
        pit_made = False
        planned_pending = False
        u_prev = start.u_prev_m
        pit_pending = False
        swing_u = None
        theta = 0.0
        swing_x = 0.0
        depth_est = 0.0
        steps: list[dict] = []
        dv_orbit = start.dv_orbit_mps
        self.v_orbit = cfg.speed_mps + dv_orbit
        windows = [
            dict(
                t0=0.0,
                x0=0.0,
                kind=0,
                depth=0.0,
                downstep=False,
                v0=float(state[2]),
                dv_orbit=dv_orbit,
                start=start,
            )
        ]
        names = (
            't x z xd zd L0 L1 r0 r1 fz0 fz1 fd0 fd1 lo0 hi0 lo1 hi1 zref dzref st0 st1 '
            'slope clf_slack band_slack phase swing_x swing_z'
        ).split()
        log = {n: [] for n in names}
        fell = None
        qp_failures = 0
        qp_inaccurate = 0
        n_steps = int(round(cfg.duration_s / dt))
        for k in range(n_steps + 1):
            t = k * dt
            # ---- events: DSP end (lift-off), window end (VLO) -----------------------------
            if win.phase in (1, 3) and t >= win.phase_end() - 1e-9:
                trail = 0 if win.phase == 1 else 1
                stance[trail] = False
                win.advance(t)
                swing_u = None
            if win.phase == 4 and t >= win.phase_end() - 1e-9:
                w_last = windows[-1]
                w_last['t_end'] = t
                w_last['mean_speed'] = (state[0] - w_last['x0']) / (t - w_last['t0'])
                # outer speed loop: the aSLIP's orbit is not the H-LIP's (variable height)
                dv_orbit += cfg.speed_integral_gain * (cfg.speed_mps - w_last['mean_speed'])
                dv_orbit = min(max(dv_orbit, -0.5), 0.5)
                self.v_orbit = cfg.speed_mps + dv_orbit
                kind, depth, downstep = 0, 0.0, False
                if cfg.scenario != 'flat' and not pit_made and t >= cfg.pit_time_s:
                    pit_made = pit_pending = True  # centred on this window's leg-1 target
                    if cfg.scenario == 'planned':
                        kind, depth, downstep = 0, cfg.depth_m, True
                        planned_pending = True
                        theta = hlip.slope_from_depth(cfg.depth_m, u_prev)
                recovery = win.downstep
                win = Window(self.s, kind, depth, t, self.level_start, downstep)
                win.recovery = recovery  # the window after a downstep window
                swing_u = None
                snap = StartState(
                    p_m=float(state[0] - feet[0][0]),
                    xd_mps=float(state[2]),
                    z_m=float(state[1]),
                    zd_mps=float(state[3]),
                    rest_m=float(state[4]),
                    rest_rate_mps=float(state[5]),
                    dv_orbit_mps=dv_orbit,
                    u_prev_m=u_prev,
                )
                windows.append(
                    dict(
                        t0=t,
                        x0=float(state[0]),
                        kind=kind,
                        depth=depth,
                        downstep=downstep,
                        v0=float(state[2]),
                        dv_orbit=dv_orbit,
                        start=snap,
                    )
                )
            # ---- swing foot (massless leg) ---------------------------------------------------
            swing = None if all(stance) else (1 if stance[0] else 0)
            swing_z = math.nan
            if swing is not None:
                t_rem = self._ssp_remaining(win, t)
                z_st = feet[1 - swing][1]
                descending = win.phase in (0, 2)  # the landing SSP of this window
                # vertical: the foot reaches its target height at the expected touchdown and
                # descends on at descent_speed_mps until it meets the ground
                if swing == 1 and win.phase == 0 and planned_pending:
                    z_target = hlip.slope_touchdown_height(z_st, u_prev, theta)
                elif z_st < -1e-9:  # stepping back up out of the pit: the level is known
                    z_target = 0.0
                else:
                    z_target = z_st
                swing_z = z_target + cfg.descent_speed_mps * (win.swing_end - t)
                if not descending:
                    swing_z = max(swing_z, z_target + 0.05)
                pen = z_target - swing_z
                if (
                    cfg.scenario == 'unplanned'
                    and swing == 1
                    and win.phase == 0
                    and not win.downstep
                    and pen > cfg.detect_threshold_m
                ):
                    before = win.sample(t)
                    win.kind, win.downstep, win.descent = 1, True, True
                    win.depth_m = float(self.s.depths_m[-1])
                    win.reanchor(t, before, cfg.detect_anchor_s)
                    windows[-1].update(kind=1, downstep=True, t_detect=t)
                if win.descent:
                    depth_est = max(depth_est, pen)
                # horizontal: the H-LIP target (for an impact now once the expected touchdown
                # has passed); a foot below the level inside the pit stops at its far wall
                if k % 20 == 0 or swing_u is None:  # the prediction every 20 ms
                    if win.descent:
                        z_land = -depth_est
                    elif planned_pending and swing == 1 and win.phase == 0:
                        z_land = -cfg.depth_m
                    else:
                        z_land = 0.0
                    swing_u = self._step_size(win, t, state, feet, swing, z_land, t_rem)
                x_new = feet[1 - swing][0] + swing_u
                if swing_z < -1e-9 and terrain.x_start_m <= swing_x < terrain.x_end_m:
                    x_new = min(max(x_new, terrain.x_start_m), terrain.x_end_m - 1e-3)
                swing_x = x_new
                u = swing_x - feet[1 - swing][0]
                if pit_pending and swing == 1 and win.phase == 0:
                    half = 0.5 * cfg.pit_length_m
                    terrain = Terrain(swing_x - half, swing_x + half, cfg.depth_m)
                    pit_pending = False
                # slope theta (logged; module docstring)
                if win.descent:
                    theta = hlip.slope_from_depth(depth_est, u)
                elif z_st < -1e-9:
                    theta = hlip.slope_from_depth(z_st, u)
                elif not planned_pending:
                    theta = 0.0
                ground = terrain.ground(swing_x)
                if (
                    descending
                    and t >= win.t_phase + 0.5 * (win.durations()[win.phase]) - 1e-9
                    and swing_z <= ground + 1e-9
                ):
                    # touchdown
                    feet[swing] = [swing_x, ground]
                    lk = leg_kinematics(state[0], state[1], state[2], state[3], swing_x, ground)
                    state[4 + 2 * swing] = lk.length
                    state[5 + 2 * swing] = lk.rate
                    stance[swing] = True
                    u_step = swing_x - feet[1 - swing][0]
                    steps.append(
                        dict(t=t, leg=swing, x_foot=swing_x, z_foot=ground, length=u_step)
                    )
                    u_prev = u_step
                    if planned_pending and swing == 1:
                        planned_pending = False
                    before = win.sample(t)
                    if win.descent:
                        win.descent = False
                        win.depth_m = min(-ground, 0.125)  # the touchdown fixes the depth
                        windows[-1]['depth'] = win.depth_m
                    win.advance(t)
                    win.reanchor(t, before, cfg.anchor_s)
            # ---- reference and QP ------------------------------------------------------------
            ref = win.sample(t)
            refz = (ref['z'], ref['dz'], ref['ddz'], ref['dddz'])
            res = self.qp.solve(state, feet, stance, refz, ref['fd'])
            if not res.usable:
                qp_failures += 1
            elif res.status != 'solved':
                qp_inaccurate += 1
            _, fz = dynamics(p, state, feet, stance)
            kin = [
                leg_kinematics(state[0], state[1], 0.0, 0.0, feet[j][0], feet[j][1]).length
                for j in range(2)
            ]
            b0 = band(ref['fd'][0][0], self.qp.gains)
            b1 = band(ref['fd'][1][0], self.qp.gains)
            row = (
                t,
                state[0],
                state[1],
                state[2],
                state[3],
                state[4],
                state[6],
                kin[0],
                kin[1],
                fz[0],
                fz[1],
                ref['fd'][0][0],
                ref['fd'][1][0],
                b0[0],
                b0[1],
                b1[0],
                b1[1],
                ref['z'],
                ref['dz'],
                float(stance[0]),
                float(stance[1]),
                theta,
                res.clf_slack,
                res.band_slack,
                float(win.phase),
                swing_x,
                swing_z,
            )
            for n, v in zip(names, row, strict=True):
                log[n].append(float(v))
            # ---- fall checks -----------------------------------------------------------------
            if state[1] < 0.5:
                fell = f'mass below 0.5 m at t = {t:.3f} s'
            elif any(stance[j] and kin[j] > 1.2 for j in range(2)):
                fell = f'a standing leg longer than 1.2 m at t = {t:.3f} s'
            elif not all(np.isfinite(state)):
                fell = f'state not finite at t = {t:.3f} s'
            if fell or k == n_steps:
                break
            # ---- integrate (RK4, input held over the step) -----------------------------------
            u_in = res.rest_acc
            state = self._rk4(state, feet, tuple(stance), u_in, dt)
        windows[-1].setdefault('t_end', math.nan)
        windows[-1].setdefault('mean_speed', math.nan)
        return WalkResult(
            config=cfg,
            terrain=terrain,
            log={n: np.asarray(v) for n, v in log.items()},
            steps=steps,
            windows=windows,
            fell=fell,
            qp_failures=qp_failures,
            qp_inaccurate=qp_inaccurate,
        )

    def _rk4(self, state, feet, stance, u_in, dt):
        def f(s):
            d, _ = dynamics(self.p, s, feet, stance)
            d = np.array(d, dtype=float)
            d[5] += u_in[0]
            d[7] += u_in[1]
            return d

        k1 = f(state)
        k2 = f(state + 0.5 * dt * k1)
        k3 = f(state + 0.5 * dt * k2)
        k4 = f(state + dt * k3)
        return state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def walk(params: AslipParams, surfaces: HumanSurfaces, config: WalkerConfig) -> WalkResult:
    """Run one walk (AslipWalker(params, surfaces, config).run())."""
    return AslipWalker(params, surfaces, config).run()
