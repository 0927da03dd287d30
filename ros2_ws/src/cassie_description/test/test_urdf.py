"""The URDF of the robot (cassie_description.urdf): it parses, names every body, and a URDF
reader (MuJoCo's own URDF importer) builds from it the same kinematics as the MJCF."""

from __future__ import annotations

from pathlib import Path
import xml.etree.ElementTree as ET

from cassie_description import model_builder, model_paths
from cassie_description.constants import PELVIS_BODY
from cassie_description.urdf import (
    matrix_to_rpy,
    quat_to_matrix,
    robot_bodies,
    rpy_to_matrix,
    urdf_from_model,
)
import mujoco
import numpy as np
import pytest

MODELS_DIR = Path(__file__).resolve().parents[1] / 'models'
POS_TOL_M = 1e-7  # the URDF writes 9 significant digits
ANGLE_TOL_RAD = 1e-7
N_CONFIGURATIONS = 20


@pytest.fixture(scope='module')
def project():
    """The model the committed URDF is generated from (the builder's spec, compiled)."""
    return model_builder.build_robot_spec().compile()


@pytest.fixture(scope='module')
def scene():
    """The committed scene, as the bridge loads it (its URDF comes from this model)."""
    return mujoco.MjModel.from_xml_path(str(MODELS_DIR / model_builder.SCENE_FILE))


@pytest.fixture(scope='module')
def committed():
    return ET.parse(MODELS_DIR / model_builder.URDF_FILE).getroot()


def _robot_names(model) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in robot_bodies(model)]


def _angle(q1, q2) -> float:
    return 2.0 * np.arccos(min(1.0, abs(float(np.dot(q1, q2)))))


def test_urdf_parses_and_names_every_body(project, committed):
    names = _robot_names(project)
    assert len(names) == 25 and names[0] == PELVIS_BODY
    assert [link.get('name') for link in committed.iter('link')] == names
    joints = list(committed.iter('joint'))
    children = [j.find('child').get('link') for j in joints]
    assert sorted(children) == sorted(names[1:])  # one joint per link, the pelvis is the root
    for j in joints:
        child = mujoco.mj_name2id(project, mujoco.mjtObj.mjOBJ_BODY, j.find('child').get('link'))
        parent = mujoco.mj_id2name(
            project, mujoco.mjtObj.mjOBJ_BODY, int(project.body_parentid[child])
        )
        assert j.find('parent').get('link') == parent
    kinds = [j.get('type') for j in joints]
    types = [int(t) for t in project.jnt_type]
    hinges = types.count(mujoco.mjtJoint.mjJNT_HINGE)
    balls = types.count(mujoco.mjtJoint.mjJNT_BALL)
    assert kinds.count('revolute') + kinds.count('continuous') == hinges == 20
    assert kinds.count('floating') == balls == 2  # the achilles rods' ball joints
    assert kinds.count('fixed') == 2  # the knee springs
    # every visual has a material defined at the top; every shape is a URDF primitive
    defined = {m.get('name') for m in committed.findall('material')}
    for v in committed.iter('visual'):
        assert v.find('material').get('name') in defined
    shapes = {s.tag for g in committed.iter('geometry') for s in g}
    assert shapes <= {'box', 'cylinder', 'sphere'}


def test_urdf_limits_are_the_hinge_ranges(project, committed):
    for j in committed.iter('joint'):
        if j.get('type') != 'revolute':
            continue
        k = mujoco.mj_name2id(project, mujoco.mjtObj.mjOBJ_JOINT, j.get('name'))
        limit = j.find('limit')
        lo, hi = float(limit.get('lower')), float(limit.get('upper'))
        assert np.allclose((lo, hi), project.jnt_range[k], atol=1e-8)
    # the motors' limits reach the actuated joints: the knee, 12.2 x 16 N m
    knee = committed.find("joint[@name='left-knee']/limit")
    assert float(knee.get('effort')) == pytest.approx(12.2 * 16, rel=1e-6)


def _mujoco_model_of_urdf(text: str) -> mujoco.MjModel:
    """MuJoCo's URDF importer on our URDF: static bodies kept, visuals kept; 'floating' (the
    URDF stand-in for a ball joint) read as MuJoCo's URDF extension 'spherical'."""
    text = text.replace('type="floating"', 'type="spherical"')
    text = text.replace(
        '<robot name="cassie">',
        '<robot name="cassie"><mujoco><compiler fusestatic="false" discardvisual="false"'
        ' balanceinertia="true"/></mujoco>',
    )
    return mujoco.MjModel.from_xml_string(text)


def _random_configuration(model, rng) -> np.ndarray:
    q = model.qpos0.copy()
    for k in range(model.njnt):
        a = int(model.jnt_qposadr[k])
        t = int(model.jnt_type[k])
        if t == mujoco.mjtJoint.mjJNT_FREE:
            q[a : a + 3] = rng.uniform(-1, 1, 3)
            quat = rng.normal(size=4)
            q[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        elif t == mujoco.mjtJoint.mjJNT_BALL:
            quat = rng.normal(size=4)
            q[a : a + 4] = quat / np.linalg.norm(quat)
        elif model.jnt_limited[k]:
            q[a] = rng.uniform(*model.jnt_range[k])
        else:
            q[a] = rng.uniform(-np.pi, np.pi)
    return q


def _relative_to_pelvis(model, data, name):
    p = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PELVIS_BODY)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    rp = data.xmat[p].reshape(3, 3)
    pos = rp.T @ (data.xpos[b] - data.xpos[p])
    q = np.zeros(4)
    conj = data.xquat[p] * np.array([1, -1, -1, -1])
    mujoco.mju_mulQuat(q, conj, data.xquat[b])
    return pos, q


def _check_kinematics(model, text: str) -> None:
    urdf_model = _mujoco_model_of_urdf(text)
    names = _robot_names(model)
    assert urdf_model.nbody - 1 == len(names)  # + world
    d, du = mujoco.MjData(model), mujoco.MjData(urdf_model)
    rng = np.random.default_rng(3)
    for _ in range(N_CONFIGURATIONS):
        d.qpos[:] = _random_configuration(model, rng)
        mujoco.mj_kinematics(model, d)
        # the URDF's joints by name, with MuJoCo's qpos values (the URDF angle is qpos)
        for k in range(urdf_model.njnt):
            name = mujoco.mj_id2name(urdf_model, mujoco.mjtObj.mjOBJ_JOINT, k)
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            assert j >= 0, name
            n = 4 if int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_BALL else 1
            a, au = int(model.jnt_qposadr[j]), int(urdf_model.jnt_qposadr[k])
            du.qpos[au : au + n] = d.qpos[a : a + n]
        mujoco.mj_kinematics(urdf_model, du)
        for name in names:
            p, q = _relative_to_pelvis(model, d, name)
            pu, qu = _relative_to_pelvis(urdf_model, du, name)
            assert np.abs(p - pu).max() < POS_TOL_M, name
            assert _angle(q, qu) < ANGLE_TOL_RAD, name


def test_a_urdf_reader_builds_the_models_kinematics(project, committed, scene):
    """Body poses relative to the pelvis, over random configurations (joints in their ranges,
    the rods' ball joints anywhere), from MuJoCo's URDF importer against the MJCF: the committed
    URDF against the builder's model, the bridge's (from the loaded scene) against the scene."""
    _check_kinematics(project, ET.tostring(committed, encoding='unicode'))
    _check_kinematics(scene, urdf_from_model(scene))


def test_shapes_sit_where_the_geoms_are(project, committed):
    """The first URDF shape of each geom (box / cylinder / the capsule's cylinder) at the geom's
    position, along its z axis; capsule end spheres at +-half-length."""
    links = {link.get('name'): link for link in committed.iter('link')}
    for b in robot_bodies(project):
        name = mujoco.mj_id2name(project, mujoco.mjtObj.mjOBJ_BODY, b)
        elements = [e for e in links[name] if e.tag in ('visual', 'collision')]
        i = 0
        for g in range(project.ngeom):
            if int(project.geom_bodyid[g]) != b:
                continue
            t = int(project.geom_type[g])
            origin = elements[i].find('origin')
            pos = np.array(origin.get('xyz').split(), dtype=float)
            rot = rpy_to_matrix(np.array(origin.get('rpy').split(), dtype=float))
            shape = elements[i].find('geometry')[0]
            size = project.geom_size[g]
            if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:  # drawn as a capsule (module docstring)
                i += 3
                continue
            assert np.abs(pos - project.geom_pos[g]).max() < POS_TOL_M, name
            rg = quat_to_matrix(project.geom_quat[g])
            assert np.abs(rot[:, 2] - rg[:, 2]).max() < 1e-7, name
            if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
                assert shape.tag == 'cylinder'
                assert float(shape.get('length')) == pytest.approx(2 * size[1], rel=1e-8)
                for k, s in ((1, -1), (2, 1)):
                    end = np.array(elements[i + k].find('origin').get('xyz').split(), dtype=float)
                    expected = project.geom_pos[g] + s * size[1] * rg[:, 2]
                    assert np.abs(end - expected).max() < 1e-7, name
                i += 3
            else:
                assert shape.tag == {mujoco.mjtGeom.mjGEOM_BOX: 'box'}.get(t, 'cylinder'), name
                i += 1
            contact = bool(project.geom_contype[g] or project.geom_conaffinity[g])
            assert elements[i - 1].tag == ('collision' if contact else 'visual')
        assert i == len(elements), name


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        r = quat_to_matrix(q / np.linalg.norm(q))
        assert np.abs(rpy_to_matrix(matrix_to_rpy(r)) - r).max() < 1e-12
    r = rpy_to_matrix((0.3, np.pi / 2, -0.4))  # gimbal lock
    assert np.abs(rpy_to_matrix(matrix_to_rpy(r)) - r).max() < 1e-12


def test_the_reference_model_gets_a_urdf_too():
    """The Menagerie model (meshes: drawn as their bounding boxes) has the same bodies."""
    try:
        path = model_paths.reference_scene_path()
    except FileNotFoundError as error:
        pytest.skip(f'reference model absent: {error}')
    reference = mujoco.MjModel.from_xml_path(str(path))
    text = urdf_from_model(reference)
    root = ET.fromstring(text)
    assert [link.get('name') for link in root.iter('link')] == _robot_names(reference)
    _check_kinematics(reference, text)


def test_unsupported_joints_are_refused():
    slide = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><body name="{PELVIS_BODY}"><freejoint/><geom size="0.1"/>'
        '<body name="b"><joint type="slide"/><geom size="0.1"/></body></body></worldbody>'
        '</mujoco>'
    )
    with pytest.raises(ValueError, match='no URDF counterpart'):
        urdf_from_model(slide)
    offset = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><body name="{PELVIS_BODY}"><freejoint/><geom size="0.1"/>'
        '<body name="b"><joint pos="0 0 0.1"/><geom size="0.1"/></body></body></worldbody>'
        '</mujoco>'
    )
    with pytest.raises(ValueError, match='anchor off the body origin'):
        urdf_from_model(offset)
    with pytest.raises(ValueError, match='no body'):
        urdf_from_model(slide, root='nothing')
