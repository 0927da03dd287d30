"""The aSLIP per-leg surfaces (planner `grf_split`): surfaces from an aSLIP fit file reproduce
the fit's per-leg forces, are C1 across the phases and keep F_sw(t0) = 0, F_st(t_f) = 0; bad
fit files are refused; `grf_split` reaches the planner's references, a bad value is refused.

The fit file here is a synthetic one (`synthetic_fit`: the human CoM's F = m (g + z'') split
with a front-loaded share, no smoothstep, on its own time grid with its own event times), so
the tests run without the real fit; the package's surfaces_aslip.npz is checked against the
package's aslip_fit.npz when both are there.
"""

from pathlib import Path

from downstep_common.reference import MODE_WALK
from downstep_planner import grf, human_data, surfaces, vertical
from downstep_planner.aslip.fit_file import AslipFit, FittedCondition
from downstep_planner.aslip.model import AslipParams
from downstep_planner.lip_sim import LipSim
from downstep_planner.params import HUMAN_MASS_KG, PlannerParams
from downstep_planner.planner import Planner
import numpy as np
import pytest
from test_surfaces import assert_c1_across_phases
import yaml

DATA = human_data.default_data_dir()
PKG = Path(surfaces.__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(
    not (DATA / 'humanDataCoM.mat').is_file(), reason=f'human data not found at {DATA}'
)
BW = HUMAN_MASS_KG * 9.81
STRETCH = np.array([1.0, 1.03, 0.96, 1.0, 1.04, 0.97])  # the fit's event intervals / human's


def landing_share(phi):
    """The synthetic fit's share of the landing leg in a DSP: front-loaded, with a slope at
    both ends (1.6 at the touchdown, 0.4 at the lift-off): no smoothstep."""
    return phi + 0.6 * phi * (1.0 - phi)


def synthetic_fit(trials) -> AslipFit:
    """An aSLIP fit file's content from the human CoM: per condition a time grid of its own
    (collocation-like: 30 nodes per phase, the boundaries repeated), event times stretched per
    phase (STRETCH) and F = m (g + z'') split by `landing_share` in the DSPs."""
    conds = {}
    for (kind, h), tr in trials.items():
        e = tr.events_s
        ef = np.concatenate([[e[0]], e[0] + np.cumsum(np.diff(e) * STRETCH)])
        sp = grf.smoothing_spline(tr.t_s, tr.z_com_m)
        ts, fa, fb = [], [], []
        for a, b in human_data.PHASE_EVENTS:
            phi = np.linspace(0.0, 1.0, 30)
            t_fit = ef[a] + phi * (ef[b] - ef[a])
            t_h = e[a] + phi * (e[b] - e[a])  # the same phase point on the human's time
            F = HUMAN_MASS_KG * (9.81 + sp.derivative(2)(t_h))
            if (a, b) == (1, 2):  # DSP1: B lands
                sb = landing_share(phi)
            elif (a, b) == (4, 5):  # DSP2: A lands
                sb = 1.0 - landing_share(phi)
            else:
                sb = np.full_like(phi, float((a, b) == (2, 4)))
            ts.append(t_fit)
            fa.append(F * (1 - sb))
            fb.append(F * sb)
        t = np.concatenate(ts)
        conds[grf.fit_condition_key(kind, h)] = FittedCondition(
            t_s=t,
            events_s=ef,
            z_m=np.interp(np.interp(t, ef, e), tr.t_s, tr.z_com_m),
            grf_a_n=np.concatenate(fa),
            grf_b_n=np.concatenate(fb),
            converged=True,
        )
    return AslipFit(
        params=AslipParams(stiffness_poly=(3.0e4, 0.0, 0.0), damping=100.0),
        leg_length_range=(0.85, 0.95),
        conditions=conds,
    )


@pytest.fixture(scope='module')
def trials():
    return human_data.load_mat_trials(DATA)


@pytest.fixture(scope='module')
def fit(trials):
    return synthetic_fit(trials)


@pytest.fixture(scope='module')
def fit_path(fit, tmp_path_factory):
    path = tmp_path_factory.mktemp('aslip') / 'aslip_fit.npz'
    fit.save(path)
    return path


@pytest.fixture(scope='module')
def hs(trials, fit_path):
    """The surfaces fit_surfaces.py builds from the fit file (through the file, as it does)."""
    fitted = grf.trials_with_fitted_grf(trials, AslipFit.load(fit_path), HUMAN_MASS_KG)
    return surfaces.fit_surfaces(fitted, HUMAN_MASS_KG)


@pytest.fixture(scope='module')
def surfaces_path(hs, tmp_path_factory):
    path = tmp_path_factory.mktemp('aslip') / 'surfaces_aslip.npz'
    hs.save(path)
    return path


def phase_of(c, t):
    """(phase, phi) of the fit's time t (the fit's own events)."""
    i = int(np.clip(np.searchsorted(c.events_s[[0, 1, 2, 4, 5, 6]], t, side='right') - 1, 0, 4))
    a, b = human_data.PHASE_EVENTS[i]
    return i, float(np.clip((t - c.events_s[a]) / (c.events_s[b] - c.events_s[a]), 0.0, 1.0))


def test_surfaces_reproduce_the_fits_per_leg_forces_at_its_samples(fit, hs):
    """At every sample of the fit (its phase point mapped onto the human phases): F_A and F_B
    of the surfaces within 1 % BW (RMS) and 4 % BW (max: the first knot interval after a
    touchdown, where the surfaces start with zero slope) at the measured depths."""
    assert hs.leg_forces == 'per_leg'
    for (kind, h), key in ((k, grf.fit_condition_key(*k)) for k in human_data_keys()):
        c = fit.conditions[key]
        ki = surfaces.kind_index(kind == 'planned')
        got = np.array(
            [[hs.sample(ki, *phase_of(c, t), h)[n] for n in ('fa', 'fb')] for t in c.t_s]
        )
        want = np.column_stack([c.grf_a_n, c.grf_b_n])
        err = np.abs(got - want) / BW
        assert np.sqrt(np.mean(err**2)) < 0.01, (kind, h)
        assert err.max() < 0.04, (kind, h, float(err.max()))


def human_data_keys():
    return [(k, h) for k in human_data.KINDS for h in human_data.DEPTHS_M]


@pytest.mark.filterwarnings('ignore:downstep depth')
@pytest.mark.parametrize('kind', [0, 1])
@pytest.mark.parametrize('h', [0.0, 0.03, 0.1, 0.11])
def test_c1_across_phases_and_the_contact_constraints(hs, kind, h):
    assert_c1_across_phases(hs, kind, h)
    # F_sw(t0) = 0 and F_st(t_f) = 0 in both DSPs (value and rate: C1 against the air)
    for i, lands, lifts in ((1, 'fb', 'fa'), (3, 'fa', 'fb')):
        t0, tf = hs.sample(kind, i, 0.0, h), hs.sample(kind, i, 1.0, h)
        assert t0[lands] == 0.0 and t0['d' + lands] == 0.0
        assert tf[lifts] == 0.0 and tf['d' + lifts] == 0.0
        assert t0[lifts] > 0.5 * BW and tf[lands] > 0.5 * BW
    # the leg in the air carries nothing in single support; no leg pulls
    for i, air in ((0, 'fb'), (2, 'fa'), (4, 'fb')):
        assert all(hs.sample(kind, i, phi, h)[air] == 0.0 for phi in np.linspace(0, 1, 41))
    for i in range(5):
        for phi in np.linspace(0, 1, 81):
            s = hs.sample(kind, i, phi, h)
            assert s['fa'] > -0.01 * BW and s['fb'] > -0.01 * BW


def test_the_dsp1_load_goes_to_the_landing_leg_as_the_fit_puts_it(hs, trials):
    """Unlike the smoothstep, the fit's front-loaded share: at 25 % of DSP1 leg B carries the
    fit's share of the total, not 3 phi^2 - 2 phi^3 of it."""
    smooth = surfaces.fit_surfaces(trials, HUMAN_MASS_KG)
    for kind in (0, 1):
        a, s = hs.sample(kind, 1, 0.25, 0.1), smooth.sample(kind, 1, 0.25, 0.1)
        assert a['fb'] / (a['fa'] + a['fb']) == pytest.approx(landing_share(0.25), abs=0.01)
        assert s['fb'] / (s['fa'] + s['fb']) == pytest.approx(grf.smoothstep(0.25)[0], abs=1e-6)


def test_save_load_keeps_the_leg_forces(hs, surfaces_path):
    back = surfaces.HumanSurfaces.load(surfaces_path)
    assert back.leg_forces == 'per_leg'
    assert back.sample(0, 1, 0.3, 0.04) == pytest.approx(hs.sample(0, 1, 0.3, 0.04))
    old = surfaces.HumanSurfaces.load(PKG / 'data' / 'surfaces.npz')
    assert old.leg_forces == 'smoothstep'


def test_bad_fit_files_are_refused(trials, fit):
    with pytest.raises(ValueError, match='mass'):
        grf.trials_with_fitted_grf(trials, fit, HUMAN_MASS_KG + 1.0)
    some = dict(fit.conditions)
    del some['unexp75']
    with pytest.raises(ValueError, match="no condition 'unexp75'"):
        grf.trials_with_fitted_grf(trials, AslipFit(fit.params, (0.8, 0.9), some), HUMAN_MASS_KG)
    swapped = {
        k: FittedCondition(c.t_s, c.events_s, c.z_m, c.grf_b_n, c.grf_a_n, c.converged)
        for k, c in fit.conditions.items()
    }
    with pytest.raises(ValueError, match='in the air'):
        grf.trials_with_fitted_grf(
            trials, AslipFit(fit.params, (0.8, 0.9), swapped), HUMAN_MASS_KG
        )
    with pytest.raises(FileNotFoundError, match='fit_surfaces.py'):
        surfaces.HumanSurfaces.load('/nonexistent/surfaces_aslip.npz')


def test_grf_split_parameter_is_validated_and_declared():
    with pytest.raises(ValueError, match="grf_split must be 'aslip' or 'smoothstep'"):
        PlannerParams(grf_split='aSLIP')
    cfg = yaml.safe_load((PKG / 'config' / 'planner.yaml').read_text())
    assert cfg['/**']['ros__parameters']['grf_split'] == PlannerParams().grf_split
    assert surfaces.default_surfaces_path('smoothstep').name == 'surfaces.npz'
    assert surfaces.default_surfaces_path('aslip').name == 'surfaces_aslip.npz'


def test_a_surfaces_file_of_the_other_split_is_refused(surfaces_path):
    with pytest.raises(ValueError, match="grf_split 'smoothstep' needs surfaces with"):
        Planner(PlannerParams(grf_split='smoothstep', surfaces_file=str(surfaces_path)))
    with pytest.raises(ValueError, match="grf_split 'aslip' needs surfaces with 'per_leg'"):
        Planner(PlannerParams(grf_split='aslip', surfaces_file=str(PKG / 'data' / 'surfaces.npz')))


X0, LEN, H = 1.2, 0.25, 0.08  # the toy loop's planned section (test_planner_downsteps.py)


def downstep_dsp_shares(params: PlannerParams):
    """The landing leg's share of F^d at the knots inside DSP1 of the planned downstep step's
    last reference in the toy LIP loop, and the knots' DSP1 phase."""
    pl = Planner(params)
    pl.announce(H, X0, LEN)
    sim = LipSim(pl, ground=lambda x, t: -H if X0 <= x < X0 + LEN else 0.0)
    sim.run(5.0)
    last = {}
    for _, r in sim.published:
        if r.mode == MODE_WALK:
            last[r.step_index] = r
    (r0,) = [r for r in last.values() if r.steps_since_downstep == 0]
    phi = (r0.knot_tau - r0.t_ssp) / r0.t_dsp
    m = (phi > 0.02) & (phi < 0.98)
    share = r0.grf_swing[m] / (r0.grf_stance[m] + r0.grf_swing[m])
    return phi[m], share, pl


@pytest.mark.parametrize('split', ['aslip', 'smoothstep'])
def test_both_splits_reach_the_planners_references(split, surfaces_path):
    """In the 'relative' embedding (the default) the landing leg's share of F^d in DSP1 is the
    aSLIP surfaces' share with 'aslip' (vertical.leg_a_share) and the smoothstep with
    'smoothstep', in the references the planner publishes."""
    kw = {'t_walk_start_s': 1.0, 'vx_mps': 0.5, 'accel_mps2': 1.0, 'grf_split': split}
    if split == 'aslip':
        kw['surfaces_file'] = str(surfaces_path)
    p = PlannerParams(**kw)
    phi, share, pl = downstep_dsp_shares(p)
    assert len(phi) >= 3
    if split == 'aslip':
        want = [
            1.0 - vertical.leg_a_share(pl.surfaces.sample_phase(0, 1, f, H), 1)[0] for f in phi
        ]
        np.testing.assert_allclose(share, want, atol=1e-9)
        np.testing.assert_allclose(share, landing_share(phi), atol=0.02)
    else:
        np.testing.assert_allclose(share, grf.smoothstep(phi)[0], atol=1e-9)


@pytest.mark.parametrize('planned', [True, False])
def test_aslip_relative_embedding_rates_match_central_differences(planned):
    """The package's aSLIP surfaces in the planner's default embedding ('relative'): the
    published rates of z_com^d and both legs' F^d are the time derivatives of their values
    (central differences: the aSLIP forces bend fast after a touchdown), the total is the
    CoM's (W + the difference of m (g + z'') to the 0 cm walk: continuous with the nominal W
    at the window's start) and the DSP shares are the surfaces' (vertical.leg_a_share)."""
    if not (PKG / 'data' / 'surfaces_aslip.npz').is_file():
        pytest.skip('no data/surfaces_aslip.npz')
    from downstep_common.reference_sample import Leg
    from downstep_planner.episodes import Episode
    from downstep_planner.stepping import Step

    p = PlannerParams(grf_split='aslip')
    cs = Planner(p).surfaces
    h, kind = 0.1, 0 if planned else 1
    ep = Episode(
        planned=planned,
        depth_m=h,
        k0=5,
        leg_a=Leg.LEFT,
        t_vlo=10.0,
        durations=cs.phase_durations(kind, h),
    )
    b = ep.bounds()
    z3 = np.zeros(3)

    def at(i, t):
        st = Step(5, Leg.LEFT, b[i], p.t_ssp_s, p.t_dsp_s, z3, z3, z3, 0.0, 0.0)
        return np.array(vertical.surface_vertical(st, ep, t, p, cs, 0.0))

    dt = 1e-6
    for i in range(5):
        T = b[i + 1] - b[i]
        for phi in (0.1, 0.3, 0.6, 0.9):
            t = b[i] + phi * T
            v, vm, vp = at(i, t), at(i, t - dt), at(i, t + dt)
            for k in (0, 2, 4):
                fd = (vp[k] - vm[k]) / (2 * dt)
                assert v[k + 1] == pytest.approx(fd, rel=1e-3, abs=0.05), (i, phi, k)
            sh, s0 = cs.sample_phase(kind, i, phi, h, T), cs.sample_phase(kind, i, phi, 0.0, T)
            if i < 4:  # (SSP3 blends into the nominal: episode_end_blend)
                assert v[2] + v[4] == pytest.approx(vertical.weight(p) + sh['fz'] - s0['fz'])
            if i in (1, 3):
                share = vertical.leg_a_share(sh, i)[0]
                assert v[2] / (v[2] + v[4]) == pytest.approx(share, abs=1e-9)
    assert at(0, b[0])[2] == pytest.approx(vertical.weight(p), abs=1e-6)  # F^d = W at the start


def test_package_aslip_surfaces_match_a_fresh_build_from_the_package_fit(trials):
    fit_file, out = PKG / 'data' / 'aslip_fit.npz', PKG / 'data' / 'surfaces_aslip.npz'
    if not fit_file.is_file():
        pytest.skip('no aSLIP fit in the package (data/aslip_fit.npz)')
    assert out.is_file(), 'run scripts/fit_surfaces.py'
    fitted = grf.trials_with_fitted_grf(trials, AslipFit.load(fit_file), HUMAN_MASS_KG)
    fresh = surfaces.fit_surfaces(fitted, HUMAN_MASS_KG)
    pkg = surfaces.HumanSurfaces.load(out)
    assert pkg.leg_forces == 'per_leg'
    for args in ((0, 1, 0.3, 0.04), (1, 3, 0.6, 0.1), (1, 2, 0.2, 0.075)):
        assert pkg.sample(*args) == pytest.approx(fresh.sample(*args), rel=1e-6, abs=1e-6)
