"""Human data caveats, GRF from the CoM, C1 surfaces (time, phase boundaries, depth), scaling."""

import math

from downstep_planner import grf, human_data, scaling, surfaces
from downstep_planner.params import CASSIE_MASS_KG, HUMAN_MASS_KG
import numpy as np
import pytest

DATA = human_data.default_data_dir()
pytestmark = pytest.mark.skipif(
    not (DATA / 'humanDataCoM.mat').is_file(), reason=f'human data not found at {DATA}'
)


@pytest.fixture(scope='module')
def trials():
    return human_data.load_mat_trials(DATA)


@pytest.fixture(scope='module')
def hs(trials):
    return surfaces.fit_surfaces(trials, HUMAN_MASS_KG)


def test_data_caveats(trials):
    for tr in trials.values():
        assert 0.8 < tr.z_com_m[0] < 1.0  # y is vertical, ~0.89 m at VLO
        assert np.all(np.diff(tr.x_com_m) > 0)  # x forward
        assert np.all(np.diff(tr.events_s) > 0) and tr.events_s[0] == 0.0
        assert tr.t_s[-1] - 0.02 < tr.events_s[-1] <= tr.t_s[-1] + 1e-9  # last VLO ~ the end
        # lab frame after the downstep: back to the start height within 2.5 cm
        assert abs(tr.z_com_m[-1] - tr.z_com_m[0]) < 0.025
    # the lowest CoM heights quoted in the data's README ($DOWNSTEP_SHARED/data/human-downstep)
    assert trials[('planned', 0.1)].z_com_m.min() == pytest.approx(0.741, abs=1e-3)
    assert trials[('unplanned', 0.1)].z_com_m.min() == pytest.approx(0.784, abs=1e-3)


def test_csv_round_trip(tmp_path, trials):
    tr = trials[('planned', 0.05)]
    p = tmp_path / 'planned_50.csv'
    human_data.write_csv_trial(tr, p)
    back = human_data.load_csv_trial(p, 'planned', 0.05)
    np.testing.assert_allclose(back.z_com_m, tr.z_com_m, atol=1e-6)
    np.testing.assert_allclose(back.events_s, tr.events_s, atol=1e-6)
    with pytest.raises(ValueError, match='missing column'):
        p.write_text('t_s,x\n0,0\n')
        human_data.load_csv_trial(p, 'planned', 0.05, events_s=tr.events_s)


def test_grf_from_known_trajectory_and_split():
    t = np.linspace(0, 1, 251)
    A, w = 0.02, 2 * math.pi * 2
    z = 0.9 + A * np.cos(w * t)
    sp = grf.smoothing_spline(t, z, lam=1e-9)
    F, dF = grf.total_vertical_grf(sp, t, 60.0)
    inner = (t > 0.1) & (t < 0.9)
    np.testing.assert_allclose(F[inner], 60 * (9.81 - A * w**2 * np.cos(w * t[inner])), rtol=0.01)
    ev = np.array([0, 0.2, 0.3, 0.5, 0.7, 0.8, 1.0])
    FA, dFA, FB, dFB = grf.leg_split(t, F, dF, ev)
    np.testing.assert_allclose(FA + FB, F)
    assert np.all(FB[t < 0.2] == 0) and np.all(FA[(t >= 0.3) & (t < 0.7)] == 0)
    # dF_A is the derivative of F_A (C1 split): finite differences inside the DSPs
    m = (t > 0.21) & (t < 0.29)
    np.testing.assert_allclose(np.gradient(FA, t)[m], dFA[m], rtol=0.02, atol=20)


def test_weight_acceptance_bounds_hold_for_any_split(trials):
    """grf.weight_acceptance_forces: leg B's peak (our split) lies between its SSP2 peak and
    the larger of the DSP1 and SSP2 peaks of F_z, as for any split with 0 <= F_B <= F_z. And
    what the data fix (README, "GRF and the leg split"): at 2.5 cm the planned SSP2 force alone
    exceeds the unplanned upper bound, so no leg split of these CoM data makes the planned
    pit leg's weight-acceptance peak the smaller one there."""
    w = {
        key: grf.weight_acceptance_forces(tr, HUMAN_MASS_KG)
        for key, tr in trials.items()
        if key[1] > 0.0
    }
    for key, v in w.items():
        hi = max(v['dsp1_total_max_n'], v['ssp2_total_max_n'])
        assert v['ssp2_total_max_n'] - 1e-6 <= v['leg_b_max_n'] <= hi + 1e-6, key
    p, u = w[('planned', 0.025)], w[('unplanned', 0.025)]
    assert p['ssp2_total_max_n'] > max(u['dsp1_total_max_n'], u['ssp2_total_max_n'])


def test_surfaces_reproduce_human_means(trials, hs):
    """At the measured depths: z within 3 mm (max), F within 3 % of body weight (RMS)."""
    BW = HUMAN_MASS_KG * 9.81
    for (kind, h), tr in trials.items():
        ki = surfaces.kind_index(kind == 'planned')
        sampler = grf.trial_grf_sampler(tr, HUMAN_MASS_KG)
        FA, _, FB, _ = sampler(tr.t_s)
        z_s, fa_s, fb_s = [], [], []
        for t in tr.t_s:
            s = hs.at_time(ki, t, h)
            z_s.append(s['z'])
            fa_s.append(s['fa'])
            fb_s.append(s['fb'])
        assert np.max(np.abs(np.array(z_s) - tr.z_com_m)) < 3e-3, (kind, h)
        assert np.sqrt(np.mean((np.array(fa_s) - FA) ** 2)) < 0.03 * BW, (kind, h)
        assert np.sqrt(np.mean((np.array(fb_s) - FB) ** 2)) < 0.03 * BW, (kind, h)


@pytest.mark.filterwarnings('ignore:downstep depth')
@pytest.mark.parametrize('kind', [0, 1])
@pytest.mark.parametrize('h', [0.0, 0.03, 0.1, 0.11])
def test_c1_across_phase_boundaries(hs, kind, h):
    assert_c1_across_phases(hs, kind, h)


def assert_c1_across_phases(hs, kind, h):
    """z, F_A, F_B and their rates agree at every phase boundary (also test_surfaces_aslip)."""
    for i in range(4):
        end, start = hs.sample(kind, i, 1.0, h), hs.sample(kind, i + 1, 0.0, h)
        for name in ('z', 'fa', 'fb'):
            assert end[name] == pytest.approx(start[name], abs=1e-6), (i, name)
            assert end['d' + name] == pytest.approx(start['d' + name], rel=1e-6, abs=1e-6)


@pytest.mark.parametrize('kind', [0, 1])
def test_c1_in_time_and_derivatives_consistent(hs, kind):
    h = 0.063
    T = sum(hs.duration(kind, i, h) for i in range(5))
    ts = np.linspace(1e-3, T - 1e-3, 400)
    z = np.array([hs.at_time(kind, t, h)['z'] for t in ts])
    dz = np.array([hs.at_time(kind, t, h)['dz'] for t in ts])
    fd = np.gradient(z, ts)
    np.testing.assert_allclose(fd[2:-2], dz[2:-2], atol=0.02)  # m/s
    assert np.max(np.abs(np.diff(dz))) < 0.05  # no jump in the rate (C1)


@pytest.mark.filterwarnings('ignore:downstep depth')
@pytest.mark.parametrize('kind', [0, 1])
def test_c1_in_depth(hs, kind):
    """Value and d/dh continuous across the depth nodes (numerically), incl. 10 cm."""
    eps = 1e-6
    for node in (0.025, 0.05, 0.075, 0.1):
        for i, phi in ((0, 0.7), (2, 0.4), (3, 0.5)):
            lo2, lo, hi, hi2 = (
                hs.sample(kind, i, phi, node + d) for d in (-2 * eps, -eps, eps, 2 * eps)
            )
            for name in ('z', 'fb'):
                scale = 1.0 if name == 'z' else 1e4
                assert lo[name] == pytest.approx(hi[name], abs=1e-4 * scale)
                d_lo = (lo[name] - lo2[name]) / eps
                d_hi = (hi2[name] - hi[name]) / eps
                assert d_lo == pytest.approx(d_hi, abs=1e-3 * scale), (node, name)


def test_depth_beyond_range_warns_and_clamps(hs):
    with pytest.warns(UserWarning, match='beyond the measured'):
        a = hs.sample(0, 2, 0.5, 0.2)
    with pytest.warns(UserWarning, match='extrapolated linearly'):
        b = hs.sample(0, 2, 0.5, hs.h_extrapolate_m)
    assert a['z'] == pytest.approx(b['z'])
    assert hs.sample(0, 2, 0.5, -0.05)['z'] == pytest.approx(hs.sample(0, 2, 0.5, 0.0)['z'])


def test_save_load_round_trip(tmp_path, hs):
    p = tmp_path / 's.npz'
    hs.save(p)
    back = surfaces.HumanSurfaces.load(p)
    assert back.sample(1, 2, 0.3, 0.04) == pytest.approx(hs.sample(1, 2, 0.3, 0.04))
    assert p.stat().st_size < 100_000


def test_package_npz_matches_a_fresh_fit(hs):
    from pathlib import Path

    p = Path(surfaces.__file__).resolve().parents[1] / 'data' / 'surfaces.npz'
    assert p.is_file(), 'run scripts/fit_surfaces.py'
    pkg = surfaces.HumanSurfaces.load(p)
    for args in ((0, 2, 0.3, 0.04), (1, 0, 0.9, 0.1)):
        assert pkg.sample(*args) == pytest.approx(hs.sample(*args), rel=1e-6)


def test_scaling(trials):
    hg = scaling.human_gait(trials[('planned', 0.0)])
    assert 0.85 < hg.leg_mean_m < 0.95 and 1.5 < hg.speed_mps < 1.8
    sc = scaling.CassieScaling.from_vlo_height(hg, 0.85, CASSIE_MASS_KG, HUMAN_MASS_KG)
    gait = sc.gait(hg, 0.15)
    assert sc.leg_vlo_m == pytest.approx(0.85)
    assert sc.kappa**2 == pytest.approx(sc.sigma)  # pendulum time scaling (step_time_scaling)
    assert sc.leg_mean_m / hg.leg_mean_m == pytest.approx(sc.sigma)  # the leg-length equation
    assert gait.t_ssp_s == pytest.approx(sc.kappa * hg.t_ssp_s)
    assert sc.mu == pytest.approx(33.312 / 66.5138)
    assert gait.speed_mps == pytest.approx(gait.step_length_m / gait.t_step_s)
    # one implementation: the leg-length constructor with that Lbar_C gives the same factors
    same = scaling.CassieScaling.from_leg_length(hg, sc.leg_mean_m, CASSIE_MASS_KG, HUMAN_MASS_KG)
    assert same.kappa == pytest.approx(sc.kappa) and same.leg_vlo_m == pytest.approx(0.85)
    # accelerations preserved: the scaled force equals m_C (g + z_C'')
    tr = trials[('planned', 0.1)]
    sp = grf.smoothing_spline(tr.t_s, tr.z_com_m)
    hs = surfaces.fit_surfaces(trials, HUMAN_MASS_KG)
    cs = surfaces.CassieSurfaces(hs, sc)
    # the planner's constructor scales by the same CassieScaling (from the surfaces' legs)
    planner_cs = surfaces.CassieSurfaces.for_cassie(hs, 0.85, CASSIE_MASS_KG)
    assert planner_cs.kappa == pytest.approx(sc.kappa, rel=1e-3)
    t_c = 0.5
    s = cs.sample_time(0, t_c, 0.1)
    zdd_c = sc.sigma / sc.kappa**2 * sp.derivative(2)(t_c / sc.kappa)
    assert s['fa'] + s['fb'] == pytest.approx(CASSIE_MASS_KG * (9.81 + zdd_c), rel=0.02)
    with pytest.raises(ValueError, match='x_roll'):
        sc.gait(hg, x_roll=1.5)
