"""The controller's own rigid-body model of Cassie from the MJCF: D, C, B, J_h, Jdot*qdot, CoM.

Paper Sec. IV-B, (EOM) D(q) qdd + C(q, qd) = J_h^T F_h + B tau and (holonomic)
J_h qdd + Jdot_h qd = 0. Everything is evaluated on a private MjData from (qpos, qvel) only, so
the controller sees nothing but what downstep_msgs/CassieState carries.

Holonomic constraints (rows of J_h), per leg:
- closed chains: the achilles-rod/heel-spring `connect` (3 world rows) and the plantar-rod/foot
  `connect` projected onto the plane of the foot loop (2 rows: the tarsus x and y axes; the row
  along the loop normal is structurally redundant, QP-facts pitfall 1);
- springs RIGID: shin and heel-spring accelerations are zero (one unit row per spring). The
  spring torque then acts along a constrained direction only and is absorbed by that row's
  multiplier, so it does not enter the predicted motion (the paper: "a rigid model is assumed");
- a stance foot: the two ground points under the capsule ends, 3 rows at the first point
  (foot line, lateral, vertical) and 2 at the second (lateral, vertical): the row along the foot
  line at the second point is dropped (QP-facts pitfall 2).
Bias accelerations Jdot*qdot of any body point (and of the CoM, from the root's cfrc_int) come
from one mj_rnePostConstraint call with qacc = 0 (classical point accelerations, no gravity).
"""

from __future__ import annotations

from dataclasses import dataclass

from cassie_mujoco_bridge.constants import CLOSED_CHAINS, SIDES, CassieIndices
import mujoco
import numpy as np

CHAIN_ROWS_PER_LEG = 5  # achilles connect 3 + plantar connect 2
SPRING_ROWS_PER_LEG = 2  # shin, heel spring
CONTACT_ROWS_PER_FOOT = 5  # 3 at the first ground point, 2 at the second


def load_model(model_path: str) -> mujoco.MjModel:
    """Load an MJCF file; raise a ValueError that names the path when it cannot be read."""
    try:
        return mujoco.MjModel.from_xml_path(str(model_path))
    except Exception as exc:  # mujoco raises ValueError with a parser message
        raise ValueError(f'cannot load the MJCF model {model_path!r}: {exc}') from exc


_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis of same-shape arrays (np.cross costs ~50 us a call)."""
    return np.einsum('ijk,...j,...k->...i', _LEVI_CIVITA, a, b)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]x, so that skew(a) @ b == cross(a, b)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class PointKinematics:
    """Position, Jacobian and bias acceleration of a point fixed on a body (world frame)."""

    p_in_world: np.ndarray  # [m]
    J: np.ndarray  # 3 x nv, v = J qd [m/s per unit qd]
    Jdot_qdot: np.ndarray  # 3, a = J qdd + Jdot_qdot [m/s^2]


class CassieDynamics:
    """Rigid-body terms of Cassie at one state; call `update(qpos, qvel)` once per tick."""

    def __init__(self, model: mujoco.MjModel | str):
        self.model = load_model(model) if isinstance(model, str) else model
        m = self.model
        self.data = mujoco.MjData(m)
        self.idx = CassieIndices.from_model(m)
        self.nv, self.nu = m.nv, self.idx.nu
        self.gravity_in_world = np.array(m.opt.gravity)
        self.total_mass = float(np.sum(m.body_mass[1:]))

        # Actuation matrix B (nv x 10): tau is the joint torque [N m], ctrl = tau / gear.
        self.B = np.zeros((self.nv, len(self.idx.actuated_dof)))
        self.B[self.idx.actuated_dof, np.arange(len(self.idx.actuated_dof))] = 1.0

        # Foot capsules: the ground points under the two ends, in the foot body frame.
        self.foot_body = dict(self.idx.foot_body)
        self.foot_radius = {}
        self._foot_ends_local = {}
        for side in SIDES:
            g = self.idx.foot_geom[side]
            radius, half = m.geom_size[g, 0], m.geom_size[g, 1]
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            axis = R.reshape(3, 3)[:, 2]
            c = m.geom_pos[g]
            self.foot_radius[side] = float(radius)
            self._foot_ends_local[side] = (c + half * axis, c - half * axis, c.copy())

        # Closed chains (connect equalities), resolved by body names.
        self._connects = {}
        for side in SIDES:
            rows = []
            for b1_name, b2_name in CLOSED_CHAINS[side]:
                b1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b1_name)
                b2 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b2_name)
                eq = [
                    e
                    for e in range(m.neq)
                    if m.eq_type[e] == mujoco.mjtEq.mjEQ_CONNECT
                    and {m.eq_obj1id[e], m.eq_obj2id[e]} == {b1, b2}
                ]
                if len(eq) != 1:
                    raise ValueError(
                        f'expected one connect equality between {b1_name} and {b2_name}'
                    )
                e = eq[0]
                rows.append(
                    (
                        int(m.eq_obj1id[e]),
                        m.eq_data[e, 0:3].copy(),
                        int(m.eq_obj2id[e]),
                        m.eq_data[e, 3:6].copy(),
                        b1_name,
                    )
                )
            self._connects[side] = rows
        self._tarsus_body = {
            side: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f'{side}-tarsus')
            for side in SIDES
        }

        # Every body point the controller needs, evaluated in one batch per update().
        self._pt = {}
        bodies, local, offset = [], [], []

        def add_point(key, body, p_local, p_offset=(0.0, 0.0, 0.0)):
            self._pt[key] = len(bodies)
            bodies.append(body)
            local.append(np.asarray(p_local, dtype=float))
            offset.append(np.asarray(p_offset, dtype=float))

        for side in SIDES:
            for k, (b1, a1, b2, a2, _) in enumerate(self._connects[side]):
                add_point((side, f'chain{k}a'), b1, a1)
                add_point((side, f'chain{k}b'), b2, a2)
            e1, e2, c = self._foot_ends_local[side]
            down = (0.0, 0.0, -self.foot_radius[side])
            add_point((side, 'toe'), self.foot_body[side], e1, down)
            add_point((side, 'heel'), self.foot_body[side], e2, down)
            add_point((side, 'center'), self.foot_body[side], c)
        # closed-chain point pairs per leg, in _connects order; which of them is planar
        self._chain_pairs = [
            [
                (self._pt[(side, f'chain{k}a')], self._pt[(side, f'chain{k}b')], 'plantar' in c[4])
                for k, c in enumerate(self._connects[side])
            ]
            for side in SIDES
        ]
        pairs = [pr for leg in self._chain_pairs for pr in leg]
        self._chain_index = (
            np.array([a for a, _, _ in pairs]),
            np.array([b for _, b, _ in pairs]),
            np.array([pl for _, _, pl in pairs]),
        )
        # one tarsus per planar loop, in leg order
        self._tarsus_ids = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f'{side}-tarsus')
                for side, leg in zip(SIDES, self._chain_pairs, strict=True)
                for _, _, pl in leg
                if pl
            ]
        )
        self._pt_body = np.array(bodies)
        self._pt_local = np.array(local)
        self._pt_offset = np.array(offset)
        npt = len(bodies)
        self.pt_p = np.zeros((npt, 3))
        self.pt_J = np.zeros((npt, 3, m.nv))
        self.pt_a = np.zeros((npt, 3))

        nv = self.nv
        self.D = np.zeros((nv, nv))
        self.C = np.zeros(nv)
        self._bias = np.zeros(nv)
        # Spring rows: unit rows on the spring dofs (rigid springs).
        self.J_spring = np.zeros((len(self.idx.spring_dof), nv))
        self.J_spring[np.arange(len(self.idx.spring_dof)), self.idx.spring_dof] = 1.0
        self._zero_spring = np.zeros(len(self.idx.spring_dof))

    # ------------------------------------------------------------------ per tick
    def update(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Kinematics, D (mj_fullM, armature included), C = qfrc_bias - qfrc_passive, points."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_factorM(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, self._bias)
        mujoco.mj_passive(m, d)
        mujoco.mj_fullM(m, d, self.D)
        np.subtract(self._bias, d.qfrc_passive, out=self.C)
        # Classical bias accelerations: body accelerations with qacc = 0 (cacc, gravity offset).
        d.qacc[:] = 0.0
        mujoco.mj_rnePostConstraint(m, d)
        self._origin = d.subtree_com[self.idx.pelvis_body].copy()
        self._memo = {}  # per-state results (com, rotations, constraint rows), see _cached
        # batch of body points: positions, Jacobians, bias accelerations
        b = self._pt_body
        R = d.xmat[b].reshape(-1, 3, 3)
        self.pt_p[:] = d.xpos[b] + np.einsum('kij,kj->ki', R, self._pt_local) + self._pt_offset
        for i in range(len(b)):
            mujoco.mj_jac(m, d, self.pt_J[i], None, self.pt_p[i], int(b[i]))
        self.pt_a[:] = self.point_bias_acc(b, self.pt_p)

    def solve_mass(self, x: np.ndarray, y: np.ndarray) -> None:
        """x_i = D^-1 y_i for every row of y (MuJoCo's sparse LDL^T of D from update())."""
        mujoco.mj_solveM(self.model, self.data, x, y)

    def _cached(self, key, fn):
        """fn() once per update(): the QP of a backup plan reuses the same state's terms."""
        memo = self._memo
        if key not in memo:
            memo[key] = fn()
        return memo[key]

    # ------------------------------------------------------------------ points
    def point(self, body: int, p_in_world: np.ndarray) -> PointKinematics:
        """Jacobian and Jdot*qdot of the world point p attached to `body`."""
        return PointKinematics(
            p_in_world.copy(),
            self.point_jacobian(body, p_in_world),
            self.point_bias_acc(body, p_in_world),
        )

    def point_jacobian(self, body: int, p_in_world: np.ndarray) -> np.ndarray:
        """Translational Jacobian (3 x nv) of the world point p attached to `body`."""
        jacp = np.zeros((3, self.nv))
        mujoco.mj_jac(self.model, self.data, jacp, None, p_in_world, body)
        return jacp

    def point_bias_acc(self, body, p_in_world: np.ndarray) -> np.ndarray:
        """Jdot*qdot of a body point: a_p = a_O + alpha x r + omega x v_p (qacc = 0, no gravity).

        cacc/cvel are spatial vectors [angular; linear] at the com-frame origin O
        (subtree_com of the root body); r = p - O, v_p = v_O + omega x r.
        """
        d = self.data
        w, v_o = d.cvel[body, :3], d.cvel[body, 3:]
        alpha, a_o = d.cacc[body, :3], d.cacc[body, 3:] + self.gravity_in_world
        r = p_in_world - self._origin
        v_p = v_o + cross(w, r)
        return a_o + cross(alpha, r) + cross(w, v_p)

    def body_rotation(self, body: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R_body_to_world, J_rot 3 x nv, angular bias acceleration Jdot_rot*qdot) in world."""
        return self._cached(('rot', body), lambda: self._body_rotation(body))

    def _body_rotation(self, body: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R_body_to_world, J_rot 3 x nv, angular bias acceleration Jdot_rot*qdot) in world."""
        jacr = np.zeros((3, self.nv))
        mujoco.mj_jacBody(self.model, self.data, None, jacr, body)
        return self.data.xmat[body].reshape(3, 3).copy(), jacr, self.data.cacc[body, :3].copy()

    def body_angular_velocity(self, body: int) -> np.ndarray:
        """Angular velocity of a body in the world frame [rad/s]."""
        return self.data.cvel[body, :3].copy()

    # ------------------------------------------------------------------ CoM
    def com(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_com_in_world, v_com_in_world, J_com 3 x nv, Jdot_com*qdot) of the whole robot."""
        return self._cached('com', self._com)

    def _com(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Jdot_com*qdot from the root's cfrc_int of the qacc = 0 pass: the net force on the
        whole robot there is sum_b m_b (a_b - g) = M (Jdot_com qd - g)."""
        m, d = self.model, self.data
        J = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(m, d, J, self.idx.pelvis_body)
        jdqd = d.cfrc_int[self.idx.pelvis_body, 3:] / self.total_mass + self.gravity_in_world
        return d.subtree_com[self.idx.pelvis_body].copy(), J @ d.qvel, J, jdqd

    # ------------------------------------------------------------------ feet
    def foot_frame(self, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(toe and heel ground points under the capsule ends, unit foot-line direction), world."""
        p1 = self.pt_p[self._pt[(side, 'toe')]]
        p2 = self.pt_p[self._pt[(side, 'heel')]]
        line = p1 - p2
        return p1, p2, line / np.sqrt(line @ line)

    def foot_center(self, side: str) -> np.ndarray:
        """Centre of the foot capsule in world [m] (CassieState's foot position)."""
        return self.pt_p[self._pt[(side, 'center')]].copy()

    def foot_center_kinematics(self, side: str) -> PointKinematics:
        """Capsule centre of a foot with its Jacobian and bias acceleration."""
        i = self._pt[(side, 'center')]
        return PointKinematics(self.pt_p[i].copy(), self.pt_J[i], self.pt_a[i])

    @staticmethod
    def ground_axes(line_in_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal unit axes (t_line, t_lateral) of a foot on level ground."""
        h = np.sqrt(line_in_world[0] ** 2 + line_in_world[1] ** 2)
        t = np.array([line_in_world[0] / h, line_in_world[1] / h, 0.0])
        return t, np.array([-t[1], t[0], 0.0])

    def contact_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """The stance-foot rows of J_h (5 x nv) and their Jdot*qdot (5); see _contact_rows."""
        return self._cached(('contact', side), lambda: self._contact_rows(side))

    def _contact_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """The stance-foot rows of J_h (5 x nv) and their Jdot*qdot (5).

        Row order (force components of F_h in the same order): at the toe point along the foot
        line, lateral, vertical; at the heel point lateral, vertical.
        """
        i1, i2 = self._pt[(side, 'toe')], self._pt[(side, 'heel')]
        _, _, line = self.foot_frame(side)
        t, n = self.ground_axes(line)
        J1, J2 = self.pt_J[i1], self.pt_J[i2]
        a1, a2 = self.pt_a[i1], self.pt_a[i2]
        J = np.empty((CONTACT_ROWS_PER_FOOT, self.nv))
        J[0] = t[0] * J1[0] + t[1] * J1[1]
        J[1] = n[0] * J1[0] + n[1] * J1[1]
        J[2] = J1[2]
        J[3] = n[0] * J2[0] + n[1] * J2[1]
        J[4] = J2[2]
        jd = np.array([t @ a1, n @ a1, a1[2], n @ a2, a2[2]])
        return J, jd

    def chain_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Closed-chain rows of one leg (5 x nv) and Jdot*qdot; see _chain_rows."""
        return self._cached(('chain', side), lambda: self._chain_rows(side))

    def _chain_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        pairs = self._chain_pairs[SIDES.index(side)]
        ia = [a for a, _, _ in pairs]
        ib = [b for _, b, _ in pairs]
        Jk = self.pt_J[ia] - self.pt_J[ib]  # (n_connect, 3, nv)
        ak = self.pt_a[ia] - self.pt_a[ib]
        Js, jds = [], []
        for k, (_, _, planar) in enumerate(pairs):
            if planar:
                # The foot loop is planar (all its hinges parallel to the tarsus z axis): keep the
                # two in-plane rows, drop the structurally redundant one along the normal.
                S = self.data.xmat[self._tarsus_body[side]].reshape(3, 3)[:, :2].T
                Js.append(S @ Jk[k])
                jds.append(S @ ak[k])
            else:
                Js.append(Jk[k])
                jds.append(ak[k])
        return np.concatenate(Js), np.concatenate(jds)

    def chain_residual(self, side: str) -> np.ndarray:
        """Position residual of the leg's connect equalities (3 + 3) [m]; for diagnostics."""
        d = self.data
        out = []
        for b1, a1, b2, a2, _ in self._connects[side]:
            p1 = d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ a1
            p2 = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ a2
            out.append(p1 - p2)
        return np.concatenate(out)

    def _internal_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Chain rows of both legs (chain_rows order, vectorised) and the spring rows."""
        ia, ib, planar = self._chain_index
        Jk = self.pt_J[ia] - self.pt_J[ib]  # (2 legs x 2 connects, 3, nv)
        ak = self.pt_a[ia] - self.pt_a[ib]
        # planar foot loops: rows along the tarsus x and y axes only
        S = self.data.xmat[self._tarsus_ids].reshape(-1, 3, 3)[:, :, :2].transpose(0, 2, 1)
        Jp = S @ Jk[planar]
        ap = np.einsum('lij,lj->li', S, ak[planar])
        nonplanar = ~planar
        Jn, an = Jk[nonplanar], ak[nonplanar]
        parts_J, parts_a = [], []
        ip = iq = 0
        for is_planar in planar:
            if is_planar:
                parts_J.append(Jp[ip])
                parts_a.append(ap[ip])
                ip += 1
            else:
                parts_J.append(Jn[iq])
                parts_a.append(an[iq])
                iq += 1
        parts_J.append(self.J_spring)
        parts_a.append(self._zero_spring)
        return np.concatenate(parts_J), np.concatenate(parts_a)

    def holonomic(self, stance_sides: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, int]:
        """Stacked J_h, Jdot_h*qdot for the closed chains, rigid springs and the stance feet.

        Returns (J_h, Jdot_qdot, n_internal): the first n_internal rows are the chains and the
        springs; then CONTACT_ROWS_PER_FOOT rows per stance side, in the order given.
        """
        J_int, jd_int = self._cached('internal', self._internal_rows)
        n_int = J_int.shape[0]
        if not stance_sides:
            return J_int.copy(), jd_int.copy(), n_int
        rows = [self.contact_rows(side) for side in stance_sides]
        J = np.concatenate([J_int] + [r[0] for r in rows])
        jd = np.concatenate([jd_int] + [r[1] for r in rows])
        return J, jd, n_int
