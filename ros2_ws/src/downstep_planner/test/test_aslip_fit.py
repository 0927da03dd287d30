"""The committed aSLIP fit (data/aslip_fit.npz) against the aSLIP dynamics and the constraints of
Eq. direct_collocation, re-evaluated with numpy through aslip.model; and scripts/fit_aslip.py
run on a subset, its --json read back."""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

from downstep_planner.aslip import fit, model
from downstep_planner.aslip.fit_file import AslipFit, FittedCondition
import numpy as np
import pytest

PKG = Path(__file__).resolve().parents[1]
ROOT = PKG.parents[2]
FIT_FILE = PKG / 'data' / 'aslip_fit.npz'
KEYS = [f'{p}{s}' for p in ('exp', 'unexp') for s in ('00', '25', '50', '75', '100')]
BW = model.HUMAN_MASS_KG * model.GRAVITY_MPS2


@pytest.fixture(scope='module')
def committed():
    return AslipFit.load(FIT_FILE)


def bounds_of(c: FittedCondition) -> list[int]:
    return [int(np.argmin(np.abs(c.t_s - c.events_s[e]))) for e in (0, 1, 2, 4, 5, 6)]


def defects(params, c: FittedCondition) -> np.ndarray:
    """Trapezoidal defects of the CoM and rest-length nodes, scaled by the step [m/s, m/s^2]."""
    b = bounds_of(c)
    f = fit.node_derivatives(params, c.state, c.rest_a, c.rest_b, c.feet_m, b)
    h = np.diff(c.t_s)[:, None]
    com = (c.state[1:] - c.state[:-1]) / h - 0.5 * (f[1:] + f[:-1])
    out = [np.abs(com).max(axis=0)]
    for rest in (c.rest_a, c.rest_b):
        ok = ~np.isnan(rest[:-1, 0]) & ~np.isnan(rest[1:, 0])
        # a leg's stance is one block of nodes; A's two stances are split by its swing
        dl = (rest[1:, 0] - rest[:-1, 0]) / h[:, 0] - 0.5 * (rest[1:, 1] + rest[:-1, 1])
        dld = (rest[1:, 1] - rest[:-1, 1]) / h[:, 0] - 0.5 * (rest[1:, 2] + rest[:-1, 2])
        out.append(np.array([np.abs(dl[ok]).max(), np.abs(dld[ok]).max()]))
    return np.concatenate(out)


def integrate_phase(params, c: FittedCondition, k0: int, k1: int, contacts, substeps=8):
    """RK4 from the fitted state at node k0 to node k1 with the fitted L'' (linear between
    nodes) through aslip.model.dynamics; returns the (x, z) at every node [m]."""
    feet = [(0.0, 0.0), (0.0, 0.0)]
    stance = [False, False]
    y = np.zeros(8)
    y[:4] = c.state[k0]
    for leg, contact in contacts:
        j = 0 if leg == 'a' else 1
        rest = c.rest_a if leg == 'a' else c.rest_b
        feet[j] = tuple(c.feet_m[contact])
        stance[j] = True
        y[4 + 2 * j : 6 + 2 * j] = rest[k0, :2]
    acc = np.zeros((k1 - k0 + 1, 2))
    for leg, _ in contacts:
        j = 0 if leg == 'a' else 1
        acc[:, j] = (c.rest_a if leg == 'a' else c.rest_b)[k0 : k1 + 1, 2]

    def rhs(y, u):
        d, _ = model.dynamics(params, y, feet, stance)
        d = np.array(d, float)
        d[5] += u[0]
        d[7] += u[1]
        return d

    out = [y[:2].copy()]
    for k in range(k0, k1):
        h = (c.t_s[k + 1] - c.t_s[k]) / substeps
        for s in range(substeps):
            a0 = s / substeps
            frac = np.array([[a0], [a0 + 0.5 / substeps], [a0 + 1.0 / substeps]])
            u = acc[k - k0] + (acc[k - k0 + 1] - acc[k - k0]) * frac
            k_1 = rhs(y, u[0])
            k_2 = rhs(y + h / 2 * k_1, u[1])
            k_3 = rhs(y + h / 2 * k_2, u[1])
            k_4 = rhs(y + h * k_3, u[2])
            y = y + h / 6 * (k_1 + 2 * k_2 + 2 * k_3 + k_4)
        out.append(y[:2].copy())
    return np.array(out)


PHASE_CONTACTS = (
    (('a', 0),),
    (('a', 0), ('b', 1)),
    (('b', 1),),
    (('b', 1), ('a', 2)),
    (('a', 2),),
)


def test_committed_fit_has_all_ten_converged_within_5_mm(committed):
    assert sorted(committed.conditions) == sorted(KEYS)
    for key, c in committed.conditions.items():
        assert c.converged, key
        rms = float(np.sqrt(np.mean((c.z_m - c.z_data_m) ** 2)))
        assert rms < 5e-3, (key, rms)


@pytest.mark.parametrize('key', KEYS)
def test_collocation_defects_vanish(committed, key):
    d = defects(committed.params, committed.conditions[key])
    assert np.all(d < 1e-6), d


def test_defect_check_catches_a_perturbed_input(committed):
    c = committed.conditions['exp50']
    rest_b = c.rest_b.copy()
    k = bounds_of(c)[2] + 10
    rest_b[k, 2] += 1.0  # 1 m/s^2 more L'' at one node of SSP2
    bad = FittedCondition(**{**c.__dict__, 'rest_b': rest_b})
    assert defects(committed.params, bad).max() > 0.1


@pytest.mark.parametrize('key', KEYS)
def test_forward_integration_follows_the_fit(committed, key):
    """Per phase, the fitted L'' integrated through the model stays within 0.2 mm of the nodes
    (measured: at most 0.03 mm)."""
    c = committed.conditions[key]
    b = bounds_of(c)
    worst = 0.0
    for i, contacts in enumerate(PHASE_CONTACTS):
        xz = integrate_phase(committed.params, c, b[i], b[i + 1], contacts)
        worst = max(worst, float(np.abs(xz - c.state[b[i] : b[i + 1] + 1, :2]).max()))
    assert worst < 2e-4, worst


@pytest.mark.parametrize('key', KEYS)
def test_constraints_hold(committed, key):
    c = committed.conditions[key]
    p = committed.params
    b = bounds_of(c)
    ga, gb = fit.vertical_grfs(p, c.t_s, c.state, c.rest_a, c.rest_b, c.feet_m, b)
    np.testing.assert_allclose(ga, c.grf_a_n, atol=1e-6)
    np.testing.assert_allclose(gb, c.grf_b_n, atol=1e-6)
    assert ga.min() > -1e-6 * BW and gb.min() > -1e-6 * BW  # F_z >= 0
    # F_sw(t0) = 0 at both touchdowns, F_st(tf) = 0 at both lift-offs
    for g, k in ((gb, b[1]), (ga, b[2]), (ga, b[3]), (gb, b[4])):
        assert abs(g[k]) < 1e-6 * BW
    # the legs carry the weight away from the switches
    assert ga[(b[0] + b[1]) // 2] > 0.3 * BW and gb[(b[2] + b[3]) // 2] > 0.3 * BW
    assert ga[(b[4] + b[5]) // 2] > 0.3 * BW
    # VLO at the three VLO events: the mass over the stance foot
    k3 = int(np.argmin(np.abs(c.t_s - c.events_s[3])))
    assert c.state[0, 0] == pytest.approx(c.feet_m[0, 0], abs=1e-9)
    assert c.state[k3, 0] == pytest.approx(c.feet_m[1, 0], abs=1e-9)
    assert c.state[-1, 0] == pytest.approx(c.feet_m[2, 0], abs=1e-9)
    # segment durations within the soft bound plus a few ms
    dur = np.diff(c.events_s) - np.diff(c.data_events_s)
    assert np.abs(dur).max() < fit.DURATION_TOL_S + 3e-3
    # the feet: the CoM x of the VLO events, the floors 0, -h, 0
    depth = int(key.removeprefix('un').removeprefix('exp')) / 1000
    np.testing.assert_allclose(c.feet_m[:, 1], [0.0, -depth, 0.0])


def test_flat_ground_fit_is_periodic_and_gives_the_leg_range(committed):
    c = committed.conditions['exp00']
    np.testing.assert_allclose(c.state[-1, 1:], c.state[0, 1:], atol=1e-9)
    np.testing.assert_allclose(c.rest_a[-1, :2], c.rest_a[0, :2], atol=1e-9)
    legs = np.concatenate([c.rest_a[:, 0], c.rest_b[:, 0]])
    legs = legs[~np.isnan(legs)]
    assert committed.leg_length_range == pytest.approx((legs.min(), legs.max()))
    lo, hi = committed.leg_length_range
    assert model.stiffness(committed.params, np.linspace(lo, hi, 50)).min() > fit.K_MIN


def test_fit_file_keeps_the_optional_fields(tmp_path, committed):
    committed.save(tmp_path / 'again.npz')
    back = AslipFit.load(tmp_path / 'again.npz')
    for key, c in committed.conditions.items():
        d = back.conditions[key]
        for name in ('state', 'rest_a', 'rest_b', 'feet_m', 'z_data_m', 'data_events_s'):
            np.testing.assert_array_equal(getattr(d, name), getattr(c, name))
        assert d.cost == c.cost


def run_script(*args, timeout=300):
    env = dict(os.environ, MPLBACKEND='Agg')
    return subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'fit_aslip.py'), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.fixture(scope='module')
def data_dir():
    from downstep_planner.human_data import default_data_dir

    d = default_data_dir()
    if not (d / 'humanDataCoM.mat').is_file():
        pytest.skip(f'no human data at {d}')
    return d


def test_script_subset_json(tmp_path, data_dir, committed):
    out, js = tmp_path / 'fit.npz', tmp_path / 'fit.json'
    r = run_script(
        '--data-dir',
        str(data_dir),
        '--conditions',
        'unexp100',
        '--out',
        str(out),
        '--json',
        str(js),
        '--doc-dir',
        'none',
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert '[1/2] exp00' in r.stdout and '[2/2] unexp100' in r.stdout
    doc = json.loads(js.read_text())
    assert set(doc['conditions']) == {'exp00', 'unexp100'}
    # the committed settings reproduce the committed K, D
    np.testing.assert_allclose(doc['stiffness_poly'], committed.params.stiffness_poly, rtol=1e-3)
    assert doc['damping'] == pytest.approx(committed.params.damping, rel=1e-3)
    lo, hi = doc['leg_length_range']
    assert 0.5 < lo < hi < 1.5
    fresh = AslipFit.load(out)
    for key, entry in doc['conditions'].items():
        assert entry['converged'] is True
        assert entry['z_rms_error_m'] < 5e-3
        c = fresh.conditions[key]
        assert entry['peak_grf_bw']['leg_a'] == pytest.approx(c.grf_a_n.max() / BW)
        assert entry['peak_grf_bw']['leg_b'] == pytest.approx(c.grf_b_n.max() / BW)
    # the leg that lands in the pit takes the larger peak after an unplanned 10 cm drop
    assert doc['conditions']['unexp100']['peak_grf_bw']['leg_b'] > 1.3


def test_script_refuses_bad_input(tmp_path):
    r = run_script('--conditions', 'exp33')
    assert r.returncode == 2 and 'unknown condition' in r.stderr
    r = run_script('--data-dir', str(tmp_path), '--doc-dir', 'none', '--out', str(tmp_path / 'x'))
    assert r.returncode == 2 and 'humanDataCoM.mat' in r.stderr


def test_events_off_the_sample_grid_are_refused():
    from downstep_planner.human_data import Trial

    t = np.arange(0.0, 1.0, fit.SAMPLE_S)
    trial = Trial(
        kind='planned',
        depth_m=0.0,
        t_s=t,
        x_com_m=1.5 * t,
        z_com_m=0.9 + 0 * t,
        dz_com_mps=None,
        events_s=np.array([0.0, 0.2, 0.3, 0.5, 0.7, 0.8, 0.952]),
    )
    assert fit.event_nodes(trial) == [0, 50, 75, 125, 175, 200, 238]
    for bad in ([0.0, 0.2, 0.3, 0.5, 0.7, 0.801, 0.952], [0.0, 0.2, 0.2, 0.5, 0.7, 0.8, 0.952]):
        with pytest.raises(ValueError, match='multiples'):
            fit.event_nodes(Trial(**{**trial.__dict__, 'events_s': np.array(bad)}))
    with pytest.raises(ValueError, match='reach event 6'):
        fit.event_nodes(
            Trial(**{**trial.__dict__, 'events_s': np.array([0, 0.2, 0.3, 0.5, 0.7, 0.8, 1.2])})
        )


def test_fitted_force_follows_the_data(committed, data_dir):
    """Fitted total F_z against m (g + z'') of the data (quadratic Savitzky-Golay, 11 samples),
    32 ms at each free end left out: within 0.1 BW RMS (measured 0.020-0.056), and the z^d
    stored in the file is the data's."""
    from downstep_planner.human_data import load_mat_trials

    trials = load_mat_trials(data_dir)
    for key, c in committed.conditions.items():
        kind = 'planned' if key.startswith('exp') else 'unplanned'
        depth = int(key.removeprefix('un').removeprefix('exp')) / 1000
        trial = trials[(kind, depth)]
        n = len(c.t_s)
        np.testing.assert_allclose(c.z_data_m, trial.z_com_m[:n])
        np.testing.assert_allclose(c.data_events_s, trial.events_s)
        data = fit.data_total_force(trial, n, committed.params.mass_kg)
        diff = (c.grf_a_n + c.grf_b_n - data)[8:-8] / BW
        assert np.sqrt(np.mean(diff**2)) < 0.1, key
