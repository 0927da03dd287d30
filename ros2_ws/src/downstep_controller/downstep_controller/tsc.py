"""The TSC QP of paper Sec. IV-B as matrices (no solver): outputs, exact elimination, constraints.

Paper problem, over (qdd, tau, F_h):
    min ||ydd_a - ydd_d - ydd_t||^2 (+ small regularisation)
    s.t. D qdd + C = J_h^T F_h + B tau                      (EOM)
         J_h qdd + Jdot_h qd = 0                            (holonomic)
         tau_min <= tau <= tau_max                          (torque limit)
         A_GRF F_GRF <= 0                                   (friction cone, pyramid)
         (1-c) F^d - dF <= S F_h <= (1+c) F^d + dF          (force embedding)
with ydd_a = J_y qdd + Jdot_y qd and ydd_t = -Kp (y_a - y_d) - Kd (yd_a - yd_d).

Elimination: with D > 0 and J_h of full row rank, (EOM) and (holonomic) together are the KKT
system [D -J_h^T; J_h 0][qdd; F_h] = [B tau - C; -Jdot_h qd], which has exactly one solution
for every tau:  F_h = f0 + F_tau tau,  qdd = a0 + A_tau tau  (Lambda = (J_h D^-1 J_h^T)^-1,
f0 = Lambda (J_h D^-1 C - Jdot_h qd), F_tau = -Lambda J_h D^-1 B,
qdd = D^-1 (B tau - C + J_h^T F_h)).
Substituting them leaves the same problem over tau alone (10 variables): same feasible set,
same cost. The QP is dense, with a fixed sparsity per number of stance feet.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np
from scipy.linalg import lapack

from downstep_controller.cassie_dynamics import CONTACT_ROWS_PER_FOOT, CassieDynamics
from downstep_controller.params import ControllerParams

EZ = np.array([0.0, 0.0, 1.0])
ROWS_PER_FOOT = 9  # constraint rows per stance foot (see contact_selection)
# Contact force components per foot, in CassieDynamics.contact_rows order.
F1_LINE, F1_LAT, F1_Z, F2_LAT, F2_Z = range(CONTACT_ROWS_PER_FOOT)


@dataclass
class Outputs:
    """Stacked task outputs: ydd_a = J qdd + jdot_qdot; command ydd_d + ydd_t."""

    labels: tuple  # (name, rows) per output group
    J: np.ndarray  # n_y x nv
    jdot_qdot: np.ndarray  # n_y
    y_err: np.ndarray  # y_a - y_d
    dy_err: np.ndarray  # yd_a - yd_d
    ydd_d: np.ndarray  # feed-forward desired acceleration
    kp: np.ndarray
    kd: np.ndarray
    w: np.ndarray  # weight of each row

    @property
    def names(self) -> list:
        """One name per row, e.g. 'pelvis_rot[0]', 'com_z'."""
        out = []
        for name, n in self.labels:
            out += [name] if n == 1 else [f'{name}[{i}]' for i in range(n)]
        return out

    @property
    def ydd_cmd(self) -> np.ndarray:
        """ydd_d + ydd_t with ydd_t = -Kp (y_a - y_d) - Kd (yd_a - yd_d)."""
        return self.ydd_d - self.kp * self.y_err - self.kd * self.dy_err


class OutputBuilder:
    """Accumulates output rows (name, J, Jdot*qdot, error, rate error, ydd_d, gains, weight)."""

    def __init__(self):
        self.rows = []

    def add(self, name, J, jdot_qdot, err, derr, ydd_d, kp, kd, w):
        J = np.atleast_2d(J)
        n = J.shape[0]

        def vec(x):
            if isinstance(x, float | int):
                return [float(x)] * n
            return x

        self.rows.append(
            (name, J, vec(jdot_qdot), vec(err), vec(derr), vec(ydd_d), vec(kp), vec(kd), vec(w))
        )

    def build(self) -> Outputs:
        labels = tuple((r[0], r[1].shape[0]) for r in self.rows)
        cols = list(zip(*[r[1:] for r in self.rows], strict=True))
        J = np.vstack(cols[0])
        rest = [np.concatenate(c, dtype=float) for c in cols[1:]]
        return Outputs(labels, J, *rest)


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rot_z(yaw) @ Ry @ Rx


def rotation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """World-frame rotation error e with R = exp([e]x) R_d (small-angle: vee of skew part)."""
    E = R @ R_d.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def wrap_angle(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def pelvis_outputs(out: OutputBuilder, dyn: CassieDynamics, ref, p: ControllerParams) -> None:
    """Pelvis roll, pitch (alpha, beta) and yaw, in the heading frame.

    The paper's stance hip yaw gamma_st is realised as the pelvis yaw towards the heading (the
    stance hip yaw is the joint that turns the pelvis over the stance foot); this keeps the
    heading in the world instead of only relative to the stance foot.
    """
    R, J_rot, alpha_bias = dyn.body_rotation(dyn.idx.pelvis_body)
    w = dyn.body_angular_velocity(dyn.idx.pelvis_body)
    R_d = rpy_to_matrix(ref.pelvis_roll, ref.pelvis_pitch, ref.heading)
    H = rot_z(ref.heading).T
    out.add(
        'pelvis_rot',
        H @ J_rot,
        H @ alpha_bias,
        H @ rotation_error(R, R_d),
        H @ w,
        0.0,
        p.kp_pelvis_rot,
        p.kd_pelvis_rot,
        p.w_pelvis_rot,
    )


def com_outputs(
    out: OutputBuilder,
    dyn: CassieDynamics,
    ref,
    p: ControllerParams,
    xy_target: np.ndarray | None,
    constant_xy_velocity: bool = False,
) -> None:
    """z_com (always); the horizontal CoM (STAND only, when xy_target is given); in DSP
    (constant_xy_velocity) a zero horizontal CoM acceleration, the H-LIP's DSP model (Sec. III-B,
    "in DSP, we assume a constant horizontal CoM velocity")."""
    p_com, v_com, J, jd = dyn.com()
    if xy_target is not None:
        out.add(
            'com_xy',
            J[:2],
            jd[:2],
            p_com[:2] - xy_target,
            v_com[:2],
            0.0,
            p.kp_com_xy,
            p.kd_com_xy,
            p.w_com_xy,
        )
    elif constant_xy_velocity and p.w_dsp_com_acc > 0.0:
        out.add('com_xy_acc', J[:2], jd[:2], 0.0, 0.0, 0.0, 0.0, 0.0, p.w_dsp_com_acc)
    out.add(
        'com_z',
        J[2],
        jd[2],
        p_com[2] - ref.z_com,
        v_com[2] - ref.dz_com,
        ref.ddz_com,
        p.kp_com_z,
        p.kd_com_z,
        p.w_com_z,
    )


def swing_outputs(
    out: OutputBuilder, dyn: CassieDynamics, ref, swing_side: str, p: ControllerParams
) -> None:
    """Swing foot x, y, z (capsule centre), pitch alpha_sw and yaw gamma_sw (towards heading)."""
    b = dyn.foot_body[swing_side]
    k = dyn.foot_center_kinematics(swing_side)
    v = k.J @ dyn.data.qvel
    out.add(
        'swing_pos',
        k.J,
        k.Jdot_qdot,
        k.p_in_world - ref.p_swing,
        v - ref.v_swing,
        ref.a_swing,
        p.kp_swing_pos,
        p.kd_swing_pos,
        p.w_swing_pos,
    )
    _, J_rot, alpha_bias = dyn.body_rotation(b)
    w = dyn.body_angular_velocity(b)
    _, _, line = dyn.foot_frame(swing_side)
    t, _ = dyn.ground_axes(line)
    # pitch of the foot line above the horizontal: theta_dot = (t x e_z) . omega
    a_pitch = np.array([t[1], -t[0], 0.0])  # t x e_z
    pitch = np.arctan2(line[2], np.hypot(line[0], line[1]))
    out.add(
        'swing_pitch',
        a_pitch @ J_rot,
        a_pitch @ alpha_bias,
        pitch - ref.swing_foot_pitch,
        a_pitch @ w,
        0.0,
        p.kp_swing_rot,
        p.kd_swing_rot,
        p.w_swing_rot,
    )
    yaw = np.arctan2(line[1], line[0])
    out.add(
        'swing_yaw',
        J_rot[2],
        alpha_bias[2],
        wrap_angle(yaw - ref.heading),
        w[2],
        0.0,
        p.kp_swing_rot,
        p.kd_swing_rot,
        p.w_swing_rot,
    )


@functools.lru_cache(maxsize=4)
def _cop_selection(n_feet: int) -> np.ndarray:
    """Rows giving f1_z - f2_z per foot from the contact forces."""
    Dz = np.zeros((n_feet, CONTACT_ROWS_PER_FOOT * n_feet))
    for k in range(n_feet):
        Dz[k, CONTACT_ROWS_PER_FOOT * k + F1_Z] = 1.0
        Dz[k, CONTACT_ROWS_PER_FOOT * k + F2_Z] = -1.0
    Dz.setflags(write=False)
    return Dz


_EYE = {10: np.eye(10)}


@functools.lru_cache(maxsize=8)
def _constraint_template(n_feet: int, mu: float, fz_min: float):
    """(S_c, lower, upper) of the contact rows before the band and the offset S_c f0."""
    S = _contact_selection_cached(n_feet, mu)
    lo = np.tile(np.r_[fz_min, fz_min, [-np.inf] * 6, -np.inf], n_feet)
    hi = np.tile(np.r_[np.inf, np.inf, [0.0] * 6, np.inf], n_feet)
    lo.setflags(write=False)
    hi.setflags(write=False)
    return S, lo, hi


@functools.lru_cache(maxsize=8)
def _contact_selection_cached(n_feet: int, mu: float) -> np.ndarray:
    S = contact_selection(n_feet, mu)
    S.setflags(write=False)
    return S


def contact_selection(n_feet: int, mu: float) -> np.ndarray:
    """Rows S_c (9 per foot) so that S_c F_contact gives, per foot:

    0: f1_z, 1: f2_z (>= fz_min); 2, 3: +-f1_line - mu (f1_z + f2_z) (<= 0);
    4, 5: +-f1_lat - mu f1_z; 6, 7: +-f2_lat - mu f2_z (<= 0, pyramid per point);
    8: f1_z + f2_z (the vertical GRF S F_h of the force embedding).
    """
    nc = CONTACT_ROWS_PER_FOOT
    S = np.zeros((ROWS_PER_FOOT * n_feet, nc * n_feet))
    for k in range(n_feet):
        r, c = ROWS_PER_FOOT * k, nc * k
        S[r + 0, c + F1_Z] = 1.0
        S[r + 1, c + F2_Z] = 1.0
        for i, sgn in enumerate((1.0, -1.0)):
            S[r + 2 + i, c + F1_LINE] = sgn
            S[r + 2 + i, [c + F1_Z, c + F2_Z]] = -mu
            S[r + 4 + i, c + F1_LAT] = sgn
            S[r + 4 + i, c + F1_Z] = -mu
            S[r + 6 + i, c + F2_LAT] = sgn
            S[r + 6 + i, c + F2_Z] = -mu
        S[r + 8, [c + F1_Z, c + F2_Z]] = 1.0
    return S


def grf_band(f_d: float, p: ControllerParams) -> tuple[float, float]:
    """Bounds of the vertical-GRF embedding for one foot; (-inf, inf) when off or F^d is NaN.

    (1-c) F^d - dF <= S F_h <= (1+c) F^d + dF. The paper prints dF with both signs; dF widens
    the band here, as its text requires ("the permissible set at the boundary of DSP is
    nontrivial": with F^d = 0 a narrowing dF would leave an empty set).
    """
    if not p.grf_band_enabled or not np.isfinite(f_d):
        return -np.inf, np.inf
    return (1.0 - p.grf_c) * f_d - p.grf_delta_f, (1.0 + p.grf_c) * f_d + p.grf_delta_f


@dataclass
class QPMatrices:
    """min 1/2 x^T P x + q^T x  s.t.  lb <= A x <= ub, with x = tau, plus the maps back."""

    P: np.ndarray  # 10 x 10, symmetric
    q: np.ndarray
    A: np.ndarray  # (10 + 9 n_feet) x 10
    lb: np.ndarray
    ub: np.ndarray
    a0: np.ndarray  # qdd = a0 + A_tau tau
    A_tau: np.ndarray
    f0: np.ndarray  # F_h = f0 + F_tau tau (internal rows first, then 5 per stance foot)
    F_tau: np.ndarray
    n_internal: int  # chain + spring rows at the start of F_h
    G: np.ndarray  # ydd_a = G tau + h
    h: np.ndarray
    outputs: Outputs
    stance_sides: tuple
    grf_bounds: np.ndarray  # n_feet x 2, band per stance foot [N]

    def contact_forces(self, tau: np.ndarray) -> np.ndarray:
        """Contact part of F_h for a torque (n_feet x 5, CassieDynamics.contact_rows order)."""
        F = self.f0 + self.F_tau @ tau
        return F[self.n_internal :].reshape(-1, CONTACT_ROWS_PER_FOOT)


def contact_stabilisation(
    dyn: CassieDynamics, J: np.ndarray, n_int: int, stance_sides: tuple, p: ControllerParams
) -> np.ndarray:
    """Right-hand side b of the stance rows: J_c qdd + Jdot_c qd = b (zero rows elsewhere).

    b = -Kd_c (J_c qd) - Kp_c e, with e on the two vertical rows of a foot = each point's height
    minus the foot's mean (the foot is driven flat). A rigid model alone keeps whatever contact
    velocity and tilt the foot has; in the simulator a foot that starts to roll then rolls on
    (the QP still counts on the lifted toe). With Kp_c = Kd_c = 0 this is the paper's constraint.
    The closed chains get no such term (QP-facts pitfall 3).
    """
    b = np.zeros(J.shape[0])
    if p.kd_contact == 0.0 and p.kp_contact == 0.0:
        return b
    qd = dyn.data.qvel
    for k, side in enumerate(stance_sides):
        r = n_int + CONTACT_ROWS_PER_FOOT * k
        rows = slice(r, r + CONTACT_ROWS_PER_FOOT)
        b[rows] = -p.kd_contact * (J[rows] @ qd)
        p1, p2, _ = dyn.foot_frame(side)
        dz = 0.5 * (p1[2] - p2[2])
        b[r + F1_Z] -= p.kp_contact * dz
        b[r + F2_Z] += p.kp_contact * dz
    return b


def formulate(
    dyn: CassieDynamics,
    outputs: Outputs,
    stance_sides: tuple,
    grf_desired,
    p: ControllerParams,
    w_tau_extra: dict | None = None,
    w_cop: float | None = None,
) -> QPMatrices:
    """The QP matrices over tau for the state loaded in `dyn` (call dyn.update first).

    grf_desired: F^d per stance side (N; NaN = no band on that foot).
    w_tau_extra: {actuator index: weight} added to the torque regularisation.
    w_cop: weight of the CoP centring (default p.w_cop).
    """
    C, act = dyn.C, dyn.idx.actuated_dof
    J, jd, n_int = dyn.holonomic(stance_sides)
    nh, nu = J.shape[0], len(act)
    # Rows of D^-1 [J^T | B | C] from MuJoCo's sparse factorisation of D (mj_solveM).
    Y = np.empty((nh + nu + 1, dyn.nv))
    Y[:nh] = J
    Y[nh : nh + nu] = dyn.B.T
    Y[-1] = C
    X = np.empty_like(Y)
    dyn.solve_mass(X, Y)
    JDinv = X[:nh]  # J D^-1 (D symmetric)
    DC = X[-1]
    Linv = JDinv @ J.T  # J D^-1 J^T
    # F_h = [F_tau | f0] [tau; 1]: columns of -J D^-1 B, then J D^-1 C - Jdot qd + b
    rhs = np.empty((nh, nu + 1))
    rhs[:, :nu] = -JDinv[:, act]
    rhs[:, nu] = J @ DC - jd + contact_stabilisation(dyn, J, n_int, stance_sides, p)
    _, x, info = lapack.dposv(Linv, rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f'holonomic constraints rank deficient (dposv info {info})')
    # qdd = [A_tau | a0] [tau; 1] = D^-1 [B | -C] + D^-1 J^T F_h
    Xa = X[nh:].T.copy()
    Xa[:, nu] *= -1.0
    Aa = Xa + JDinv.T @ x
    F_tau, f0 = x[:, :nu], x[:, nu]
    A_tau, a0 = Aa[:, :nu], Aa[:, nu]

    # cost: ||W^1/2 (G tau + h - ydd_cmd)||^2 + w_tau ||tau||^2 + w_f ||F_contact||^2
    #       + w_cop sum_feet (f1_z - f2_z)^2 (CoP centring: keeps each foot's CoP off its ends),
    # stacked as one least-squares ||Z [tau; 1]||^2: P = 2 Z_tau^T Z_tau, q = 2 Z_tau^T z_1
    GH = outputs.J @ Aa  # [G | h - Jdot_y qd]
    GH[:, nu] += outputs.jdot_qdot
    G, h = GH[:, :nu], GH[:, nu].copy()
    xc = x[n_int:]
    n_feet = len(stance_sides)
    w_cop = p.w_cop if w_cop is None else w_cop
    sw = np.sqrt(outputs.w)
    Zo = GH * sw[:, None]
    Zo[:, nu] -= outputs.ydd_cmd * sw
    Z = np.concatenate(
        [Zo, math.sqrt(p.w_force) * xc, math.sqrt(w_cop) * (_cop_selection(n_feet) @ xc)]
    )
    M = Z[:, :nu].T @ Z
    M *= 2.0
    P, q = np.ascontiguousarray(M[:, :nu]), M[:, nu].copy()
    P.flat[:: nu + 1] += 2.0 * p.w_torque
    for i, w in (w_tau_extra or {}).items():
        P[i, i] += 2.0 * w

    # constraints: torque box, then 9 contact rows per stance foot
    Sc, lo0, hi0 = _constraint_template(n_feet, float(p.mu), float(p.fz_min))
    Sx = Sc @ xc
    A = np.empty((nu + Sc.shape[0], nu))
    A[:nu] = _EYE[nu] if nu in _EYE else np.eye(nu)
    A[nu:] = Sx[:, :nu]
    s0 = Sx[:, nu]
    lo, hi = lo0.copy(), hi0.copy()
    bounds = np.zeros((n_feet, 2))
    for k in range(n_feet):
        bounds[k] = grf_band(grf_desired[k], p)
        lo[ROWS_PER_FOOT * k + 8], hi[ROWS_PER_FOOT * k + 8] = bounds[k]
    tau_max = dyn.idx.torque_limit
    lb = np.concatenate([-tau_max, lo - s0])
    ub = np.concatenate([tau_max, hi - s0])
    return QPMatrices(
        P, q, A, lb, ub, a0, A_tau, f0, F_tau, n_int, G, h, outputs, tuple(stance_sides), bounds
    )
