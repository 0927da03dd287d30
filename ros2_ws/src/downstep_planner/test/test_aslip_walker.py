"""The aSLIP walker (aslip.walker) and its BBF-QP pieces (aslip.bbf_qp)."""

from pathlib import Path

from downstep_planner.aslip import bbf_qp, model, walker
from downstep_planner.aslip.fit_file import AslipFit
from downstep_planner.surfaces import HumanSurfaces, default_surfaces_path
import numpy as np
import pytest

#: Physically reasonable parameters near the package fit (K about 21 kN/m, D about 1.6 kN s/m):
#: the tests do not depend on the fit file, which another branch produces.
PARAMS = model.AslipParams(stiffness_poly=(2.6e4, -1.2e4, 6.0e3), damping=1600.0)
FIT_PATH = Path(__file__).resolve().parents[1] / 'data' / 'aslip_fit.npz'


def _fz(params, state, feet, stance):
    return np.array(model.dynamics(params, state, feet, stance)[1])


def _rate(params, state, feet, stance, u):
    d, _ = model.dynamics(params, state, feet, stance)
    d = np.array(d, float)
    d[5] += u[0]
    d[7] += u[1]
    return d


@pytest.mark.parametrize('stance', [(True, False), (False, True), (True, True)])
def test_grf_rate_is_affine_in_the_input_and_matches_finite_differences(stance):
    """F_z,j' = a_j + b_j L_j'' (b_j = D cos theta) against a central difference along the flow."""
    rng = np.random.default_rng(3)
    feet = ((-0.25, 0.0), (0.35, -0.05))
    for _ in range(20):
        state = np.array(
            [
                rng.uniform(-0.1, 0.1),
                rng.uniform(0.8, 0.9),
                rng.uniform(0.5, 2.0),
                rng.uniform(-0.4, 0.4),
                rng.uniform(0.9, 1.0),
                rng.uniform(-0.5, 0.5),
                rng.uniform(0.9, 1.0),
                rng.uniform(-0.5, 0.5),
            ]
        )
        u = rng.uniform(-200.0, 200.0, size=2)
        legs = bbf_qp.grf_rate_affine(PARAMS, state, feet, stance)
        eps = 1e-6
        d = _rate(PARAMS, state, feet, stance, u)
        fd = (
            _fz(PARAMS, state + eps * d, feet, stance) - _fz(PARAMS, state - eps * d, feet, stance)
        ) / (2 * eps)
        fz = _fz(PARAMS, state, feet, stance)
        for j in range(2):
            f, a, b = legs[j]
            assert f == pytest.approx(fz[j], abs=1e-9)
            if stance[j]:
                assert a + b * u[j] == pytest.approx(fd[j], rel=1e-5, abs=1e-3)
                lk = model.leg_kinematics(*state[:4], *feet[j])
                assert b == pytest.approx(PARAMS.damping * lk.ez)
            else:
                assert (f, a, b) == (0.0, 0.0, 0.0)


def test_band_is_the_papers_equation_and_widens_with_a_negative_delta():
    g = bbf_qp.BbfGains(c_band=0.3, delta_f_n=-40.0)
    assert bbf_qp.band(1000.0, g) == pytest.approx((660.0, 1340.0))
    lo, hi = bbf_qp.band(0.0, g)  # the DSP boundary: still a non-empty set
    assert lo < 0.0 < hi
    lo, hi = bbf_qp.band(0.0, bbf_qp.BbfGains(delta_f_n=40.0))
    assert lo > hi  # the equation with Delta_F > 0 is empty where F^d -> 0


def test_backstepping_terms_match_the_lyapunov_derivative_along_the_flow():
    """V' from Backstepping.terms equals the finite difference of V along the closed loop."""
    clf = bbf_qp.Backstepping(PARAMS.mass_kg, PARAMS.g_mps2, bbf_qp.BbfGains())
    feet = ((0.0, 0.0), (0.0, 0.0))
    stance = (True, False)
    state = np.array([0.05, 0.87, 1.0, 0.1, 0.93, 0.2, 0.9, 0.0])
    ref = (0.88, 0.0, 0.0, 0.0)  # constant reference
    u = np.array([37.0, 0.0])

    def V(s):
        fz = _fz(PARAMS, s, feet, stance).sum()
        return clf.terms(s[1], s[3], (fz, 0.0), ref)[0]

    legs = bbf_qp.grf_rate_affine(PARAMS, state, feet, stance)
    F = sum(leg[0] for leg in legs)
    a = sum(leg[1] for leg in legs)
    v0, row, rhs, _ = clf.terms(state[1], state[3], (F, a), ref)
    # V' = row * (b u) + (input-free part); rhs = -gamma V - (input-free part)
    v_rate = row * legs[0][2] * u[0] - rhs - clf.gamma * v0
    eps = 1e-6
    d = _rate(PARAMS, state, feet, stance, u)
    fd = (V(state + eps * d) - V(state - eps * d)) / (2 * eps)
    assert v_rate == pytest.approx(fd, rel=1e-4)
    assert clf.gamma > 1.0  # a useful decay rate [1/s]
    assert np.all(np.linalg.eigvalsh(clf.P) > 0)


def _hold(qp, state, feet, stance, ref, fd, n, dt=1e-3):
    out = []
    for _ in range(n):
        res = qp.solve(state, feet, stance, ref, fd)
        out.append((state.copy(), res))
        k = [np.array(_rate(PARAMS, s, feet, stance, res.rest_acc)) for s in (state,)]
        d1 = k[0]
        d2 = _rate(PARAMS, state + 0.5 * dt * d1, feet, stance, res.rest_acc)
        d3 = _rate(PARAMS, state + 0.5 * dt * d2, feet, stance, res.rest_acc)
        d4 = _rate(PARAMS, state + dt * d3, feet, stance, res.rest_acc)
        state = state + dt / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
    return state, out


def test_clf_qp_brings_the_mass_to_a_constant_height_on_one_leg():
    """Standing on a vertical leg 3 cm below z^d: the QP drives z -> z^d, V decreasing."""
    qp = bbf_qp.BbfQp(PARAMS)
    feet = ((0.0, 0.0), (0.0, 0.0))
    stance = (True, False)
    W = PARAMS.mass_kg * PARAMS.g_mps2
    L = walker.static_rest_length(PARAMS, 0.85, W)
    state = np.array([0.0, 0.85, 0.0, 0.0, L, 0.0, 0.9, 0.0])
    ref = (0.88, 0.0, 0.0, 0.0)
    fd = ((W, 0.0), (0.0, 0.0))
    state, out = _hold(qp, state, feet, stance, ref, fd, 1500)
    assert state[1] == pytest.approx(0.88, abs=1e-4)
    assert state[3] == pytest.approx(0.0, abs=1e-3)
    V = [
        bbf_qp.lyapunov_value(qp, s[1], s[3], _fz(PARAMS, s, feet, stance).sum(), ref)
        for s, _ in out
    ]
    assert V[-1] < 1e-3 * V[0]
    assert all(r.rest_acc[1] == 0.0 for _, r in out)  # the leg in the air gets no input
    assert all('solved' in r.status for _, r in out)


def test_cbf_keeps_the_grf_in_its_band_against_the_clf():
    """z^d asks for a fall (F -> 0) while the band keeps F near F^d = W: the force stays in
    the band (to the barrier's tolerance) and the CLF gives way (slack)."""
    qp = bbf_qp.BbfQp(PARAMS)
    feet = ((0.0, 0.0), (0.0, 0.0))
    stance = (True, False)
    W = PARAMS.mass_kg * PARAMS.g_mps2
    L = walker.static_rest_length(PARAMS, 0.88, W)
    state = np.array([0.0, 0.88, 0.0, 0.0, L, 0.0, 0.9, 0.0])
    ref = (0.80, 0.0, 0.0, 0.0)  # 8 cm below: unconstrained, the CLF would drop F to ~0
    fd = ((W, 0.0), (0.0, 0.0))
    lo, hi = bbf_qp.band(W, qp.gains)
    _, out = _hold(qp, state, feet, stance, ref, fd, 200)
    forces = np.array([_fz(PARAMS, s, feet, stance)[0] for s, _ in out])
    assert forces.min() >= lo - 2.0
    assert forces.max() <= hi + 2.0
    assert forces.min() < lo + 20.0  # the band is what holds it
    assert max(r.clf_slack for _, r in out) > 0.0
    # without the band (c = 1, Delta_F = 0 leaves only F >= 0) the force leaves it
    free = bbf_qp.BbfQp(PARAMS, bbf_qp.BbfGains(c_band=1.0, delta_f_n=0.0))
    _, out = _hold(free, state, feet, stance, ref, fd, 200)
    forces = np.array([_fz(PARAMS, s, feet, stance)[0] for s, _ in out])
    assert forces.min() < lo - 50.0
    assert forces.min() >= -1.0  # F >= 0 is its own barrier


def test_dsp_splits_the_input_between_two_legs():
    qp = bbf_qp.BbfQp(PARAMS)
    feet = ((-0.3, 0.0), (0.3, 0.0))
    stance = (True, True)
    W = PARAMS.mass_kg * PARAMS.g_mps2
    r = float(np.hypot(0.3, 0.85))
    L = walker.static_rest_length(PARAMS, r, 0.5 * W * r / 0.85)
    state = np.array([0.0, 0.85, 0.0, 0.0, L, 0.0, L, 0.0])
    ref = (0.86, 0.0, 0.0, 0.0)
    fd = ((0.5 * W, 0.0), (0.5 * W, 0.0))
    res = qp.solve(state, feet, stance, ref, fd)
    assert 'solved' in res.status
    assert res.rest_acc[0] != 0.0 and res.rest_acc[1] != 0.0
    assert res.rest_acc[0] == pytest.approx(res.rest_acc[1], rel=1e-3)  # symmetric


def test_config_rejects_bad_input():
    with pytest.raises(ValueError, match='scenario'):
        walker.WalkerConfig(scenario='stairs')
    with pytest.raises(ValueError, match='depth_m'):
        walker.WalkerConfig(depth_m=0.3)
    with pytest.raises(ValueError, match='speed_mps'):
        walker.WalkerConfig(speed_mps=0.0)


def test_window_closure_makes_consecutive_level_windows_c1():
    s = HumanSurfaces.load(default_surfaces_path())
    lv = s.sample(0, 0, 0.0, 0.0)
    w = walker.Window(s, 0, 0.0, 0.0, (lv['z'], lv['dz']), downstep=False)
    for _ in range(4):
        w.advance(w.phase_end())
    end = w.sample(w.phase_end())
    assert end['z'] == pytest.approx(lv['z'], abs=1e-9)
    assert end['dz'] == pytest.approx(lv['dz'], abs=1e-9)
    raw_end = s.sample(0, 4, 1.0, 0.0)
    assert abs(raw_end['dz'] - lv['dz']) > 0.1  # what the closure removes


# ---- walks -------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def surfaces():
    return HumanSurfaces.load(default_surfaces_path())


@pytest.fixture(scope='module')
def start(surfaces):
    w = walker.AslipWalker(PARAMS, surfaces, walker.WalkerConfig())
    return w.calibrate()


def _walk(surfaces, start, scenario, depth=0.1, params=PARAMS):
    cfg = walker.WalkerConfig(scenario=scenario, depth_m=depth, duration_s=7.0)
    return walker.AslipWalker(params, surfaces, cfg).run(start)


def _assert_walks_on(res, n_after=4):
    L = res.log
    assert res.fell is None, res.fell
    assert res.qp_failures == 0
    assert res.qp_inaccurate < 0.01 * len(L['t'])
    assert L['z'].min() > 0.7
    for j in (0, 1):
        standing = L[f'st{j}'] > 0
        assert L[f'r{j}'][standing].min() > 0.8
        assert L[f'r{j}'][standing].max() < 1.12
    assert min(L['fz0'].min(), L['fz1'].min()) >= -1.0  # N (the barrier's tolerance)
    assert L['t'][-1] == pytest.approx(res.config.duration_s, abs=2e-3)
    ds = res.downstep_window()
    if ds is not None:
        pit = [i for i, st in enumerate(res.steps) if st['z_foot'] < -1e-6]
        assert len(pit) == 1  # one step into the pit
        assert len(res.steps) - pit[0] - 1 >= n_after  # steps after it
        after = [w for w in res.windows if w['t0'] > ds['t0'] and np.isfinite(w['mean_speed'])]
        assert after
        for w in after:
            assert 1.2 < w['mean_speed'] < 2.0


@pytest.mark.slow
def test_walks_flat_at_the_human_speed(surfaces, start):
    res = _walk(surfaces, start, 'flat')
    _assert_walks_on(res)
    speeds = [w['mean_speed'] for w in res.windows if np.isfinite(w['mean_speed'])]
    assert np.all(np.abs(np.array(speeds) - 1.6) < 0.05)
    assert np.abs(res.log['z'] - res.log['zref']).max() < 2e-3
    assert res.log['band_slack'].max() < 1.0  # the band holds on flat ground


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['planned', 'unplanned'])
def test_walks_on_past_a_10cm_downstep(surfaces, start, scenario):
    res = _walk(surfaces, start, scenario)
    _assert_walks_on(res)
    ds = res.downstep_window()
    assert ds['kind'] == (0 if scenario == 'planned' else 1)
    assert ds['depth'] == pytest.approx(0.1)
    if scenario == 'unplanned':
        assert 'descent' not in ds and ds['t_detect'] > ds['t0']


@pytest.mark.slow
@pytest.mark.skipif(not FIT_PATH.is_file(), reason='no data/aslip_fit.npz in this tree')
@pytest.mark.parametrize('scenario', ['planned', 'unplanned'])
def test_walks_on_past_a_10cm_downstep_with_the_package_fit(surfaces, scenario):
    params = AslipFit.load(FIT_PATH).params
    res = walker.walk(params, surfaces, walker.WalkerConfig(scenario=scenario, duration_s=7.0))
    _assert_walks_on(res)
