"""The human reduced to the aSLIP by direct collocation (paper Sec. II-C, Eq. direct_collocation).

One condition (a Trial of human_data) from the VLO before the downstep to the VLO after it, five
phases SSP1 DSP1 SSP2 DSP2 SSP3 between the events 0, 1, 2, 4, 5, 6 (human_data.PHASE_EVENTS).
Three contacts, each a fixed foot: A1 (leg A, events 0-2, foot at the CoM x of event 0, floor
0), B (leg B, events 1-5, at the CoM x of event 3, floor -h: the lowered platform; the data's
vertical frame is the lab's, human_data), A2 (leg A again, events 4-6, at the CoM x of event 6,
floor 0). The model is aslip.model (F = K(L) s + D s', K quadratic), evaluated on CasADi symbols.

Transcription (choices not in the paper; the planner README, "aSLIP fit", gives their effect):
- trapezoidal collocation with one node per data sample (4 ms) at the data's phase durations;
  the CoM state (x, z, x', z') is one chain of nodes across the phases (continuity by
  construction), each contact has its own (L, L', L'') nodes over its stance only; a leg in
  the air has no rest length (it is massless), its (L, L') at touchdown are free;
- SSP2 is split at event 3 (the VLO over leg B) into two segments, six in all; their
  durations T_i are decision variables with a soft bound (Eq. direct_collocation's "soft bounds
  on the step duration" for the horizontal velocity): |T_i - T_i^data| <= one sample + slack,
  slack^2 in the cost; the nodes keep their segment fraction, and z^d at a node is the data at
  the same fraction;
- cost: the integral of ((z - z^d) / 1 mm)^2 plus w times the integral of the L''^2 of the
  standing legs, plus the slack cost;
- constraints: F_z >= 0 for every standing leg and node; F_z,sw = 0 at each touchdown and F_z,st
  = 0 at each lift-off; the VLO at the three VLO events (x = the stance foot's x at events 0,
  3, 6: each step's mean horizontal velocity is the human's up to the duration bound); on flat
  ground (the K, D fit) also the periodic VLO x_0(t0) = x_5(tf) in z, x', z' and leg A's (L,
  L'); K_MIN <= K(L) <= K_MAX at every node, 0 <= D <= D_MAX. Forces enter the constraints in
  body weights and K over K_MAX (order-1 constraints: IPOPT then ends with Solve_Succeeded
  where it stopped at an acceptable level in N).
- K(L) is fitted as c0 + c1 (L - L_REF) + c2 (L - L_REF)^2 (better conditioned than k0 + k1 L
  + k2 L^2 at L ~ 0.9 m) and reported as (k0, k1, k2).
"""

from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np

from downstep_planner import grf
from downstep_planner.aslip import model
from downstep_planner.human_data import Trial

#: Data sample period (250 Hz) = the collocation step at the data's durations [s].
SAMPLE_S = 0.004
#: Contacts: leg, first and last event of its stance, event whose CoM x places the foot.
CONTACTS = (('A1', 'a', 0, 2, 0), ('B', 'b', 1, 5, 3), ('A2', 'a', 4, 6, 6))
#: The default weight w of the L''^2 integral [1/(m/s^2)^2, relative to (z error / 1 mm)^2].
W_INPUT = 1e-3
#: Weight of the stiffness-shape regulariser (the change of K over STIFFNESS_SPAN_M, relative
#: to STIFFNESS_SCALE, squared), flat-ground fit only.
W_STIFFNESS = 1.0
STIFFNESS_SPAN_M = 0.05
STIFFNESS_SCALE = 1.0e4
#: Scale of the tracking error in the cost [m].
Z_SCALE_M = 1e-3
#: Soft bound on each segment duration: free within this, the excess penalised [s].
DURATION_TOL_S = SAMPLE_S
#: Scale of the duration excess in the cost [s].
DURATION_SCALE_S = 1e-3
#: Expansion point of the stiffness polynomial [m]; bounds of K [N/m] and D [N s/m].
L_REF_M = 0.9
K_MIN = 1.0e3
K_MAX = 1.0e5
D_MAX = 2.0e3
#: Initial guess of K and D on flat ground.
K0_GUESS = 2.0e4
D_GUESS = 100.0


@dataclass
class ConditionFit:
    """One solved condition: the node trajectories and the solver's verdict."""

    key: str
    depth_m: float
    params: model.AslipParams
    t_s: np.ndarray  # node times (fitted durations) [s]
    events_s: np.ndarray  # fitted events (event 3: the mass over foot B) [s]
    data_events_s: np.ndarray  # the data's events [s]
    state: np.ndarray  # (n, 4): x, z, x', z'
    rest_a: np.ndarray  # (n, 3): L, L', L'' of leg A (NaN in the air)
    rest_b: np.ndarray  # (n, 3): leg B
    feet_m: np.ndarray  # (3, 2): A1, B, A2 (x, z)
    z_data_m: np.ndarray  # z^d at the nodes (same segment fraction) [m]
    grf_a_n: np.ndarray
    grf_b_n: np.ndarray
    cost: float
    converged: bool
    status: str
    iterations: int
    solve_s: float

    @property
    def z_rms_error_m(self) -> float:
        return float(np.sqrt(np.mean((self.state[:, 1] - self.z_data_m) ** 2)))

    def to_fitted(self):
        """The fit_file.FittedCondition of this fit (with the optional re-check fields)."""
        from downstep_planner.aslip.fit_file import FittedCondition

        return FittedCondition(
            t_s=self.t_s,
            events_s=self.events_s,
            z_m=self.state[:, 1],
            grf_a_n=self.grf_a_n,
            grf_b_n=self.grf_b_n,
            converged=self.converged,
            state=self.state,
            rest_a=self.rest_a,
            rest_b=self.rest_b,
            feet_m=self.feet_m,
            z_data_m=self.z_data_m,
            data_events_s=self.data_events_s,
            cost=self.cost,
        )

    @property
    def boundary_nodes(self) -> list[int]:
        """Node indices of the events 0, 1, 2, 4, 5, 6."""
        return [int(np.argmin(np.abs(self.t_s - self.events_s[e]))) for e in (0, 1, 2, 4, 5, 6)]


def event_nodes(trial: Trial) -> list[int]:
    """Sample indices of the 7 events; refuses events off the 4 ms grid or not increasing."""
    idx = np.asarray(trial.events_s) / SAMPLE_S
    n = np.rint(idx).astype(int)
    if np.max(np.abs(idx - n)) > 1e-6 or np.any(np.diff(n) <= 0):
        raise ValueError(f'events {trial.events_s} are not increasing multiples of {SAMPLE_S} s')
    if n[6] >= len(trial.t_s) or abs(trial.t_s[0]) > 1e-9:
        raise ValueError('the trial must start at event 0 and reach event 6')
    return [int(v) for v in n]


def feet_of(trial: Trial) -> np.ndarray:
    """(3, 2) foot points of A1, B, A2: CoM x at the events 0/3/6, floor 0 / -h / 0 [m]."""
    xe = np.interp(trial.events_s, trial.t_s, trial.x_com_m)
    floor = (0.0, -trial.depth_m, 0.0)
    return np.array([[xe[c[4]], floor[i]] for i, c in enumerate(CONTACTS)])


def _initial_guess(trial: Trial, nodes: list[int], feet: np.ndarray, k_of_l, mass_kg: float):
    """Data CoM (spline derivatives), rest lengths from the smoothstep split of m (g + z'')."""
    n = nodes[6] + 1
    t = trial.t_s[:n]
    sx = grf.smoothing_spline(trial.t_s, trial.x_com_m)
    sz = grf.smoothing_spline(trial.t_s, trial.z_com_m)
    state = np.column_stack([sx(t), sz(t), sx.derivative(1)(t), sz.derivative(1)(t)])
    F, dF = grf.total_vertical_grf(sz, t, mass_kg)
    fa, _, fb, _ = grf.leg_split(t, np.maximum(F, 0.0), dF, trial.events_s)
    rest = {}
    for (name, leg, e0, e1, _), foot in zip(CONTACTS, feet, strict=True):
        k = np.arange(nodes[e0], nodes[e1] + 1)
        dx, dz = state[k, 0] - foot[0], state[k, 1] - foot[1]
        r = np.hypot(dx, dz)
        fz = (fa if leg == 'a' else fb)[k]
        L = r + fz / (dz / r) / k_of_l
        Ld = np.gradient(L, t[k])
        rest[name] = np.column_stack([L, Ld, np.gradient(Ld, t[k])])
    return state, rest


def fit_condition(
    trial: Trial,
    key: str,
    params: model.AslipParams | None = None,
    w_input: float = W_INPUT,
    w_stiffness: float = W_STIFFNESS,
    vlo_b: bool = True,
    periodic: bool | None = None,
    max_iter: int = 3000,
    verbose: bool = False,
) -> ConditionFit:
    """Solve Eq. direct_collocation for one trial.

    params None: K(L) and D are decision variables (the flat-ground fit); else they are held.
    periodic None: the periodic VLO condition on flat ground (depth 0, params None) only.
    """
    import casadi as ca

    fit_kd = params is None
    if periodic is None:
        periodic = fit_kd
    mass = model.HUMAN_MASS_KG if params is None else params.mass_kg
    g = model.GRAVITY_MPS2
    nodes = event_nodes(trial)
    bounds = [nodes[e] for e in (0, 1, 2, 4, 5, 6)]
    # six segments: the five phases with SSP2 split at event 3 (the VLO over leg B)
    counts = np.diff(nodes)
    n_int = int(bounds[-1])
    n = n_int + 1
    feet = feet_of(trial)
    z_data = np.asarray(trial.z_com_m[:n], float)
    dur_data = np.diff(np.asarray(trial.events_s, float))

    opti = ca.Opti()
    # stiffness and damping
    if fit_kd:
        cs = opti.variable(3)
        cvec = ca.vertcat(1e4 * cs[0], 1e4 * cs[1], 1e5 * cs[2])
        ds = opti.variable()
        damp = 100.0 * ds
        opti.set_initial(cs, [K0_GUESS / 1e4, 0.0, 0.0])
        opti.set_initial(ds, D_GUESS / 100.0)
        opti.subject_to(opti.bounded(0.0, damp, D_MAX))
        k_guess = K0_GUESS
    else:
        k0, k1, k2 = params.stiffness_poly
        # c-coefficients of the same polynomial around L_REF
        cvec = ca.DM([k0 + k1 * L_REF_M + k2 * L_REF_M**2, k1 + 2 * k2 * L_REF_M, k2])
        damp = ca.DM(params.damping)
        k_guess = float(cvec[0])

    def k_of(L):
        dl = L - L_REF_M
        return cvec[0] + cvec[1] * dl + cvec[2] * dl * dl

    k0s = cvec[0] - cvec[1] * L_REF_M + cvec[2] * L_REF_M**2
    k1s = cvec[1] - 2 * cvec[2] * L_REF_M
    sym_params = model.AslipParams(
        stiffness_poly=(k0s, k1s, cvec[2]), damping=damp, mass_kg=mass, g_mps2=g
    )

    # durations with their soft bound
    T = opti.variable(6)
    slack = opti.variable(6)
    opti.subject_to(slack >= 0)
    opti.subject_to(T - dur_data <= DURATION_TOL_S + slack)
    opti.subject_to(dur_data - T <= DURATION_TOL_S + slack)
    opti.subject_to(T >= 0.5 * dur_data)
    opti.set_initial(T, dur_data)
    opti.set_initial(slack, 0.0)
    h = ca.horzcat(*[ca.repmat(T[i] / int(counts[i]), 1, int(counts[i])) for i in range(6)])

    X = opti.variable(4, n)
    state0, rest0 = _initial_guess(trial, nodes, feet, k_guess, mass)
    opti.set_initial(X, state0.T)

    ax = ca.MX.zeros(1, n)
    az = ca.MX.zeros(1, n) - g
    legs = {}
    for (name, _leg, e0, e1, _), foot in zip(CONTACTS, feet, strict=True):
        a, b = nodes[e0], nodes[e1]
        m = b - a + 1
        L = opti.variable(1, m)
        Ld = opti.variable(1, m)
        U = opti.variable(1, m)
        opti.set_initial(L, rest0[name][:, 0])
        opti.set_initial(Ld, rest0[name][:, 1])
        opti.set_initial(U, rest0[name][:, 2])
        Xs = X[:, a : b + 1]
        kin = model.leg_kinematics(
            Xs[0, :], Xs[1, :], Xs[2, :], Xs[3, :], foot[0], foot[1], sqrt=ca.sqrt
        )
        F = model.leg_force(sym_params, L, Ld, kin)
        fz = F * kin.ez
        ax[0, a : b + 1] = ax[0, a : b + 1] + F * kin.ex / mass
        az[0, a : b + 1] = az[0, a : b + 1] + fz / mass
        hs = h[0, a:b]
        opti.subject_to(L[0, 1:] - L[0, :-1] - hs / 2 * (Ld[0, 1:] + Ld[0, :-1]) == 0)
        opti.subject_to(Ld[0, 1:] - Ld[0, :-1] - hs / 2 * (U[0, 1:] + U[0, :-1]) == 0)
        opti.subject_to(fz / (mass * g) >= 0)  # in body weights: constraints of order 1
        opti.subject_to(opti.bounded(K_MIN / K_MAX, k_of(L) / K_MAX, 1.0))
        legs[name] = (a, b, L, Ld, U, fz)

    # contact switches: the new leg starts, the old leg ends, without vertical force
    bw = mass * g
    opti.subject_to(legs['B'][5][0, 0] / bw == 0)  # touchdown on the platform
    opti.subject_to(legs['A1'][5][0, -1] / bw == 0)  # lift-off of A
    opti.subject_to(legs['A2'][5][0, 0] / bw == 0)  # touchdown of A after the section
    opti.subject_to(legs['B'][5][0, -1] / bw == 0)  # lift-off of B

    f = ca.vertcat(X[2, :], X[3, :], ax, az)
    opti.subject_to(X[:, 1:] - X[:, :-1] - ca.repmat(h / 2, 4, 1) * (f[:, 1:] + f[:, :-1]) == 0)
    # VLO at both ends
    opti.subject_to(X[0, 0] == feet[0, 0])
    opti.subject_to(X[0, -1] == feet[2, 0])
    if vlo_b:
        opti.subject_to(X[0, nodes[3]] == feet[1, 0])
    if periodic:
        opti.subject_to(X[1:, -1] == X[1:, 0])
        opti.subject_to(legs['A2'][2][0, -1] == legs['A1'][2][0, 0])
        opti.subject_to(legs['A2'][3][0, -1] == legs['A1'][3][0, 0])

    # trapezoidal quadrature weights of the node values
    wq = ca.MX.zeros(1, n)
    wq[0, :-1] = wq[0, :-1] + h / 2
    wq[0, 1:] = wq[0, 1:] + h / 2
    err = (X[1, :] - z_data.reshape(1, -1)) / Z_SCALE_M
    J = ca.sum2(wq * err**2)
    for a, b, _L, _Ld, U, _fz in legs.values():
        J = J + w_input * ca.sum2(wq[0, a : b + 1] * U**2)
    J = J + ca.sumsqr(slack / DURATION_SCALE_S)
    if fit_kd:
        span = STIFFNESS_SPAN_M
        J = J + w_stiffness * (
            (cvec[1] * span / STIFFNESS_SCALE) ** 2 + (cvec[2] * span**2 / STIFFNESS_SCALE) ** 2
        )
    opti.minimize(J)
    opts = {'ipopt.max_iter': max_iter, 'ipopt.tol': 1e-8, 'print_time': False, 'expand': True}
    if not verbose:
        opts.update({'ipopt.print_level': 0, 'ipopt.sb': 'yes'})
    opti.solver('ipopt', opts)
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        val = sol.value
    except RuntimeError:
        val = opti.debug.value
    solve_s = time.perf_counter() - t0
    stats = opti.stats()
    status = str(stats.get('return_status', '?'))

    cv = np.asarray(val(cvec)).ravel()
    kpoly = (
        float(cv[0] - cv[1] * L_REF_M + cv[2] * L_REF_M**2),
        float(cv[1] - 2 * cv[2] * L_REF_M),
        float(cv[2]),
    )
    out_params = model.AslipParams(stiffness_poly=kpoly, damping=float(val(damp)), mass_kg=mass)
    Tv = np.asarray(val(T)).ravel()
    hv = np.concatenate([np.full(int(c), Tv[i] / int(c)) for i, c in enumerate(counts)])
    t_s = np.concatenate([[0.0], np.cumsum(hv)])
    Xv = np.asarray(val(X)).T.reshape(n, 4)
    rest = {'a': np.full((n, 3), np.nan), 'b': np.full((n, 3), np.nan)}
    for (_name, leg, *_), (a, b, L, Ld, U, _fz) in zip(CONTACTS, legs.values(), strict=True):
        rest[leg][a : b + 1] = np.column_stack([np.ravel(val(v)) for v in (L, Ld, U)])
    grf_a, grf_b = vertical_grfs(out_params, t_s, Xv, rest['a'], rest['b'], feet, bounds)
    ev = np.zeros(7)
    ev[[0, 1, 2, 4, 5, 6]] = t_s[bounds]
    ev[3] = t_s[nodes[3]] if vlo_b else float(np.interp(feet[1, 0], Xv[:, 0], t_s))
    return ConditionFit(
        key=key,
        depth_m=trial.depth_m,
        params=out_params,
        t_s=t_s,
        events_s=ev,
        data_events_s=np.asarray(trial.events_s, float),
        state=Xv,
        rest_a=rest['a'],
        rest_b=rest['b'],
        feet_m=feet,
        z_data_m=z_data,
        grf_a_n=grf_a,
        grf_b_n=grf_b,
        cost=float(val(J)),
        converged=status == 'Solve_Succeeded',
        status=status,
        iterations=int(stats.get('iter_count', -1)),
        solve_s=solve_s,
    )


def data_total_force(trial: Trial, n: int, mass_kg: float, source: str = 'z', window: int = 11):
    """m (g + z'') of the data on its first n samples [N], z'' by a quadratic Savitzky-Golay
    derivative over `window` samples: of z twice (source 'z', what the fit tracks) or of the
    data's separate mean velocity dz once (source 'dz', the data README's figures)."""
    from scipy.signal import savgol_filter

    if source == 'z':
        zdd = savgol_filter(trial.z_com_m, window, 2, deriv=2, delta=SAMPLE_S)
    elif source == 'dz':
        if trial.dz_com_mps is None:
            raise ValueError('the trial has no vertical velocity (source dz)')
        zdd = savgol_filter(trial.dz_com_mps, window, 2, deriv=1, delta=SAMPLE_S)
    else:
        raise ValueError(f"source must be 'z' or 'dz', got {source!r}")
    return mass_kg * (model.GRAVITY_MPS2 + zdd[:n])


def contact_of_node(k: int, leg: str, bounds) -> int | None:
    """Which contact (index into CONTACTS) of leg 'a'/'b' stands at node k, None in the air."""
    b0, b1, b2, b4, b5, b6 = bounds
    if leg == 'b':
        return 1 if b1 <= k <= b5 else None
    if k <= b2:
        return 0
    if k >= b4:
        return 2
    return None


def vertical_grfs(params, t_s, state, rest_a, rest_b, feet, bounds):
    """(F_z,A, F_z,B) at the nodes by aslip.model (numpy) [N]; 0 for a leg in the air."""
    n = len(t_s)
    out = np.zeros((2, n))
    for j, (leg, rest) in enumerate((('a', rest_a), ('b', rest_b))):
        for k in range(n):
            c = contact_of_node(k, leg, bounds)
            if c is None:
                continue
            kin = model.leg_kinematics(*state[k], feet[c][0], feet[c][1])
            out[j, k] = model.leg_force(params, rest[k, 0], rest[k, 1], kin) * kin.ez
    return out[0], out[1]


def node_derivatives(params, state, rest_a, rest_b, feet, bounds):
    """(n, 4) CoM state derivative at the nodes through aslip.model.dynamics (numpy)."""
    n = len(state)
    out = np.zeros((n, 4))
    for k in range(n):
        ca_, cb = contact_of_node(k, 'a', bounds), contact_of_node(k, 'b', bounds)
        la = rest_a[k, :2] if ca_ is not None else (0.0, 0.0)
        lb = rest_b[k, :2] if cb is not None else (0.0, 0.0)
        foot_a = feet[ca_] if ca_ is not None else (0.0, 0.0)
        foot_b = feet[cb] if cb is not None else (0.0, 0.0)
        s = (*state[k], la[0], la[1], lb[0], lb[1])
        d, _ = model.dynamics(params, s, (foot_a, foot_b), (ca_ is not None, cb is not None))
        out[k] = d[:4]
    return out
