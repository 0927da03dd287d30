"""Planned and unplanned downsteps in the toy LIP loop (planner core with the human surfaces)."""

import math

from downstep_common.reference import DOWNSTEP_DETECTED, DOWNSTEP_PLANNED, MODE_WALK, evaluate
from downstep_common.reference_sample import Leg
from downstep_planner.lip_sim import LipSim
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner
import numpy as np
import pytest

X0, LEN, H = 1.2, 0.25, 0.08  # the lowered section [X0, X0 + LEN), depth H


def ground(x, t):
    return -H if X0 <= x < X0 + LEN else 0.0


def make():
    return Planner(PlannerParams(t_walk_start_s=1.0, vx_mps=0.5, accel_mps2=1.0))


def last_refs(sim):
    last = {}
    for _, r in sim.published:
        if r.mode == MODE_WALK:
            last[r.step_index] = r
    return last


def run(planner, t_end=6.5):
    sim = LipSim(planner, ground=ground)
    traj = []
    sim.run(
        t_end, on_tick=lambda s: traj.append((s.t, *s.com, *s.feet[Leg.LEFT], *s.feet[Leg.RIGHT]))
    )
    return sim, np.array(traj)


def recovered(traj, v=0.5):
    m = traj[:, 0] > traj[-1, 0] - 1.5
    vx = (traj[m][-1, 1] - traj[m][0, 1]) / (traj[m][-1, 0] - traj[m][0, 0])
    return abs(vx - v) < 0.06 and np.ptp(traj[m][:, 2]) < 0.25


def scaled_min(planner, planned):
    """Lowest z_com^d of the episode: the scaled human surface ('human') or its difference
    to the human 0 cm walk at the same phase ('relative', the default for planned)."""
    cs = planner.surfaces
    kind = 0 if planned else 1
    p = planner.p
    mode = p.episode_embedding_planned if planned else p.episode_embedding_unplanned
    phases = np.linspace(0.0, 1.0, 60)
    dz = [
        cs.sample_phase(kind, i, phi, H)['dz_offset']
        - (cs.sample_phase(kind, i, phi, 0.0)['dz_offset'] if mode == 'relative' else 0.0)
        for i in range(5)
        for phi in phases
    ]
    return p.z_com_m + min(dz)


def test_planned_downstep():
    pl = make()
    pl.announce(H, X0, LEN)
    # 8 s: with the default SSP2 of 0.64 x the human's at 8 cm the toy LIP (no vertical
    # dynamics: the drop does not speed it up as it does the robot) slows to 0.1-0.2 m/s for
    # about a second after the section and is back at 0.5 m/s by 8 s (0.75: by 6.5 s)
    sim, traj = run(pl, t_end=8.0)
    log = ' | '.join(e[1] for e in pl.log)
    assert 'planned downstep' in log and 'late' not in log and 'early' not in log, log
    refs = last_refs(sim)
    ds = [r for r in refs.values() if r.steps_since_downstep >= 0]
    assert [r.steps_since_downstep for r in ds] == [0, 1, 2]
    assert all(r.downstep_status == DOWNSTEP_PLANNED for r in ds)
    r0, r1, r2 = ds
    # the foot lands inside the section, on the lowered ground
    assert X0 + pl.p.section_margin_m - 1e-9 <= r0.swing_bezier_x[-1] <= X0 + LEN
    assert r0.swing_bezier_z[-1] == pytest.approx(-H + 0.02)
    # scaled human timing of the downstep step: T_SSP / 2 + kappa T_SSP1,H(h); SSP2 (the
    # step n_ds = 1) scaled by the SSP2 scale, linear in the depth between its 0 and 10 cm values
    D = pl.surfaces.phase_durations(0, H)
    s0, s10 = pl.p.episode_ssp2_scale_planned, pl.p.episode_ssp2_scale_planned_10cm
    D[2] *= s0 + (s10 - s0) * H / 0.1
    assert r0.t_ssp == pytest.approx(0.5 * pl.p.t_ssp_s + D[0], abs=0.006)  # touchdown tick
    assert r0.t_dsp == pytest.approx(D[1], abs=1e-6)
    assert r1.t_ssp == pytest.approx(D[2], abs=1e-6)
    # slope set from the previous step size and the known depth
    prev = refs[r0.step_index - 1]
    u_prev = abs(prev.swing_bezier_x[-1] - refs[r0.step_index - 2].swing_bezier_x[-1])
    assert r0.slope == pytest.approx(math.atan2(-H, u_prev), abs=0.02)
    # the step back up: from the lowered ground to the original level
    assert r2.swing_bezier_z[0] == pytest.approx(-H + 0.02, abs=2e-3)
    assert r2.swing_bezier_z[-1] == pytest.approx(0.02) and r2.slope > 0
    # z_com^d follows the scaled planned surface (min within 1 cm)
    z_min = min(r.z_com.min() for r in ds)
    assert z_min == pytest.approx(scaled_min(pl, True), abs=0.01)
    assert recovered(traj)


def boundary_jumps(refs):
    """|jump| of z, dz and the load-taking foot's GRF where one step's reference hands over."""
    out = []
    ks = sorted(refs)
    for k in ks[:-1]:
        a, b = refs[k], refs[k + 1]
        te = a.t_step_end
        if abs(te - b.t_step_start) > 1e-6:
            continue  # a re-based (late touchdown) reference: no common boundary
        sa, sb = evaluate(a, te - 1e-9), evaluate(b, b.t_step_start)
        leg = int(b.stance_leg)
        out.append(
            (
                k,
                abs(sa.z_com - sb.z_com),
                abs(sa.dz_com - sb.dz_com),
                abs(sa.grf_z[leg] - sb.grf_z[leg]),
            )
        )
    return out


def test_planned_references_are_c1_across_steps():
    pl = make()
    pl.announce(H, X0, LEN)
    sim, _ = run(pl, t_end=5.5)
    jumps = boundary_jumps(last_refs(sim))
    assert len(jumps) >= 8
    # C0 exactly; the rate is C1 up to the actual touchdown deviating from the plan by up to a
    # planner tick (the phase it ends is stretched to the real event): < 5 mm/s
    for k, dz, ddz, df in jumps:
        assert dz < 1e-6 and ddz < 5e-3 and df < 1e-3, (k, dz, ddz, df)


def test_unplanned_downstep_detected_measured_and_recovered():
    # the 'human' embedding: its z_com^d minimum is the scaled human one (scaled_min); the
    # default 'relative' is checked on the robot (scripts/bench_downsteps.py, README
    # "Embedding the surfaces at 0.6 m/s")
    pl = Planner(
        PlannerParams(
            t_walk_start_s=1.0, vx_mps=0.5, accel_mps2=1.0, episode_embedding_unplanned='human'
        )
    )
    obs_log = []
    orig = pl.update

    def spy(obs):
        obs_log.append(obs)
        return orig(obs)

    pl.update = spy
    sim, traj = run(pl)
    det = [e for e in pl.log if 'unplanned downstep detected' in e[1]]
    assert len(det) == 1, pl.log
    # detection at the first planner tick with the swing foot 1.5 cm below the expected ground
    step = pl.log
    del step
    t_det = det[0][0]
    first = None
    for o in obs_log:
        for leg in (Leg.LEFT, Leg.RIGHT):
            if (
                o.foot(leg)[2] < 0.02 - pl.p.penetration_threshold_m
                and not o.in_contact(leg)
                and first is None
            ):
                first = o.t_s
    assert t_det == pytest.approx(first)
    meas = [e for e in pl.log if 'measured depth' in e[1]]
    assert meas and float(meas[0][1].split()[-2]) == pytest.approx(H, abs=2e-3)
    refs = last_refs(sim)
    ds = [r for r in refs.values() if r.steps_since_downstep >= 0]
    assert [r.steps_since_downstep for r in ds] == [0, 1, 2]
    assert all(r.downstep_status == DOWNSTEP_DETECTED for r in ds)
    assert ds[0].downstep_depth == pytest.approx(H, abs=2e-3)
    r2 = ds[2]  # step back up with the measured depth
    assert r2.swing_bezier_z[0] == pytest.approx(-H + 0.02, abs=2e-3)
    assert r2.swing_bezier_z[-1] == pytest.approx(0.02) and r2.slope > 0
    z_min = min(r.z_com.min() for r in ds)
    assert z_min == pytest.approx(scaled_min(pl, False), abs=0.02)
    assert recovered(traj)


def test_flat_walking_with_surfaces_never_detects():
    pl = make()
    sim = LipSim(pl)
    sim.run(6.0)
    assert not [e for e in pl.log if 'detected' in e[1] or 'episode' in e[1]], pl.log
    assert all(r.downstep_status == 0 for _, r in sim.published)


def test_no_step_lands_on_the_far_edge_of_a_planned_section():
    """A one-step section (0.30 m) at 0.6 m/s: the step after the downstep lands at least
    section_margin_m beyond x_end (stepping back up), every final target is clear of the far
    edge, and the n_ds = 1 target never flips between the two levels across re-plans."""
    x0, length = 1.2, 0.30
    # the toy plant is the H-LIP: its deadbeat gain (the damped one is for the robot)
    pp = PlannerParams(t_walk_start_s=1.0, vx_mps=0.6, accel_mps2=1.0, velocity_gain_scale_fast=1)
    pl = Planner(pp)
    pl.announce(H, x0, length)
    sim = LipSim(pl, ground=lambda x, t: -H if x0 <= x < x0 + length else 0.0)
    sim.run(6.0)
    m = pl.p.section_margin_m
    refs = last_refs(sim)
    for r in refs.values():
        assert not (x0 + length - m < r.swing_bezier_x[-1] < x0 + length + m - 1e-9), r
    r1 = next(r for r in refs.values() if r.steps_since_downstep == 1)
    assert r1.swing_bezier_x[-1] >= x0 + length + m - 1e-9
    # (a preliminary reference published before the step starts may still be superseded)
    ground_n1 = {
        round(r.ground_height, 6)
        for t, r in sim.published
        if r.mode == MODE_WALK and r.step_index == r1.step_index and t >= r1.t_step_start
    }
    assert ground_n1 == {0.0}, ground_n1


def test_unplanned_depth_estimate_is_republished_while_the_foot_descends():
    """The depth estimate grows by ~4 mm per planner tick; it must be re-published every
    > 5 mm (not compared with the previous tick's estimate), so several estimates between the
    detection (~1.5 cm) and the measured depth reach the controller."""
    pl = make()
    sim, _ = run(pl, t_end=4.5)
    depths = [
        r.downstep_depth
        for _, r in sim.published
        if r.downstep_status == DOWNSTEP_DETECTED and r.steps_since_downstep == 0
    ]
    assert depths, pl.log
    distinct = sorted({round(d, 4) for d in depths})
    assert distinct[0] < 0.03 and distinct[-1] == pytest.approx(H, abs=2e-3)
    assert len([d for d in distinct if 0.03 <= d < H - 0.005]) >= 3, distinct


def _late_step_targets(lim):
    """Published swing targets (x, y) of the unplanned downstep step: the last one before the
    detection and all from the detection (the extension start) on."""
    pl = Planner(
        PlannerParams(t_walk_start_s=1.0, vx_mps=0.5, accel_mps2=1.0, extension_max_advance_m=lim)
    )
    sim, _ = run(pl, t_end=4.5)
    t_det = next(e[0] for e in pl.log if 'unplanned downstep detected' in e[1])
    k = next(r.step_index for _, r in sim.published if r.downstep_status == DOWNSTEP_DETECTED)
    xy = [(t, tuple(evaluate(r, t).p_swing[:2])) for t, r in sim.published if r.step_index == k]
    before = np.array([p for t, p in xy if t < t_det][-1])
    after = np.array([p for t, p in xy if t >= t_det])
    meas = [e for e in pl.log if 'measured depth' in e[1]]
    return before, after, meas


@pytest.mark.parametrize('lim', [0.0, 0.02])
def test_extension_max_advance_bounds_the_late_step_target_forward_only(lim):
    """`extension_max_advance_m`: while the foot descends into the unplanned section, the
    H-LIP target moves at most that far forward (the heading is +x) from where it was when the
    extension started; without a limit it follows the H-LIP (9 cm in this toy run); sideways it
    follows the H-LIP either way."""
    before, after, meas = _late_step_targets(lim)
    assert (after[:, 0] - before[0]).max() <= lim + 1e-9
    assert meas and float(meas[0][1].split()[-2]) == pytest.approx(H, abs=2e-3)
    b_inf, a_inf, _ = _late_step_targets(math.inf)
    assert (a_inf[:, 0] - b_inf[0]).max() > 0.05
    lateral = np.abs(after[:, 1] - before[1]).max()
    assert lateral > 0.01
    assert lateral == pytest.approx(np.abs(a_inf[:, 1] - b_inf[1]).max(), rel=0.2)


def test_a_step_back_into_a_planned_section_is_not_a_downstep():
    """Only a forward step from the near level starts a planned episode: the human surfaces are
    forward downsteps. A robot that stalled beyond the section and steps back into it (sim:
    planned 2.5 cm, a second episode on the backward step ran away) or walks backwards over it
    gets the nominal reference, with the lowered ground as the expected ground. (0.6 m long: the
    far-edge rule `_clear_far_edges` assumes forward steps and moves a backward walker's target
    off a shorter section.)"""
    x0, length = -1.2, 0.6  # behind the start, walked over backwards
    pl = Planner(PlannerParams(t_walk_start_s=1.0, vx_mps=-0.4, accel_mps2=1.0))
    pl.announce(H, x0, length)
    sim = LipSim(pl, ground=lambda x, t: -H if x0 <= x < x0 + length else 0.0)
    feet = []
    sim.run(6.0, on_tick=lambda s: feet.append(min(s.feet[Leg.LEFT][0], s.feet[Leg.RIGHT][0])))
    assert min(feet) < x0 - 0.3  # walked past it
    log = ' | '.join(e[1] for e in pl.log)
    assert 'planned downstep' not in log and 'episode' not in log, log
    refs = last_refs(sim)
    assert all(r.steps_since_downstep < 0 for r in refs.values())
    # feet did land in the section, and their references expected the lowered ground there
    inside = [r for r in refs.values() if x0 <= r.swing_bezier_x[-1] < x0 + length]
    assert len(inside) >= 2
    assert all(r.swing_bezier_z[-1] == pytest.approx(-H + 0.02) for r in inside)
