"""The backstepping-barrier function QP (BBF-QP) of the aSLIP walker (paper Sec. III-A).

Strict-feedback form (paper Eqs. strict_feedback_1, strict_feedback_2): with the output
eta = (z - z^d, z' - z^d') and the legs' total vertical GRF F_z as the intermediate state,

    eta' = f_eta + g_eta F_z,        f_eta = (eta_2, -g - z^d''),  g_eta = (0, 1/m)
    F_z' = f_z + g_z L'',            (per standing leg j: F_z,j' = a_j + b_j L_j'')

`grf_rate_affine` derives a_j and b_j from model.py (F_z,j = F_j e_z,j, F_j = K(L) s + D s'):

    F_j'   = K'(L) L' s + K(L) (L' - r') + D (L'' - r''),
    r''    = (|v|^2 - r'^2) / r + e . a,    a = the CoM acceleration of model.com_acceleration
    e_z'   = (z' - r' e_z) / r,
    F_z,j' = F_j' e_z + F_j e_z'   =>   b_j = D e_z,  a_j = F_z,j' at L'' = 0.

L'' does not enter the CoM acceleration (the forces depend on L and L' only), so the rate is
affine in L'' with gain D cos(theta).

Backstepping CLF: the virtual control F_bar = m (g + z^d'' - k_p eta_1 - k_d eta_2) makes
eta' = A_cl eta + (0, (F_z - F_bar) / m), A_cl = [[0, 1], [-k_p, -k_d]], and the augmented
V = eta' P eta + beta/2 (F_z - F_bar)^2 (P from A_cl' P + P A_cl = -I) is a CLF for the pair.
The QP asks V' <= -gamma V + delta (delta >= 0, penalised).

Barrier (paper Eq. desired_GRF_RoM): per standing leg,
    (1 - c) F^d_j + Delta_F <= F_z,j <= (1 + c) F^d_j - Delta_F,  and  F_z,j >= 0,
each h >= 0 enforced as h' + alpha h >= 0 (linear in L''); the band rows share one slack
sigma >= 0 with a large weight so that the QP stays feasible when the band and the state's
rate limits conflict. With the equation's signs the band is empty where c F^d < Delta_F (the
DSP boundaries, F^d -> 0); the paper wants Delta_F to make the set there "nontrivial", so
Delta_F is negative here (the band widened by |Delta_F| on both sides) and F_z,j >= 0 is its own
barrier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
from scipy import linalg, sparse

from downstep_planner.aslip.model import (
    AslipParams,
    com_acceleration,
    leg_force,
    leg_kinematics,
    stiffness,
    stiffness_slope,
)


def grf_rate_affine(params: AslipParams, state, feet, stance):
    """Per leg (F_z,j, a_j, b_j) with F_z,j' = a_j + b_j L_j'' (zeros for a leg in the air).

    state (x, z, x', z', L_1, L_1', L_2, L_2'), feet ((x, z), (x, z)), stance (bool, bool).
    """
    x, z, xd, zd = (float(state[i]) for i in range(4))
    legs, forces, idx = [], [], []
    for j in range(2):
        if stance[j]:
            leg = leg_kinematics(x, z, xd, zd, feet[j][0], feet[j][1])
            legs.append(leg)
            forces.append(leg_force(params, state[4 + 2 * j], state[5 + 2 * j], leg))
            idx.append(j)
    ax, az = com_acceleration(params, legs, forces)
    v2 = xd * xd + zd * zd
    out = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
    for leg, f, j in zip(legs, forces, idx, strict=True):
        rest, rest_rate = state[4 + 2 * j], state[5 + 2 * j]
        s = rest - leg.length
        r_dd = (v2 - leg.rate**2) / leg.length + leg.ex * ax + leg.ez * az
        f_rate0 = (
            stiffness_slope(params, rest) * rest_rate * s
            + stiffness(params, rest) * (rest_rate - leg.rate)
            - params.damping * r_dd
        )
        ez_rate = (zd - leg.rate * leg.ez) / leg.length
        out[j] = (
            float(f * leg.ez),
            float(f_rate0 * leg.ez + f * ez_rate),
            params.damping * leg.ez,
        )
    return out


@dataclass(frozen=True)
class BbfGains:
    """Gains of the BBF-QP (one set for every phase and scenario)."""

    kp: float = 400.0  # outer loop on z [1/s^2]
    kd: float = 40.0  # [1/s]
    k_force: float = 60.0  # bound of the CLF decay rate from the force loop [1/s]
    c_band: float = 0.3  # c of Eq. desired_GRF_RoM [-]
    delta_f_n: float = -40.0  # Delta_F of Eq. desired_GRF_RoM (< 0: band widened) [N]
    alpha: float = 150.0  # barrier rate [1/s]
    w_input: float = 1e-4  # weight of the input's force rate D cos(theta) L'' [1/(kN/s)^2]
    w_clf_slack: float = 1.0  # weight of delta^2 (delta in V / V(1 cm) per second)
    w_band_slack: float = 1e6  # weight of sigma^2 (feasibility only) [1/(kN/s)^2]
    max_rest_acc: float = 5e3  # |L''| bound [m/s^2]


#: The QP's variables are force rates in this unit (O(1) numbers for OSQP) [N/s].
F_RATE_UNIT = 1e3


class Backstepping:
    """The backstepping CLF of the strict-feedback pair (eta, F_z): V, F_bar and the V' row.

    P solves A_cl' P + P A_cl = -Q with Q = diag(k_p, 1); gamma is 0.9 of the best decay rate
    of eta' P eta under A_cl (the smallest eigenvalue of P^-1/2 Q P^-1/2), capped by k_force.
    """

    def __init__(self, mass_kg: float, g_mps2: float, gains: BbfGains) -> None:
        self.m, self.g, self.gains = mass_kg, g_mps2, gains
        a_cl = np.array([[0.0, 1.0], [-gains.kp, -gains.kd]])
        Q = np.diag([gains.kp, 1.0])
        self.P = linalg.solve_continuous_lyapunov(a_cl.T, -Q)
        self.Q = Q
        Li = np.linalg.inv(np.linalg.cholesky(self.P))
        rate = float(np.linalg.eigvalsh(Li @ Q @ Li.T).min())
        self.gamma = 0.9 * min(rate, gains.k_force)
        # beta: a force error xi equals the output error xi / (m k_p) in the outer loop
        self.beta = 2.0 * self.P[0, 0] / (mass_kg * gains.kp) ** 2
        self.v_unit = float(self.P[0, 0]) * 1e-4  # V of a 1 cm position error

    def terms(self, z, zd, fz_total, ref):
        """(V, row, rhs, F_bar): V' = row * (sum_j b_j L_j'') + (input-free part), so that
        V' <= -gamma V reads row * (sum b u) <= rhs. `ref`: z, dz, ddz, dddz of the reference;
        fz_total: the legs' vertical GRF and its input-free rate (F, a)."""
        m, g, k = self.m, self.g, self.gains
        F, a_sum = fz_total
        eta = np.array([z - ref[0], zd - ref[1]])
        eta_dd = F / m - g - ref[2]  # eta_2'
        f_bar = m * (g + ref[2] - k.kp * eta[0] - k.kd * eta[1])
        f_bar_rate = m * (ref[3] - k.kp * eta[1] - k.kd * eta_dd)
        xi = F - f_bar
        V = float(eta @ self.P @ eta + 0.5 * self.beta * xi * xi)
        # V' = -eta' Q eta + 2 eta' P (0, 1/m) xi + beta xi (F' - F_bar')
        v_rate0 = -float(eta @ self.Q @ eta) + 2.0 * float(eta @ self.P[:, 1]) * xi / m
        v_rate0 += self.beta * xi * (a_sum - f_bar_rate)
        return V, self.beta * xi, -self.gamma * V - v_rate0, f_bar


def band(fd_n: float, gains: BbfGains) -> tuple[float, float]:
    """(lower, upper) of Eq. desired_GRF_RoM for a desired GRF F^d [N]."""
    c, d = gains.c_band, gains.delta_f_n
    return (1.0 - c) * fd_n + d, (1.0 + c) * fd_n - d


@dataclass
class QpResult:
    rest_acc: np.ndarray  # L_j'' (0 for a leg in the air) [m/s^2]
    clf_slack: float  # delta
    band_slack: float  # sigma [N/s]
    status: str
    f_bar_n: float  # the backstepping's virtual control [N]
    usable: bool = True  # False: no solution, L'' = 0 applied


class BbfQp:
    """One OSQP workspace for min w|y|^2 + p delta^2 + q sigma^2, y_j = b_j L_j'' / F_RATE_UNIT
    (the input's share of F_z,j', so that every number is O(1)).

    Rows: 0 the CLF (in V(1 cm) per second); 1-3 leg 1 band low / band high / F >= 0; 4-6 leg
    2; 7-8 bounds on y; 9-10 delta, sigma >= 0. A leg in the air has its y fixed to 0 and its
    rows free.
    """

    N_VAR, N_ROW = 4, 11

    def __init__(self, params: AslipParams, gains: BbfGains | None = None) -> None:
        self.params = params
        self.gains = gains or BbfGains()
        self.clf = Backstepping(params.mass_kg, params.g_mps2, self.gains)
        g = self.gains
        self._p_diag = np.array([g.w_input, g.w_input, g.w_clf_slack, g.w_band_slack])
        self._A = np.zeros((self.N_ROW, self.N_VAR))
        self._A[0, 2] = -1.0
        self._A[7, 0] = self._A[8, 1] = 1.0
        self._A[9, 2] = self._A[10, 3] = 1.0
        for j in range(2):
            r = 1 + 3 * j
            self._A[r, j] = self._A[r + 1, j] = self._A[r + 2, j] = 1.0
            self._A[r, 3] = 1.0  # low band row: y + sigma >= ...
            self._A[r + 1, 3] = -1.0  # high band row: y - sigma <= ...
        self._solver = osqp.OSQP()
        self._solver.setup(
            sparse.diags(self._p_diag, format='csc'),
            np.zeros(self.N_VAR),
            sparse.csc_matrix(np.ones_like(self._A)),  # dense pattern: every entry explicit
            -np.ones(self.N_ROW),
            np.ones(self.N_ROW),
            verbose=False,
            eps_abs=1e-6,
            eps_rel=1e-6,
            max_iter=4000,
            polishing=False,
            warm_starting=True,
        )
        self._solver.update(Ax=self._A.ravel(order='F'))
        self._inf = float(self._solver.constant('OSQP_INFTY'))

    def rows(self, state, feet, stance, ref, fd):
        """(A, lo, hi, legs, f_bar): the QP's rows in its scaled variables (y, delta, sigma)."""
        g, inf, U = self.gains, self._inf, F_RATE_UNIT
        legs = grf_rate_affine(self.params, state, feet, stance)
        F = sum(leg[0] for leg in legs)
        a_sum = sum(leg[1] for leg in legs)
        _, row, rhs, f_bar = self.clf.terms(float(state[1]), float(state[3]), (F, a_sum), ref)
        A = self._A.copy()
        lo = np.full(self.N_ROW, -inf)
        hi = np.full(self.N_ROW, inf)
        hi[0] = rhs / self.clf.v_unit
        lo[9] = lo[10] = 0.0
        c = g.c_band
        for j in range(2):
            fz, a, b = legs[j]
            if not stance[j]:
                lo[7 + j] = hi[7 + j] = 0.0
                continue
            A[0, j] = row * U / self.clf.v_unit
            y_max = abs(b) * g.max_rest_acc / U
            lo[7 + j], hi[7 + j] = -y_max, y_max
            f_lo, f_hi = band(fd[j][0], g)
            r = 1 + 3 * j
            # h = F - f_lo: y + sigma >= (-alpha h - a + (1 - c) dF^d) / U
            lo[r] = (-g.alpha * (fz - f_lo) - a + (1.0 - c) * fd[j][1]) / U
            # h = f_hi - F: y - sigma <= (alpha h - a + (1 + c) dF^d) / U
            hi[r + 1] = (g.alpha * (f_hi - fz) - a + (1.0 + c) * fd[j][1]) / U
            # h = F: y >= (-alpha F - a) / U
            lo[r + 2] = (-g.alpha * fz - a) / U
        return A, lo, hi, legs, f_bar

    def solve(self, state, feet, stance, ref, fd) -> QpResult:
        """One QP. ref: (z, dz, ddz, dddz) of z^d; fd: ((F^d_1, dF^d_1), (F^d_2, dF^d_2))."""
        A, lo, hi, legs, f_bar = self.rows(state, feet, stance, ref, fd)
        self._solver.update(Ax=A.ravel(order='F'), l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        status = res.info.status
        x = res.x
        usable = (
            x is not None
            and bool(np.all(np.isfinite(x)))
            and ('solved' in status or status == 'maximum iterations reached')
        )
        if not usable:
            x = np.zeros(self.N_VAR)  # hold L' (no rest-length acceleration)
        u = np.zeros(2)
        for j in range(2):
            if stance[j] and legs[j][2] != 0.0:
                u[j] = x[j] * F_RATE_UNIT / legs[j][2]
        return QpResult(
            u, float(max(x[2], 0.0)), float(max(x[3], 0.0)) * F_RATE_UNIT, status, f_bar, usable
        )


def lyapunov_value(qp: BbfQp, z: float, zd: float, fz: float, ref) -> float:
    """V of the backstepping CLF at a state (for the tests and logs)."""
    return qp.clf.terms(z, zd, (fz, 0.0), ref)[0]


__all__ = [
    'BbfGains',
    'BbfQp',
    'Backstepping',
    'QpResult',
    'band',
    'grf_rate_affine',
    'lyapunov_value',
]
