"""H-LIP S2S map, orbits and deadbeat stepping checked against numerical integration of the LIP."""

import math

from downstep_planner import hlip
import numpy as np
import pytest
from scipy.integrate import solve_ivp

Z0, TSSP, TDSP, G = 0.85, 0.35, 0.1, 9.81


def integrate_step(x_pre, u, z0=Z0, t_ssp=TSSP, t_dsp=TDSP, g=G):
    """One H-LIP step by ODE: DSP at constant velocity, foot switch, SSP pddot = g/z0 p."""
    lam2 = g / z0
    dsp = solve_ivp(lambda t, y: [y[1], 0.0], (0.0, t_dsp), list(x_pre), rtol=1e-11, atol=1e-12)
    p, v = dsp.y[:, -1]
    ssp = solve_ivp(
        lambda t, y: [y[1], lam2 * y[0]], (0.0, t_ssp), [p - u, v], rtol=1e-11, atol=1e-12
    )
    return ssp.y[:, -1]


def test_s2s_matches_integration():
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal([0.1, 0.4], [0.1, 0.3])
        u = rng.normal(0.2, 0.1)
        np.testing.assert_allclose(m.step_map(x, u), integrate_step(x, u), atol=1e-8)


def test_deadbeat_gain_is_nilpotent_and_matches_closed_form():
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    Acl = m.A + np.outer(m.B, m.K_db)
    np.testing.assert_allclose(Acl @ Acl, np.zeros((2, 2)), atol=1e-9)
    # closed form of Xiong & Ames: K = [1, T_DSP + coth(lambda T_SSP) / lambda]
    lam = math.sqrt(G / Z0)
    k2 = TDSP + 1.0 / (lam * math.tanh(lam * TSSP))
    np.testing.assert_allclose(m.K_db, [1.0, k2], rtol=1e-9)


@pytest.mark.parametrize('v', [0.0, 0.5, 1.2])
def test_p1_orbit_periodic_and_closed_form(v):
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    orb = m.orbit_p1(v)
    np.testing.assert_allclose(integrate_step(orb.x_pre, orb.u_m), orb.x_pre, atol=1e-8)
    lam = math.sqrt(G / Z0)
    sigma1 = lam / math.tanh(lam * TSSP / 2)
    p = orb.u_m / (2 + TDSP * sigma1)
    np.testing.assert_allclose(orb.x_pre, [p, sigma1 * p], atol=1e-12)
    assert orb.u_m == pytest.approx(v * (TSSP + TDSP))


@pytest.mark.parametrize('v', [0.0, 0.6])
def test_deadbeat_two_steps_sagittal_by_integration(v):
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    orb = m.orbit_p1(v)
    x = orb.x_pre + np.array([0.05, -0.25])  # perturbed pre-impact state
    errs = []
    for _ in range(3):
        u = m.step_size(x, orb.x_pre, orb.u_m)
        x = integrate_step(x, u)
        errs.append(np.linalg.norm(x - orb.x_pre))
    assert errs[0] > 1e-3  # one step is not enough
    assert errs[1] < 1e-6 and errs[2] < 1e-6


@pytest.mark.parametrize('vy,w', [(0.0, 0.27), (0.2, 0.27)])
def test_p2_orbit_periodic_and_deadbeat_by_integration(vy, w):
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    orb = m.orbit_p2(vy, w)
    # periodic: from the end of a right-stance SSP, place the left foot, then the right foot
    x1 = integrate_step(orb.x_pre_stance_right, orb.u_left_m)
    np.testing.assert_allclose(x1, orb.x_pre_stance_left, atol=1e-8)
    x2 = integrate_step(x1, orb.u_right_m)
    np.testing.assert_allclose(x2, orb.x_pre_stance_right, atol=1e-8)
    assert orb.u_left_m - orb.u_right_m == pytest.approx(2 * w)
    # the two states differ (a genuine period-2 orbit, CoM swaying towards each stance foot)
    assert orb.x_pre_stance_right[0] * orb.x_pre_stance_left[0] < 0 or vy != 0.0
    # deadbeat onto the P2 orbit: perturb, alternate the targets
    x = orb.x_pre_stance_right + np.array([-0.03, 0.1])
    targets = [
        (orb.x_pre_stance_right, orb.u_left_m, orb.x_pre_stance_left),
        (orb.x_pre_stance_left, orb.u_right_m, orb.x_pre_stance_right),
    ]
    errs = []
    for k in range(4):
        x_star, u_star, x_next_star = targets[k % 2]
        x = integrate_step(x, m.step_size(x, x_star, u_star))
        errs.append(np.linalg.norm(x - x_next_star))
    assert errs[0] > 1e-3 and max(errs[1:]) < 1e-6


def test_lip_on_a_slope_has_unchanged_horizontal_dynamics():
    """Kajita: point mass with leg force along the leg, constrained to z = z0 + p tan(theta)."""
    theta = math.atan2(-0.1, 0.4)
    k = math.tan(theta)

    def rhs(t, y):  # full point-mass dynamics with the force f along the leg keeping the line
        p, v = y
        z = Z0 + k * p
        # f/m * p/r = pddot, f/m * z/r - g = zddot = k pddot  -> pddot = g p / (z - k p)
        return [v, G * p / (z - k * p)]

    x0 = [-0.1, 0.5]
    sol = solve_ivp(rhs, (0, TSSP), x0, rtol=1e-11, atol=1e-12)
    lam = math.sqrt(G / Z0)
    np.testing.assert_allclose(sol.y[:, -1], hlip.propagate_ssp(x0, lam, TSSP), atol=1e-8)
    assert hlip.slope_from_depth(0.1, 0.4) == pytest.approx(theta)
    assert hlip.slope_touchdown_height(0.0, 0.4, theta) == pytest.approx(-0.1)


def test_known_disturbance_is_zero_for_constant_height_and_nonzero_on_a_dip():
    m = hlip.Hlip(Z0, TSSP, TDSP, G)
    orb = m.orbit_p1(0.5)
    w0 = hlip.known_disturbance(m, orb.x_pre, orb.u_m, lambda t: (Z0, 0.0, 0.0), n_steps=60)
    np.testing.assert_allclose(w0, 0.0, atol=1e-7)

    def dip(t):  # CoM 5 cm lower in the middle of the SSP: a raised pendulum
        om = 2 * math.pi / TSSP
        return (Z0 + 0.025 * (math.cos(om * t) - 1), 0.0, -0.025 * om**2 * math.cos(om * t))

    w = hlip.known_disturbance(m, orb.x_pre, orb.u_m, dip, n_steps=60)
    assert np.linalg.norm(w) > 1e-3


def test_invalid_parameters_raise():
    with pytest.raises(ValueError, match='z0_m'):
        hlip.Hlip(0.0, TSSP, TDSP)
    with pytest.raises(ValueError, match='t_ssp_s'):
        hlip.Hlip(Z0, 0.0, TDSP)
