"""The TSC QP the plain, slow way (MuJoCo Jacobian calls, dense KKT): the fast path's reference.

Same problem as downstep_controller.tsc (see its docstring and the package README), computed
without any of the fast path's machinery: every Jacobian from its own MuJoCo call (mj_jac,
mj_jacBody, mj_jacSubtreeCom), every Jdot*qdot from mj_jacDot (the CoM's as the mass-weighted
sum over the bodies), every point from geom_xpos, every row of J_h and of the outputs written
out one by one, and (qdd, F_h) as affine functions of tau from the full KKT system
[D -J_h^T; J_h 0] [qdd; F_h] = [B tau - C; b - Jdot_h qd] with the dense D (mj_fullM).
Only the names of the bodies, points and constraints are taken from CassieDynamics.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from cassie_description.constants import SIDES
from downstep_controller import tsc
from downstep_controller.cassie_dynamics import CassieDynamics
from downstep_controller.params import ControllerParams
import mujoco
import numpy as np


@dataclass
class ReferenceQP:
    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    J_h: np.ndarray
    jd_h: np.ndarray


class ReferenceModel:
    """Jacobians and biases of a state, each from its own MuJoCo call."""

    def __init__(self, dyn: CassieDynamics, qpos: np.ndarray, qvel: np.ndarray):
        self.dyn, m = dyn, dyn.model
        self.m, self.d = m, mujoco.MjData(m)
        d = self.d
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, d)  # no contacts matter: only kinematics, M, bias are used
        self.nv = m.nv
        self.D = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, self.D)
        self.C = d.qfrc_bias - d.qfrc_passive

    def point(self, body: int, p: np.ndarray):
        J, Jd = np.zeros((3, self.nv)), np.zeros((3, self.nv))
        mujoco.mj_jac(self.m, self.d, J, None, p, body)
        mujoco.mj_jacDot(self.m, self.d, Jd, None, p, body)
        return J, Jd @ self.d.qvel

    def rotation(self, body: int):
        J, Jd = np.zeros((3, self.nv)), np.zeros((3, self.nv))
        mujoco.mj_jacBody(self.m, self.d, None, J, body)
        mujoco.mj_jacDot(self.m, self.d, None, Jd, self.d.xpos[body], body)
        return self.d.xmat[body].reshape(3, 3).copy(), J, Jd @ self.d.qvel

    def com(self):
        m, d = self.m, self.d
        root = self.dyn.idx.pelvis_body
        J = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(m, d, J, root)
        jd = np.zeros(3)
        for b in range(1, m.nbody):
            jd += m.body_mass[b] * self.point(b, d.xipos[b])[1]
        return d.subtree_com[root].copy(), J @ d.qvel, J, jd / np.sum(m.body_mass[1:])

    def foot_points(self, side: str):
        """(toe, heel, centre) in world: the capsule ends minus the radius along z, the centre."""
        g = self.dyn.idx.foot_geom[side]
        radius, half = self.m.geom_size[g, 0], self.m.geom_size[g, 1]
        c = self.d.geom_xpos[g].copy()
        axis = self.d.geom_xmat[g].reshape(3, 3)[:, 2]
        down = np.array([0.0, 0.0, radius])
        return c + half * axis - down, c - half * axis - down, c

    def holonomic(self, stance: tuple):
        """Rows: per leg (CLOSED_CHAINS order) the connects, planar loop along the tarsus x, y;
        one row per spring; per stance foot 5 rows (toe line, lateral, z; heel lateral, z)."""
        dyn, d = self.dyn, self.d
        Js, jds = [], []
        for side in SIDES:
            for b1, a1, b2, a2, name in dyn.connects[side]:
                p1 = d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ a1
                p2 = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ a2
                (J1, j1), (J2, j2) = self.point(b1, p1), self.point(b2, p2)
                Jk, jk = J1 - J2, j1 - j2
                if 'plantar' in name:
                    R = d.xmat[dyn.tarsus_body[side]].reshape(3, 3)
                    for i in range(2):
                        Js.append(R[:, i] @ Jk)
                        jds.append(R[:, i] @ jk)
                else:
                    Js += list(Jk)
                    jds += list(jk)
        for dof in dyn.idx.spring_dof:
            row = np.zeros(self.nv)
            row[dof] = 1.0
            Js.append(row)
            jds.append(0.0)
        n_int = len(Js)
        for side in stance:
            toe, heel, _ = self.foot_points(side)
            b = dyn.foot_body[side]
            (Jt, jt), (Jh, jh) = self.point(b, toe), self.point(b, heel)
            line = toe - heel
            t = np.array([line[0], line[1], 0.0]) / math.hypot(line[0], line[1])
            n = np.array([-t[1], t[0], 0.0])
            Js += [t @ Jt, n @ Jt, Jt[2], n @ Jh, Jh[2]]
            jds += [t @ jt, n @ jt, jt[2], n @ jh, jh[2]]
        return np.array(Js), np.array(jds), n_int


def reference_qp(
    dyn: CassieDynamics,
    qpos: np.ndarray,
    qvel: np.ndarray,
    ref,
    domain: str,
    stance: tuple,
    swing: str | None,
    p: ControllerParams,
    xy_target: np.ndarray | None,
    w_tau_extra: dict | None = None,
    w_cop: float | None = None,
) -> ReferenceQP:
    """The QP over tau (P, q, A, lb, ub as tsc.formulate returns them) for one state and plan."""
    mdl = ReferenceModel(dyn, qpos, qvel)
    qd = mdl.d.qvel
    rows = []  # (J, jdot_qdot, err, derr, ydd_d, kp, kd, w) per output row

    # pelvis orientation in the heading frame
    R, Jr, ar = mdl.rotation(dyn.idx.pelvis_body)
    c, s = math.cos(ref.heading), math.sin(ref.heading)
    H = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    E = R @ tsc.rpy_to_matrix(ref.pelvis_roll, ref.pelvis_pitch, ref.heading).T
    e = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    for i in range(3):
        rows.append(
            ((H @ Jr)[i], (H @ ar)[i], (H @ e)[i], (H @ Jr @ qd)[i], 0.0)
            + (p.kp_pelvis_rot, p.kd_pelvis_rot, p.w_pelvis_rot)
        )
    # centre of mass
    pc, vc, Jc, jc = mdl.com()
    if xy_target is not None:
        for i in range(2):
            rows.append(
                (Jc[i], jc[i], pc[i] - xy_target[i], vc[i], 0.0)
                + (p.kp_com_xy, p.kd_com_xy, p.w_com_xy)
            )
    elif domain == 'DSP' and p.w_dsp_com_acc > 0.0:
        for i in range(2):
            rows.append((Jc[i], jc[i], 0.0, 0.0, 0.0, 0.0, 0.0, p.w_dsp_com_acc))
    rows.append(
        (Jc[2], jc[2], pc[2] - ref.z_com, vc[2] - ref.dz_com, ref.ddz_com)
        + (p.kp_com_z, p.kd_com_z, p.w_com_z)
    )
    # swing foot
    if swing is not None:
        toe, heel, centre = mdl.foot_points(swing)
        b = dyn.foot_body[swing]
        Jp, jp = mdl.point(b, centre)
        for i in range(3):
            rows.append(
                (Jp[i], jp[i], centre[i] - ref.p_swing[i], (Jp @ qd)[i] - ref.v_swing[i])
                + (ref.a_swing[i], p.kp_swing_pos, p.kd_swing_pos, p.w_swing_pos)
            )
        _, Jr, ar = mdl.rotation(b)
        line = toe - heel
        h = math.hypot(line[0], line[1])
        a_pitch = np.array([line[1] / h, -line[0] / h, 0.0])  # t x e_z
        gains = (p.kp_swing_rot, p.kd_swing_rot, p.w_swing_rot)
        pitch = math.atan2(line[2], h)
        rows.append(
            (a_pitch @ Jr, a_pitch @ ar, pitch - ref.swing_foot_pitch, a_pitch @ Jr @ qd, 0.0)
            + gains
        )
        yaw_err = tsc.wrap_angle(math.atan2(line[1], line[0]) - ref.heading)
        rows.append((Jr[2], ar[2], yaw_err, Jr[2] @ qd, 0.0) + gains)
    Jy = np.array([r[0] for r in rows])
    jdy, err, derr, yddd, kp, kd, w = (np.array([r[i] for r in rows]) for i in range(1, 8))
    ydd_cmd = yddd - kp * err - kd * derr

    # (qdd, F_h) = affine in tau from the full KKT system
    J, jd, n_int = mdl.holonomic(stance)
    b = np.zeros(len(jd))
    for k, side in enumerate(stance):
        r = n_int + 5 * k
        b[r : r + 5] = -p.kd_contact * (J[r : r + 5] @ qd)
        toe, heel, _ = mdl.foot_points(side)
        dz = 0.5 * (toe[2] - heel[2])
        b[r + 2] -= p.kp_contact * dz
        b[r + 4] += p.kp_contact * dz
    nv, nh, nu = mdl.nv, J.shape[0], dyn.B.shape[1]
    K = np.block([[mdl.D, -J.T], [J, np.zeros((nh, nh))]])
    rhs = np.zeros((nv + nh, nu + 1))
    rhs[:nv, :nu], rhs[:nv, nu] = dyn.B, -mdl.C
    rhs[nv:, nu] = b - jd
    sol = np.linalg.solve(K, rhs)
    Aa, Fa = sol[:nv], sol[nv:]  # qdd = Aa [tau; 1], F_h = Fa [tau; 1]
    Fc = Fa[n_int:]

    # cost terms, each as a linear function of [tau; 1], then P = 2 sum Z_tau^T Z
    Zs = [np.sqrt(w)[:, None] * (Jy @ Aa + np.c_[np.zeros((len(w), nu)), jdy - ydd_cmd])]
    Zs.append(math.sqrt(p.w_force) * Fc)
    w_cop = p.w_cop if w_cop is None else w_cop
    cop = [Fc[5 * k + 2] - Fc[5 * k + 4] for k in range(len(stance))]  # f_toe,z - f_heel,z
    Zs.append(math.sqrt(w_cop) * np.array(cop))
    Z = np.concatenate(Zs)
    P = 2.0 * Z[:, :nu].T @ Z[:, :nu] + 2.0 * p.w_torque * np.eye(nu)
    for i, wi in (w_tau_extra or {}).items():
        P[i, i] += 2.0 * wi
    q = 2.0 * Z[:, :nu].T @ Z[:, nu]

    # constraints: torque box; per foot fz >= fz_min at both points, pyramid, band
    A_rows, lb, ub = list(np.eye(nu)), list(-dyn.idx.torque_limit), list(dyn.idx.torque_limit)
    for k in range(len(stance)):
        f1l, f1t, f1z, f2t, f2z = Fc[5 * k : 5 * k + 5]
        lo_band, hi_band = tsc.grf_band(ref.grf_z[0 if stance[k] == 'left' else 1], p)
        for row, lo, hi in (
            (f1z, p.fz_min, np.inf),
            (f2z, p.fz_min, np.inf),
            (f1l - p.mu * (f1z + f2z), -np.inf, 0.0),
            (-f1l - p.mu * (f1z + f2z), -np.inf, 0.0),
            (f1t - p.mu * f1z, -np.inf, 0.0),
            (-f1t - p.mu * f1z, -np.inf, 0.0),
            (f2t - p.mu * f2z, -np.inf, 0.0),
            (-f2t - p.mu * f2z, -np.inf, 0.0),
            (f1z + f2z, lo_band, hi_band),
        ):
            A_rows.append(row[:nu])
            lb.append(lo - row[nu])
            ub.append(hi - row[nu])
    return ReferenceQP(P, q, np.array(A_rows), np.array(lb), np.array(ub), J, jd)
