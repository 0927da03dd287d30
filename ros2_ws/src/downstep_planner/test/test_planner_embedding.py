"""`episode_embedding_*` 'relative', the SSP2 time scale, the C1 hand-over at the end of a
downstep episode, the touchdown anchor and the yield (README, "Embedding the surfaces at
0.6 m/s"): the public functions of vertical.py and episodes.py with the human surfaces."""

from downstep_common.reference_sample import Leg
from downstep_planner import episodes, vertical
from downstep_planner.episodes import Episode
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner
from downstep_planner.stepping import Step
import numpy as np
import pytest

H = 0.10


class Embedding:
    """Parameters, the planner's surfaces, the ground at 0 and the planner's time: the inputs
    of the vertical embedding besides the step and the episode."""

    def __init__(self, p: PlannerParams) -> None:
        self.p = p
        self.surfaces = Planner(p).surfaces
        self.episode: Episode | None = None
        self.t_now = 0.0
        self.weight = vertical.weight(p)

    def surface_vertical(self, st, t, ep):
        return vertical.surface_vertical(st, ep, t, self.p, self.surfaces, 0.0, self.t_now)

    def vertical(self, st, t):
        return vertical.vertical(st, self.episode, t, self.p, self.surfaces, 0.0, self.t_now)

    def durations(self, planned, depth_m):
        return episodes.durations(planned, depth_m, self.p, self.surfaces)

    def ssp2_scale(self, planned, depth_m):
        return episodes.ssp2_scale(planned, depth_m, self.p)

    def anchor_at_touchdown(self, st, obs, ep):
        return episodes.anchor_at_touchdown(st, obs, ep, self.p, self.surfaces, 0.0, self.t_now)


def planner(embedding=None, **kw):
    if embedding is not None:  # the same for both kinds
        kw.update(episode_embedding_planned=embedding, episode_embedding_unplanned=embedding)
    return Embedding(PlannerParams(**kw))


def episode(pl, planned=True):
    D = pl.surfaces.phase_durations(0 if planned else 1, H)
    return Episode(planned=planned, depth_m=H, k0=5, leg_a=Leg.LEFT, t_vlo=10.0, durations=D)


def step_on(leg, n_ds, t0, pl):
    z = np.zeros(3)
    s = Step(5 + n_ds, leg, t0, pl.p.t_ssp_s, pl.p.t_dsp_s, z, z, z, 0.0, 0.0)
    s.n_ds = n_ds
    return s


def sample(pl, ep, t):
    """(z, dz, F_A, dF_A, F_B, dF_B) at time t: leg A is the stance of SSP1/SSP3."""
    b = ep.bounds()
    i = int(np.clip(np.searchsorted(b, t, side='right') - 1, 0, 4))
    leg = Leg.LEFT if i in (0, 1, 3, 4) else Leg.RIGHT
    n_ds = {0: 0, 1: 0, 2: 1, 3: 1, 4: 2}[i]
    st = step_on(leg, n_ds, b[i], pl)
    z, dz, fs, dfs, fw, dfw = pl.surface_vertical(st, t, ep)
    if leg == Leg.LEFT:
        return np.array([z, dz, fs, dfs, fw, dfw]), i
    return np.array([z, dz, fw, dfw, fs, dfs]), i


@pytest.mark.parametrize('planned', [True, False])
def test_relative_embedding_is_the_human_difference_to_its_own_flat_walk(planned):
    # the smoothstep split (its transfer fraction); the aSLIP split: test_surfaces_aslip.py
    pl = planner(
        'relative', grf_split='smoothstep', episode_dsp_split_fraction=0.4, episode_end_blend=0.0
    )
    ep = episode(pl, planned)
    pl.episode = ep
    cs, kind = pl.surfaces, 0 if planned else 1
    W = pl.weight
    b = ep.bounds()
    for t in np.linspace(b[0], b[5] - 1e-6, 120):
        v, i = sample(pl, ep, t)
        phi = (t - b[i]) / (b[i + 1] - b[i])
        T = b[i + 1] - b[i]
        h, h0 = cs.sample_phase(kind, i, phi, H, T), cs.sample_phase(kind, i, phi, 0.0, T)
        assert v[0] == pytest.approx(pl.p.z_com_m + h['dz_offset'] - h0['dz_offset'], abs=1e-9)
        total = W + h['fa'] + h['fb'] - h0['fa'] - h0['fb']
        assert v[2] + v[4] == pytest.approx(total, abs=1e-6)
        if i in (0, 4):
            assert v[4] == 0.0  # single support on leg A
        elif i == 2:
            assert v[2] == 0.0  # single support on leg B (the lowered foot)
        elif phi >= 0.4:
            landing = v[4] if i == 1 else v[2]
            assert landing == pytest.approx(total, abs=1e-6)  # transfer done at 40 %
    # the vertical oscillation of the human's 1.6 m/s walk is gone: the 0 cm depth is flat
    pl0 = planner('relative', grf_split='smoothstep', episode_end_blend=0.0)
    ep0 = episode(pl0, planned)
    ep0.depth_m = 0.0
    pl0.episode = ep0
    z0 = [sample(pl0, ep0, t)[0][0] for t in np.linspace(b[0], ep0.bounds()[5] - 1e-6, 60)]
    assert np.ptp(z0) < 1e-9


def test_relative_grf_rates_match_finite_differences():
    pl = planner('relative', grf_split='smoothstep', episode_dsp_split_fraction=0.4)
    ep = episode(pl)
    pl.episode = ep
    b = ep.bounds()
    dt = 1e-5
    for i in range(5):
        for phi in (0.1, 0.3, 0.6, 0.9):
            t = b[i] + phi * (b[i + 1] - b[i])
            (v, _), (vp, _) = sample(pl, ep, t), sample(pl, ep, t + dt)
            for k in (0, 2, 4):
                fd = (vp[k] - v[k]) / dt
                assert v[k + 1] == pytest.approx(fd, rel=2e-3, abs=0.5), (i, phi, k)


@pytest.mark.parametrize('embedding', ['human', 'relative'])
def test_end_blend_hands_over_c1_to_the_nominal(embedding):
    """The human surfaces end at the VLO with the CoM still rising (0.1-0.2 m/s); with
    episode_end_blend the reference reaches the nominal height with rate 0 at the window end,
    without it the rate jumps there."""
    ends = {}
    for blend in (0.0, 0.6):
        pl = planner(embedding, episode_end_blend=blend)
        ep = episode(pl)
        pl.episode = ep
        b = ep.bounds()
        v, i = sample(pl, ep, b[5] - 1e-9)
        assert i == 4
        ends[blend] = v
        # the blended reference stays C1 inside the last phase (rate = finite difference)
        for phi in (0.45, 0.7, 0.95):
            t = b[4] + phi * (b[5] - b[4])
            (a, _), (c, _) = sample(pl, ep, t), sample(pl, ep, t + 1e-6)
            assert a[1] == pytest.approx((c[0] - a[0]) / 1e-6, abs=2e-3)
    assert abs(ends[0.0][1]) > 0.05  # the jump the blend removes
    assert ends[0.6][0] == pytest.approx(PlannerParams().z_com_m, abs=1e-6)
    assert ends[0.6][1] == pytest.approx(0.0, abs=1e-6)
    assert ends[0.6][2] == pytest.approx(planner().weight, abs=1e-6)


@pytest.mark.parametrize('planned', [True, False])
def test_ssp2_scale_shortens_the_step_out_of_the_section(planned):
    kind = 0 if planned else 1
    name = 'episode_ssp2_scale_planned' if planned else 'episode_ssp2_scale_unplanned'
    other = 'episode_ssp2_scale_unplanned' if planned else 'episode_ssp2_scale_planned'
    both = {name: 1.0, name + '_10cm': 1.0, other: 0.5, other + '_10cm': 0.5}
    human = planner(**both).durations(planned, H)
    both = {name: 0.75, name + '_10cm': 0.75, other: 1.0, other + '_10cm': 1.0}
    scaled = planner(**both).durations(planned, H)
    assert human == pytest.approx(planner().surfaces.phase_durations(kind, H))
    assert scaled[2] == pytest.approx(0.75 * human[2])
    assert np.delete(scaled, 2) == pytest.approx(np.delete(human, 2))  # the other phases


@pytest.mark.parametrize('planned', [True, False])
def test_ssp2_scale_is_linear_in_the_depth(planned):
    """episode_ssp2_scale_<kind> at 0 cm, episode_ssp2_scale_<kind>_10cm at 10 cm, linear in
    between, held beyond (and at 0 cm for a non-positive depth); the other kind untouched."""
    kind = 0 if planned else 1
    name = 'episode_ssp2_scale_planned' if planned else 'episode_ssp2_scale_unplanned'
    other = 'episode_ssp2_scale_unplanned' if planned else 'episode_ssp2_scale_planned'
    pl = planner(**{name: 0.8, name + '_10cm': 0.6, other: 1.2, other + '_10cm': 1.2})
    for depth, want in ((-0.01, 0.8), (0.0, 0.8), (0.025, 0.75), (0.05, 0.7), (0.1, 0.6)):
        assert pl.ssp2_scale(planned, depth) == pytest.approx(want)
    assert pl.ssp2_scale(planned, 0.15) == pytest.approx(0.6)
    assert pl.ssp2_scale(not planned, 0.05) == pytest.approx(1.2)
    D = pl.durations(planned, 0.05)
    assert D[2] == pytest.approx(0.7 * pl.surfaces.phase_durations(kind, 0.05)[2])


def test_embedding_is_chosen_per_kind():
    pl = planner(episode_embedding_planned='relative', episode_embedding_unplanned='human')
    for planned, rel in ((True, True), (False, False)):
        ep = episode(pl, planned)
        pl.episode = ep
        b = ep.bounds()
        t = b[2] + 0.5 * (b[3] - b[2])  # mid SSP2: the human total GRF dips far below W there
        v, _ = sample(pl, ep, t)
        cs, kind = pl.surfaces, 0 if planned else 1
        T = b[3] - b[2]
        h, h0 = cs.sample_phase(kind, 2, 0.5, H, T), cs.sample_phase(kind, 2, 0.5, 0.0, T)
        # in SSP2 leg B carries the total: fa + fb, or fz of per-leg (aSLIP) surfaces
        tot, tot0 = h.get('fz', h['fb']), h0.get('fz', h0['fb'])
        want = pl.weight + tot - tot0 if rel else h['fb']
        assert v[4] == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize(
    'kw',
    [
        {'episode_embedding_planned': 'aslip'},
        {'episode_embedding_unplanned': 'relative '},
        {'episode_ssp2_scale_planned': 0.1},
        {'episode_ssp2_scale_unplanned': 2.0},
        {'episode_ssp2_scale_planned_10cm': 0.1},
        {'episode_ssp2_scale_unplanned_10cm': 1.6},
        {'episode_dsp_split_fraction': 0.0},
        {'episode_dsp_split_fraction': 1.5},
        {'episode_end_blend': -0.1},
        {'episode_end_blend': 1.2},
        {'detect_yield_mps2': -1.0},
        {'detect_yield_mps2': 9.81},
        {'detect_yield_mps2': float('nan')},
    ],
)
def test_bad_embedding_parameters_are_refused(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        PlannerParams(**kw)


def test_touchdown_anchor_restarts_z_com_from_the_measured_com_with_a_consistent_f():
    """`touchdown_anchor_s` (README, "Re-anchoring at the unplanned touchdown"): at the late
    touchdown of an unplanned episode z_com^d takes the measured CoM height and vertical
    velocity with zero acceleration (total F^d = W); F^d - F^d(unanchored) = m d2/dt2 (z^d -
    z^d(unanchored)); from t_td1 + touchdown_anchor_s on it is the surfaces' reference again; a
    planned episode and touchdown_anchor_s = 0 are not anchored."""
    from downstep_common.state import Observation

    Ta = 0.2
    pl = planner(touchdown_anchor_s=Ta)
    ep = episode(pl, planned=False)
    t_td = ep.t_vlo + ep.durations[0] + 0.03  # 30 ms late
    ep.t_detect, ep.t_td1 = t_td - 0.08, t_td
    pl.episode, pl.t_now = ep, t_td
    W, m = pl.weight, pl.p.mass_kg

    def unanchored(t):
        a, ep.anchor = ep.anchor, None
        try:
            return sample(pl, ep, t)[0]
        finally:
            ep.anchor = a

    s0 = unanchored(t_td)
    z_meas, vz_meas = s0[0] + 0.04, s0[1] + 0.35  # the CoM 4 cm above, falling slower
    z = np.zeros(3)
    obs = Observation(
        t_s=t_td,
        p_com_in_world=np.array([0.0, 0.0, z_meas]),
        v_com_in_world=np.array([0.5, 0.0, vz_meas]),
        p_left_foot_in_world=z,
        p_right_foot_in_world=z,
        contact=np.array([True, True]),
    )
    off = pl.anchor_at_touchdown(step_on(Leg.LEFT, 0, ep.t_vlo, pl), obs, ep)
    assert ep.anchor is not None
    assert off == pytest.approx((0.04, 0.35), abs=1e-9)  # the offsets it anchors
    v = sample(pl, ep, t_td)[0]
    assert v[0] == pytest.approx(z_meas, abs=1e-9)
    assert v[1] == pytest.approx(vz_meas, abs=1e-9)
    assert v[2] + v[4] == pytest.approx(W, abs=1e-6)

    def offset(t):
        return sample(pl, ep, t)[0] - unanchored(t)

    h = 1e-4
    for t in np.linspace(t_td, t_td + Ta, 21)[1:-1]:
        dde = (offset(t + h)[0] - 2 * offset(t)[0] + offset(t - h)[0]) / h**2
        d = offset(t)
        assert d[2] + d[4] == pytest.approx(m * dde, rel=1e-3, abs=0.5)
        assert d[1] == pytest.approx((offset(t + h)[0] - offset(t - h)[0]) / (2 * h), abs=1e-5)
    for t in (t_td + Ta, t_td + Ta + 0.05, ep.bounds()[4]):
        np.testing.assert_array_equal(sample(pl, ep, t)[0], unanchored(t))

    planned = episode(pl, planned=True)
    planned.t_td1 = t_td
    pl.episode = planned
    assert pl.anchor_at_touchdown(step_on(Leg.LEFT, 0, planned.t_vlo, pl), obs, planned) is None
    assert planned.anchor is None
    off = planner(touchdown_anchor_s=0.0)
    ep2 = episode(off, planned=False)
    ep2.t_detect, ep2.t_td1 = ep.t_detect, t_td
    off.episode, off.t_now = ep2, t_td
    assert off.anchor_at_touchdown(step_on(Leg.LEFT, 0, ep2.t_vlo, off), obs, ep2) is None
    assert ep2.anchor is None


def test_detect_yield_falls_with_a_consistent_f_until_the_human_drop_at_the_touchdown():
    """`detect_yield_mps2` a (README, "The stance leg yields after a detection"): on the
    downstep step of an unplanned episode, from the detection to the touchdown, z_com^d = z_nom
    - a tau^2 / 2 with its rate, F^d = m (g + z_com^d'') on the stance leg and 0 on the swing
    leg, down to the drop D(h) of the surfaces at the start of DSP1, where it holds with F^d =
    W; from the touchdown on, and for a planned episode or a = 0, the surfaces as before."""
    a = 4.0
    pl = planner(detect_yield_mps2=a)
    ep = episode(pl, planned=False)
    t_det = ep.t_vlo + 0.05
    ep.t_detect, ep.t_td1_pred = t_det, t_det + 0.25
    pl.episode, pl.t_now = ep, t_det
    W, m, g = pl.weight, pl.p.mass_kg, pl.p.g_mps2
    st = step_on(Leg.LEFT, 0, ep.t_vlo - 0.5 * pl.p.t_ssp_s, pl)
    z_nom = pl.p.z_com_m  # the stance ground is at 0

    def ref(t):
        return np.array(pl.vertical(st, t))

    assert ref(t_det) == pytest.approx([z_nom, 0.0, m * (g - a), 0.0, 0.0, 0.0], abs=1e-9)
    # D(h): the relative surface at the start of DSP1, the human touchdown (about 4.8 cm)
    b = ep.bounds(t_det)
    D = z_nom - sample(pl, ep, b[1])[0][0]
    assert 0.03 < D < H
    t_cap = t_det + np.sqrt(2 * D / a)
    h = 1e-4
    for t in np.linspace(t_det + 0.005, t_cap - 0.005, 7):
        r = ref(t)
        assert r[0] == pytest.approx(z_nom - 0.5 * a * (t - t_det) ** 2, abs=1e-12)
        assert r[1] == pytest.approx((ref(t + h)[0] - ref(t - h)[0]) / (2 * h), abs=1e-6)
        dd = (ref(t + h)[0] - 2 * r[0] + ref(t - h)[0]) / h**2
        assert r[2] == pytest.approx(m * (g + dd), rel=1e-4)
        assert r[4] == 0.0
    for t in (t_cap + 0.005, t_det + 0.2):
        assert ref(t) == pytest.approx([z_nom - D, 0.0, W, 0.0, 0.0, 0.0], abs=1e-9)
    # D follows the growing depth estimate (the planner memoizes it per depth)
    depth0 = ep.depth_m
    ep.depth_m, ep.durations = 0.5 * depth0, pl.durations(False, 0.5 * depth0)
    D_half = z_nom - sample(pl, ep, ep.bounds(t_det)[1])[0][0]
    assert 0.0 <= D_half < D - 0.005
    assert ref(t_det + 0.2) == pytest.approx([z_nom - D_half, 0.0, W, 0.0, 0.0, 0.0], abs=1e-9)
    ep.depth_m, ep.durations = depth0, pl.durations(False, depth0)
    assert ref(t_det + 0.2)[0] == pytest.approx(z_nom - D, abs=1e-9)
    # the touchdown ends it: the surfaces (here without blend and anchor) from t_td1 on
    ep.t_td1 = t_det + 0.06
    for t in (ep.t_td1, ep.t_td1 + 0.03):
        np.testing.assert_array_equal(ref(t), sample(pl, ep, t)[0])
    assert ref(t_det + 0.03)[0] == pytest.approx(z_nom - 0.5 * a * 0.03**2, abs=1e-12)

    for pl2, planned in ((planner(detect_yield_mps2=0.0), False), (pl, True)):
        ep2 = episode(pl2, planned=planned)
        ep2.t_detect = t_det
        pl2.episode, pl2.t_now = ep2, t_det
        t = t_det + 0.03
        np.testing.assert_array_equal(
            pl2.vertical(step_on(Leg.LEFT, 0, st.t_start, pl2), t), sample(pl2, ep2, t)[0]
        )
