"""The controller's own rigid-body model of Cassie from the MJCF: D, C, B, J_h, Jdot*qdot, CoM.

Paper Sec. IV-B, (EOM) D(q) qdd + C(q, qd) = J_h^T F_h + B tau and (holonomic)
J_h qdd + Jdot_h qd = 0. Everything is evaluated on a private MjData from (qpos, qvel) only, so
the controller sees nothing but what downstep_msgs/CassieState carries.

Holonomic constraints (rows of J_h), per leg:
- closed chains: the achilles-rod/heel-spring `connect` (3 world rows) and the plantar-rod/foot
  `connect` projected onto the plane of the foot loop (2 rows: the tarsus x and y axes; the row
  along the loop normal is structurally redundant);
- springs RIGID: shin and heel-spring accelerations are zero (one unit row per spring). The
  spring torque then acts along a constrained direction only and is absorbed by that row's
  multiplier, so it does not enter the predicted motion (the paper: "a rigid model is assumed");
- a stance foot: the two ground points under the capsule ends, 3 rows at the first point
  (foot line, lateral, vertical) and 2 at the second (lateral, vertical): the row along the foot
  line at the second point is dropped.
Bias accelerations Jdot*qdot of any body point (and of the CoM, from the root's cfrc_int) come
from one mj_rnePostConstraint call with qacc = 0 (classical point accelerations, no gravity).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from cassie_description.constants import CLOSED_CHAINS, SIDES, CassieIndices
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
        self._com_view = self.data.subtree_com[self.idx.pelvis_body]  # whole-body CoM [m]
        self.nv, self.nu = m.nv, self.idx.nu
        self.gravity_in_world = np.array(m.opt.gravity)
        self.total_mass = float(np.sum(m.body_mass[1:]))

        # Actuation matrix B (nv x 10): tau is the joint torque [N m], ctrl = tau / gear.
        self.B = np.zeros((self.nv, len(self.idx.actuated_dof)))
        self.B[self.idx.actuated_dof, np.arange(len(self.idx.actuated_dof))] = 1.0
        self.B_neg = -self.B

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

        # Closed chains (connect equalities), resolved by body names: per side the rows
        # (body 1, anchor 1, body 2, anchor 2, equality name).
        self.connects = {}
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
            self.connects[side] = rows
        self.tarsus_body = {
            side: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f'{side}-tarsus')
            for side in SIDES
        }

        # Every body point the controller needs, evaluated in one batch per update():
        # point_index[(side, name)] -> row of point_body (its body id) and of pt_p.
        self.point_index = {}
        bodies, local, offset = [], [], []

        def add_point(key, body, p_local, p_offset=(0.0, 0.0, 0.0)):
            self.point_index[key] = len(bodies)
            bodies.append(body)
            local.append(np.asarray(p_local, dtype=float))
            offset.append(np.asarray(p_offset, dtype=float))

        for side in SIDES:
            for k, (b1, a1, b2, a2, _) in enumerate(self.connects[side]):
                add_point((side, f'chain{k}a'), b1, a1)
                add_point((side, f'chain{k}b'), b2, a2)
            e1, e2, c = self._foot_ends_local[side]
            down = (0.0, 0.0, -self.foot_radius[side])
            add_point((side, 'toe'), self.foot_body[side], e1, down)
            add_point((side, 'heel'), self.foot_body[side], e2, down)
            add_point((side, 'center'), self.foot_body[side], c)
        # closed-chain point pairs per leg, in connects order; which of them is planar
        self._chain_pairs = [
            [
                (
                    self.point_index[(side, f'chain{k}a')],
                    self.point_index[(side, f'chain{k}b')],
                    'plantar' in c[4],
                )
                for k, c in enumerate(self.connects[side])
            ]
            for side in SIDES
        ]
        # one tarsus per planar loop, in leg order
        self._tarsus_ids = np.array(
            [
                self.tarsus_body[side]
                for side, leg in zip(SIDES, self._chain_pairs, strict=True)
                for _, _, pl in leg
                if pl
            ]
        )
        self.point_body = np.array(bodies)
        self._pt_local = np.array(local)[:, :, None]
        self._pt_offset = np.array(offset)
        npt = len(bodies)
        nv = self.nv
        self.pt_p = np.zeros((npt, 3))
        self.pt_J = np.zeros((npt, 3, nv))
        self.pt_a = np.zeros((npt, 3))
        # Jacobian of a point p on body b from MuJoCo's cdof (as mj_jac does it):
        # J[:, i] = mask_b[i] (cdof_lin_i + cdof_ang_i x r) = mask_b[i] (lin_i - [r]x ang_i)
        # with r = p - o, o = subtree_com of the root; mask_b = the dofs on the path from b to
        # the world (the dof_parentid chain mj_jac walks).
        self._pt_mask = np.array([self._dof_mask(b) for b in bodies])[:, None, :]
        # T(p) = [-[r]x | I] (3 x 6, row-major 18) = [r, 1] @ _G18, so that J = T(p) cdof^T
        self._G18 = np.zeros((4, 18))
        for c, i, j, v in (
            (2, 0, 1, 1.0),
            (1, 0, 2, -1.0),
            (2, 1, 0, -1.0),
            (0, 1, 2, 1.0),
            (1, 2, 0, 1.0),
            (0, 2, 1, -1.0),
        ):
            self._G18[c, 6 * i + j] = v
        for i in range(3):
            self._G18[3, 6 * i + 3 + i] = 1.0
        self._r1 = np.ones((npt, 4))  # [p - o, 1] per point
        # w x v = (w v^T).ravel() @ E9 (E9[3 i + j, k] = eps_kij)
        self._E9 = np.einsum('kij->ijk', _LEVI_CIVITA).reshape(9, 3)
        # R p_local (R row-major, 9) = (R * [l, l, l]) @ _sum3
        self._pt_local9 = np.tile(self._pt_local[:, :, 0], (1, 3))
        self._sum3 = np.kron(np.eye(3), np.ones((3, 1)))
        self._pt_J2 = self.pt_J.reshape(npt * 3, nv)

        # Angular Jacobians of the bodies the outputs use (pelvis, feet): mask_b * cdof_ang.
        self._rot_bodies = [self.idx.pelvis_body] + [self.foot_body[s] for s in SIDES]
        self._rot_index = {b: k for k, b in enumerate(self._rot_bodies)}
        self._rot_mask = np.array([self._dof_mask(b) for b in self._rot_bodies])[:, None, :]
        self.rot_J = np.zeros((len(self._rot_bodies), 3, nv))

        self.C = np.zeros(nv)
        self._bias = np.zeros(nv)
        self._D = np.zeros((nv, nv))
        self._D_valid = False
        self.J_com = np.zeros((3, nv))
        # Spring rows: unit rows on the spring dofs (rigid springs).
        self.J_spring = np.zeros((len(self.idx.spring_dof), nv))
        self.J_spring[np.arange(len(self.idx.spring_dof)), self.idx.spring_dof] = 1.0
        self._build_holonomic_map()

    def _dof_mask(self, body: int) -> np.ndarray:
        """1 on the dofs that move `body` (the dof_parentid chain mj_jac walks), else 0."""
        m = self.model
        mask = np.zeros(m.nv)
        b = body
        while b > 0 and m.body_dofnum[b] == 0:
            b = m.body_parentid[b]
        if b > 0:
            da = m.body_dofadr[b] + m.body_dofnum[b] - 1
            while da >= 0:
                mask[da] = 1.0
                da = m.dof_parentid[da]
        return mask

    def _build_holonomic_map(self) -> None:
        """J_h of both feet as one linear map of the stacked point Jacobians: J_h = P_h J_pts.

        Row layout (`holonomic` order): per leg the chain rows (planar loop: 2 rows along the
        tarsus x, y axes; other connect: 3 world rows), then one row per spring, then 5 rows per
        foot (left, right). The state-dependent entries of P_h (tarsus axes, foot ground axes)
        are written each update through one index list.
        """
        npt = len(self.point_body)
        rows_var, cols_var = [], []  # state-dependent entries, in _holonomic_all order
        P = []  # constant entries (row, col, value)
        r = 0
        self._leg_rows = {}
        for side, leg in zip(SIDES, self._chain_pairs, strict=True):
            r0 = r
            for ia, ib, planar in leg:
                if planar:
                    for i in range(2):  # tarsus axis i, world component j
                        for pt in (ia, ib):  # + on point a, - on point b
                            for j in range(3):
                                rows_var.append(r + i)
                                cols_var.append(3 * pt + j)
                    r += 2
                else:
                    for j in range(3):
                        P.append((r + j, 3 * ia + j, 1.0))
                        P.append((r + j, 3 * ib + j, -1.0))
                    r += 3
            self._leg_rows[side] = slice(r0, r)
        self.n_chain_rows = r
        self.n_internal = r + len(self.idx.spring_dof)
        self._foot_rows = {}
        r = self.n_internal
        for side in SIDES:
            i1, i2 = self.point_index[(side, 'toe')], self.point_index[(side, 'heel')]
            # toe: line (t_x, t_y), lateral (n_x, n_y), vertical; heel: lateral, vertical
            rows_var += [r, r, r + 1, r + 1, r + 3, r + 3]
            cols_var += [3 * i1, 3 * i1 + 1, 3 * i1, 3 * i1 + 1, 3 * i2, 3 * i2 + 1]
            P.append((r + 2, 3 * i1 + 2, 1.0))
            P.append((r + 4, 3 * i2 + 2, 1.0))
            self._foot_rows[side] = slice(r, r + CONTACT_ROWS_PER_FOOT)
            r += CONTACT_ROWS_PER_FOOT
        self.n_holonomic = r
        self._row_sel = {}
        self._Ph = np.zeros((r, 3 * npt))
        for row, col, val in P:
            self._Ph[row, col] = val
        self._Ph_flat = np.array(rows_var) * self._Ph.shape[1] + np.array(cols_var)
        # tarsus axes: per planar loop, axis i (x, y), +- (points a, b), world component j =
        # xmat[tarsus, 3 j + i], as flat indices into data.xmat
        self._tarsus_flat = np.array(
            [
                9 * t + 3 * j + i
                for t in self._tarsus_ids
                for i in range(2)
                for _ in (0, 1)
                for j in range(3)
            ]
        )
        self._tarsus_sign = np.array(
            [s for _ in self._tarsus_ids for _ in range(2) for s in (1.0, -1.0) for _ in range(3)]
        )
        self._Ph_vals = np.zeros(len(rows_var))
        # point indices (toe, heel) per foot, and flat indices into pt_p of (toe x, toe y,
        # heel x, heel y) per foot
        self.toe_heel_points = np.array(
            [[self.point_index[(s, 'toe')], self.point_index[(s, 'heel')]] for s in SIDES]
        )
        self._toe_heel_xy = np.array(
            [
                [3 * self.point_index[(s, 'toe')], 3 * self.point_index[(s, 'toe')] + 1]
                + [3 * self.point_index[(s, 'heel')], 3 * self.point_index[(s, 'heel')] + 1]
                for s in SIDES
            ]
        )
        # Y = [J_h (both feet); B^T; C], X = Y D^-1 (rows), in one mj_solveM per state
        nh, nu = r, len(self.idx.actuated_dof)
        self._Y = np.zeros((nh + nu + 1, self.nv))
        self._Y[nh : nh + nu] = self.B.T
        self._X = np.zeros_like(self._Y)
        self.J_h_all = self._Y[:nh]
        self.jd_h_all = np.zeros(nh)

    # ------------------------------------------------------------------ per tick
    def update(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Kinematics, C = qfrc_bias - qfrc_passive, the point table, J_h of both feet.

        D (mj_fullM, armature included) is formed on demand (`D`); the controller only needs
        MuJoCo's sparse factorisation of it (`solve_mass`).
        """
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
        np.subtract(self._bias, d.qfrc_passive, out=self.C)
        self._D_valid = False
        # Classical bias accelerations: body accelerations with qacc = 0 (cacc, gravity offset).
        d.qacc[:] = 0.0
        mujoco.mj_rnePostConstraint(m, d)
        self._origin = d.subtree_com[self.idx.pelvis_body].copy()
        self._memo = {}  # per-state results (com, rotations, elimination), see cached
        # batch of body points: positions, Jacobians, bias accelerations (2-D products only:
        # numpy's stacked 3 x 3 matmuls cost more than the arithmetic)
        b = self.point_body
        p = self.pt_p
        np.matmul(d.xmat.take(b, 0) * self._pt_local9, self._sum3, out=p)  # R_b p_local
        p += d.xpos.take(b, 0)
        p += self._pt_offset
        r1 = self._r1
        r = r1[:, :3]
        np.subtract(p, self._origin, out=r)
        J2 = self._pt_J2
        np.matmul((r1 @ self._G18).reshape(-1, 6), d.cdof.T, out=J2)  # T(p) cdof^T
        self.pt_J *= self._pt_mask
        # a_p = a_O + alpha x r + w x v_p + g with v_p = J_p qd (classical, qacc = 0)
        cvel, cacc = d.cvel.take(b, 0), d.cacc.take(b, 0)
        v = (J2 @ d.qvel).reshape(-1, 3)
        wv = cacc[:, :3, None] * r[:, None, :]
        wv += cvel[:, :3, None] * v[:, None, :]
        a = self.pt_a
        np.matmul(wv.reshape(-1, 9), self._E9, out=a)
        a += cacc[:, 3:]
        a += self.gravity_in_world
        np.multiply(self._rot_mask, d.cdof.T[:3], out=self.rot_J)
        self._holonomic_all()

    def _holonomic_all(self) -> None:
        """J_h, Jdot_h*qdot of the chains, springs and both feet (layout: _build_holonomic_map)."""
        vals = self._Ph_vals
        n_t = len(self._tarsus_flat)
        np.multiply(
            self.data.xmat.reshape(-1).take(self._tarsus_flat), self._tarsus_sign, out=vals[:n_t]
        )
        # foot line in the ground plane: t = (toe - heel)_xy / |.|, lateral n = (-t_y, t_x)
        foot = []
        for x1, y1, x2, y2 in self.pt_p.reshape(-1).take(self._toe_heel_xy).tolist():
            h = math.hypot(x1 - x2, y1 - y2)
            tx, ty = (x1 - x2) / h, (y1 - y2) / h
            foot += (tx, ty, -ty, tx, -ty, tx)
        vals[n_t:] = foot
        Ph = self._Ph
        Ph.reshape(-1)[self._Ph_flat] = vals
        J = self.J_h_all
        np.matmul(Ph, self.pt_J.reshape(-1, self.nv), out=J)
        J[self.n_chain_rows : self.n_internal] = self.J_spring
        np.matmul(Ph, self.pt_a.reshape(-1), out=self.jd_h_all)
        self._Y[-1] = self.C

    # ------------------------------------------------------------------ compiled backend
    def index_tables(self) -> dict:
        """The index tables of this model as the compiled core takes them (compiled_tsc): the
        point table (bodies, local points, offsets, the dofs moving each body), the rotation
        bodies, the closed-chain point pairs per leg (tarsus body of a planar loop, else -1),
        spring and actuated dofs, the feet's points and bodies, torque limits, pelvis, mass."""
        chains = []
        for side, leg in zip(SIDES, self._chain_pairs, strict=True):
            tarsus = int(self.tarsus_body[side])
            chains.append([[int(a), int(b), tarsus if planar else -1] for a, b, planar in leg])
        return {
            'point_body': [int(b) for b in self.point_body],
            'point_local': self._pt_local[:, :, 0].tolist(),
            'point_offset': self._pt_offset.tolist(),
            'point_dofs': [np.flatnonzero(mk).tolist() for mk in self._pt_mask[:, 0, :]],
            'rot_body': [int(b) for b in self._rot_bodies],
            'rot_dofs': [np.flatnonzero(mk).tolist() for mk in self._rot_mask[:, 0, :]],
            'chains': chains,
            'spring_dof': [int(k) for k in self.idx.spring_dof],
            'toe_point': [self.point_index[(s, 'toe')] for s in SIDES],
            'heel_point': [self.point_index[(s, 'heel')] for s in SIDES],
            'center_point': [self.point_index[(s, 'center')] for s in SIDES],
            'foot_body': [int(self.foot_body[s]) for s in SIDES],
            'actuated_dof': [int(k) for k in self.idx.actuated_dof],
            'torque_limit': [float(x) for x in self.idx.torque_limit],
            'pelvis_body': int(self.idx.pelvis_body),
            'total_mass': float(self.total_mass),
        }

    def state_arrays(self) -> dict:
        """The arrays update() writes, which the compiled core writes instead: the point table
        (pt_p, pt_J, pt_a), rot_J, Y = [J_h (both feet); B^T; C], jd_h = Jdot_h qd, C."""
        return {
            'pt_p': self.pt_p,
            'pt_J': self.pt_J,
            'pt_a': self.pt_a,
            'rot_J': self.rot_J,
            'Y': self._Y,
            'jd_h': self.jd_h_all,
            'C': self.C,
        }

    def state_written(self) -> None:
        """Reset the per-state caches after the compiled core wrote a state into this object's
        MjData and arrays (downstep_controller.compiled_tsc: what update() computes)."""
        self._D_valid = False
        self._memo = {}
        self._origin = self._com_view.copy()

    @property
    def D(self) -> np.ndarray:
        """Joint-space inertia (nv x nv, armature included) of the state of the last update."""
        if not self._D_valid:
            mujoco.mj_fullM(self.model, self.data, self._D)
            self._D_valid = True
        return self._D

    def solve_mass(self, x: np.ndarray, y: np.ndarray) -> None:
        """x_i = D^-1 y_i for every row of y (MuJoCo's sparse LDL^T of D from update())."""
        mujoco.mj_solveM(self.model, self.data, x, y)

    def mass_solves(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J_h D^-1 (both feet), D^-1 B as rows (10 x nv), D^-1 C): one mj_solveM per state."""
        return self.cached('mass_solves', self._mass_solves)

    def _mass_solves(self):
        mujoco.mj_solveM(self.model, self.data, self._X, self._Y)
        nh, X = self.n_holonomic, self._X
        return X[:nh], X[nh:-1], X[-1]

    def cached(self, key, fn):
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
        return self.cached(('rot', body), lambda: self._body_rotation(body))

    def _body_rotation(self, body: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = self._rot_index.get(body)
        if k is not None:
            jacr = self.rot_J[k]
        else:
            jacr = np.zeros((3, self.nv))
            mujoco.mj_jacBody(self.model, self.data, None, jacr, body)
        return self.data.xmat[body].reshape(3, 3).copy(), jacr, self.data.cacc[body, :3].copy()

    def rotation_jacobian(self, body: int) -> np.ndarray:
        """J_rot (3 x nv, world) of a body; a view into the update's table for the pelvis and
        the feet (do not modify)."""
        k = self._rot_index.get(body)
        return self.rot_J[k] if k is not None else self.body_rotation(body)[1]

    def body_angular_velocity(self, body: int) -> np.ndarray:
        """Angular velocity of a body in the world frame [rad/s]."""
        return self.data.cvel[body, :3].copy()

    # ------------------------------------------------------------------ CoM
    def com(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_com_in_world, v_com_in_world, J_com 3 x nv, Jdot_com*qdot) of the whole robot."""
        return self.cached('com', self._com)

    def _com(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Jdot_com*qdot from the root's cfrc_int of the qacc = 0 pass: the net force on the
        whole robot there is sum_b m_b (a_b - g) = M (Jdot_com qd - g)."""
        m, d = self.model, self.data
        J = self.J_com
        mujoco.mj_jacSubtreeCom(m, d, J, self.idx.pelvis_body)
        jdqd = d.cfrc_int[self.idx.pelvis_body, 3:] / self.total_mass + self.gravity_in_world
        return d.subtree_com[self.idx.pelvis_body].copy(), J @ d.qvel, J, jdqd

    # ------------------------------------------------------------------ feet
    def foot_frame(self, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(toe and heel ground points under the capsule ends, unit foot-line direction), world."""
        p1 = self.pt_p[self.point_index[(side, 'toe')]]
        p2 = self.pt_p[self.point_index[(side, 'heel')]]
        line = p1 - p2
        return p1, p2, line / np.sqrt(line @ line)

    def foot_line(self, side: str) -> list:
        """Toe minus heel ground point of a foot in world [m], as three Python floats."""
        p = self.pt_p
        t, h = (
            p[self.point_index[(side, 'toe')]].tolist(),
            p[self.point_index[(side, 'heel')]].tolist(),
        )
        return [t[0] - h[0], t[1] - h[1], t[2] - h[2]]

    def foot_center(self, side: str) -> np.ndarray:
        """Centre of the foot capsule in world [m] (CassieState's foot position)."""
        return self.pt_p[self.point_index[(side, 'center')]].copy()

    def foot_center_kinematics(self, side: str) -> PointKinematics:
        """Capsule centre of a foot with its Jacobian and bias acceleration."""
        i = self.point_index[(side, 'center')]
        return PointKinematics(self.pt_p[i].copy(), self.pt_J[i], self.pt_a[i])

    @staticmethod
    def ground_axes(line_in_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal unit axes (t_line, t_lateral) of a foot on level ground."""
        h = np.sqrt(line_in_world[0] ** 2 + line_in_world[1] ** 2)
        t = np.array([line_in_world[0] / h, line_in_world[1] / h, 0.0])
        return t, np.array([-t[1], t[0], 0.0])

    def contact_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """The stance-foot rows of J_h (5 x nv) and their Jdot*qdot (5).

        Row order (force components of F_h in the same order): at the toe point along the foot
        line, lateral, vertical; at the heel point lateral, vertical.
        """
        rows = self._foot_rows[side]
        return self.J_h_all[rows].copy(), self.jd_h_all[rows].copy()

    def chain_rows(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Closed-chain rows of one leg (5 x nv) and Jdot*qdot: per connect in CLOSED_CHAINS
        order, the planar foot loop along the tarsus x, y axes (all its hinges are parallel to
        the tarsus z axis, so the row along the normal is structurally redundant), the other
        connect in world x, y, z."""
        rows = self._leg_rows[side]
        return self.J_h_all[rows].copy(), self.jd_h_all[rows].copy()

    def chain_residual(self, side: str) -> np.ndarray:
        """Position residual of the leg's connect equalities (3 + 3) [m]; for diagnostics."""
        d = self.data
        out = []
        for b1, a1, b2, a2, _ in self.connects[side]:
            p1 = d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ a1
            p2 = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ a2
            out.append(p1 - p2)
        return np.concatenate(out)

    def holonomic_rows(self, stance_sides: tuple[str, ...]) -> slice | np.ndarray:
        """Rows of J_h_all for the chains, springs and the stance feet (in the order given):
        a slice when they are contiguous (left, or left and right), else an index array."""
        key = tuple(stance_sides)
        sel = self._row_sel.get(key)
        if sel is None:
            rows = np.arange(self.n_holonomic)
            idx = np.concatenate(
                [rows[: self.n_internal]] + [rows[self._foot_rows[s]] for s in key]
            )
            sel = slice(0, len(idx)) if np.array_equal(idx, rows[: len(idx)]) else idx
            self._row_sel[key] = sel
        return sel

    def holonomic(self, stance_sides: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, int]:
        """Stacked J_h, Jdot_h*qdot for the closed chains, rigid springs and the stance feet.

        Returns (J_h, Jdot_qdot, n_internal): the first n_internal rows are the chains and the
        springs; then CONTACT_ROWS_PER_FOOT rows per stance side, in the order given.
        """
        sel = self.holonomic_rows(stance_sides)
        return self.J_h_all[sel].copy(), self.jd_h_all[sel].copy(), self.n_internal
