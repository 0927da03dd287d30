"""A URDF of a compiled MuJoCo robot model, for viewers (Foxglove, RViz) and robot_state_publisher.

`urdf_from_model(model)` writes one URDF link per MuJoCo body of the robot (the subtree of the
root body, the pelvis) with the body's name, and one joint per body below the root:

- links: the inertial (mass, principal inertia, its frame), the geoms as URDF primitives, those
  with contact bits as <collision>, the others as <visual> (with their rgba). A box, sphere or
  cylinder is itself; a capsule is a cylinder and two spheres; an ellipsoid (URDF has none) is
  drawn as the capsule along its longest semi-axis whose radius is the mean of the two others;
  a mesh (the reference model) as the box of its bounding box.
- joints: no MuJoCo joint -> fixed; a hinge -> revolute (continuous when unlimited) about the
  hinge axis. The joint origin is the body frame at angle 0, so the URDF joint angle is MuJoCo's
  qpos (the `ref` of the MJCF folded into the origin) and the limits are MuJoCo's ranges:
  /cassie/joint_states drives the URDF as it is. A ball joint (URDF has no spherical joint) is
  written as floating; its pose comes from /tf only.
- the root body's free joint is not a URDF joint: world -> root is a transform (/tf).

Pure: numpy and mujoco, no ROS. MuJoCo requires a hinge's anchor at the body origin here
(every joint of Cassie's model is); another anchor raises ValueError.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from cassie_description.constants import PELVIS_BODY

_G = mujoco.mjtGeom
_J = mujoco.mjtJoint


def _num(v: float) -> str:
    v = float(v)
    return '0' if abs(v) < 1e-12 else f'{v:.9g}'


def _vec(values) -> str:
    return ' '.join(_num(v) for v in values)


def quat_to_matrix(q_wxyz) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w x y z)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q_wxyz, dtype=float))
    return m.reshape(3, 3)


def matrix_to_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z) [rad]."""
    sp = -float(r[2, 0])
    pitch = math.asin(max(-1.0, min(1.0, sp)))
    if abs(sp) < 1.0 - 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: roll folded into yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def rpy_to_matrix(rpy) -> np.ndarray:
    """Inverse of `matrix_to_rpy`: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(parent: ET.Element, pos, rot: np.ndarray) -> None:
    ET.SubElement(parent, 'origin', xyz=_vec(pos), rpy=_vec(matrix_to_rpy(rot)))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=float), float(angle))
    return quat_to_matrix(q)


def _primitives(model: mujoco.MjModel, g: int) -> list[tuple[str, dict, np.ndarray, np.ndarray]]:
    """URDF shapes of geom g: (tag, attributes, position, rotation) in the body frame."""
    t = int(model.geom_type[g])
    size = model.geom_size[g]
    pos = model.geom_pos[g].copy()
    rot = quat_to_matrix(model.geom_quat[g])
    if t == _G.mjGEOM_BOX:
        return [('box', {'size': _vec(2 * size)}, pos, rot)]
    if t == _G.mjGEOM_SPHERE:
        return [('sphere', {'radius': _num(size[0])}, pos, rot)]
    if t == _G.mjGEOM_CYLINDER:
        return [('cylinder', {'radius': _num(size[0]), 'length': _num(2 * size[1])}, pos, rot)]
    if t == _G.mjGEOM_CAPSULE:
        return _capsule(size[0], size[1], pos, rot)
    if t == _G.mjGEOM_ELLIPSOID:
        long_axis = int(np.argmax(size))
        others = [size[i] for i in range(3) if i != long_axis]
        radius = float(np.mean(others))
        # the capsule's own z along the longest semi-axis of the ellipsoid
        to_z = np.eye(3)[:, [(long_axis + 1) % 3, (long_axis + 2) % 3, long_axis]]
        return _capsule(radius, max(float(size[long_axis]) - radius, 0.0), pos, rot @ to_z)
    if t == _G.mjGEOM_MESH:
        aabb = model.geom_aabb[g]  # centre (3) and half sizes (3) in the geom frame
        return [('box', {'size': _vec(2 * aabb[3:])}, pos + rot @ aabb[:3], rot)]
    raise ValueError(f'geom {g} of type {t} has no URDF shape (a plane on a robot body?)')


def _capsule(radius: float, half_length: float, pos, rot):
    out = []
    if half_length > 0.0:
        out.append(
            ('cylinder', {'radius': _num(radius), 'length': _num(2 * half_length)}, pos, rot)
        )
    for s in (-1.0, 1.0) if half_length > 0.0 else (0.0,):
        out.append(('sphere', {'radius': _num(radius)}, pos + rot[:, 2] * s * half_length, rot))
    return out


def _has_contact(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def _rgba(model: mujoco.MjModel, g: int) -> tuple[float, ...]:
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return tuple(round(float(c), 4) for c in rgba)


def _material_name(model: mujoco.MjModel, g: int, n: int) -> str:
    mat = int(model.geom_matid[g])
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, mat) if mat >= 0 else None
    return name or f'rgba-{n}'


def robot_bodies(model: mujoco.MjModel, root: str = PELVIS_BODY) -> list[int]:
    """Body ids of the subtree of `root`, parents first (MuJoCo's body order)."""
    r = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root)
    if r < 0:
        raise ValueError(f'the model has no body {root!r}')
    inside = {r}
    for b in range(r + 1, model.nbody):
        if int(model.body_parentid[b]) in inside:
            inside.add(b)
    return sorted(inside)


def body_name(model: mujoco.MjModel, b: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)


def urdf_from_model(
    model: mujoco.MjModel, robot_name: str = 'cassie', root: str = PELVIS_BODY
) -> str:
    """The URDF text of the robot below (and including) body `root`; see the module docstring."""
    bodies = robot_bodies(model, root)
    robot = ET.Element('robot', name=robot_name)
    materials: dict[tuple[float, ...], str] = {}  # rgba -> name, of the visual geoms
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) in bodies and not _has_contact(model, g):
            materials.setdefault(_rgba(model, g), _material_name(model, g, len(materials)))
    for rgba, name in materials.items():
        ET.SubElement(ET.SubElement(robot, 'material', name=name), 'color', rgba=_vec(rgba))

    for b in bodies:
        link = ET.SubElement(robot, 'link', name=body_name(model, b))
        inertial = ET.SubElement(link, 'inertial')
        _origin(inertial, model.body_ipos[b], quat_to_matrix(model.body_iquat[b]))
        ET.SubElement(inertial, 'mass', value=_num(model.body_mass[b]))
        ixx, iyy, izz = model.body_inertia[b]
        ET.SubElement(
            inertial,
            'inertia',
            ixx=_num(ixx),
            ixy='0',
            ixz='0',
            iyy=_num(iyy),
            iyz='0',
            izz=_num(izz),
        )
        for g in range(model.ngeom):
            if int(model.geom_bodyid[g]) != b:
                continue
            contact = _has_contact(model, g)
            for shape, attrs, pos, rot in _primitives(model, g):
                el = ET.SubElement(link, 'collision' if contact else 'visual')
                _origin(el, pos, rot)
                ET.SubElement(ET.SubElement(el, 'geometry'), shape, attrs)
                if not contact:
                    ET.SubElement(el, 'material', name=materials[_rgba(model, g)])

    for b in bodies[1:]:
        _add_joint(robot, model, b)
    ET.indent(robot, space='  ')
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'


def _add_joint(robot: ET.Element, model: mujoco.MjModel, b: int) -> None:
    name = body_name(model, b)
    parent = body_name(model, int(model.body_parentid[b]))
    n_joints = int(model.body_jntnum[b])
    rot = quat_to_matrix(model.body_quat[b])
    pos = model.body_pos[b]
    if n_joints == 0:
        joint = ET.SubElement(robot, 'joint', name=f'{name}-fixed', type='fixed')
        _origin(joint, pos, rot)
    elif n_joints == 1:
        j = int(model.body_jntadr[b])
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if np.linalg.norm(model.jnt_pos[j]) > 1e-12:
            raise ValueError(f'joint {jname!r}: anchor off the body origin is not supported')
        jt = int(model.jnt_type[j])
        if jt == _J.mjJNT_HINGE:
            axis = model.jnt_axis[j]
            qpos0 = float(model.qpos0[model.jnt_qposadr[j]])
            limited = bool(model.jnt_limited[j])
            joint = ET.SubElement(
                robot, 'joint', name=jname, type='revolute' if limited else 'continuous'
            )
            # body frame at angle 0 = the model's frame (at qpos0) turned back by qpos0
            _origin(joint, pos, rot @ _axis_rotation(axis, -qpos0))
            ET.SubElement(joint, 'axis', xyz=_vec(axis))
            effort, velocity = _actuator_limits(model, j)
            limit = {'effort': _num(effort), 'velocity': _num(velocity)}
            if limited:
                lo, hi = model.jnt_range[j]
                limit |= {'lower': _num(lo), 'upper': _num(hi)}
            ET.SubElement(joint, 'limit', limit)
        elif jt == _J.mjJNT_BALL:
            joint = ET.SubElement(robot, 'joint', name=jname, type='floating')
            _origin(joint, pos, rot)
        else:
            raise ValueError(f'joint {jname!r} of type {jt} has no URDF counterpart here')
    else:
        raise ValueError(f'body {name!r} has {n_joints} joints; URDF allows one per link')
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=name)


def _actuator_limits(model: mujoco.MjModel, j: int) -> tuple[float, float]:
    """URDF effort [N m] and velocity [rad/s] limits of a hinge from the motor driving it
    (gear x ctrlrange; max rpm / gear from the actuator's userdata), 0 for a passive joint."""
    for a in range(model.nu):
        if (
            int(model.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT
            and int(model.actuator_trnid[a, 0]) == j
        ):
            gear = float(model.actuator_gear[a, 0])
            effort = gear * float(np.max(np.abs(model.actuator_ctrlrange[a])))
            rpm = float(model.actuator_user[a, 0]) if model.nuser_actuator > 0 else 0.0
            return abs(effort), rpm * 2 * math.pi / 60 / abs(gear) if gear else 0.0
    return 0.0, 0.0
