"""CassieDynamics against MuJoCo and finite differences (Jacobians, Jdot*qdot, D and C)."""

from cassie_description.constants import SIDES
import mujoco
import numpy as np

EPS = 1e-6


def random_state(dyn, rng, scale=0.05, vscale=0.5):
    m = dyn.model
    q = m.key_qpos[0].copy()
    dq = rng.normal(size=m.nv) * scale
    mujoco.mj_integratePos(m, q, dq, 1.0)
    return q, rng.normal(size=m.nv) * vscale


def points(dyn):
    """(body, world point) of every batch point: positions follow the body."""
    return [(int(dyn.point_body[i]), i) for i in range(len(dyn.point_body))]


def test_point_jacobians_and_bias_match_finite_differences(dyn):
    """Each batch point as a material point of its body: v = J qd, a(qdd=0) = Jdot qd."""
    rng = np.random.default_rng(1)
    m = dyn.model
    for _ in range(3):
        q, v = random_state(dyn, rng)
        dyn.update(q, v)
        b = dyn.point_body
        p0, J0, a0 = dyn.pt_p.copy(), dyn.pt_J.copy(), dyn.pt_a.copy()
        R0, x0 = dyn.data.xmat[b].reshape(-1, 3, 3).copy(), dyn.data.xpos[b].copy()
        local = np.einsum('kji,kj->ki', R0, p0 - x0)  # R0^T (p - x)
        q1 = q.copy()
        mujoco.mj_integratePos(m, q1, v, EPS)
        dyn.update(q1, v)
        R1, x1 = dyn.data.xmat[b].reshape(-1, 3, 3), dyn.data.xpos[b]
        p1 = x1 + np.einsum('kij,kj->ki', R1, local)
        J1 = np.zeros_like(J0)
        for i in range(len(b)):
            mujoco.mj_jac(m, dyn.data, J1[i], None, p1[i], int(b[i]))
        np.testing.assert_allclose(np.einsum('kij,j->ki', J0, v), (p1 - p0) / EPS, atol=2e-5)
        jd_fd = (np.einsum('kij,j->ki', J1, v) - np.einsum('kij,j->ki', J0, v)) / EPS
        np.testing.assert_allclose(a0, jd_fd, atol=5e-4)


def test_point_bias_matches_mj_jacdot(dyn):
    rng = np.random.default_rng(2)
    q, v = random_state(dyn, rng)
    dyn.update(q, v)
    jacp = np.zeros((3, dyn.nv))
    for b, i in points(dyn):
        mujoco.mj_jacDot(dyn.model, dyn.data, jacp, None, dyn.pt_p[i], b)
        np.testing.assert_allclose(dyn.pt_a[i], jacp @ v, atol=1e-9)


def test_com_jacobian_and_bias_match_finite_differences(dyn):
    rng = np.random.default_rng(3)
    m = dyn.model
    q, v = random_state(dyn, rng)
    dyn.update(q, v)
    p0, v0, J0, jd0 = dyn.com()
    q1 = q.copy()
    mujoco.mj_integratePos(m, q1, v, EPS)
    dyn.update(q1, v)
    p1, v1, _, _ = dyn.com()
    np.testing.assert_allclose(v0, (p1 - p0) / EPS, atol=2e-5)
    np.testing.assert_allclose(jd0, (v1 - v0) / EPS, atol=5e-4)


def test_rotation_jacobian_and_bias(dyn):
    rng = np.random.default_rng(4)
    m = dyn.model
    q, v = random_state(dyn, rng)
    for body in (dyn.idx.pelvis_body, dyn.foot_body['left']):
        dyn.update(q, v)
        R0, Jr, alpha = dyn.body_rotation(body)
        w0 = Jr @ v
        np.testing.assert_allclose(w0, dyn.body_angular_velocity(body), atol=1e-10)
        q1 = q.copy()
        mujoco.mj_integratePos(m, q1, v, EPS)
        dyn.update(q1, v)
        R1, Jr1, _ = dyn.body_rotation(body)
        W = (R1 - R0) / EPS @ R0.T  # skew(omega)
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], w0, atol=2e-5)
        np.testing.assert_allclose(alpha, (Jr1 @ v - w0) / EPS, atol=5e-4)


def test_mass_matrix_and_bias_reproduce_mujoco_forward(dyn):
    """In the air with random controls: D qacc + C = qfrc_constraint + qfrc_actuator."""
    m = dyn.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, v = random_state(dyn, rng)
        q[2] += 1.0  # no ground contact
        d.qpos[:], d.qvel[:] = q, v
        d.ctrl[:] = rng.uniform(-1, 1, m.nu)
        mujoco.mj_forward(m, d)
        assert d.ncon == 0
        dyn.update(q, v)
        lhs = dyn.D @ d.qacc + dyn.C
        np.testing.assert_allclose(lhs, d.qfrc_constraint + d.qfrc_actuator, atol=1e-8)
        np.testing.assert_allclose(
            dyn.B @ (d.ctrl[dyn.idx.actuator_ids] * dyn.idx.gear), d.qfrc_actuator, atol=1e-9
        )


def test_holonomic_rows_full_rank_and_span_mujoco_constraint_forces(dyn):
    """J_h has full row rank; MuJoCo's equality + contact forces lie in span(J_h^T)."""
    m = dyn.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(400):  # settle onto the ground under a hold-free damping law
        d.ctrl[:] = -0.05 * d.qvel[dyn.idx.actuated_dof]
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    dyn.update(d.qpos, d.qvel)
    J, _, n_int = dyn.holonomic(SIDES)
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] / s[0] > 1e-3
    no_springs = np.r_[0 : n_int - 4, n_int : J.shape[0]]
    x, *_ = np.linalg.lstsq(J[no_springs].T, d.qfrc_constraint, rcond=None)
    resid = J[no_springs].T @ x - d.qfrc_constraint
    assert np.abs(resid).max() < 1e-3 * max(1.0, np.abs(d.qfrc_constraint).max())


def test_contact_rows_along_foot_axes(dyn):
    rng = np.random.default_rng(6)
    q, v = random_state(dyn, rng)
    dyn.update(q, v)
    for side in SIDES:
        J, jd = dyn.contact_rows(side)
        p1, p2, line = dyn.foot_frame(side)
        t, n = dyn.ground_axes(line)
        i1 = dyn.point_index[(side, 'toe')]
        np.testing.assert_allclose(J[0], t @ dyn.pt_J[i1], atol=1e-12)
        np.testing.assert_allclose(J[2], dyn.pt_J[i1][2], atol=1e-12)
        assert abs(t @ n) < 1e-12 and abs(n[2]) < 1e-12
        assert p1[0] > p2[0] - 0.2  # toe ahead of the heel near home
