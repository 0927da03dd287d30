"""MJCF names of Cassie (the reference Menagerie model and the project's own) and name lookups.

Code resolves qpos/qvel/actuator indices from these names at load time (`CassieIndices`), never
by hard-coded position, so the project's model and an external MJCF load the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

SIDES = ('left', 'right')

PELVIS_BODY = 'cassie-pelvis'
IMU_SITE = 'imu'

# Per-leg joints, from hip to foot (prefix 'left-' / 'right-').
LEG_JOINTS = (
    'hip-roll',
    'hip-yaw',
    'hip-pitch',
    'achilles-rod',  # ball joint: 4 qpos, 3 qvel
    'knee',
    'shin',  # spring, 1500 N m/rad
    'tarsus',
    'heel-spring',  # spring, 1250 N m/rad
    'foot-crank',
    'plantar-rod',
    'foot',
)
ACTUATED_LEG_JOINTS = ('hip-roll', 'hip-yaw', 'hip-pitch', 'knee', 'foot')
SPRING_LEG_JOINTS = ('shin', 'heel-spring')

# Actuators have the names of the joints they drive, in this order (left leg, then right).
ACTUATOR_NAMES = tuple(f'{side}-{joint}' for side in SIDES for joint in ACTUATED_LEG_JOINTS)

# Bodies a contact may touch the ground with.
FOOT_BODIES = {side: f'{side}-foot' for side in SIDES}

# Closed chains: the MJCF's `connect` equalities (body1, body2) per side.
CLOSED_CHAINS = {
    side: (
        (f'{side}-plantar-rod', f'{side}-foot'),
        (f'{side}-achilles-rod', f'{side}-heel-spring'),
    )
    for side in SIDES
}

HOME_KEYFRAME = 'home'


def joint_name(side: str, joint: str) -> str:
    """MJCF name of a leg joint, e.g. joint_name('left', 'knee') == 'left-knee'."""
    if side not in SIDES or joint not in LEG_JOINTS:
        raise ValueError(
            f'unknown leg joint {side!r}/{joint!r}; sides {SIDES}, joints {LEG_JOINTS}'
        )
    return f'{side}-{joint}'


@dataclass(frozen=True)
class CassieIndices:
    """qpos/qvel/actuator indices of a loaded Cassie model, resolved by name."""

    nq: int
    nv: int
    nu: int
    pelvis_body: int
    free_qpos: np.ndarray  # 7 qpos of the floating base: x y z qw qx qy qz
    free_dof: np.ndarray  # 6 dofs of the floating base: vx vy vz wx wy wz
    actuator_ids: np.ndarray  # actuator ids in ACTUATOR_NAMES order
    actuated_qpos: np.ndarray  # qpos index of each actuated joint, ACTUATOR_NAMES order
    actuated_dof: np.ndarray  # dof index of each actuated joint, ACTUATOR_NAMES order
    spring_dof: np.ndarray  # dofs of the springs: left shin, left heel, right shin, right heel
    foot_body: dict  # side -> body id of the foot
    foot_geom: dict  # side -> id of the foot's contact capsule
    gear: np.ndarray  # joint torque per unit ctrl, ACTUATOR_NAMES order [N m]
    torque_limit: np.ndarray  # |joint torque| limit = gear * ctrlrange bound [N m]

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> CassieIndices:
        """Resolve every index by name; raise a ValueError naming what the model lacks."""

        def lookup(objtype, name):
            idx = mujoco.mj_name2id(model, objtype, name)
            if idx < 0:
                raise ValueError(f'the model has no {objtype.name.lower()[5:]} named {name!r}')
            return idx

        pelvis = lookup(mujoco.mjtObj.mjOBJ_BODY, PELVIS_BODY)
        free_jnt = model.body_jntadr[pelvis]
        if free_jnt < 0 or model.jnt_type[free_jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f'body {PELVIS_BODY!r} must carry a free joint')
        qa, da = model.jnt_qposadr[free_jnt], model.jnt_dofadr[free_jnt]

        act_ids, act_q, act_d, gear, limit = [], [], [], [], []
        for name in ACTUATOR_NAMES:
            a = lookup(mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            j = lookup(mujoco.mjtObj.mjOBJ_JOINT, name)
            if model.actuator_trnid[a, 0] != j:
                raise ValueError(f'actuator {name!r} does not drive joint {name!r}')
            act_ids.append(a)
            act_q.append(model.jnt_qposadr[j])
            act_d.append(model.jnt_dofadr[j])
            g = model.actuator_gear[a, 0]
            gear.append(g)
            limit.append(abs(g) * np.max(np.abs(model.actuator_ctrlrange[a])))

        spring = [
            model.jnt_dofadr[lookup(mujoco.mjtObj.mjOBJ_JOINT, joint_name(s, j))]
            for s in SIDES
            for j in SPRING_LEG_JOINTS
        ]
        foot_body, foot_geom = {}, {}
        for side, body in FOOT_BODIES.items():
            b = lookup(mujoco.mjtObj.mjOBJ_BODY, body)
            capsules = [
                g
                for g in range(model.ngeom)
                if model.geom_bodyid[g] == b
                and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            ]
            if len(capsules) != 1:
                raise ValueError(f'body {body!r} must have exactly one capsule (its contact geom)')
            foot_body[side], foot_geom[side] = b, capsules[0]

        return cls(
            nq=model.nq,
            nv=model.nv,
            nu=model.nu,
            pelvis_body=pelvis,
            free_qpos=np.arange(qa, qa + 7),
            free_dof=np.arange(da, da + 6),
            actuator_ids=np.array(act_ids),
            actuated_qpos=np.array(act_q),
            actuated_dof=np.array(act_d),
            spring_dof=np.array(spring),
            foot_body=foot_body,
            foot_geom=foot_geom,
            gear=np.array(gear),
            torque_limit=np.array(limit),
        )
