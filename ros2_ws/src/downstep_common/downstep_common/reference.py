"""Per-step trajectory parameters (StepReference), cheaply evaluated into a ReferenceSample.

`StepReference` mirrors downstep_msgs/PlannerReference field for field (same names), so
`reference_msg.py` copies it to and from the message. `evaluate(ref, t)` is called by the
controller every 2 kHz tick:
- domain: MODE_STAND -> STAND; otherwise tau = t - t_step_start < t_ssp -> SSP, else DSP;
- swing foot: Bezier over s = clip(tau / t_ssp, 0, 1) (downstep_common.bezier),
  d/dt = (1/t_ssp) d/ds;
- z_com and the vertical GRFs: cubic Hermite through (knot_tau, value, derivative), C1; at the
  knots themselves the stored derivative; before the first knot / after the last one the value
  is held with zero derivative.
In MODE_STAND, `p_com_xy_stand` holds Bezier control points (n+1, 2) of the horizontal CoM
target over s = clip(tau / t_ssp, 0, 1) (t_ssp = the stand duration until walking starts); the
message carries them as swing_bezier_x / swing_bezier_y (and an empty swing_bezier_z), see
reference_msg.py. The planner uses it to shift the CoM towards the first stance foot.
A StepReference is treated as immutable once evaluated (its fast-evaluation cache is built on
first use); build a new one (dataclasses.replace) to change it.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
import math

import numpy as np

from downstep_common.bezier import bezier_power_coefficients
from downstep_common.reference_sample import Domain, Leg, ReferenceSample

MODE_STAND = 0
MODE_WALK = 1
DOWNSTEP_NONE = 0
DOWNSTEP_PLANNED = 1
DOWNSTEP_DETECTED = 2


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass
class StepReference:
    """Trajectory parameters of one step (mirror of downstep_msgs/PlannerReference)."""

    stamp: float = 0.0  # sim time the reference was computed [s]
    step_index: int = 0  # index of the step since walking started [-]
    stance_leg: Leg = Leg.LEFT  # stance leg of the SSP [-]
    mode: int = MODE_STAND  # MODE_STAND / MODE_WALK [-]
    t_step_start: float = 0.0  # sim time the SSP (or the stand) started [s]
    t_ssp: float = 0.35  # SSP duration [s]
    t_dsp: float = 0.1  # DSP duration [s]
    swing_bezier_x: np.ndarray = field(default_factory=_empty)  # world [m], over s in [0, 1]
    swing_bezier_y: np.ndarray = field(default_factory=_empty)  # world [m]
    swing_bezier_z: np.ndarray = field(default_factory=_empty)  # world [m] (foot point)
    knot_tau: np.ndarray = field(default_factory=_empty)  # knot times of the step clock [s]
    z_com: np.ndarray = field(default_factory=_empty)  # CoM height, world [m]
    dz_com: np.ndarray = field(default_factory=_empty)  # [m/s]
    grf_stance: np.ndarray = field(default_factory=_empty)  # vertical GRF, stance foot [N]
    dgrf_stance: np.ndarray = field(default_factory=_empty)  # [N/s]
    grf_swing: np.ndarray = field(default_factory=_empty)  # vertical GRF, swing foot [N]
    dgrf_swing: np.ndarray = field(default_factory=_empty)  # [N/s]
    heading: float = 0.0  # pelvis / hip yaw heading [rad]
    velocity_x: float = 0.0  # commanded forward speed [m/s]
    velocity_y: float = 0.0  # commanded lateral speed [m/s]
    ground_height: float = 0.0  # expected ground height under the swing foot [m]
    slope: float = 0.0  # H-LIP slope theta of this step [rad]
    downstep_status: int = DOWNSTEP_NONE  # DOWNSTEP_* [-]
    downstep_depth: float = 0.0  # known / estimated depth, > 0 down [m]
    steps_since_downstep: int = -1  # n_ds [-]
    p_com_xy_stand: np.ndarray = field(default_factory=lambda: np.zeros((1, 2)))  # STAND, [m]

    @property
    def t_ssp_end(self) -> float:
        """Sim time the SSP ends [s]."""
        return self.t_step_start + self.t_ssp

    @property
    def t_step_end(self) -> float:
        """Sim time the DSP ends, i.e. the next step's start [s]."""
        return self.t_step_start + self.t_ssp + self.t_dsp

    def validate(self) -> None:
        """Raise ValueError if the arrays are inconsistent."""
        n = len(self.knot_tau)
        for name in ('z_com', 'dz_com', 'grf_stance', 'dgrf_stance', 'grf_swing', 'dgrf_swing'):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f'{name} has {len(getattr(self, name))} entries, knot_tau has {n}'
                )
        if n and np.any(np.diff(self.knot_tau) <= 0.0):
            raise ValueError('knot_tau must be strictly increasing')
        if self.mode == MODE_WALK:
            if not self.t_ssp > 0.0 or not self.t_dsp >= 0.0:
                raise ValueError(f'need t_ssp > 0 and t_dsp >= 0, got {self.t_ssp}, {self.t_dsp}')
            if not (
                len(self.swing_bezier_x) and len(self.swing_bezier_y) and len(self.swing_bezier_z)
            ):
                raise ValueError('MODE_WALK needs swing Bezier control points in x, y and z')


class _Fast:
    """Precomputed, pure-Python data for `evaluate`: the swing polynomials in power basis,
    highest order first (Horner's order), per axis and derivative; the knots and values."""

    __slots__ = ('sw', 'p_end', 'knots', 'z', 'dz', 'fs', 'dfs', 'fw', 'dfw', 'xy_stand')

    def __init__(self, ref: StepReference) -> None:
        px, py, pz = (
            _poly(ref.swing_bezier_x),
            _poly(ref.swing_bezier_y),
            _poly(ref.swing_bezier_z),
        )
        # sw[order] = (x, y, z) coefficients of b, b', b'' (reversed for _horner)
        self.sw = tuple(tuple(c[order][::-1] for c in (px, py, pz)) for order in range(3))
        self.p_end = (sum(px[0]), sum(py[0]), sum(pz[0]))  # b(1)
        self.knots = [float(v) for v in ref.knot_tau]
        self.z = [float(v) for v in ref.z_com]
        self.dz = [float(v) for v in ref.dz_com]
        self.fs = [float(v) for v in ref.grf_stance]
        self.dfs = [float(v) for v in ref.dgrf_stance]
        self.fw = [float(v) for v in ref.grf_swing]
        self.dfw = [float(v) for v in ref.dgrf_swing]
        xy = np.asarray(ref.p_com_xy_stand, dtype=float).reshape(-1, 2)
        self.xy_stand = (_poly(xy[:, 0])[0][::-1], _poly(xy[:, 1])[0][::-1])


def _poly(ctrl: np.ndarray) -> tuple[list[float], list[float], list[float]]:
    """Power coefficients of b, b', b'' (pure-Python lists, lowest order first)."""
    if len(ctrl) == 0:
        return [0.0], [0.0], [0.0]
    c = [float(v) for v in bezier_power_coefficients(ctrl)]
    d = [k * c[k] for k in range(1, len(c))] or [0.0]
    dd = [k * d[k] for k in range(1, len(d))] or [0.0]
    return c, d, dd


def _horner(c_high_first: list[float], s: float) -> float:
    """The polynomial of coefficients c (highest order first) at s."""
    acc = 0.0
    for coef in c_high_first:
        acc = acc * s + coef
    return acc


def hermite(knots: list[float], y: list[float], dy: list[float], tau: float):
    """Cubic Hermite (value, first, second derivative) at tau; held constant outside the knots."""
    n = len(knots)
    if n == 0:
        return math.nan, 0.0, 0.0
    if tau < knots[0] or n == 1:
        return y[0], 0.0, 0.0
    if tau > knots[-1]:
        return y[-1], 0.0, 0.0
    i = min(bisect_right(knots, tau) - 1, n - 2)
    h = knots[i + 1] - knots[i]
    u = (tau - knots[i]) / h
    y0, y1, m0, m1 = y[i], y[i + 1], dy[i] * h, dy[i + 1] * h
    u2 = u * u
    u3 = u2 * u
    val = (
        (2 * u3 - 3 * u2 + 1) * y0
        + (u3 - 2 * u2 + u) * m0
        + (-2 * u3 + 3 * u2) * y1
        + (u3 - u2) * m1
    )
    d1 = (
        (6 * u2 - 6 * u) * y0
        + (3 * u2 - 4 * u + 1) * m0
        + (-6 * u2 + 6 * u) * y1
        + (3 * u2 - 2 * u) * m1
    )
    d2 = (12 * u - 6) * y0 + (6 * u - 4) * m0 + (-12 * u + 6) * y1 + (6 * u - 2) * m1
    return val, d1 / h, d2 / (h * h)


_TEMPLATE = ReferenceSample().__dict__
_NAN = math.nan
_array = np.array
_zeros = np.zeros
_SSP, _DSP, _STAND = Domain.SSP, Domain.DSP, Domain.STAND


def evaluate(ref: StepReference, t: float) -> ReferenceSample:
    """Desired outputs at sim time t from one step's trajectory parameters (see module doc)."""
    rd = ref.__dict__
    fast = rd.get('_fast')
    if fast is None:
        fast = rd['_fast'] = _Fast(ref)
    tau = t - ref.t_step_start
    stance = ref.stance_leg
    st = int(stance)
    # the ReferenceSample's fields, in its order (a fresh dict of fresh arrays per sample)
    d = dict(_TEMPLATE)
    d['t_s'] = t
    d['stance_leg'] = stance
    d['heading'] = ref.heading
    d['ground_height'] = ref.ground_height
    grf = [_NAN, _NAN]
    # z_com and the GRFs: cubic Hermite basis on the knot interval of tau (held outside)
    knots = fast.knots
    n = len(knots)
    if n == 0:
        w = None
        d['z_com'] = _NAN
    elif tau < knots[0] or n == 1 or tau > knots[-1]:
        i = 0 if (tau < knots[0] or n == 1) else n - 1
        d['z_com'] = fast.z[i]
        d['dz_com'] = 0.0
        d['ddz_com'] = 0.0
        grf[st] = fast.fs[i]
        w = (i, None)
    else:
        i = bisect_right(knots, tau) - 1  # a knot itself: the interval it starts
        if i > n - 2:
            i = n - 2
        h = knots[i + 1] - knots[i]
        u = (tau - knots[i]) / h
        u2 = u * u
        u3 = u2 * u
        b0, b1, b2, b3 = (
            2 * u3 - 3 * u2 + 1,
            (u3 - 2 * u2 + u) * h,
            -2 * u3 + 3 * u2,
            (u3 - u2) * h,
        )
        z, dz, j = fast.z, fast.dz, i + 1
        d['z_com'] = b0 * z[i] + b1 * dz[i] + b2 * z[j] + b3 * dz[j]
        hh = h * h
        d['dz_com'] = (
            (6 * u2 - 6 * u) / h * z[i]
            + (3 * u2 - 4 * u + 1) * dz[i]
            + (-6 * u2 + 6 * u) / h * z[j]
            + (3 * u2 - 2 * u) * dz[j]
        )
        d['ddz_com'] = (
            (12 * u - 6) / hh * z[i]
            + (6 * u - 4) / h * dz[i]
            + (-12 * u + 6) / hh * z[j]
            + (6 * u - 2) / h * dz[j]
        )
        fs, dfs = fast.fs, fast.dfs
        grf[st] = b0 * fs[i] + b1 * dfs[i] + b2 * fs[j] + b3 * dfs[j]
        w = (i, (b0, b1, b2, b3))
    d['xy_com'] = _zeros(2)
    if ref.mode == MODE_STAND:
        d['domain'] = _STAND
        s = min(1.0, max(0.0, tau / ref.t_ssp)) if ref.t_ssp > 0.0 else 1.0
        d['phase'] = s
        d['xy_com'] = _array((_horner(fast.xy_stand[0], s), _horner(fast.xy_stand[1], s)))
        if w is not None:
            grf[1 - st] = _swing_grf(fast, w)
        d['p_swing'], d['v_swing'], d['a_swing'] = _zeros(3), _zeros(3), _zeros(3)
    else:
        t_ssp = ref.t_ssp
        if tau < t_ssp:
            d['domain'] = _SSP
            s = max(0.0, tau / t_ssp)
            d['phase'] = s
            inv = 1.0 / t_ssp
            inv2 = inv * inv
            (px, py, pz), (vx, vy, vz), (ax, ay, az) = fast.sw
            d['p_swing'] = _array((_horner(px, s), _horner(py, s), _horner(pz, s)))
            d['v_swing'] = _array(
                (_horner(vx, s) * inv, _horner(vy, s) * inv, _horner(vz, s) * inv)
            )
            d['a_swing'] = _array(
                (_horner(ax, s) * inv2, _horner(ay, s) * inv2, _horner(az, s) * inv2)
            )
        else:
            d['domain'] = _DSP
            d['phase'] = min(1.0, (tau - t_ssp) / ref.t_dsp) if ref.t_dsp > 0.0 else 1.0
            d['p_swing'] = _array(fast.p_end)
            d['v_swing'], d['a_swing'] = _zeros(3), _zeros(3)
            if w is not None:
                grf[1 - st] = _swing_grf(fast, w)
    d['grf_z'] = _array(grf)
    out = ReferenceSample.__new__(ReferenceSample)
    out.__dict__ = d
    return out


def _swing_grf(fast: _Fast, w) -> float:
    """The swing foot's desired GRF (value) on the Hermite basis w = (interval, weights)."""
    i, b = w
    if b is None:
        return fast.fw[i]
    fw, dfw = fast.fw, fast.dfw
    return b[0] * fw[i] + b[1] * dfw[i] + b[2] * fw[i + 1] + b[3] * dfw[i + 1]


class ReferenceBuffer:
    """The controller's choice among received references (GRAPH.md).

    Keeps the most recent reference per step_index (a re-plan of a step replaces it) and answers
    the one with the highest step_index whose t_step_start <= t; a MODE_STAND reference is used
    until a walking one is active. Old steps are dropped.
    """

    def __init__(self, keep: int = 4) -> None:
        self._walk: dict[int, StepReference] = {}
        self._stand: StepReference | None = None
        self._keep = keep

    def add(self, ref: StepReference) -> None:
        if ref.mode == MODE_STAND:
            self._stand = ref
            return
        self._walk[ref.step_index] = ref
        while len(self._walk) > self._keep:
            del self._walk[min(self._walk)]

    def active(self, t: float) -> StepReference | None:
        best = None
        for idx, ref in self._walk.items():
            if ref.t_step_start <= t and (best is None or idx > best.step_index):
                best = ref
        return best if best is not None else self._stand


class ReferenceGate:
    """Which received references the controller uses at a state: lockstep with the planner.

    The planner numbers its references (`sequence` 1, 2, ...); a state carries the count the
    bridge confirmed (CassieState.planner_references, GRAPH.md "The lockstep protocol"). At a
    state with count n >= 0 the buffer holds exactly references 1..n: `ready(n)` says whether
    they all arrived (else the controller queues the state), `release(n)` moves them into the
    buffer in sequence order. n < 0 (not gated: realtime, or no planner in lockstep) releases
    everything received. A reference with sequence 0 (not numbered, e.g. published by a test
    tool) goes to the buffer on arrival.
    """

    def __init__(self, buffer: ReferenceBuffer) -> None:
        self.buffer = buffer
        self.released = 0  # highest sequence moved into the buffer [-]
        self._pending: dict[int, StepReference] = {}  # sequence -> reference, not yet released

    def add(self, ref: StepReference, sequence: int) -> None:
        if sequence <= 0:
            self.buffer.add(ref)
        elif sequence > self.released:
            self._pending[sequence] = ref

    def ready(self, n: int) -> bool:
        """References 1..n are all in hand (always for n < 0)."""
        return n < 0 or all(s in self._pending for s in range(self.released + 1, n + 1))

    def missing(self, n: int) -> list[int]:
        """The sequence numbers of 1..n not received yet."""
        return [s for s in range(self.released + 1, n + 1) if s not in self._pending]

    def release(self, n: int) -> None:
        """Move references up to n (every pending one for n < 0) into the buffer, in order."""
        last = max(self._pending, default=0) if n < 0 else n
        for s in range(self.released + 1, last + 1):
            ref = self._pending.pop(s, None)
            if ref is not None:
                self.buffer.add(ref)
        self.released = max(self.released, last)
