"""downstep_tools.series on synthetic series: touchdowns, step lengths, recovery count, impact."""

from downstep_tools import series as bag_series
import numpy as np
import pytest

DT = 0.005  # 200 Hz [s]
T_STEP = 0.45  # [s]


def gait(n_steps=16, v=0.5, u=0.225, dip_steps=(), t_met_step=6, depth=0.1):
    """Alternating feet, one touchdown per T_STEP (left first at T_STEP), feet unloaded 0.3 s
    before each touchdown; CoM at constant speed and height 0.85 except the listed step
    indices (after the meeting), where the CoM is 0.45 m low; the foot of step t_met_step lands
    in a section [x - 0.15, x + 0.15) at depth `depth`."""
    t = np.arange(0.0, (n_steps + 1) * T_STEP, DT)
    s = bag_series.Series()
    s.t = t
    s.com = np.zeros((t.size, 3))
    s.com[:, 0] = v * t
    s.com[:, 2] = 0.85
    s.vcom = np.zeros((t.size, 3))
    s.vcom[:, 0] = v
    s.pelvis = s.com + np.array([0.0, 0.0, 0.13])
    s.foot = np.zeros((t.size, 2, 3))
    s.fz = np.zeros((t.size, 2))
    for k in range(1, n_steps + 1):
        leg = (k - 1) % 2
        t_td = k * T_STEP
        on = (t >= t_td) & (t < t_td + T_STEP + 0.15)
        s.fz[on, leg] = 300.0
        s.foot[t >= t_td, leg, 0] = k * u
        if k == t_met_step:
            s.fz[(t >= t_td) & (t < t_td + 0.02), leg] = 700.0  # impact
            s.foot[t >= t_td, leg, 2] = 0.02 - depth
    for k in dip_steps:
        m = (t >= (t_met_step + k) * T_STEP) & (t < (t_met_step + k + 1) * T_STEP)
        s.com[m, 2] = 0.40
    s.st_t = t
    s.st_grf = s.fz.copy()
    s.st_lo = np.full_like(s.fz, 100.0)
    s.st_hi = np.full_like(s.fz, 500.0)
    x_met = t_met_step * u
    sec = {
        'kind': 0,
        'depth_m': depth,
        'x_start_m': x_met - 0.15,
        'x_end_m': x_met + 0.15,
        'drop_time_s': np.nan,
    }
    return s, sec


def test_touchdowns_are_the_load_onsets_after_debounce():
    s, _ = gait()
    tds = bag_series.all_touchdowns(s)
    # an onset counts only after a load -> no-load transition inside the record: the first
    # loading of each foot (steps 1 and 2) is not a touchdown; one per step from step 3 on
    assert [round(t / T_STEP) for t, _, _ in tds] == list(range(3, 17))
    assert [leg for _, leg, _ in tds] == [(k - 1) % 2 for k in range(3, 17)]
    # a 20 ms load-off does not make a touchdown (debounce 50 ms)
    s.fz[(s.t > 3.0) & (s.t < 3.02), :] = 0.0
    assert len(bag_series.all_touchdowns(s)) == len(tds)


def test_step_lengths_are_the_foothold_spacing():
    s, _ = gait(u=0.25)
    sl = bag_series.step_lengths(s)
    assert sl and all(abs(u - 0.25) < 1e-9 for _, u, _ in sl)


@pytest.mark.parametrize('dips,expected', [((), 0), ((0,), 1), ((0, 1, 2), 3), ((2,), 3)])
def test_recovery_counts_steps_until_height_stays_within_10_percent(dips, expected):
    s, sec = gait(dip_steps=dips)
    t_met = 6 * T_STEP
    r = bag_series.recovery_steps(s, t_met, sec, 0.5, 0.85)
    assert r['steps_com_height'] == expected
    assert r['steps_forward_speed'] == 0


def test_recovery_never_when_still_low_at_the_end():
    s, sec = gait(dip_steps=tuple(range(0, 11)))
    r = bag_series.recovery_steps(s, 6 * T_STEP, sec, 0.5, 0.85)
    assert r['steps_com_height'] is None


def with_terrain(s, sec):
    """The series with one /terrain/state message of the section."""
    s.terrain = [
        (
            0.0,
            type(
                'T',
                (),
                {
                    'active': True,
                    'kind': sec['kind'],
                    'depth': sec['depth_m'],
                    'x_start': sec['x_start_m'],
                    'x_end': sec['x_end_m'],
                    'drop_time': np.nan,
                },
            )(),
        )
    ]
    return s


def test_downstep_facts_find_the_meeting_and_the_impact():
    s, sec = gait()
    f = bag_series.downstep_facts(with_terrain(s, sec), 0.5)
    assert f['present'] and f['kind'] == 'planned'
    assert f['met']['t_s'] == pytest.approx(6 * T_STEP)
    assert f['met']['leg'] == 'right'  # step 6: (6 - 1) % 2 = 1
    assert f['grf_impact_peak']['fz_n'] == pytest.approx(700.0)
    assert f['grf_impact_peak']['band_at_peak_n'] == [100.0, 500.0]
    assert f['grf_impact_peak']['window_s'] == bag_series.IMPACT_WINDOW_S
    assert f['grf_loading_peak']['fz_n'] == pytest.approx(700.0)
    assert f['detection'] is None


def test_impact_is_the_collision_and_loading_the_weight_acceptance():
    """The impact counts the first 50 ms after the touchdown only (Nigg's definition), the
    loading peak the first 0.2 s: a later, larger peak (the weight acceptance) is the loading
    peak and not the impact."""
    s, sec = gait()
    t_td = 6 * T_STEP
    leg = 1  # step 6
    s.fz[(s.t >= t_td + 0.12) & (s.t < t_td + 0.14), leg] = 900.0  # weight acceptance
    s.fz[(s.t >= t_td + 0.25) & (s.t < t_td + 0.27), leg] = 1200.0  # beyond both windows
    s.st_grf = s.fz.copy()
    f = bag_series.downstep_facts(with_terrain(s, sec), 0.5)
    assert f['grf_impact_peak']['fz_n'] == pytest.approx(700.0)
    assert f['grf_impact_peak']['t_s'] < t_td + bag_series.IMPACT_WINDOW_S
    assert f['grf_loading_peak']['fz_n'] == pytest.approx(900.0)
    assert f['grf_loading_peak']['t_s'] == pytest.approx(t_td + 0.12, abs=DT)
    assert f['grf_loading_peak']['qp_fz_max_n'] == pytest.approx(900.0)
    assert f['grf_loading_peak']['window_s'] == bag_series.LOADING_WINDOW_S


@pytest.mark.parametrize(
    'x_start_shift,sink,sole_inside,floor_reached',
    [
        (0.0, 1.0, True, True),  # the whole sole in the section, the foot on its floor
        (0.0, 0.4, True, False),  # in the section but only 4 of the 10 cm down
        (0.07, 1.0, False, False),  # heel over the near edge (on the upper level): bridging
        (0.045, 1.0, False, False),  # heel end 0.5 cm inside the edge: it rests on the corner
        (0.03, 1.0, True, True),  # heel end 2 cm inside the edge
    ],
)
def test_floor_reached_needs_the_sole_inside_and_the_foot_down(
    x_start_shift, sink, sole_inside, floor_reached
):
    """The foot that meets a section only stepped DOWN when its sole landed within it and its
    point went most of the depth down (a foot bridging the near edge pivots on it)."""
    s, sec = gait(depth=0.1 * sink)
    sec['depth_m'] = 0.1
    sec['x_start_m'] += x_start_shift  # 0.15 m behind the foot point before the shift
    f = bag_series.downstep_facts(with_terrain(s, sec), 0.5)
    assert f['met']['sole_inside'] is sole_inside
    assert f['met']['floor_reached'] is floor_reached
    assert f['met']['foot_z_min_m'] == pytest.approx(0.02 - 0.1 * sink)


def test_impact_from_the_peak_hold_when_the_bag_has_it():
    """A touchdown spike between two 200 Hz state samples: only /cassie/foot_force_peak holds
    it, and the impact is taken from there ('source'); without it, from the state samples."""
    s, sec = gait()
    t_td = 6 * T_STEP
    leg = 1
    s.fz[(s.t >= t_td) & (s.t < t_td + 0.02), leg] = 300.0  # no spike in the samples
    s.fz_peak_t = s.t.copy()
    s.fz_peak = s.fz.copy()
    s.fz_peak[np.argmin(np.abs(s.t - (t_td + 0.005))), leg] = 950.0  # between two samples
    f = bag_series.downstep_facts(with_terrain(s, sec), 0.5)
    assert f['grf_impact_peak']['fz_n'] == pytest.approx(950.0)
    assert f['grf_impact_peak']['source'] == 'foot_force_peak'
    s.fz_peak_t, s.fz_peak = np.zeros(0), np.zeros((0, 2))
    f = bag_series.downstep_facts(with_terrain(s, sec), 0.5)
    assert f['grf_impact_peak']['fz_n'] == pytest.approx(300.0)
    assert f['grf_impact_peak']['source'] == 'state samples'


def test_commanded_speed_is_the_last_walking_reference():
    s = bag_series.Series()
    assert np.isnan(bag_series.commanded_speed(s))
    ref = type('R', (), {})
    stand, walk1, walk2 = ref(), ref(), ref()
    stand.mode, stand.velocity_x = 0, 0.0
    walk1.mode, walk1.velocity_x = bag_series.MODE_WALK, 0.3
    walk2.mode, walk2.velocity_x = bag_series.MODE_WALK, 0.6
    s.refs = [(0.0, stand), (1.0, walk1), (2.0, walk2), (3.0, stand)]
    assert bag_series.commanded_speed(s) == 0.6
