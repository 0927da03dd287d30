"""The aSLIP model (downstep_planner.aslip.model) against first principles."""

from downstep_planner.aslip import model
import numpy as np
import pytest

PARAMS = model.AslipParams(stiffness_poly=(2.0e4, -1.0e4, 3.0e3), damping=150.0)


def test_stiffness_polynomial_and_slope():
    L = np.linspace(0.8, 1.1, 7)
    k = model.stiffness(PARAMS, L)
    np.testing.assert_allclose(k, 2.0e4 - 1.0e4 * L + 3.0e3 * L**2)
    h = 1e-6
    fd = (model.stiffness(PARAMS, L + h) - model.stiffness(PARAMS, L - h)) / (2 * h)
    np.testing.assert_allclose(model.stiffness_slope(PARAMS, L), fd, rtol=1e-6)


def test_static_vertical_leg_balances_gravity():
    """A vertical leg compressed by m g / K(L) holds the mass still."""
    L = 0.95
    s = PARAMS.mass_kg * PARAMS.g_mps2 / model.stiffness(PARAMS, L)
    state = (0.0, L - s, 0.0, 0.0, L, 0.0, 0.0, 0.0)
    d, fz = model.dynamics(PARAMS, state, ((0.0, 0.0), (0.0, 0.0)), (True, False))
    assert d[2] == pytest.approx(0.0, abs=1e-12)
    assert d[3] == pytest.approx(0.0, abs=1e-12)
    assert fz[0] == pytest.approx(PARAMS.mass_kg * PARAMS.g_mps2)
    assert fz[1] == 0.0


def test_flight_is_ballistic():
    state = (0.3, 1.0, 1.2, -0.4, 0.9, 0.1, 0.9, 0.0)
    d, fz = model.dynamics(PARAMS, state, ((0.0, 0.0), (0.5, 0.0)), (False, False))
    assert d[:4] == (1.2, -0.4, 0.0, -PARAMS.g_mps2)
    assert fz == (0.0, 0.0)


def test_leaning_leg_force_direction_and_damping():
    """The axial force pushes along foot -> mass; compressing faster adds D r'."""
    foot = (0.0, 0.0)
    x, z, xd, zd = 0.3, 0.9, 0.5, -0.2
    leg = model.leg_kinematics(x, z, xd, zd, *foot)
    r = np.hypot(x, z)
    assert leg.length == pytest.approx(r)
    assert leg.rate == pytest.approx((x * xd + z * zd) / r)
    L, Ld = 1.0, 0.0
    f = model.leg_force(PARAMS, L, Ld, leg)
    assert f == pytest.approx(
        model.stiffness(PARAMS, L) * (L - r) + PARAMS.damping * (Ld - leg.rate)
    )
    state = (x, z, xd, zd, L, Ld, 0.0, 0.0)
    d, fz = model.dynamics(PARAMS, state, (foot, foot), (True, False))
    assert d[2] == pytest.approx(f * x / r / PARAMS.mass_kg)
    assert d[3] == pytest.approx(f * z / r / PARAMS.mass_kg - PARAMS.g_mps2)
    assert fz[0] == pytest.approx(f * z / r)


def test_energy_conserved_without_damping():
    """Undamped, fixed rest length: the spring-mass system conserves energy (RK4 check)."""
    p = model.AslipParams(stiffness_poly=(1.5e4, 0.0, 0.0), damping=0.0)
    foot = ((0.0, 0.0), (0.0, 0.0))

    def f(y):
        d, _ = model.dynamics(p, y, foot, (True, False))
        return np.array(d)

    def energy(y):
        r = np.hypot(y[0], y[1])
        return (
            0.5 * p.mass_kg * (y[2] ** 2 + y[3] ** 2)
            + p.mass_kg * p.g_mps2 * y[1]
            + 0.5 * 1.5e4 * (y[4] - r) ** 2
        )

    y = np.array([-0.15, 0.92, 0.8, 0.0, 1.0, 0.0, 0.0, 0.0])
    e0 = energy(y)
    h = 1e-4
    for _ in range(3000):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert energy(y) == pytest.approx(e0, rel=1e-8)


def test_bad_parameters_rejected():
    with pytest.raises(ValueError, match='stiffness_poly'):
        model.AslipParams(stiffness_poly=(1.0, 2.0), damping=0.0)
    with pytest.raises(ValueError, match='mass_kg'):
        model.AslipParams(stiffness_poly=(1.0, 2.0, 3.0), damping=0.0, mass_kg=0.0)


def test_fit_file_round_trip(tmp_path):
    from downstep_planner.aslip.fit_file import AslipFit, FittedCondition

    t = np.linspace(0.0, 1.0, 11)
    cond = FittedCondition(
        t_s=t,
        events_s=np.linspace(0, 1, 7),
        z_m=0.9 + 0 * t,
        grf_a_n=t,
        grf_b_n=1 - t,
        converged=True,
    )
    fit = AslipFit(params=PARAMS, leg_length_range=(0.9, 1.0), conditions={'exp00': cond})
    fit.save(tmp_path / 'fit.npz')
    back = AslipFit.load(tmp_path / 'fit.npz')
    assert back.params == PARAMS
    assert back.leg_length_range == (0.9, 1.0)
    np.testing.assert_array_equal(back.conditions['exp00'].grf_b_n, 1 - t)
    assert back.conditions['exp00'].converged is True
    np.savez(tmp_path / 'other.npz', x=np.zeros(2))
    with pytest.raises(ValueError, match='not an aSLIP fit'):
        AslipFit.load(tmp_path / 'other.npz')
    with pytest.raises(FileNotFoundError, match='fit_aslip.py'):
        AslipFit.load(tmp_path / 'missing.npz')
