"""Planner core without ROS: stand, flat walking, early and late touchdown in a toy LIP loop."""

import math

from downstep_common.reference import MODE_STAND, MODE_WALK, evaluate
from downstep_common.reference_sample import Domain, Leg
from downstep_common.state import MODE_HELD, MODE_RUNNING
from downstep_planner.lip_sim import LipSim
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner
import numpy as np
import pytest


def make(**kw):
    base = dict(t_walk_start_s=1.0, vx_mps=0.4, accel_mps2=1.0, use_surfaces=False)
    base.update(kw)
    return Planner(PlannerParams(**base))


def test_stand_before_walking():
    sim = LipSim(make(t_walk_start_s=2.0))
    sim.run(1.8)
    refs = [r for _, r in sim.published]
    assert refs and all(r.mode == MODE_STAND for r in refs)
    hold, shift = refs[0], refs[-1]
    s = evaluate(hold, 1.0)
    assert s.domain == Domain.STAND
    np.testing.assert_allclose(s.xy_com, [0.0, 0.0], atol=1e-12)  # over the middle of the feet
    W = sim.planner.p.mass_kg * 9.81
    assert np.nansum(s.grf_z) == pytest.approx(W)
    assert s.z_com == pytest.approx(sim.planner.p.z_com_m)  # after the ramp (ground at 0)
    # shift towards the first stance foot (left, +y) and weight on it when walking starts
    assert shift.t_step_start == pytest.approx(2.0 - sim.planner.p.t_stand_shift_s, abs=0.006)
    s = evaluate(shift, 2.0)
    np.testing.assert_allclose(s.xy_com, [0.0, sim.planner.p.stand_shift_m], atol=1e-9)
    assert s.grf_z[Leg.LEFT] == pytest.approx(W) and s.grf_z[Leg.RIGHT] == pytest.approx(0.0)
    # the simulated CoM followed; no walking reference before 2 s - t_publish_ahead
    assert sim.com[1] > 0.05


def walk_refs(sim):
    """Last reference of every walking step, by index."""
    last = {}
    for _, r in sim.published:
        if r.mode == MODE_WALK:
            last[r.step_index] = r
    return last


def test_flat_walking_tracks_commanded_speed_and_alternates():
    traj = []
    sim = LipSim(make())
    sim.run(7.0, on_tick=lambda s: traj.append((s.t, *s.com[:2])))
    walk = [(t, r) for t, r in sim.published if r.mode == MODE_WALK]
    idx = sorted({r.step_index for _, r in walk})
    assert len(idx) >= 12
    first_pub = {}
    for t, r in walk:
        first_pub.setdefault(r.step_index, (t, r))
    for k in idx:
        t_pub, r = first_pub[k]
        assert r.stance_leg == (Leg.LEFT if k % 2 == 0 else Leg.RIGHT)
        assert t_pub < r.t_step_start  # published before the step starts
    traj = np.array(traj)
    m = traj[:, 0] > 4.0
    v = (traj[m][-1, 1] - traj[m][0, 1]) / (traj[m][-1, 0] - traj[m][0, 0])
    assert v == pytest.approx(0.4, abs=0.03)
    assert np.ptp(traj[m][:, 2]) < 0.2  # lateral sway bounded
    assert not [e for e in sim.planner.log if 'late' in e[1] or 'early' in e[1]]


def test_steps_follow_hlip_orbit_in_steady_state():
    sim = LipSim(make())
    sim.run(6.0)
    last = walk_refs(sim)
    p = sim.planner.p
    u_star = p.vx_mps * (p.t_ssp_s + p.t_dsp_s)
    ks = sorted(last)[-6:-1]
    xs = [last[k].swing_bezier_x[-1] for k in ks]
    np.testing.assert_allclose(np.diff(xs), u_star, atol=0.01)
    ys = [last[k].swing_bezier_y[-1] for k in ks]
    np.testing.assert_allclose(np.abs(np.diff(ys)), p.step_width_m, atol=0.01)


def test_early_touchdown_starts_dsp_at_contact():
    # an unknown 3 cm rise from x = 0.6: the swing foot touches before the SSP ends
    sim = LipSim(make(), ground=lambda x, t: 0.03 if x > 0.6 else 0.0)
    sim.run(4.0)
    early = [e for e in sim.planner.log if 'early touchdown' in e[1]]
    assert early, sim.planner.log
    t_e = early[0][0]
    refs = [r for t, r in sim.published if t == t_e and r.mode == MODE_WALK]
    cur = min(refs, key=lambda r: r.step_index)
    assert cur.t_step_start + cur.t_ssp == pytest.approx(t_e)
    assert cur.t_ssp < sim.planner.p.t_ssp_s


def test_late_touchdown_extends_ssp_with_descending_foot():
    drop = 0.05
    sim = LipSim(make(), ground=lambda x, t: -drop if x > 0.6 else 0.0)
    zs = []
    sim.run(4.0, on_tick=lambda s: zs.append((s.t, s.feet[Leg.LEFT][2], s.feet[Leg.RIGHT][2])))
    late = [e for e in sim.planner.log if 'late touchdown' in e[1]]
    assert late, sim.planner.log
    zs = np.array(zs)
    # a foot reached the lower ground
    assert zs[:, 1:].min() == pytest.approx(-drop + 0.02, abs=2e-3)
    assert not [e for e in sim.planner.log if 'DSP anyway' in e[1]]


@pytest.mark.parametrize('late_dsp', [0.05, 1.0])
def test_dsp_after_a_late_touchdown(late_dsp):
    """`t_dsp_late_s`: the step that touched down late (the foot descended into a drop) gets
    that DSP instead of the nominal one (>= t_dsp_s: off); the steps before keep theirs."""
    sim = LipSim(make(t_dsp_late_s=late_dsp), ground=lambda x, t: -0.05 if x > 0.6 else 0.0)
    sim.run(4.0)
    t_late = next(e[0] for e in sim.planner.log if 'late touchdown' in e[1])
    late = next(r for t, r in sim.published if t > t_late and r.mode == MODE_WALK)
    last = {}
    for _, r in sim.published:
        last[r.step_index] = r
    p = sim.planner.p
    assert last[late.step_index].t_dsp == pytest.approx(min(late_dsp, p.t_dsp_s))
    assert last[late.step_index - 1].t_dsp == pytest.approx(p.t_dsp_s)


def test_extension_reference_chases_the_moving_target():
    """While the foot descends late, the horizontal swing reference published at t passes the
    re-planned target at t with the target's rate, not a curve that stops on it: the reference
    velocity follows the rate of the published targets and stays within the speed bound."""
    pl = make(extension_max_advance_m=math.inf)  # the target keeps moving forward
    sim = LipSim(pl, ground=lambda x, t: -0.05 if x > 0.6 else 0.0)
    sim.run(4.0)
    t_late = next(e[0] for e in sim.planner.log if 'late touchdown' in e[1])
    k = next(r.step_index for t, r in sim.published if t >= t_late and r.mode == MODE_WALK)
    ext = {t: r for t, r in sim.published if r.step_index == k and t >= t_late}
    ext = sorted((t, r) for t, r in ext.items() if len(r.swing_bezier_x) == 2)  # in the air
    assert len(ext) >= 4
    ts = np.array([t for t, _ in ext])
    xy = np.array([evaluate(r, t).p_swing[:2] for t, r in ext])
    v = np.array([evaluate(r, t).v_swing[:2] for t, r in ext])
    rate = (xy[2:] - xy[:-2]) / (ts[2:] - ts[:-2])[:, None]  # over two re-plans
    assert np.median(rate[:, 0]) > 0.5  # the target moves forward in this run
    assert np.all(np.abs(v) <= sim.planner.p.extension_chase_max_speed_mps + 1e-9)
    # the feed-forward follows the target's rate (a filtered finite difference, one re-plan
    # behind), where a curve that stops on the target had slowed to zero
    assert np.median(np.abs(v[3:, 0] - rate[1:, 0])) < 0.05
    assert v[3:, 0].min() > 0.5


def test_hlip_velocity_from_the_angular_momentum():
    """v = (L_y, -L_x) / (m z0), L about the stance contact point: the CoM velocity for a point
    mass at z0 over the contact, plus (L_com,y, -L_com,x) / (m z0) for a spinning body (a swing
    leg moving forward); the CoM velocity in 'com' mode or without L."""
    from downstep_common.state import Observation
    from downstep_planner.stepping import Step

    pl = make(hlip_velocity='angular_momentum')
    p = pl.p
    stance = np.array([0.3, 0.1, p.foot_height_m])
    step = Step(0, Leg.LEFT, 0.0, p.t_ssp_s, p.t_dsp_s, stance, stance, stance, 0.0, 0.0)
    v = np.array([0.6, -0.2, 0.0])
    com = np.array([0.35, 0.05, p.z_com_m])
    z = np.zeros(3)

    def obs(L):
        return Observation(
            t_s=0.1,
            p_com_in_world=com,
            v_com_in_world=v,
            p_left_foot_in_world=z,
            p_right_foot_in_world=z,
            contact=np.array([True, False]),
            l_com_in_world=L,
        )

    np.testing.assert_allclose(pl.hlip_velocity(step, obs(np.zeros(3))), v[:2], atol=1e-12)
    L = np.array([0.8, 2.5, 0.0])
    m, z0 = p.mass_kg, p.z_com_m
    expect = v[:2] + np.array([L[1], -L[0]]) / (m * z0)
    np.testing.assert_allclose(pl.hlip_velocity(step, obs(L)), expect, atol=1e-12)
    np.testing.assert_allclose(pl.hlip_velocity(step, obs(None)), v[:2])
    com_mode = make(hlip_velocity='com')
    np.testing.assert_allclose(com_mode.hlip_velocity(step, obs(L)), v[:2])
    # and the prediction uses it: a larger velocity, a larger predicted pre-impact state
    x_a = pl.predicted_pre_impact(step, obs(L))
    x_c = com_mode.predicted_pre_impact(step, obs(L))
    assert x_a[0, 1] > x_c[0, 1] and x_a[1, 1] < x_c[1, 1]


def test_hlip_velocity_in_a_detected_unplanned_episode():
    """`hlip_velocity_unplanned` (default 'angular_momentum') replaces `hlip_velocity` ('com')
    for the steps k0..k0+2 of an unplanned episode once it is detected, and nowhere else: not
    before the detection, not in a planned episode, not after the window's steps, not with
    'same'."""
    from downstep_common.state import Observation
    from downstep_planner import placement
    from downstep_planner.episodes import Episode
    from downstep_planner.stepping import Step

    pl = make(hlip_velocity='com')
    assert pl.p.hlip_velocity_unplanned == 'angular_momentum'
    p = pl.p
    stance = np.array([0.3, 0.1, p.foot_height_m])
    v = np.array([0.6, -0.2, 0.0])
    com = np.array([0.35, 0.05, p.z_com_m])
    L = np.array([0.8, 2.5, 0.0])
    alip = v[:2] + np.array([L[1], -L[0]]) / (p.mass_kg * p.z_com_m)
    obs = Observation(
        t_s=0.1,
        p_com_in_world=com,
        v_com_in_world=v,
        contact=np.array([True, False]),
        l_com_in_world=L,
    )

    def step(k):
        return Step(k, Leg.LEFT, 0.0, p.t_ssp_s, p.t_dsp_s, stance, stance, stance, 0.0, 0.0)

    def episode(planned, t_detect):
        return Episode(planned, 0.05, 7, Leg.RIGHT, 0.0, np.full(5, 0.1), t_detect=t_detect)

    def hv(pl, k, ep):  # the H-LIP velocity of step k with the planner's episode ep
        return placement.hlip_velocity(step(k), obs, ep, pl.p)

    for k in (7, 8, 9):
        np.testing.assert_allclose(hv(pl, k, episode(False, 0.05)), alip, atol=1e-12)
    for k in (6, 10):
        np.testing.assert_allclose(hv(pl, k, episode(False, 0.05)), v[:2])
    np.testing.assert_allclose(hv(pl, 7, episode(False, math.nan)), v[:2])  # not detected yet
    np.testing.assert_allclose(hv(pl, 7, episode(True, math.nan)), v[:2])
    np.testing.assert_allclose(hv(pl, 7, None), v[:2])
    np.testing.assert_allclose(pl.hlip_velocity(step(7), obs), v[:2])  # the planner's: none
    same = make(hlip_velocity='com', hlip_velocity_unplanned='same')
    np.testing.assert_allclose(hv(same, 7, episode(False, 0.05)), v[:2])
    with pytest.raises(ValueError, match='hlip_velocity_unplanned'):
        PlannerParams(hlip_velocity_unplanned='alip')


def test_evaluate_is_fast():
    import time

    sim = LipSim(make())
    sim.run(2.0)
    ref = [r for _, r in sim.published if r.mode == MODE_WALK][-1]
    evaluate(ref, ref.t_step_start)
    n, best = 1000, math.inf
    for _ in range(10):  # best of 10 batches: robust to other processes on the machine
        t0 = time.perf_counter()
        for i in range(n):
            evaluate(ref, ref.t_step_start + 0.4 * i / n)
        best = min(best, (time.perf_counter() - t0) / n)
    print(f'evaluate: {best * 1e6:.1f} us')
    # target 20 us (measured 20 us idle); 4x slack: 2 cores shared by several engineers
    assert best < 80e-6


def test_invalid_params_rejected():
    with pytest.raises(ValueError, match='t_ssp_s'):
        PlannerParams(t_ssp_s=-1.0)
    with pytest.raises(ValueError, match='first_stance_leg'):
        PlannerParams(first_stance_leg='middle')
    for bad in (-0.01, math.nan):
        with pytest.raises(ValueError, match='extension_max_advance_m'):
            PlannerParams(extension_max_advance_m=bad)
    with pytest.raises(ValueError, match='hlip_velocity'):
        PlannerParams(hlip_velocity='capture_point')
    with pytest.raises(ValueError, match='t_dsp_late_s'):
        PlannerParams(t_dsp_late_s=-0.1)
    with pytest.raises(ValueError, match='unknown planner parameters'):
        PlannerParams.from_dict({'tssp': 0.3})
    assert math.isfinite(PlannerParams().z_com_m)


def test_config_yaml_is_the_defaults():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / 'config' / 'planner.yaml'
    assert PlannerParams.from_yaml(path) == PlannerParams()


def test_held_robot_stands_and_walks_after_release():
    pl = make(t_walk_start_s=1.0)
    sim = LipSim(pl)
    released = {'t': 1.5}
    orig = sim.obs

    def obs():
        o = orig()
        o.mode = MODE_RUNNING if sim.t >= released['t'] else MODE_HELD
        return o

    sim.obs = obs
    sim.run(3.0)
    walk = [r for _, r in sim.published if r.mode == MODE_WALK]
    assert walk and min(r.t_step_start for r in walk) == pytest.approx(
        1.5 + pl.p.t_stand_after_release_s, abs=0.006
    )
    assert all(t >= 1.5 for t, r in sim.published if r.stamp > 0.0)
