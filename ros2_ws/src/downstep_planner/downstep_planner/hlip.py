"""H-LIP step-to-step dynamics, period-1/period-2 orbits, deadbeat stepping and the slope H-LIP.

State convention (paper Sec. III-B, eq. HLIP_propagation): x = [p, pdot], the horizontal CoM
position relative to the stance foot and its velocity, taken at the END of the SSP (pre-impact,
x_SSP^-). u_k is the step size placed at that instant: the new stance foot lands at
p_new_foot = p_old_foot + u_k, so the post-impact position is p - u_k. During the DSP of
duration T_DSP the CoM velocity is constant; during the SSP pddot = lambda^2 p with
lambda = sqrt(g / z0).

    x_{k+1} = e^{A_SSP T_SSP} [[1, T_DSP], [0, 1]] x_k + e^{A_SSP T_SSP} [-1, 0]^T u_k
            = A x_k + B u_k                                        (eq. HLIP_propagation)

Slope H-LIP (the paper only says the H-LIP "takes the slope into account"; our formulation):
the CoM of the H-LIP moves on a line parallel to the walking slope,
z_com = z_stance_foot + z0 + p tan(theta). For a point mass whose leg force acts along the leg
and which is constrained to that line, the horizontal dynamics are exactly pddot = (g/z0) p
whatever theta (Kajita's linear-constraint LIP), so the S2S map (A, B), its orbits and the
deadbeat gain are unchanged on a slope; the slope changes (i) where the foot lands vertically,
z_touchdown = z_stance + u tan(theta), (ii) the vertical CoM of the H-LIP line, and (iii) the
pre-impact prediction when the actual CoM height above the stance foot differs from z0 (treated
as the known disturbance w of x_{k+1} = A x_k + B u_k + w, see `known_disturbance`).
theta < 0 is downhill (a downstep of depth h > 0 over a step u: tan(theta) = -h / u).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

GRAVITY_MPS2 = 9.81


def lip_lambda(z0_m: float, g_mps2: float = GRAVITY_MPS2) -> float:
    """lambda = sqrt(g / z0) of the LIP [1/s]."""
    if not z0_m > 0.0:
        raise ValueError(f'z0_m must be > 0 m, got {z0_m}')
    return math.sqrt(g_mps2 / z0_m)


def ssp_transition(lam: float, t_s: float) -> np.ndarray:
    """e^{A_SSP t}: the closed-form flow of pddot = lambda^2 p over t seconds."""
    c, s = math.cosh(lam * t_s), math.sinh(lam * t_s)
    return np.array([[c, s / lam], [lam * s, c]])


def propagate_ssp(x: np.ndarray, lam: float, t_s: float) -> np.ndarray:
    """[p, pdot] after t_s seconds of SSP (closed form of the LIP ODE)."""
    return ssp_transition(lam, t_s) @ np.asarray(x, dtype=float)


def s2s_matrices(
    z0_m: float, t_ssp_s: float, t_dsp_s: float, g_mps2: float = GRAVITY_MPS2
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the H-LIP step-to-step map, eq. HLIP_propagation."""
    if not t_ssp_s > 0.0 or not t_dsp_s >= 0.0:
        raise ValueError(f'need t_ssp_s > 0 and t_dsp_s >= 0, got {t_ssp_s}, {t_dsp_s}')
    e = ssp_transition(lip_lambda(z0_m, g_mps2), t_ssp_s)
    A = e @ np.array([[1.0, t_dsp_s], [0.0, 1.0]])
    B = e @ np.array([-1.0, 0.0])
    return A, B


def deadbeat_gain(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """K_db (shape (2,)) with (A + B K)^2 = 0.

    A 2x2 matrix is nilpotent iff its trace and determinant vanish. With a rank-one update,
    tr(A + B K) = tr A + K B and det(A + B K) = det A (1 + K A^-1 B): two linear equations in K.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(2)
    M = np.vstack([B, np.linalg.solve(A, B)])
    return np.linalg.solve(M, np.array([-np.trace(A), -1.0]))


@dataclass(frozen=True)
class HlipOrbitP1:
    """Period-1 orbit (sagittal): pre-impact state and step size."""

    x_pre: np.ndarray  # [p (m), pdot (m/s)] at the end of every SSP
    u_m: float  # step size [m]


@dataclass(frozen=True)
class HlipOrbitP2:
    """Period-2 orbit (coronal) of the H-LIP.

    `x_pre_stance_right` is the pre-impact state at the end of an SSP on the RIGHT foot, when the
    LEFT foot is placed at u_left = y_left - y_right; likewise for the other parity.
    """

    x_pre_stance_right: np.ndarray  # [p (m), pdot (m/s)]
    x_pre_stance_left: np.ndarray  # [p (m), pdot (m/s)]
    u_left_m: float  # y_left_foot - y_right_foot when the left foot lands [m]
    u_right_m: float  # y_right_foot - y_left_foot when the right foot lands [m]


class Hlip:
    """H-LIP of height z0 with fixed SSP/DSP durations: S2S map, orbits and deadbeat stepping."""

    def __init__(
        self, z0_m: float, t_ssp_s: float, t_dsp_s: float, g_mps2: float = GRAVITY_MPS2
    ) -> None:
        self.z0_m = float(z0_m)
        self.t_ssp_s = float(t_ssp_s)
        self.t_dsp_s = float(t_dsp_s)
        self.g_mps2 = float(g_mps2)
        self.lam = lip_lambda(z0_m, g_mps2)
        self.A, self.B = s2s_matrices(z0_m, t_ssp_s, t_dsp_s, g_mps2)
        self.K_db = deadbeat_gain(self.A, self.B)
        self._orbits: dict = {}  # memo of orbit_p1 / orbit_p2 (called at the planner rate)

    @property
    def t_step_s(self) -> float:
        """T = T_SSP + T_DSP [s]."""
        return self.t_ssp_s + self.t_dsp_s

    def step_map(self, x: np.ndarray, u_m: float) -> np.ndarray:
        """x_{k+1} = A x_k + B u_k (eq. HLIP_propagation)."""
        return self.A @ np.asarray(x, dtype=float) + self.B * u_m

    def orbit_p1(self, v_mps: float) -> HlipOrbitP1:
        """Period-1 orbit at mean velocity v: u* = v T, x* = (I - A)^-1 B u*."""
        key = ('p1', float(v_mps))
        orb = self._orbits.get(key)
        if orb is None:
            u = v_mps * self.t_step_s
            x = np.linalg.solve(np.eye(2) - self.A, self.B * u)
            orb = self._memo(key, HlipOrbitP1(x_pre=x, u_m=u))
        return orb

    def orbit_p2(self, v_mps: float, step_width_m: float) -> HlipOrbitP2:
        """Period-2 orbit with u_left = v T + w, u_right = v T - w (mean velocity v, width w).

        Solves x_sl = A x_sr + B u_left, x_sr = A x_sl + B u_right for the two pre-impact states.
        """
        key = ('p2', float(v_mps), float(step_width_m))
        orb = self._orbits.get(key)
        if orb is not None:
            return orb
        T = self.t_step_s
        u_left, u_right = v_mps * T + step_width_m, v_mps * T - step_width_m
        M = np.block([[np.eye(2), -self.A], [-self.A, np.eye(2)]])
        rhs = np.concatenate([self.B * u_right, self.B * u_left])  # unknowns [x_sr, x_sl]
        x = np.linalg.solve(M, rhs)
        return self._memo(
            key,
            HlipOrbitP2(
                x_pre_stance_right=x[:2],
                x_pre_stance_left=x[2:],
                u_left_m=u_left,
                u_right_m=u_right,
            ),
        )

    def _memo(self, key, orb):
        if len(self._orbits) > 512:
            self._orbits.clear()
        self._orbits[key] = orb
        return orb

    def step_size(
        self,
        x_pre: np.ndarray,
        x_orbit: np.ndarray,
        u_orbit_m: float,
        gain: np.ndarray | None = None,
    ) -> float:
        """u = u^H-LIP + K (x - x^H-LIP), x the (predicted) pre-impact state; K = K_db unless
        `gain` is given."""
        K = self.K_db if gain is None else np.asarray(gain, dtype=float)
        return float(u_orbit_m + K @ (np.asarray(x_pre) - np.asarray(x_orbit)))

    def predict_pre_impact(self, x_now: np.ndarray, t_remaining_s: float) -> np.ndarray:
        """The H-LIP pre-impact state from the current SSP state after t_remaining_s of SSP."""
        return propagate_ssp(x_now, self.lam, max(0.0, t_remaining_s))


# ---- slope H-LIP ---------------------------------------------------------------------------


def slope_from_depth(depth_m: float, step_size_m: float, min_step_m: float = 0.05) -> float:
    """theta = atan(-h / u): the slope of a downstep of depth h (> 0 down) over step size u.

    |u| is floored at min_step_m so that stepping in place does not produce a vertical slope.
    """
    u = max(abs(step_size_m), min_step_m)
    return math.atan2(-depth_m, u)


def slope_touchdown_height(z_stance_m: float, u_m: float, theta_rad: float) -> float:
    """Height where the swing foot lands on the slope: z_stance + u tan(theta) [m]."""
    return z_stance_m + u_m * math.tan(theta_rad)


def slope_com_height(z_stance_m: float, p_m: float, z0_m: float, theta_rad: float) -> float:
    """The slope H-LIP's CoM line z = z_stance + z0 + p tan(theta) [m]."""
    return z_stance_m + z0_m + p_m * math.tan(theta_rad)


def variable_height_lip_rhs(p: float, pdot: float, z_rel_m: float, zddot_mps2: float, g: float):
    """Point mass with leg force along the leg: pddot = p (g + zddot) / z_rel."""
    return pdot, p * (g + zddot_mps2) / z_rel_m


def integrate_variable_height(
    x0: np.ndarray,
    t_span_s: float,
    z_rel_of_t,
    n_steps: int = 40,
    g_mps2: float = GRAVITY_MPS2,
) -> np.ndarray:
    """RK4 of pddot = p (g + z_rel'') / z_rel over t_span_s, z_rel_of_t(t) -> (z, zdot, zddot).

    z_rel is the CoM height above the stance foot. With a constant z_rel = z0 this is the LIP.
    """
    p, v = float(x0[0]), float(x0[1])
    if t_span_s <= 0.0:
        return np.array([p, v])
    h = t_span_s / n_steps

    def f(t, p_, v_):
        z, _, zdd = z_rel_of_t(t)
        return variable_height_lip_rhs(p_, v_, z, zdd, g_mps2)

    t = 0.0
    for _ in range(n_steps):
        k1 = f(t, p, v)
        k2 = f(t + h / 2, p + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(t + h / 2, p + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(t + h, p + h * k3[0], v + h * k3[1])
        p += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t += h
    return np.array([p, v])


def known_disturbance(
    hlip: Hlip, x_pre: np.ndarray, u_m: float, z_rel_of_t, n_steps: int = 40
) -> np.ndarray:
    """w = x_{k+1} (variable-height pendulum) - (A x_k + B u_k), the model difference (Sec. III-B).

    The DSP keeps the velocity constant (as in the H-LIP); the SSP integrates the pendulum whose
    height above the stance foot follows z_rel_of_t (e.g. the human-derived z_com^d minus the
    lowered stance foot height on a downstep).
    """
    p, v = float(x_pre[0]), float(x_pre[1])
    x_post = np.array([p + v * hlip.t_dsp_s - u_m, v])
    x_next = integrate_variable_height(x_post, hlip.t_ssp_s, z_rel_of_t, n_steps, hlip.g_mps2)
    return x_next - hlip.step_map(x_pre, u_m)
