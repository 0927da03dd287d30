"""The project's Cassie MJCF against the reference (Menagerie), its generated files, the floor."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from cassie_description import cassie_parameters as cp
from cassie_description import model_builder, model_paths
from cassie_description.constants import FOOT_BODIES, SIDES, CassieIndices
import mujoco
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[4]
GENERATOR = REPO / 'scripts' / 'generate_cassie_model.py'
MODELS_DIR = Path(__file__).resolve().parents[1] / 'models'

# The committed XML is MjSpec.to_xml output: numbers rounded to 6 significant digits (angles in
# rad, orientations as quats). Measured against the reference: joint ranges <= 3.4e-6 rad,
# quats <= 5.4e-7, keyframe <= 1e-7, anchors <= 8.3e-7 m. The tolerances below allow for that.
ANGLE_TOL_RAD = 1e-5
LENGTH_TOL_M = 1e-6
KINEMATICS_POS_TOL_M = 1e-5  # world body positions (the brief allows 1 mm)
KINEMATICS_ANGLE_TOL_RAD = 1e-5  # world body orientations
N_RANDOM_CONFIGURATIONS = 20
FALL_DURATION_S = 1.0
MAX_PENETRATION_M = 0.005


@pytest.fixture(scope='module')
def project():
    # The committed source-tree file (an installed share dir may be older than the tree).
    return mujoco.MjModel.from_xml_path(str(MODELS_DIR / model_builder.SCENE_FILE))


@pytest.fixture(scope='module')
def reference():
    try:
        path = model_paths.reference_scene_path()
    except FileNotFoundError as error:
        pytest.skip(f'reference model absent, comparison impossible: {error}')
    return mujoco.MjModel.from_xml_path(str(path))


def _names(model, objtype, count):
    return [mujoco.mj_id2name(model, objtype, i) for i in range(count)]


def _angle_between_quats(q1, q2) -> float:
    """Rotation angle [rad] between two unit quaternions (sign-invariant)."""
    dot = min(1.0, abs(float(np.dot(q1, q2))))
    return 2.0 * np.arccos(dot)


def _inertia_in_body(model, b) -> np.ndarray:
    """Full 3x3 inertia about the CoM in the body frame [kg m^2]."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[b])
    R = R.reshape(3, 3)
    return R @ np.diag(model.body_inertia[b]) @ R.T


def _collision_geoms(model):
    return [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]


def _robot_geoms(model):
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]


# --- sizes and names ----------------------------------------------------------------------------


def test_sizes_and_names_are_the_references(project, reference):
    for size in (
        'nq',
        'nv',
        'nu',
        'neq',
        'nbody',
        'njnt',
        'nsensor',
        'nsensordata',
        'nsite',
        'nkey',
    ):
        assert getattr(project, size) == getattr(reference, size), size
    assert (project.nq, project.nv, project.nu, project.neq, project.nbody) == (35, 32, 10, 4, 26)
    for objtype, count in (
        (mujoco.mjtObj.mjOBJ_BODY, 'nbody'),
        (mujoco.mjtObj.mjOBJ_JOINT, 'njnt'),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, 'nu'),
        (mujoco.mjtObj.mjOBJ_SENSOR, 'nsensor'),
        (mujoco.mjtObj.mjOBJ_SITE, 'nsite'),
        (mujoco.mjtObj.mjOBJ_KEY, 'nkey'),
        (mujoco.mjtObj.mjOBJ_CAMERA, 'ncam'),
    ):
        n = getattr(reference, count)
        assert _names(project, objtype, n) == _names(reference, objtype, n), objtype
    assert list(project.body_parentid) == list(reference.body_parentid)
    assert list(project.jnt_type) == list(reference.jnt_type)
    assert list(project.jnt_qposadr) == list(reference.jnt_qposadr)
    assert list(project.jnt_dofadr) == list(reference.jnt_dofadr)


def test_simulation_options_are_the_references(project, reference):
    for option in (
        'timestep',
        'integrator',
        'solver',
        'cone',
        'jacobian',
        'iterations',
        'tolerance',
    ):
        assert getattr(project.opt, option) == getattr(reference.opt, option), option
    np.testing.assert_array_equal(project.opt.gravity, reference.opt.gravity)
    assert project.opt.timestep == cp.TIMESTEP_S


# --- mass properties -----------------------------------------------------------------------------


def test_masses_are_the_references(project, reference):
    np.testing.assert_allclose(project.body_mass, reference.body_mass, rtol=1e-12, atol=0)
    total = project.body_subtreemass[0]
    assert total == pytest.approx(reference.body_subtreemass[0], rel=1e-12)
    assert total == pytest.approx(33.312, abs=1e-9)
    np.testing.assert_allclose(project.body_ipos, reference.body_ipos, rtol=0, atol=1e-12)


def test_inertias_are_the_references(project, reference):
    for b in range(1, reference.nbody):
        I_ref, I_project = _inertia_in_body(reference, b), _inertia_in_body(project, b)
        scale = np.max(reference.body_inertia[b])
        name = reference.body(b).name
        np.testing.assert_allclose(I_project, I_ref, rtol=0, atol=1e-5 * scale, err_msg=name)


# --- joints, actuators, sensors, closed chains, keyframe -----------------------------------------


def test_joints_are_the_references(project, reference):
    np.testing.assert_array_equal(project.jnt_limited, reference.jnt_limited)
    np.testing.assert_allclose(project.jnt_range, reference.jnt_range, atol=ANGLE_TOL_RAD)
    np.testing.assert_allclose(project.jnt_axis, reference.jnt_axis, atol=1e-12)
    np.testing.assert_allclose(project.jnt_pos, reference.jnt_pos, atol=1e-12)
    np.testing.assert_allclose(project.qpos0, reference.qpos0, atol=ANGLE_TOL_RAD)
    np.testing.assert_allclose(project.qpos_spring, reference.qpos_spring, atol=ANGLE_TOL_RAD)
    np.testing.assert_array_equal(project.jnt_stiffness, reference.jnt_stiffness)
    np.testing.assert_array_equal(project.dof_damping, reference.dof_damping)
    np.testing.assert_array_equal(project.dof_armature, reference.dof_armature)
    np.testing.assert_array_equal(project.dof_frictionloss, reference.dof_frictionloss)
    springs = {project.joint(j).name: project.jnt_stiffness[j] for j in range(project.njnt)}
    for side in SIDES:
        assert springs[f'{side}-shin'] == 1500.0
        assert springs[f'{side}-heel-spring'] == 1250.0


def test_actuators_are_the_references(project, reference):
    np.testing.assert_array_equal(project.actuator_gear, reference.actuator_gear)
    np.testing.assert_array_equal(project.actuator_ctrlrange, reference.actuator_ctrlrange)
    np.testing.assert_array_equal(project.actuator_ctrllimited, reference.actuator_ctrllimited)
    np.testing.assert_array_equal(project.actuator_forcelimited, reference.actuator_forcelimited)
    np.testing.assert_array_equal(project.actuator_trntype, reference.actuator_trntype)
    np.testing.assert_array_equal(project.actuator_trnid, reference.actuator_trnid)
    for field in ('dyntype', 'gaintype', 'biastype', 'gainprm', 'biasprm', 'dynprm', 'user'):
        key = f'actuator_{field}'
        np.testing.assert_array_equal(getattr(project, key), getattr(reference, key), err_msg=key)


def test_sensors_are_the_references(project, reference):
    for field in ('type', 'objtype', 'objid', 'dim', 'adr', 'noise', 'cutoff', 'user'):
        key = f'sensor_{field}'
        np.testing.assert_array_equal(getattr(project, key), getattr(reference, key), err_msg=key)
    np.testing.assert_allclose(project.site_pos, reference.site_pos, atol=1e-12)


def test_closed_chains_are_the_references(project, reference):
    for field in ('type', 'obj1id', 'obj2id', 'objtype', 'active0', 'solref', 'solimp'):
        key = f'eq_{field}'
        np.testing.assert_array_equal(getattr(project, key), getattr(reference, key), err_msg=key)
    np.testing.assert_allclose(project.eq_data, reference.eq_data, atol=LENGTH_TOL_M)
    np.testing.assert_array_equal(project.eq_solref, np.tile([0.005, 1.0], (4, 1)))


def test_home_keyframe_is_the_references(project, reference):
    np.testing.assert_allclose(project.key_qpos, reference.key_qpos, rtol=0, atol=1e-6)
    data = mujoco.MjData(project)
    mujoco.mj_resetDataKeyframe(project, data, project.key('home').id)
    np.testing.assert_allclose(data.qpos, cp.HOME_QPOS, rtol=0, atol=1e-6)
    assert data.qpos[2] == pytest.approx(1.0059301, abs=1e-6)


# --- kinematics over random configurations -------------------------------------------------------


def _random_qpos(model, rng) -> np.ndarray:
    """A configuration with every limited hinge within its range; others within +-0.5 rad."""
    qpos = model.qpos0.copy()
    for j in range(model.njnt):
        a = model.jnt_qposadr[j]
        kind = model.jnt_type[j]
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            qpos[a : a + 3] = rng.uniform(-1.0, 1.0, 3) + [0.0, 0.0, 1.0]
            quat = rng.normal(size=4)
            qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            axis = rng.normal(size=3)
            quat = np.zeros(4)
            mujoco.mju_axisAngle2Quat(quat, axis / np.linalg.norm(axis), rng.uniform(-0.5, 0.5))
            qpos[a : a + 4] = quat
        elif model.jnt_limited[j]:
            qpos[a] = rng.uniform(*model.jnt_range[j])
        else:
            qpos[a] = model.qpos0[a] + rng.uniform(-0.5, 0.5)
    return qpos


def test_world_poses_of_every_body_match_over_random_configurations(project, reference):
    rng = np.random.default_rng(20261213)
    d_project, d_reference = mujoco.MjData(project), mujoco.MjData(reference)
    worst_pos, worst_angle = 0.0, 0.0
    for _ in range(N_RANDOM_CONFIGURATIONS):
        qpos = _random_qpos(reference, rng)
        d_project.qpos[:], d_reference.qpos[:] = qpos, qpos
        mujoco.mj_kinematics(project, d_project)
        mujoco.mj_kinematics(reference, d_reference)
        worst_pos = max(worst_pos, np.max(np.abs(d_project.xpos - d_reference.xpos)))
        worst_pos = max(worst_pos, np.max(np.abs(d_project.site_xpos - d_reference.site_xpos)))
        for b in range(1, reference.nbody):
            angle = _angle_between_quats(d_project.xquat[b], d_reference.xquat[b])
            worst_angle = max(worst_angle, angle)
        for g in _collision_geoms(reference):  # geom ids are the reference's (same geom order)
            worst_pos = max(
                worst_pos, np.max(np.abs(d_project.geom_xpos[g] - d_reference.geom_xpos[g]))
            )
    assert worst_pos < KINEMATICS_POS_TOL_M, f'a body or geom is {worst_pos:.3g} m off'
    assert worst_angle < KINEMATICS_ANGLE_TOL_RAD, f'a body is rotated {worst_angle:.3g} rad off'


# --- geometry ------------------------------------------------------------------------------------


def test_collision_geoms_are_the_references(project, reference):
    assert project.ngeom - 1 == reference.ngeom - 1 == len(_robot_geoms(reference))  # + floor
    np.testing.assert_array_equal(project.geom_bodyid, reference.geom_bodyid)
    collision = _collision_geoms(reference)
    assert _collision_geoms(project) == collision
    for field in ('type', 'contype', 'conaffinity', 'condim', 'priority', 'group'):
        key = f'geom_{field}'
        np.testing.assert_array_equal(
            getattr(project, key)[collision], getattr(reference, key)[collision], err_msg=key
        )
    for field in ('size', 'pos', 'friction', 'solref', 'solimp', 'margin', 'gap', 'solmix'):
        key = f'geom_{field}'
        np.testing.assert_allclose(
            getattr(project, key)[collision],
            getattr(reference, key)[collision],
            atol=LENGTH_TOL_M,
            err_msg=key,
        )
    for g in collision:
        angle = _angle_between_quats(project.geom_quat[g], reference.geom_quat[g])
        assert angle < ANGLE_TOL_RAD, project.geom(g).name


def test_feet_are_single_capsules_of_the_reference(project, reference):
    for side in SIDES:
        feet = []
        for model in (project, reference):
            body = model.body(FOOT_BODIES[side]).id
            geoms = [g for g in _collision_geoms(model) if model.geom_bodyid[g] == body]
            assert len(geoms) == 1
            feet.append(geoms[0])
        g_project, g_reference = feet
        assert project.geom_type[g_project] == mujoco.mjtGeom.mjGEOM_CAPSULE
        np.testing.assert_allclose(project.geom_size[g_project, :2], (0.02, 0.08), atol=1e-6)
        np.testing.assert_allclose(
            project.geom_size[g_project], reference.geom_size[g_reference], atol=LENGTH_TOL_M
        )
        np.testing.assert_allclose(
            project.geom_pos[g_project], reference.geom_pos[g_reference], atol=LENGTH_TOL_M
        )
        bits = cp.COLLISION_BITS[side]
        assert (project.geom_contype[g_project], project.geom_conaffinity[g_project]) == bits


def test_visual_geoms_are_primitives_without_contact(project):
    collision = set(_collision_geoms(project))
    visual = [g for g in _robot_geoms(project) if g not in collision]
    assert len(visual) == project.nbody - 1  # one primitive per body
    primitives = ('mjGEOM_BOX', 'mjGEOM_CAPSULE', 'mjGEOM_CYLINDER', 'mjGEOM_ELLIPSOID')
    for g in visual:
        assert mujoco.mjtGeom(project.geom_type[g]).name in primitives
        assert project.geom_group[g] == 2
    assert project.nmesh == 0 and project.nhfield == 0


# --- generated files -----------------------------------------------------------------------------


def test_committed_xml_is_the_builder_output():
    for name, text in model_builder.generated_files().items():
        assert (MODELS_DIR / name).read_text() == text, f'{name} is stale: run {GENERATOR.name}'


def test_generator_check_passes_on_committed_files_and_fails_on_a_stale_one(tmp_path):
    ok = subprocess.run(
        [sys.executable, str(GENERATOR), '--check'], capture_output=True, text=True
    )
    assert ok.returncode == 0, ok.stdout + ok.stderr
    for name, text in model_builder.generated_files().items():
        (tmp_path / name).write_text(text)
    robot = tmp_path / model_builder.ROBOT_FILE
    robot.write_text(robot.read_text().replace('stiffness="1500"', 'stiffness="1400"', 1))
    stale = subprocess.run(
        [sys.executable, str(GENERATOR), '--check', '--out', str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert stale.returncode == 1
    assert 'cassie.xml' in stale.stderr


def test_in_memory_spec_compiles_to_the_committed_model(project):
    built = model_builder.build_robot_spec().compile()
    np.testing.assert_allclose(built.body_mass, project.body_mass[: built.nbody])
    np.testing.assert_allclose(built.jnt_range, project.jnt_range, atol=ANGLE_TOL_RAD)
    np.testing.assert_allclose(built.key_qpos, project.key_qpos, atol=1e-6)


# --- mirror --------------------------------------------------------------------------------------


def test_right_leg_is_the_mirror_of_the_left():
    right = {link.name: link for link in model_builder.leg_links('right')}
    left = {link.name: link for link in model_builder.leg_links('left')}
    assert right['hip-roll'].joint.range_deg == (-22.5, 15)  # roll sense flips
    assert right['hip-pitch'].joint.range_deg == left['hip-pitch'].joint.range_deg
    assert right['hip-roll'].pos_m == (0.021, -0.135, 0.0)
    assert right['achilles-rod'].pos_m == (0.0, 0.0, -0.045)
    for link in right.values():
        if link.xyaxes is not None:
            x, y = np.reshape(link.xyaxes, (2, 3))
            assert abs(np.dot(x, y)) < 1e-4  # still a right-handed orthonormal frame
    with pytest.raises(ValueError, match='side must be'):
        model_builder.leg_links('middle')


# --- on the floor --------------------------------------------------------------------------------


def _foot_floor_contacts(model, data) -> dict[str, int]:
    floor = model.geom('floor').id
    idx = CassieIndices.from_model(model)
    counts = dict.fromkeys(SIDES, 0)
    for c in data.contact[: data.ncon]:
        for side in SIDES:
            if {c.geom1, c.geom2} == {floor, idx.foot_geom[side]}:
                counts[side] += 1
    return counts


def _fall_from_home(model) -> tuple[np.ndarray, float, dict]:
    """Zero torque from `home` for FALL_DURATION_S: qpos per step, worst penetration, contacts."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key('home').id)
    mujoco.mj_forward(model, data)
    contacts_at_home = _foot_floor_contacts(model, data)
    trajectory, deepest = [], 0.0
    for _ in range(round(FALL_DURATION_S / model.opt.timestep)):
        mujoco.mj_step(model, data)
        trajectory.append(data.qpos.copy())
        if data.ncon:
            deepest = max(deepest, -float(np.min(data.contact.dist[: data.ncon])))
    return np.array(trajectory), deepest, contacts_at_home


def test_home_stands_on_the_floor_and_zero_torque_falls_onto_it(project):
    trajectory, deepest, contacts = _fall_from_home(project)
    assert contacts['left'] >= 1 and contacts['right'] >= 1, contacts  # both feet on the floor
    assert np.all(np.isfinite(trajectory))
    assert deepest < MAX_PENETRATION_M, f'a geom sank {deepest * 1e3:.1f} mm into the floor'
    pelvis_z = trajectory[:, 2]
    assert pelvis_z[-1] < 0.5, 'zero torque must collapse the robot (springs, no controller)'
    assert pelvis_z.min() > 0.1, 'the pelvis went through the floor'


def test_zero_torque_fall_follows_the_reference(project, reference):
    ours, _, contacts_ours = _fall_from_home(project)
    theirs, _, contacts_theirs = _fall_from_home(reference)
    assert contacts_ours == contacts_theirs
    worst = float(np.max(np.abs(ours - theirs)))
    assert worst < 1e-3, f'qpos differs from the reference by {worst:.3g} during the fall'


def test_geoms_added_in_code_reach_the_robot_only_with_explicit_bits(project):
    spec = model_paths.load_scene_spec('project')
    plain = spec.worldbody.add_geom(name='plain', type=mujoco.mjtGeom.mjGEOM_BOX, size=[1, 1, 1])
    assert (plain.contype, plain.conaffinity) == (0, 0)  # the robot's default reaches it
    spec.delete(plain)
    height_m = 0.1  # a platform under the feet, the home pose raised by its height
    model_builder.add_ground_geom(
        spec, 'platform', 'box', (1.0, 1.0, height_m / 2), (0, 0, height_m / 2)
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key('home').id)
    data.qpos[2] += height_m
    mujoco.mj_forward(model, data)
    platform = model.geom('platform').id
    idx = CassieIndices.from_model(model)
    for side in SIDES:
        on_platform = [
            c
            for c in data.contact[: data.ncon]
            if {c.geom1, c.geom2} == {platform, idx.foot_geom[side]}
        ]
        assert on_platform, f'the {side} foot does not touch the added platform'
    assert model.geom_contype[platform] == cp.GROUND_CONTACT['contype']
    assert model.geom_conaffinity[platform] == cp.GROUND_CONTACT['conaffinity']
    with pytest.raises(ValueError, match='geom_type'):
        model_builder.add_ground_geom(spec, 'bad', 'mesh', (1, 1, 1), (0, 0, 0))


# --- names and paths -----------------------------------------------------------------------------


def test_cassie_indices_are_the_same_on_both_models(project, reference):
    ours, theirs = CassieIndices.from_model(project), CassieIndices.from_model(reference)
    for field in ours.__dataclass_fields__:
        a, b = getattr(ours, field), getattr(theirs, field)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=field)
        else:
            assert a == b, field


def test_model_paths_find_the_project_and_explain_a_missing_reference(tmp_path, monkeypatch):
    assert model_paths.scene_path('project').name == 'scene.xml'
    assert (
        model_paths.scene_path(model_paths.project_scene_path())
        == model_paths.project_scene_path()
    )
    monkeypatch.setenv(model_paths.SHARED_ENV, str(tmp_path))
    assert model_paths.shared_dir() == tmp_path
    with pytest.raises(FileNotFoundError, match=model_paths.SHARED_ENV):
        model_paths.reference_scene_path()
    with pytest.raises(ValueError, match='project'):
        model_paths.scene_path('menagerie')
    with pytest.raises(FileNotFoundError, match='does not exist'):
        model_paths.scene_path(tmp_path / 'missing.xml')


def test_default_shared_dir_is_next_to_the_repo(monkeypatch):
    monkeypatch.delenv(model_paths.SHARED_ENV, raising=False)
    assert model_paths.shared_dir() == REPO.parent / 'shared'
    assert os.path.samefile(model_paths.repo_root(), REPO)
