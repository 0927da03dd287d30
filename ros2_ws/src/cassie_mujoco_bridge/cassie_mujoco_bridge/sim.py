"""CassieSim: MuJoCo Cassie on the downstep terrain at 2 kHz (reset / step(torque) / observation).

Pure core (no ROS). One tick = one MuJoCo step of 0.5 ms, split as mj_step2 (acceleration with
this tick's torque, integration) then mj_step1 (positions, velocities, collisions of the new
state), so that every observation is consistent: kinematics, CoM and contact flags are those of
the state (qpos, qvel) it reports. The foot wrenches and the applied torque of the observation at
tick k are those that acted over the interval [t_{k-1}, t_k] (as a force sensor reports them).
"""

from __future__ import annotations

import math

from cassie_description.constants import HOME_KEYFRAME, SIDES, CassieIndices
from downstep_common.cdr import STATE_FLAT, STATE_FLAT_QPOS
from downstep_common.state import MODE_DAMPING, MODE_HELD, MODE_RUNNING
import mujoco
import numpy as np

from .params import SimParams, TerrainParams
from .terrain import Decision, DownstepRequest, FootState, Terrain, TerrainChange

TERRAIN_GEOMS = ('terrain-before', 'terrain-section', 'terrain-after')
_TERRAIN_RGBA = {
    'terrain-before': (0.45, 0.5, 0.55, 1.0),
    'terrain-section': (0.75, 0.2, 0.2, 1.0),
    'terrain-after': (0.45, 0.5, 0.55, 1.0),
}

# Layout of CassieObservation.flat: the codec's flat CassieState (qpos, qvel at the end).
FLAT = STATE_FLAT
FLAT_QPOS = STATE_FLAT_QPOS


class CassieObservation:
    """Everything downstep_msgs/CassieState holds, world frame. `flat` is a fresh vector per call
    (layout FLAT, then qpos, qvel); the array properties are views into it."""

    __slots__ = ('tick', 't_s', 'flat', 'contact', 'mode', '_nq')

    def __init__(
        self, tick: int, t_s: float, flat: np.ndarray, contact: tuple, mode: int, nq: int
    ):
        self.tick = tick  # ticks since reset [-]
        self.t_s = t_s  # sim time [s]
        self.flat = flat  # everything below in one float64 vector
        self.contact = contact  # (left, right): the foot capsule touches the terrain [-]
        self.mode = mode  # MODE_* [-]
        self._nq = nq

    @property
    def nq(self) -> int:  # number of generalized positions (qpos starts at FLAT_QPOS) [-]
        return self._nq

    @property
    def qpos(self) -> np.ndarray:  # (nq,) [m, rad; quaternions w x y z]
        return self.flat[FLAT_QPOS : FLAT_QPOS + self._nq]

    @property
    def qvel(self) -> np.ndarray:  # (nv,) [m/s, rad/s]
        return self.flat[FLAT_QPOS + self._nq :]

    @property
    def p_pelvis_in_world(self) -> np.ndarray:  # (3,) [m]
        return self.flat[FLAT['p_pelvis']]

    @property
    def quat_pelvis_wxyz(self) -> np.ndarray:  # (4,) pelvis orientation, world frame [-]
        return self.flat[FLAT['quat_pelvis']]

    @property
    def v_pelvis_in_world(self) -> np.ndarray:  # (3,) pelvis origin velocity [m/s]
        return self.flat[FLAT['v_pelvis']]

    @property
    def w_pelvis_in_world(self) -> np.ndarray:  # (3,) pelvis angular velocity [rad/s]
        return self.flat[FLAT['w_pelvis']]

    @property
    def p_com_in_world(self) -> np.ndarray:  # (3,) whole-body CoM [m]
        return self.flat[FLAT['p_com']]

    @property
    def v_com_in_world(self) -> np.ndarray:  # (3,) [m/s]
        return self.flat[FLAT['v_com']]

    @property
    def p_feet_in_world(self) -> np.ndarray:  # (2, 3) left, right foot capsule centres [m]
        return self.flat[FLAT['feet']].reshape(2, 3)

    @property
    def wrench_feet_in_world(self) -> np.ndarray:
        """(2, 6) ground on each foot: force [N], torque about the capsule centre [N m]."""
        return self.flat[FLAT['wrench']].reshape(2, 6)

    @property
    def applied_torque(self) -> np.ndarray:  # (10,) torque of the last tick, actuator order [N m]
        return self.flat[FLAT['torque']]

    @property
    def l_com_in_world(self) -> np.ndarray:  # (3,) angular momentum about the CoM [kg m^2/s]
        return self.flat[FLAT['angmom']]


def resolve_model_path(model_path: str) -> str:
    """'' or 'project' -> the project's scene; 'reference' -> Menagerie; else a path to an MJCF."""
    from cassie_description import model_paths

    return str(model_paths.scene_path(model_path or 'project'))


def _build_model(path: str, terrain: TerrainParams) -> mujoco.MjModel:
    """Load the scene, replace its floor plane(s) by the three terrain boxes, compile."""
    spec = mujoco.MjSpec.from_file(path)
    contact = None
    for g in list(spec.worldbody.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_PLANE and (g.contype or g.conaffinity):
            contact = contact or dict(
                condim=g.condim,
                friction=list(g.friction),
                solref=list(g.solref),
                solimp=list(g.solimp),
                margin=g.margin,
                gap=g.gap,
                priority=g.priority,
                solmix=g.solmix,
                material=g.material,
            )
            spec.delete(g)
    if contact is None:  # no floor in the file: MuJoCo's defaults for the contact
        contact = dict(
            condim=3,
            friction=[1.0, 0.005, 0.0001],
            solref=[0.02, 1.0],
            solimp=[0.9, 0.95, 0.001, 0.5, 2.0],
            margin=0.0,
            gap=0.0,
            priority=0,
            solmix=1.0,
            material='',
        )
    L, W, T = terrain.ground_half_length_m, terrain.ground_half_width_m, terrain.ground_thickness_m
    for name in TERRAIN_GEOMS:
        kw = dict(contact)
        if name == 'terrain-section' or not kw['material']:
            kw.pop('material')
            kw['rgba'] = list(_TERRAIN_RGBA[name])
        # contype 0 / conaffinity 15 as the reference floor: every robot collision group hits it,
        # the boxes never collide with each other. Explicit, since cassie.xml's default is 0/0.
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[L, W, T / 2],
            pos=[0.0, 0.0, -T / 2],
            contype=0,
            conaffinity=15,
            **kw,
        )
    return spec.compile()


class CassieSim:
    """Cassie in MuJoCo on the downstep terrain; see the module docstring for the tick order."""

    def __init__(
        self, params: SimParams | None = None, terrain_params: TerrainParams | None = None
    ):
        self.params = params or SimParams()
        self.terrain_params = terrain_params or TerrainParams()
        self.model_path = resolve_model_path(self.params.model_path)
        m = self.model = _build_model(self.model_path, self.terrain_params)
        m.opt.timestep = self.params.timestep_s
        self.dt = m.opt.timestep
        d = self.data = mujoco.MjData(m)
        idx = self.idx = CassieIndices.from_model(m)
        self._key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, self.params.keyframe)
        if self._key < 0:
            raise ValueError(
                f'the model has no keyframe {self.params.keyframe!r} '
                f'(the default is {HOME_KEYFRAME!r})'
            )
        # Torques: joint side, clamped to gear * ctrlrange; ctrl = tau / gear.
        self._act = idx.actuator_ids
        self._act_is_range = bool(np.array_equal(idx.actuator_ids, np.arange(m.nu)))
        gear = idx.gear
        lo = m.actuator_ctrlrange[idx.actuator_ids, 0] * gear
        hi = m.actuator_ctrlrange[idx.actuator_ids, 1] * gear
        self.torque_lower = np.minimum(lo, hi)  # joint-side torque limits, actuator order [N m]
        self.torque_upper = np.maximum(lo, hi)
        self._inv_gear = 1.0 / gear
        self._neg_damping_kd = -np.tile(np.asarray(self.params.damping_kd_nms_per_rad), 2)
        self._act_dof = idx.actuated_dof
        self._pelvis = idx.pelvis_body
        qa, da = int(idx.free_qpos[0]), int(idx.free_dof[0])
        self._qa = qa
        self._nq = m.nq
        # 1-dof joints (hinge/slide) for sensor_msgs/JointState: name, qpos/dof address and the
        # index of the actuator driving it in ACTUATOR_NAMES order (-1: passive).
        act_of_dof = {int(dof): i for i, dof in enumerate(idx.actuated_dof)}
        one_dof_types = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        one_dof = [j for j in range(m.njnt) if int(m.jnt_type[j]) in one_dof_types]
        self.joint_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in one_dof]
        self.joint_qpos_adr = [int(m.jnt_qposadr[j]) for j in one_dof]
        self.joint_dof_adr = [int(m.jnt_dofadr[j]) for j in one_dof]
        self.joint_actuator = [act_of_dof.get(int(m.jnt_dofadr[j]), -1) for j in one_dof]
        # Per-geom lookups for the contact loop.
        self._geom_side = [-1] * m.ngeom
        for i, side in enumerate(SIDES):
            self._geom_side[idx.foot_geom[side]] = i
        # geom ids of the terrain boxes (TERRAIN_GEOMS order) and of the foot capsules (SIDES)
        self.terrain_geom_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in TERRAIN_GEOMS
        ]
        self._is_terrain = [False] * m.ngeom
        for g in self.terrain_geom_ids:
            self._is_terrain[g] = True
        self.foot_geom_ids = [idx.foot_geom[s] for s in SIDES]
        fg = self.foot_geom_ids[0]
        r, half = float(m.geom_size[fg, 0]), float(m.geom_size[fg, 1])
        self.foot_radius_m = r
        self.terrain = Terrain(self.terrain_params, foot_half_extent_m=half + r, foot_radius_m=r)
        # Views into MjData's fixed-size buffers (each attribute access costs ~1 us).
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._xfrc_pelvis = d.xfrc_applied[self._pelvis]
        self._xmat_pelvis = d.xmat[self._pelvis].reshape(3, 3)
        self._free_q = d.qpos[qa : qa + 7]
        self._free_v = d.qvel[da : da + 6]
        self._v_lin = d.qvel[da : da + 3]
        self._w_body = d.qvel[da + 3 : da + 6]
        self._com = d.subtree_com[self._pelvis]
        self._com_vel = d.subtree_linvel[self._pelvis]
        self._angmom = d.subtree_angmom[self._pelvis]  # about the CoM (mj_subtreeVel)
        self._foot_xpos = [d.geom_xpos[g] for g in self.foot_geom_ids]
        self._buf6 = np.zeros(6)
        self._tau = np.zeros(m.nu)  # applied (clamped) torque of the last tick
        self._tau_raw = np.zeros(m.nu)  # this tick's command or damping law, before clamping
        self._wrench = np.zeros(12)  # left force, left torque, right force, right torque
        self._contact = (False, False)
        self._contact_f = np.zeros(2)
        self._foot_contacts: list[tuple[int, int, float]] = []  # (contact, side, sign)
        self._contact_frames: list = []  # MjData.contact.frame, pos of the last collision
        self._contact_pos: list = []  # (read where there are foot contacts)
        self._changes: list[TerrainChange] = []
        self.reset()

    # --- interface -----------------------------------------------------------------------------

    def reset(self) -> CassieObservation:
        """Keyframe, pelvis held at the keyframe pose, flat terrain, tick 0."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._key)
        self.tick = 0
        self.held = True
        self.damping = False
        self._tau[:] = 0.0
        # the pelvis position the start-up hold pulls to [m]
        self.hold_position = tuple(d.qpos[self._qa : self._qa + 3].tolist())
        self._hold_q = tuple(d.qpos[self._qa + 3 : self._qa + 7].tolist())
        self.terrain.reset()
        self._terrain_version = -1
        self._apply_terrain_geometry()
        self._changes.clear()
        mujoco.mj_forward(m, d)
        self._collect_contacts()
        self._collect_wrenches()  # the forces of mj_forward's solve at the keyframe
        return self.observation()

    @property
    def t_s(self) -> float:
        return self.tick * self.dt

    @property
    def mode(self) -> int:
        if self.damping:
            return MODE_DAMPING
        return MODE_HELD if self.held else MODE_RUNNING

    def release(self) -> None:
        """Let go of the pelvis (idempotent)."""
        self.held = False
        self._xfrc_pelvis[:] = 0.0

    def set_hold_target(self, p_pelvis_in_world, quat_pelvis_wxyz=None) -> None:
        """Move the pelvis hold's target (default after reset: the keyframe pose) [m, -]."""
        self.hold_position = tuple(float(v) for v in p_pelvis_in_world)
        if quat_pelvis_wxyz is not None:
            q = np.asarray(quat_pelvis_wxyz, dtype=float)
            self._hold_q = tuple((q / np.linalg.norm(q)).tolist())

    def hold_here(self) -> None:
        """Hold the pelvis (the start-up hold's PD wrench) at its current pose."""
        self.set_hold_target(
            self.data.qpos[self._qa : self._qa + 3], self.data.qpos[self._qa + 3 : self._qa + 7]
        )
        self.held = True

    def set_damping(self, on: bool) -> None:
        """Damping mode: the commanded torques are ignored, tau = -kd * joint velocity."""
        self.damping = bool(on)

    def step(self, torque) -> None:
        """Advance one tick applying `torque` (joint side, actuator order, clamped) [N m].

        In damping mode `torque` is ignored. Raises ValueError on a non-finite torque (and
        does not step).
        """
        m, d = self.model, self.data
        raw = self._tau_raw
        if self.damping:
            np.multiply(self._qvel[self._act_dof], self._neg_damping_kd, out=raw)
        else:
            raw[:] = torque
            if not math.isfinite(raw @ raw):
                raise ValueError(f'torque must be finite, got {torque!r}')
        tau = self._tau
        np.maximum(raw, self.torque_lower, out=tau)
        np.minimum(tau, self.torque_upper, out=tau)
        if self._act_is_range:
            np.multiply(tau, self._inv_gear, out=self._ctrl)
        else:
            self._ctrl[self._act] = tau * self._inv_gear
        if self.held:
            self._apply_hold()
        mujoco.mj_step2(m, d)
        self._collect_wrenches()
        mujoco.mj_step1(m, d)
        self.tick += 1
        self._collect_contacts()
        if self.terrain.watching:
            change = self.terrain.update(self._feet(), self.tick * self.dt)
            if change is not None:
                self._changes.append(change)
                if self.terrain.geometry_version != self._terrain_version:
                    self._apply_terrain_geometry()
                    mujoco.mj_step1(m, d)  # collisions against the new geometry
                    self._collect_contacts()

    def inject(self, request: DownstepRequest) -> Decision:
        """Hand a downstep request to the terrain; a rejected one changes nothing."""
        decision = self.terrain.request(request, self._feet(), self.t_s)
        if self.terrain.geometry_version != self._terrain_version:
            self._apply_terrain_geometry()
            mujoco.mj_step1(self.model, self.data)
            self._collect_contacts()
        return decision

    def pop_terrain_changes(self) -> list[TerrainChange]:
        """What the terrain did since the last call (placed, dropped, passed, ...)."""
        if not self._changes:
            return []
        out = self._changes[:]
        self._changes.clear()
        return out

    def observation(self) -> CassieObservation:
        mujoco.mj_subtreeVel(self.model, self.data)
        flat = np.concatenate(
            (
                self._free_q,
                self._v_lin,
                self._xmat_pelvis @ self._w_body,
                self._com,
                self._com_vel,
                self._foot_xpos[0],
                self._foot_xpos[1],
                self._wrench,
                self._contact_f,
                self._tau,
                self._angmom,
                self._qpos,
                self._qvel,
            )
        )
        return CassieObservation(
            self.tick, self.tick * self.dt, flat, self._contact, self.mode, self._nq
        )

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are not zero (e.g. mjWARN_BADQACC: the state was
        reset by MuJoCo after a divergence), by name."""
        out = {}
        for name, w in mujoco.mjtWarning.__members__.items():
            if int(w) < mujoco.mjtWarning.mjNWARNING.value:
                n = int(self.data.warning[int(w)].number)
                if n:
                    out[name] = n
        return out

    def close(self) -> None:
        """Release MuJoCo's memory."""
        self.data = None
        self.model = None

    # --- internals -----------------------------------------------------------------------------

    def _apply_hold(self) -> None:
        """Soft pelvis hold: PD wrench toward the target pose through xfrc_applied.

        F = kp (p* - p) - kd v;  tau = kr * rotvec(q* conj(q)) - dr w  (world frame).
        """
        p = self.params
        x, y, z, qw, qx, qy, qz = self._free_q.tolist()
        vx, vy, vz, wbx, wby, wbz = self._free_v.tolist()
        tx, ty, tz = self.hold_position
        aw, ax, ay, az = self._hold_q
        # error quaternion e = q* (x) conj(q), world frame
        ew = aw * qw + ax * qx + ay * qy + az * qz
        ex = -aw * qx + ax * qw - ay * qz + az * qy
        ey = -aw * qy + ax * qz + ay * qw - az * qx
        ez = -aw * qz - ax * qy + ay * qx + az * qw
        if ew < 0.0:
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        s = math.sqrt(ex * ex + ey * ey + ez * ez)
        k = 2.0 * math.atan2(s, ew) / s if s > 1e-12 else 2.0
        wx, wy, wz = (self._xmat_pelvis @ self._w_body).tolist()  # body -> world
        kp, kd = p.hold_kp_n_per_m, p.hold_kd_ns_per_m
        kr, dr = p.hold_kr_nm_per_rad * k, p.hold_dr_nms_per_rad
        self._xfrc_pelvis[:] = (
            kp * (tx - x) - kd * vx,
            kp * (ty - y) - kd * vy,
            kp * (tz - z) - kd * vz,
            kr * ex - dr * wx,
            kr * ey - dr * wy,
            kr * ez - dr * wz,
        )

    def _collect_contacts(self) -> None:
        """Contact flags of the current state, and which contacts are foot-on-terrain.

        The contact list found here is the one the next mj_step2 solves (it changes neither the
        list nor the contact frames), so `_collect_wrenches` reuses the classification and the
        frames and positions read here.
        """
        fc = []
        left = right = False
        d = self.data
        if d.ncon:
            side_of, is_terrain = self._geom_side, self._is_terrain
            con = d.contact
            for i, (g1, g2) in enumerate(con.geom.tolist()):
                s1, s2 = side_of[g1], side_of[g2]
                if s1 >= 0 and is_terrain[g2]:
                    fc.append((i, s1, -1.0))  # the foot is geom1: force on it is -f
                elif s2 >= 0 and is_terrain[g1]:
                    fc.append((i, s2, 1.0))
                else:
                    continue
                if fc[-1][1] == 0:
                    left = True
                else:
                    right = True
            if fc:
                self._contact_frames, self._contact_pos = con.frame.tolist(), con.pos.tolist()
        self._foot_contacts = fc
        self._contact = (left, right)
        self._contact_f[0] = left
        self._contact_f[1] = right

    def _collect_wrenches(self) -> None:
        """Ground-on-foot wrench per foot from the last constraint solve (mj_contactForce).

        The contact frame's force acts on geom2 (from geom1), so a foot that is geom1 gets minus
        it; rotated to world by the frame (rows = normal, tangents); torque about the foot's
        capsule centre at the same instant.
        """
        acc = [0.0] * 12
        fc = self._foot_contacts
        if fc:
            m, d = self.model, self.data
            frames, pos = self._contact_frames, self._contact_pos
            centres = (self._foot_xpos[0].tolist(), self._foot_xpos[1].tolist())
            buf = self._buf6
            contact_force = mujoco.mj_contactForce
            for i, side, sign in fc:
                contact_force(m, d, i, buf)
                f0, f1, f2, t0, t1, t2 = buf.tolist()
                # rows: normal, tangent 1, tangent 2 (world)
                a0, a1, a2, a3, a4, a5, a6, a7, a8 = frames[i]
                fx = sign * (f0 * a0 + f1 * a3 + f2 * a6)
                fy = sign * (f0 * a1 + f1 * a4 + f2 * a7)
                fz = sign * (f0 * a2 + f1 * a5 + f2 * a8)
                px, py, pz = pos[i]
                cx, cy, cz = centres[side]
                rx, ry, rz = px - cx, py - cy, pz - cz
                o = 6 * side
                acc[o] += fx
                acc[o + 1] += fy
                acc[o + 2] += fz
                acc[o + 3] += sign * (t0 * a0 + t1 * a3 + t2 * a6) + ry * fz - rz * fy
                acc[o + 4] += sign * (t0 * a1 + t1 * a4 + t2 * a7) + rz * fx - rx * fz
                acc[o + 5] += sign * (t0 * a2 + t1 * a5 + t2 * a8) + rx * fy - ry * fx
        self._wrench[:] = acc

    def _feet(self) -> tuple[FootState, FootState]:
        lx, _, lz = self._foot_xpos[0].tolist()
        rx, _, rz = self._foot_xpos[1].tolist()
        return (FootState(lx, lz, self._contact[0]), FootState(rx, rz, self._contact[1]))

    def _apply_terrain_geometry(self) -> None:
        T = self.terrain_params.ground_thickness_m
        boxes = self.terrain.ground_boxes()
        for name, gid in zip(TERRAIN_GEOMS, self.terrain_geom_ids, strict=True):
            x, top = boxes[name.removeprefix('terrain-')]
            self.model.geom_pos[gid] = (x, 0.0, top - T / 2)
        self._terrain_version = self.terrain.geometry_version
