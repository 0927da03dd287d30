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
    """Accumulates output rows (name, J, Jdot*qdot, error, rate error, ydd_d, gains, weight).

    Each group is stored as its J rows and one 7 x n block (jdot_qdot, err, derr, ydd_d, kp, kd,
    w; scalars broadcast), so `build` stacks with two numpy calls.
    """

    def __init__(self):
        self.labels = []
        self.Js = []
        self.blocks = []

    def add(self, name, J, jdot_qdot, err, derr, ydd_d, kp, kd, w):
        if J.ndim == 1:
            J = J[None]
        n = J.shape[0]
        self.labels.append((name, n))
        self.Js.append(J)
        if n == 1:
            blk = np.array([jdot_qdot, err, derr, ydd_d, kp, kd, w], dtype=float)[:, None]
        else:
            blk = np.empty((7, n))
            blk[0], blk[1], blk[2], blk[3], blk[4], blk[5], blk[6] = (
                jdot_qdot,
                err,
                derr,
                ydd_d,
                kp,
                kd,
                w,
            )
        self.blocks.append(blk)

    def build(self) -> Outputs:
        J = np.concatenate(self.Js)
        t = np.concatenate(self.blocks, axis=1)
        return Outputs(tuple(self.labels), J, t[0], t[1], t[2], t[3], t[4], t[5], t[6])


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return np.array(_rpy_rows(roll, pitch, yaw))


def _rpy_rows(roll: float, pitch: float, yaw: float) -> list:
    """Rows of Rz(yaw) Ry(pitch) Rx(roll) as Python floats."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def rotation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """World-frame rotation error e with R = exp([e]x) R_d (small-angle: vee of skew part)."""
    E = R @ R_d.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _rotation_error_rows(R: list, Rd: list) -> tuple:
    """rotation_error on nested lists (3 x 3 Python floats): vee of the skew part of R R_d^T."""

    def e(i, j):
        a, b = R[i], Rd[j]
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    return (0.5 * (e(2, 1) - e(1, 2)), 0.5 * (e(0, 2) - e(2, 0)), 0.5 * (e(1, 0) - e(0, 1)))


def wrap_angle(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def pelvis_outputs(out: OutputBuilder, dyn: CassieDynamics, ref, p: ControllerParams) -> None:
    """Pelvis roll, pitch (alpha, beta) and yaw, in the heading frame.

    The paper's stance hip yaw gamma_st is realised as the pelvis yaw towards the heading (the
    stance hip yaw is the joint that turns the pelvis over the stance foot); this keeps the
    heading in the world instead of only relative to the stance foot.
    Error: H e with e = vee(R R_d^T) (rotation_error), H = Rz(heading)^T; rate H omega.
    """
    body, d = dyn.idx.pelvis_body, dyn.data
    J_rot = dyn.rotation_jacobian(body)
    R = d.xmat[body].tolist()
    ex, ey, ez = _rotation_error_rows(
        [R[0:3], R[3:6], R[6:9]], _rpy_rows(ref.pelvis_roll, ref.pelvis_pitch, ref.heading)
    )
    c, s = math.cos(ref.heading), math.sin(ref.heading)
    ax, ay, az = d.cacc[body, :3].tolist()  # Jdot_rot qd (qacc = 0 pass)
    wx, wy, wz = d.cvel[body, :3].tolist()
    H = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    out.add(
        'pelvis_rot',
        H @ J_rot,
        (c * ax + s * ay, c * ay - s * ax, az),
        (c * ex + s * ey, c * ey - s * ex, ez),
        (c * wx + s * wy, c * wy - s * wx, wz),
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
    """Swing foot x, y, z (capsule centre), pitch alpha_sw and yaw gamma_sw (towards heading).

    Pitch of the foot line above the horizontal, rate (t x e_z) . omega with t the foot line's
    horizontal direction; yaw = atan2 of the foot line, rate omega_z.
    """
    b = dyn.foot_body[swing_side]
    k = dyn.foot_center_kinematics(swing_side)
    out.add(
        'swing_pos',
        k.J,
        k.Jdot_qdot,
        k.p_in_world - ref.p_swing,
        k.J @ dyn.data.qvel - ref.v_swing,
        ref.a_swing,
        p.kp_swing_pos,
        p.kd_swing_pos,
        p.w_swing_pos,
    )
    J_rot = dyn.rotation_jacobian(b)
    wx, wy, wz = dyn.data.cvel[b, :3].tolist()
    ax, ay, az = dyn.data.cacc[b, :3].tolist()  # Jdot_rot qd (qacc = 0 pass)
    lx, ly, lz = dyn.foot_line(swing_side)
    h = math.hypot(lx, ly)
    tx, ty = lx / h, ly / h
    # pitch of the foot line above the horizontal: rate (t x e_z) . omega, t x e_z = (ty, -tx, 0)
    pitch = math.atan2(lz, h)
    J_pitch = ty * J_rot[0]
    J_pitch -= tx * J_rot[1]
    out.add(
        'swing_pitch',
        J_pitch,
        ty * ax - tx * ay,
        pitch - ref.swing_foot_pitch,
        ty * wx - tx * wy,
        0.0,
        p.kp_swing_rot,
        p.kd_swing_rot,
        p.w_swing_rot,
    )
    yaw = math.atan2(ly, lx)
    out.add(
        'swing_yaw',
        J_rot[2],
        az,
        wrap_angle(yaw - ref.heading),
        wz,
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
    nontrivial": with F^d = 0 a narrowing dF would leave an empty set). F^d < 0 (a reference
    whose Hermite interpolation undershoots) counts as 0: below -dF / c the band would be empty
    (lower > upper) and OSQP refuses the data.
    """
    if not p.grf_band_enabled or not np.isfinite(f_d):
        return -np.inf, np.inf
    f_d = max(float(f_d), 0.0)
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
    outputs: Outputs | None  # None from the compiled backend (CompiledFormulation.outputs)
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
    The closed chains get no such term.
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


def _elimination(dyn: CassieDynamics, kd_c: float, kp_c: float):
    """State terms of the elimination for the rows of both feet (dyn.J_h_all), once per state.

    Returns (J D^-1, Linv = J D^-1 J^T, rhs = [-J D^-1 B | J D^-1 C - Jdot qd + b],
    Xa = D^-1 [B | -C]); a plan takes the rows (and columns of Linv) of its stance feet.
    b is the contact stabilisation (contact_stabilisation) of each foot's rows.
    """
    return dyn.cached(('elimination', kd_c, kp_c), lambda: _elimination_terms(dyn, kd_c, kp_c))


def _elimination_terms(dyn: CassieDynamics, kd_c: float, kp_c: float):
    JX, XB, XC = dyn.mass_solves()  # J D^-1 (D symmetric), (D^-1 B)^T, D^-1 C
    J, nu = dyn.J_h_all, XB.shape[0]
    L = JX @ J.T
    rhs = np.empty((J.shape[0], nu + 1))
    np.matmul(JX, dyn.B_neg, out=rhs[:, :nu])  # -J D^-1 B (exact: B has unit columns)
    np.matmul(J, XC, out=rhs[:, nu])
    rhs[:, nu] -= dyn.jd_h_all
    if kd_c != 0.0 or kp_c != 0.0:
        n_int = dyn.n_internal
        rhs[n_int:, nu] -= kd_c * (J[n_int:] @ dyn.data.qvel)
        zs = dyn.pt_p[:, 2].take(dyn.toe_heel_points).tolist()
        for k, (z1, z2) in enumerate(zs):
            dz = kp_c * (0.5 * (z1 - z2))
            r = n_int + CONTACT_ROWS_PER_FOOT * k
            rhs[r + F1_Z, nu] -= dz
            rhs[r + F2_Z, nu] += dz
    Xa = np.empty((dyn.nv, nu + 1))
    Xa[:, :nu] = XB.T
    np.negative(XC, out=Xa[:, nu])
    return JX, L, rhs, Xa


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
    JX_all, L_all, rhs_all, Xa = _elimination(dyn, float(p.kd_contact), float(p.kp_contact))
    sel = dyn.holonomic_rows(stance_sides)
    n_int = dyn.n_internal
    nu = Xa.shape[1] - 1
    # F_h = [F_tau | f0] [tau; 1] solves Linv F_h = rhs (Lambda = Linv^-1, the Schur complement)
    if isinstance(sel, slice):
        L, rhs, JX = L_all[sel, sel], rhs_all[sel], JX_all[sel]
    else:
        L = L_all.take(sel, 0).take(sel, 1)
        rhs, JX = rhs_all.take(sel, 0), JX_all.take(sel, 0)
    _, x, info = lapack.dposv(L, rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f'holonomic constraints rank deficient (dposv info {info})')
    # qdd = [A_tau | a0] [tau; 1] = D^-1 [B | -C] + D^-1 J^T F_h
    Aa = JX.T @ x
    Aa += Xa
    F_tau, f0 = x[:, :nu], x[:, nu]
    A_tau, a0 = Aa[:, :nu], Aa[:, nu]

    # cost: ||W^1/2 (G tau + h - ydd_cmd)||^2 + w_tau ||tau||^2 + w_f ||F_contact||^2
    #       + w_cop sum_feet (f1_z - f2_z)^2 (CoP centring: keeps each foot's CoP off its ends),
    # stacked as one least-squares ||Z [tau; 1]||^2: P = 2 Z_tau^T Z_tau, q = 2 Z_tau^T z_1
    GH = outputs.J @ Aa  # [G | J_y a0]; h = J_y a0 + Jdot_y qd
    G, h = GH[:, :nu], GH[:, nu] + outputs.jdot_qdot
    xc = x[n_int:]
    n_feet = len(stance_sides)
    w_cop = p.w_cop if w_cop is None else w_cop
    ny, nc = GH.shape[0], xc.shape[0]
    sw = np.sqrt(outputs.w)
    Z = np.empty((ny + nc + n_feet, nu + 1))
    np.multiply(GH, sw[:, None], out=Z[:ny])
    Z[:ny, nu] += (outputs.jdot_qdot - outputs.ydd_cmd) * sw
    np.multiply(xc, math.sqrt(p.w_force), out=Z[ny : ny + nc])
    np.subtract(xc[F1_Z::CONTACT_ROWS_PER_FOOT], xc[F2_Z::CONTACT_ROWS_PER_FOOT], out=Z[ny + nc :])
    Z[ny + nc :] *= math.sqrt(w_cop)
    M = Z[:, :nu].T @ Z
    M *= 2.0
    P, q = M[:, :nu].copy(), M[:, nu].copy()
    P.ravel()[:: nu + 1] += 2.0 * p.w_torque  # P is a fresh C-contiguous copy
    for i, w in (w_tau_extra or {}).items():
        P[i, i] += 2.0 * w

    # constraints: torque box, then 9 contact rows per stance foot (A column-major for OSQP)
    Sc, lo0, hi0 = _constraint_template(n_feet, float(p.mu), float(p.fz_min))
    Sx = Sc @ xc
    m = nu + Sc.shape[0]
    A = np.empty((m, nu), order='F')
    A[:nu] = _EYE[nu] if nu in _EYE else np.eye(nu)
    A[nu:] = Sx[:, :nu]
    s0 = Sx[:, nu]
    tau_max = dyn.idx.torque_limit
    lb, ub = np.empty(m), np.empty(m)
    np.negative(tau_max, out=lb[:nu])
    ub[:nu] = tau_max
    np.subtract(lo0, s0, out=lb[nu:])
    np.subtract(hi0, s0, out=ub[nu:])
    # the band rows (row 8 of each foot): (1-c) F^d - dF <= S F_h <= (1+c) F^d + dF
    band = [grf_band(grf_desired[k], p) for k in range(n_feet)]
    s_band = s0[8::ROWS_PER_FOOT].tolist()
    lb[nu + 8 :: ROWS_PER_FOOT] = [lo - s for (lo, _), s in zip(band, s_band, strict=True)]
    ub[nu + 8 :: ROWS_PER_FOOT] = [hi - s for (_, hi), s in zip(band, s_band, strict=True)]
    bounds = np.array(band, dtype=float).reshape(n_feet, 2)
    return QPMatrices(
        P, q, A, lb, ub, a0, A_tau, f0, F_tau, n_int, G, h, outputs, tuple(stance_sides), bounds
    )
