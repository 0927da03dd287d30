"""Bezier evaluation (finite differences) and swing-foot profile boundary values."""

from downstep_common import bezier
from downstep_planner import swing
from downstep_planner.swing import SwingProfile
import numpy as np
import pytest


def test_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    for n in (1, 3, 5, 7):
        P = rng.normal(size=(n + 1, 3))
        for s in (0.0, 0.13, 0.5, 0.91, 1.0):
            b, db, ddb = bezier.bezier_eval(P, s)
            h = 1e-6
            sp, sm = min(s + h, 1.0), max(s - h, 0.0)
            fd = (bezier.bezier_eval(P, sp)[0] - bezier.bezier_eval(P, sm)[0]) / (sp - sm)
            np.testing.assert_allclose(db, fd, rtol=1e-4, atol=1e-4)
            fdd = (bezier.bezier_eval(P, sp)[1] - bezier.bezier_eval(P, sm)[1]) / (sp - sm)
            np.testing.assert_allclose(ddb, fdd, rtol=1e-4, atol=1e-3)
        # endpoints interpolate the first/last control point, end slopes n (P1 - P0)
        np.testing.assert_allclose(bezier.bezier_eval(P, 0.0)[0], P[0])
        np.testing.assert_allclose(bezier.bezier_eval(P, 1.0)[0], P[-1])
        np.testing.assert_allclose(bezier.bezier_eval(P, 0.0)[1], n * (P[1] - P[0]))


def test_power_coefficients_reproduce_curve():
    P = np.array([0.0, 0.3, -0.2, 1.0, 0.5, 0.1])
    c = bezier.bezier_power_coefficients(P)
    for s in np.linspace(0, 1, 7):
        assert np.polyval(c[::-1], s) == pytest.approx(bezier.bezier_eval(P, s)[0], abs=1e-12)


def test_horizontal_swing_boundaries():
    P = swing.swing_horizontal_ctrl(0.2, 0.55)
    for s, p in ((0.0, 0.2), (1.0, 0.55)):
        b, db, ddb = bezier.bezier_eval(P, s)
        assert b == pytest.approx(p) and db == pytest.approx(0) and ddb == pytest.approx(0)
    vals = [bezier.bezier_eval(P, s)[0] for s in np.linspace(0, 1, 50)]
    assert np.all(np.diff(vals) >= -1e-12)  # monotone, no overshoot


@pytest.mark.parametrize(
    'profile,z0,zf',
    [
        (SwingProfile.NOMINAL, 0.02, 0.02),
        (SwingProfile.DOWNSTEP, 0.02, -0.08),
        (SwingProfile.AFTER_DOWNSTEP, 0.02, 0.02),
        (SwingProfile.STEP_UP, -0.08, 0.02),
    ],
)
@pytest.mark.parametrize('v_td', [0.0, 0.1])
def test_vertical_swing_boundaries(profile, z0, zf, v_td):
    T, clr = 0.35, 0.1
    P = swing.swing_vertical_ctrl(z0, zf, T, clr, v_td, profile)
    b0, db0, _ = bezier.bezier_eval(P, 0.0)
    b1, db1, _ = bezier.bezier_eval(P, 1.0)
    assert b0 == pytest.approx(z0) and db0 == pytest.approx(0.0, abs=1e-12)
    assert b1 == pytest.approx(zf) and db1 / T == pytest.approx(-v_td)
    s = np.linspace(0, 1, 401)
    z = np.array([bezier.bezier_eval(P, si)[0] for si in s])
    top = max(z0, zf)
    assert z.max() >= top + clr - 1e-9  # the apex clears the higher end by `clearance`
    assert z.max() <= top + clr + 0.06  # without a wild overshoot
    assert z.min() >= min(z0, zf) - 0.01  # does not dig below the lower end (1 cm slack)
    if profile == SwingProfile.STEP_UP:
        # late apex: still above the upper ground at 80 % of the swing
        assert bezier.bezier_eval(P, 0.8)[0] > zf + 0.5 * clr


def test_downstep_profile_distinct_from_nominal_and_clears_the_edge():
    a = swing.swing_vertical_ctrl(0.02, -0.08, 0.35, 0.1, 0.0, SwingProfile.NOMINAL)
    b = swing.swing_vertical_ctrl(0.02, -0.08, 0.35, 0.1, 0.0, SwingProfile.DOWNSTEP)
    assert not np.allclose(a, b)
    for h in (0.025, 0.1, 0.15):
        P = swing.swing_vertical_ctrl(0.02, 0.02 - h, 0.4, 0.1, 0.05, SwingProfile.DOWNSTEP)
        for s in np.linspace(0.0, 0.7, 30):  # above the lift-off level until s = 0.7
            assert bezier.bezier_eval(P, s)[0] >= 0.02 - 1e-9


def test_descent_profile():
    T, v_now, v_d = 0.2, -0.05, 0.5
    P = swing.descent_ctrl(0.02, v_now, v_d, T, 0.05)
    b0, db0, _ = bezier.bezier_eval(P, 0.0)
    b1, db1, _ = bezier.bezier_eval(P, 1.0)
    assert b0 == pytest.approx(0.02) and db0 / T == pytest.approx(v_now)
    assert db1 / T == pytest.approx(-v_d)
    v = np.array([bezier.bezier_eval(P, s)[1] / T for s in np.linspace(0, 1, 41)])
    assert np.all(v < 0.0)  # never rises back up
    assert b1 == pytest.approx(0.02 + 0.5 * (v_now - v_d) * 0.05 - v_d * (T - 0.05))


def test_fit_needs_right_number_of_constraints():
    with pytest.raises(ValueError, match='needs 4'):
        bezier.bezier_fit(3, [(0.0, 0, 1.0)])


def test_step_up_horizontal_swing_starts_late():
    """STEP_UP: sextic with zero velocity, acceleration and jerk at lift-off, the same end
    conditions as the quintic, monotone; it has covered less of the way early in the swing (the
    foot rises before it moves towards the riser) and all of it at the end."""
    p0, pf = 1.93, 2.53
    P = swing.swing_horizontal_ctrl(p0, pf, SwingProfile.STEP_UP)
    Q = swing.swing_horizontal_ctrl(p0, pf)
    assert len(P) == 7 and len(Q) == 6
    b0, db0, ddb0 = bezier.bezier_eval(P, 0.0)
    assert b0 == pytest.approx(p0) and db0 == pytest.approx(0.0) and ddb0 == pytest.approx(0.0)
    h = 1e-6  # jerk at 0 by finite differences of the second derivative (quintic: 60 (pf - p0))
    assert (bezier.bezier_eval(P, h)[2] - ddb0) / h == pytest.approx(0.0, abs=1e-3)
    assert (bezier.bezier_eval(Q, h)[2] - ddb0) / h == pytest.approx(60 * (pf - p0), rel=1e-3)
    b1, db1, ddb1 = bezier.bezier_eval(P, 1.0)
    assert b1 == pytest.approx(pf) and db1 == pytest.approx(0.0) and ddb1 == pytest.approx(0.0)
    s = np.linspace(0.0, 1.0, 101)
    x = np.array([bezier.bezier_eval(P, si)[0] for si in s])
    assert np.all(np.diff(x) >= -1e-12)
    xq = np.array([bezier.bezier_eval(Q, si)[0] for si in s])
    early = (s > 0.0) & (s <= 0.4)
    assert np.all(x[early] < xq[early])
    assert (x[s == 0.3][0] - p0) / (pf - p0) < 0.1
    # every other profile keeps the quintic
    for prof in (SwingProfile.NOMINAL, SwingProfile.DOWNSTEP, SwingProfile.AFTER_DOWNSTEP):
        np.testing.assert_array_equal(swing.swing_horizontal_ctrl(p0, pf, prof), Q)


@pytest.mark.parametrize('v', [0.0, 1.3, -0.4])
def test_chase_passes_the_target_now_at_its_rate(v):
    """The extension's horizontal reference: at the step-clock time tau it is the target p,
    moving at the target's rate v (the swing task's velocity feed-forward), at any later time
    of the window the target extrapolated."""
    from downstep_common.bezier import bezier_eval
    from downstep_planner.swing import chase_ctrl

    p, tau, T = 2.05, 0.04, 0.25
    c = chase_ctrl(p, v, tau, T)
    b, db, ddb = bezier_eval(c, tau / T)
    assert b == pytest.approx(p) and db / T == pytest.approx(v) and ddb == pytest.approx(0.0)
    assert bezier_eval(c, 0.2 / T)[0] == pytest.approx(p + v * (0.2 - tau))
    with pytest.raises(ValueError):
        chase_ctrl(p, v, tau, 0.0)


@pytest.mark.parametrize('profile', list(SwingProfile))
def test_apex_is_measured_from_the_ground_not_from_a_risen_foot(profile):
    """A foot already 7 cm up when its step is planned (an early lift-off in the DSP) keeps
    the apex of a foot on the ground (z_base_m), and still starts where it is."""
    zf = 0.02 if profile != SwingProfile.DOWNSTEP else -0.08
    ground = swing.swing_vertical_ctrl(0.02, zf, 0.35, 0.1, 0.05, profile)
    risen = swing.swing_vertical_ctrl(0.09, zf, 0.35, 0.1, 0.05, profile, z_base_m=0.02)
    unbased = swing.swing_vertical_ctrl(0.09, zf, 0.35, 0.1, 0.05, profile)
    s = np.linspace(0, 1, 401)

    def apex(P):
        return max(bezier.bezier_eval(P, si)[0] for si in s)

    assert bezier.bezier_eval(risen, 0.0)[0] == pytest.approx(0.09)
    assert apex(risen) == pytest.approx(apex(ground), abs=0.01)
    assert apex(unbased) > apex(ground) + 0.05  # what the planner did before z_base_m


def test_anchor_ctrl_is_the_quintic_with_the_given_start_and_a_zero_end():
    anchor, T = (0.04, 0.35, -3.0), 0.2
    P = swing.anchor_ctrl(*anchor, T)

    def at(s):  # time derivatives 0..3 of the offset
        return [d / T**k for k, d in enumerate(bezier.bezier_eval(P, s, 4))]

    assert at(0.0)[:3] == pytest.approx(anchor, abs=1e-12)
    assert at(1.0)[:3] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    h = 1e-6
    for s in (0.1, 0.37, 0.8):
        a, b = at(s - h), at(s + h)
        for k in range(3):  # each output is the time derivative of the one before
            assert at(s)[k + 1] == pytest.approx((b[k] - a[k]) / (2 * h * T), rel=1e-5, abs=1e-6)
    with pytest.raises(ValueError, match='t_window_s'):
        swing.anchor_ctrl(*anchor, 0.0)
