"""CassieSim on the real model: terrain geometry, unplanned drop, clamping, hold, determinism."""

import math

from cassie_mujoco_bridge.params import SimParams, TerrainParams
from cassie_mujoco_bridge.sim import (
    MODE_DAMPING,
    MODE_HELD,
    MODE_RUNNING,
    TERRAIN_GEOMS,
    CassieSim,
    resolve_model_path,
)
from cassie_mujoco_bridge.terrain import DownstepRequest, Kind, Phase
import mujoco
import numpy as np
import pytest

G = 9.81


def _model_name() -> str:
    for name in ('project', 'reference'):
        try:
            resolve_model_path(name)
            return name
        except FileNotFoundError:
            continue
    pytest.skip('neither the project model nor the reference model is available')


@pytest.fixture(scope='module')
def model_name():
    return _model_name()


def make_sim(model_name, **terrain) -> CassieSim:
    return CassieSim(SimParams(model_path=model_name), TerrainParams(**terrain))


class JointPD:
    """Joint PD toward the keyframe on the actuated joints (a test stand-in for a controller)."""

    def __init__(self, sim: CassieSim):
        self.sim = sim
        self.q_home = sim.data.qpos[sim.idx.actuated_qpos].copy()
        self.kp = np.tile([200.0, 200.0, 200.0, 200.0, 40.0], 2)
        self.kd = np.tile([8.0, 8.0, 8.0, 8.0, 1.0], 2)

    def __call__(self) -> np.ndarray:
        s = self.sim
        q = s.data.qpos[s.idx.actuated_qpos]
        v = s.data.qvel[s.idx.actuated_dof]
        return self.kp * (self.q_home - q) - self.kd * v


def run(sim, ticks, law, target_z=None, z_from=None):
    """Step `ticks` with torque law(); optionally ramp the hold's target z from z_from to
    target_z over the run (linear)."""
    p0 = sim.hold_position
    for k in range(ticks):
        if target_z is not None:
            a = min(1.0, (k + 1) / max(1, ticks // 2))
            z = z_from + a * (target_z - z_from)
            sim.set_hold_target((p0[0], p0[1], z))
        sim.step(law())


def foot_bottoms(sim) -> np.ndarray:
    """Lowest point (z) of each foot capsule [m]."""
    m, d = sim.model, sim.data
    out = []
    for g in sim.foot_geom_ids:
        r, half = m.geom_size[g, 0], m.geom_size[g, 1]
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        c = d.geom_xpos[g]
        out.append(min(c[2] + half * axis[2], c[2] - half * axis[2]) - r)
    return np.array(out)


# --- terrain in the simulation ------------------------------------------------------------------


@pytest.mark.parametrize('h', [0.0, 0.1, 0.2])
def test_a_foot_resting_on_the_section_is_h_lower(model_name, h):
    sim = make_sim(model_name)
    pd = JointPD(sim)
    z_home = sim.observation().p_pelvis_in_world[2]
    run(sim, 400, pd, target_z=z_home + 0.12, z_from=z_home)  # lift the feet off the ground
    assert not any(sim.observation().contact)
    d = sim.inject(DownstepRequest(int(Kind.PLANNED), h, 0.6, -0.3))  # under both feet
    assert d.accepted, d.reason
    run(sim, 1200, pd, target_z=z_home - h, z_from=z_home + 0.12)  # put them down again
    obs = sim.observation()
    assert all(obs.contact)
    # Resting on the section's top at -h (up to the contact penetration, < 2 mm).
    np.testing.assert_allclose(foot_bottoms(sim), -h, atol=2e-3)
    # And the section's geom really is where the terrain says.
    top = (
        sim.model.geom_pos[sim.terrain_geom_ids[1], 2] + sim.terrain_params.ground_thickness_m / 2
    )
    assert top == pytest.approx(-h)
    # The weight rests on the feet, not only on the hold: vertical ground force > 20 N each.
    assert (obs.wrench_feet_in_world[:, 2] > 20.0).all()


def test_unplanned_section_drops_when_the_swing_foot_approaches(model_name):
    h = 0.1
    sim = make_sim(model_name, approach_height_m=0.05)
    pd = JointPD(sim)
    z_home = sim.observation().p_pelvis_in_world[2]
    run(sim, 400, pd, target_z=z_home + 0.15, z_from=z_home)
    assert sim.inject(DownstepRequest(int(Kind.UNPLANNED), h, 0.6, -0.3)).accepted
    assert sim.terrain.phase is Phase.ARMED
    # Hover well above the approach height: the section stays level.
    run(sim, 400, pd)
    assert foot_bottoms(sim).min() > 0.08
    assert sim.terrain.current_depth_m == 0.0
    assert not any(c.what == 'dropped' for c in sim.pop_terrain_changes())
    # Lower slowly; record the feet every tick until the drop.
    p0 = sim.hold_position
    bottoms = []
    drop_tick = None
    for k in range(3000):
        sim.set_hold_target((p0[0], p0[1], z_home + 0.15 - 0.0002 * k))
        sim.step(pd())
        bottoms.append(sim.observation().p_feet_in_world[:, 2] - sim.foot_radius_m)
        if any(c.what == 'dropped' for c in sim.pop_terrain_changes()):
            drop_tick = k
            break
    assert drop_tick is not None, 'the section never dropped'
    b = np.array(bottoms)
    # The drop came at the first tick a foot bottom was below 5 cm, and not before.
    assert b[-1].min() < 0.05
    assert (b[:-1].min(axis=1) >= 0.05).all()
    assert sim.terrain.current_depth_m == h
    assert not any(sim.observation().contact)  # the foot had not touched the level section
    run(sim, 1500, pd, target_z=z_home - h, z_from=sim.hold_position[2])
    np.testing.assert_allclose(foot_bottoms(sim), -h, atol=2e-3)


def test_bad_events_change_nothing_in_the_simulation(model_name):
    sim = make_sim(model_name)
    pd = JointPD(sim)
    run(sim, 50, pd)
    geoms = sim.model.geom_pos[sim.terrain_geom_ids].copy()
    q, v, ncon = sim.data.qpos.copy(), sim.data.qvel.copy(), sim.data.ncon
    for bad in (
        DownstepRequest(0, math.nan, 0.0, 0.5),
        DownstepRequest(0, -0.1, 0.0, 0.5),
        DownstepRequest(0, 0.5, 0.0, 0.5),
        DownstepRequest(3, 0.1, 0.0, 0.5),
        DownstepRequest(0, 0.1, -1.0, 0.5),
        DownstepRequest(0, 0.1, 0.0, -0.2),
    ):
        d = sim.inject(bad)
        assert not d.accepted and d.reason
    assert np.array_equal(sim.model.geom_pos[sim.terrain_geom_ids], geoms)
    assert np.array_equal(sim.data.qpos, q) and np.array_equal(sim.data.qvel, v)
    assert sim.data.ncon == ncon and not sim.terrain.status().active
    # While an event is under way, another is rejected.
    assert sim.inject(DownstepRequest(1, 0.1, 0.0, 0.5)).accepted
    geoms = sim.model.geom_pos[sim.terrain_geom_ids].copy()
    d = sim.inject(DownstepRequest(0, 0.05, 0.0, 2.0))
    assert not d.accepted and 'under way' in d.reason
    assert np.array_equal(sim.model.geom_pos[sim.terrain_geom_ids], geoms)


def test_terrain_geoms_collide_with_the_robot(model_name):
    sim = make_sim(model_name)
    m = sim.model
    for name in TERRAIN_GEOMS:
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 15
    # No floor plane is left that would hold a foot up over a lowered section.
    planes = [
        g
        for g in range(m.ngeom)
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
        and (m.geom_contype[g] or m.geom_conaffinity[g])
    ]
    assert planes == []


# --- stepping ----------------------------------------------------------------------------------


def _random_torques(sim, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.3, 0.3, (n, sim.model.nu)) * sim.torque_upper


def _trace(sim, torques, inject_at=100, release_at=200):
    states = []
    for k, tau in enumerate(torques):
        if k == inject_at:
            assert sim.inject(DownstepRequest(1, 0.1, 0.0, 0.3)).accepted
        if k == release_at:
            sim.release()
        sim.step(tau)
        o = sim.observation()
        states.append(
            np.concatenate(
                [
                    o.qpos,
                    o.qvel,
                    o.wrench_feet_in_world.ravel(),
                    o.p_com_in_world,
                    o.v_com_in_world,
                ]
            )
        )
    return np.array(states)


def test_two_runs_fed_the_same_torques_are_bit_identical(model_name):
    a, b = make_sim(model_name), make_sim(model_name)
    torques = _random_torques(a, 600, seed=1)
    sa, sb = _trace(a, torques), _trace(b, torques)
    assert np.array_equal(sa, sb)  # bitwise
    # reset() gives the same run again
    a.reset()
    assert np.array_equal(_trace(a, torques), sa)
    # ... and different torques give a different run (the comparison can fail).
    a.reset()
    torques[300, 0] += 1.0
    assert not np.array_equal(_trace(a, torques), sa)


def test_torques_are_clamped_to_gear_times_ctrlrange(model_name):
    sim = make_sim(model_name)
    m, idx = sim.model, sim.idx
    limit = idx.gear * m.actuator_ctrlrange[idx.actuator_ids, 1]
    np.testing.assert_allclose(sim.torque_upper, limit)
    np.testing.assert_allclose(sim.torque_upper, idx.torque_limit)
    big = np.where(np.arange(m.nu) % 2 == 0, 1e4, -1e4)
    sim.step(big)
    o = sim.observation()
    np.testing.assert_array_equal(o.applied_torque, np.where(big > 0, limit, -limit))
    ctrl_max = m.actuator_ctrlrange[idx.actuator_ids, 1]
    np.testing.assert_allclose(sim.data.ctrl[idx.actuator_ids], np.sign(big) * ctrl_max)
    small = 0.5 * limit * np.linspace(-1, 1, m.nu)
    sim.step(small)
    np.testing.assert_array_equal(sim.observation().applied_torque, small)
    tick, q = sim.tick, sim.data.qpos.copy()
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match='finite'):
            sim.step(np.where(np.arange(m.nu) == 3, bad, 1.0))
    assert sim.tick == tick and np.array_equal(sim.data.qpos, q)
    np.testing.assert_array_equal(sim.observation().applied_torque, small)  # unchanged


def test_hold_then_release(model_name):
    sim = make_sim(model_name)
    o0 = sim.observation()
    assert o0.mode == MODE_HELD
    z = np.zeros(sim.model.nu)
    for _ in range(1000):  # 0.5 s with zero torque: the legs fold, the hold carries Cassie
        sim.step(z)
    o = sim.observation()
    assert np.linalg.norm(o.p_pelvis_in_world - o0.p_pelvis_in_world) < 0.03
    assert abs(o.quat_pelvis_wxyz @ o0.quat_pelvis_wxyz) > math.cos(math.radians(1.0))
    assert o.mode == MODE_HELD
    sim.release()
    assert sim.observation().mode == MODE_RUNNING
    for _ in range(2000):
        sim.step(z)
    assert not sim.data.xfrc_applied.any()
    assert sim.observation().p_pelvis_in_world[2] < 0.6  # zero torque collapses once released


def test_static_balance_of_the_foot_wrenches(model_name):
    """Held and quasi-static: feet + hold + gravity give zero net force and moment (world)."""
    sim = make_sim(model_name)
    pd = JointPD(sim)
    z_home = sim.observation().p_pelvis_in_world[2]
    run(sim, 1200, pd, target_z=z_home - 0.02, z_from=z_home)  # lean on the legs
    M = float(sim.model.body_subtreemass[sim.idx.pelvis_body])
    F, T = [], []
    for _ in range(200):
        sim.step(pd())
        o = sim.observation()
        w = o.wrench_feet_in_world
        hold = sim.data.xfrc_applied[sim.idx.pelvis_body]
        x_hold = sim.data.xipos[sim.idx.pelvis_body]
        f_grav = np.array([0.0, 0.0, -M * G])
        F.append(w[:, :3].sum(0) + hold[:3] + f_grav)
        T.append(
            sum(w[i, 3:] + np.cross(o.p_feet_in_world[i], w[i, :3]) for i in (0, 1))
            + hold[3:]
            + np.cross(x_hold, hold[:3])
            + np.cross(o.p_com_in_world, f_grav)
        )
    F, T = np.mean(F, 0), np.mean(T, 0)
    assert o.wrench_feet_in_world[:, 2].sum() > 0.3 * M * G  # the feet carry weight
    np.testing.assert_allclose(F, 0.0, atol=1.0)  # [N], against a weight of ~327 N
    np.testing.assert_allclose(T, 0.0, atol=0.2)  # [N m]


def test_damping_mode_ignores_commands(model_name):
    sim = make_sim(model_name)
    sim.release()
    z = np.zeros(sim.model.nu)
    for _ in range(200):
        sim.step(z)
    sim.set_damping(True)
    kd = np.tile(sim.params.damping_kd_nms_per_rad, 2)
    # A fast joint: the damping law saturates and is clamped on both sides.
    sim.data.qvel[sim.idx.actuated_dof[0]] = 100.0
    sim.data.qvel[sim.idx.actuated_dof[1]] = -100.0
    v = sim.data.qvel[sim.idx.actuated_dof].copy()
    sim.step(np.zeros(sim.model.nu))
    a = sim.observation().applied_torque
    assert a[0] == sim.torque_lower[0] and a[1] == sim.torque_upper[1]
    np.testing.assert_allclose(a, np.clip(-kd * v, sim.torque_lower, sim.torque_upper))
    for _ in range(5):
        v = sim.data.qvel[sim.idx.actuated_dof].copy()
        sim.step(np.full(sim.model.nu, 50.0))
        o = sim.observation()
        assert o.mode == MODE_DAMPING
        np.testing.assert_allclose(
            o.applied_torque, np.clip(-kd * v, sim.torque_lower, sim.torque_upper)
        )
    sim.set_damping(False)
    sim.step(np.full(sim.model.nu, 1.0))
    np.testing.assert_allclose(sim.observation().applied_torque, 1.0)


def test_observed_velocities_match_finite_differences(model_name):
    sim = make_sim(model_name)
    sim.release()
    z = np.zeros(sim.model.nu)
    for _ in range(600):  # falling: everything moves
        sim.step(z)
    obs = []
    for _ in range(3):
        sim.step(z)
        obs.append(sim.observation())
    dt = sim.dt
    a, b, c = obs
    v_fd = (c.p_pelvis_in_world - a.p_pelvis_in_world) / (2 * dt)
    np.testing.assert_allclose(b.v_pelvis_in_world, v_fd, rtol=0.02, atol=2e-3)
    vc_fd = (c.p_com_in_world - a.p_com_in_world) / (2 * dt)
    np.testing.assert_allclose(b.v_com_in_world, vc_fd, rtol=0.02, atol=2e-3)
    # world angular velocity from the quaternion: q_c = exp(w 2dt) q_a (world frame)
    qa, qc = a.quat_pelvis_wxyz, c.quat_pelvis_wxyz
    dq = np.empty(4)
    mujoco.mju_mulQuat(dq, qc, np.array([qa[0], -qa[1], -qa[2], -qa[3]]))
    w_fd = 2 * dq[1:] * np.sign(dq[0]) / (2 * dt)
    np.testing.assert_allclose(b.w_pelvis_in_world, w_fd, rtol=0.03, atol=5e-3)
    assert np.linalg.norm(b.v_pelvis_in_world) > 0.1  # the check was not trivial


def test_mujoco_warnings_are_reported(model_name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends the warning to ./MUJOCO_LOG.TXT
    sim = make_sim(model_name)
    assert sim.warnings() == {}
    sim.data.qvel[10] = 1e12  # a diverged state: MuJoCo resets it and counts a warning
    sim.step(np.zeros(sim.model.nu))
    assert sim.warnings().get('mjWARN_BADQVEL', 0) >= 1


def test_angular_momentum_about_the_com(model_name):
    """CassieState.angular_momentum: sum over bodies of m (x - c) x v + R I R^T w, about the
    whole-body CoM c, computed here from each body's inertial-frame velocity."""
    sim = make_sim(model_name)
    rng = np.random.default_rng(3)
    m, d = sim.model, sim.data
    d.qvel[:] = rng.normal(0.0, 0.5, m.nv)
    mujoco.mj_forward(m, d)
    o = sim.observation()
    c = o.p_com_in_world
    L = np.zeros(3)
    vel = np.zeros(6)
    for b in range(1, m.nbody):
        if sim.model.body_rootid[b] != sim.model.body_rootid[sim.idx.pelvis_body]:
            continue
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)  # [w, v], world
        R = d.ximat[b].reshape(3, 3)
        w, v = vel[:3], vel[3:]
        L += m.body_mass[b] * np.cross(d.xipos[b] - c, v) + R @ (m.body_inertia[b] * (R.T @ w))
    assert np.linalg.norm(L) > 1.0  # a state that moves
    np.testing.assert_allclose(o.l_com_in_world, L, rtol=1e-9, atol=1e-9)
