"""Terrain state machine on synthetic foot trajectories: placement, drops, rejections (pure)."""

import math

from cassie_mujoco_bridge.params import TerrainParams
from cassie_mujoco_bridge.terrain import (
    LEVEL_Z_M,
    DownstepRequest,
    FootState,
    Kind,
    Phase,
    Terrain,
)
import numpy as np
import pytest

R = 0.02  # foot capsule radius [m]
E = 0.1  # foot half extent along x [m]
DT = 0.0005


def make(**kw) -> Terrain:
    return Terrain(TerrainParams(**kw), foot_half_extent_m=E, foot_radius_m=R)


def standing(x_left=0.0, x_right=0.0):
    return (FootState(x_left, R, True), FootState(x_right, R, True))


def req(kind=Kind.PLANNED, depth=0.1, length=0.0, x_start=0.5):
    return DownstepRequest(int(kind), depth, length, x_start)


def snapshot(t: Terrain):
    return (t.status(), t.ground_boxes(), t.geometry_version, t.phase)


# --- geometry ---------------------------------------------------------------------------------


@pytest.mark.parametrize('h', [0.0, 0.05, 0.2, 0.3])
def test_planned_section_is_h_lower_and_boxes_leave_a_gap(h):
    t = make()
    d = t.request(req(depth=h, length=0.4, x_start=0.5), standing(), 0.0)
    assert d.accepted, d.reason
    assert t.phase is Phase.LOWERED and t.current_depth_m == h
    for x in (0.5, 0.7, 0.8999):
        assert t.surface_height_m(x) == pytest.approx(LEVEL_Z_M - h)
    for x in (0.4999, 0.9, 5.0, -5.0):
        assert t.surface_height_m(x) == LEVEL_Z_M
    # The boxes reproduce surface_height_m: the highest box top covering x is the surface.
    L = t.params.ground_half_length_m
    boxes = t.ground_boxes()

    def top_at(x):
        tops = [top for cx, top in boxes.values() if cx - L <= x <= cx + L]
        return max(tops)

    for x in np.linspace(-3.0, 3.0, 241):
        if abs(x - 0.5) > 1e-9 and abs(x - 0.9) > 1e-9:
            assert top_at(x) == pytest.approx(t.surface_height_m(x)), x


def test_curb_stays_lowered_far_ahead():
    t = make()
    assert t.request(req(depth=0.1, length=math.inf, x_start=0.5), standing(), 0.0).accepted
    for x in (0.5, 1.0, 10.0, 100.0):
        assert t.surface_height_m(x) == pytest.approx(-0.1)
    cx, top = t.ground_boxes()['after']
    assert cx - t.params.ground_half_length_m > 100.0  # the 'after' box is far away


def test_flat_without_event():
    t = make()
    assert not t.status().active
    for name, (_cx, top) in t.ground_boxes().items():
        assert top == LEVEL_Z_M, name


# --- unplanned drop -------------------------------------------------------------------------


def swing(t: Terrain, x0, x1, apex, n=800, stance_x=0.0, t0=0.0, side=1):
    """Swing one foot from x0 to x1 on a sine arc of `apex` above the ground; the other foot
    stands at stance_x. Returns the first tick index a change happened, its kind, and the arc."""
    xs = np.linspace(x0, x1, n)
    zs = R + apex * np.sin(np.linspace(0.0, np.pi, n))
    first = None
    for k in range(n):
        moving = FootState(float(xs[k]), float(zs[k]), k == 0 or k == n - 1)
        still = FootState(stance_x, R, True)
        feet = (still, moving) if side == 1 else (moving, still)
        ch = t.update(feet, t0 + k * DT)
        if ch is not None and first is None:
            first = (k, ch.what)
    return first, xs, zs


def test_unplanned_drops_only_when_the_swing_foot_approaches():
    t = make(approach_height_m=0.05)
    d = t.request(req(kind=Kind.UNPLANNED, depth=0.1, length=0.3, x_start=0.15), standing(), 0.0)
    assert d.accepted, d.reason
    assert t.phase is Phase.ARMED and t.current_depth_m == 0.0
    assert t.surface_height_m(0.3) == LEVEL_Z_M  # level while armed
    first, xs, zs = swing(t, -0.3, 0.3, apex=0.12)
    assert first is not None and first[1] == 'dropped'
    k = first[0]
    # Expected: first tick with the foot above the section, bottom below 5 cm, descending.
    expect = next(
        i
        for i in range(1, len(xs))
        if 0.15 <= xs[i] <= 0.45 and zs[i] - R < 0.05 and zs[i] < zs[i - 1]
    )
    assert k == expect
    assert t.phase is Phase.LOWERED and t.current_depth_m == 0.1
    assert t.status().drop_time_s == pytest.approx(k * DT)
    assert t.surface_height_m(0.3) == pytest.approx(-0.1)


def test_unplanned_does_not_drop_for_a_high_or_rising_foot_or_one_outside():
    t = make(approach_height_m=0.05)
    assert t.request(
        req(kind=Kind.UNPLANNED, depth=0.1, length=0.3, x_start=0.15), standing(), 0.0
    ).accepted
    # Passing high over the section (never below 5 cm while above it), landing beyond it.
    first, _, _ = swing(t, -0.2, 0.6, apex=0.3, n=400)
    assert first is None or first[1] != 'dropped'
    assert t.current_depth_m == 0.0
    # Rising slowly inside the approach band above the section: no drop.
    t2 = make(approach_height_m=0.05)
    assert t2.request(
        req(kind=Kind.UNPLANNED, depth=0.1, length=0.3, x_start=0.15), standing(), 0.0
    ).accepted
    for k, z in enumerate(np.linspace(R + 0.001, R + 0.04, 50)):
        assert (
            t2.update((FootState(0.0, R, True), FootState(0.3, float(z), False)), k * DT) is None
        )
    # Descending low but beside the section (x < x_start): no drop.
    for k, z in enumerate(np.linspace(R + 0.04, R + 0.001, 50)):
        assert (
            t2.update((FootState(0.0, R, True), FootState(0.1, float(z), False)), (60 + k) * DT)
            is None
        )
    assert t2.current_depth_m == 0.0
    # ... and the same descent above it drops.
    changes = [
        t2.update((FootState(0.0, R, True), FootState(0.3, float(z), False)), (120 + k) * DT)
        for k, z in enumerate(np.linspace(R + 0.04, R, 5))
    ]
    assert [c.what for c in changes if c] == ['dropped']


# --- automatic placement ------------------------------------------------------------------------


def test_automatic_placement_at_the_next_touchdown():
    L = 0.3
    t = make(
        expected_step_length_m=L, default_length_m=0.3, auto_place_steps_ahead=1, min_swing_s=0.1
    )
    d = t.request(req(kind=Kind.PLANNED, depth=0.1, x_start=math.nan), standing(), 0.0)
    assert d.accepted and d.section is None
    assert t.phase is Phase.PENDING and not t.status().active
    # A short lift-off (chatter, 10 ms in the air) is not a touchdown.
    k = 0
    for _ in range(20):
        assert (
            t.update((FootState(0.0, R, True), FootState(0.0, R + 0.001, False)), k * DT) is None
        )
        k += 1
    assert t.update(standing(), k * DT) is None
    k += 1
    assert t.phase is Phase.PENDING
    # A real step of the right foot from 0 to 0.3 m (0.4 s): the touchdown places the section
    # one step ahead of the right foot, where the left foot lands next.
    first, _, _ = swing(t, 0.0, L, apex=0.1, n=800, stance_x=0.0, t0=k * DT)
    assert first is not None and first[1] == 'placed'
    s = t.section
    assert s.landing_side == 'left'
    assert (s.x_start_m + s.x_end_m) / 2 == pytest.approx(L + L)
    assert s.x_end_m - s.x_start_m == pytest.approx(0.3)
    assert t.phase is Phase.LOWERED
    # Exactly one foot lands in it when the gait keeps the expected step length: the left foot
    # (from 0 to 0.6) lands inside with margin, and the right foot's next foothold (0.9) is out.
    for x in (0.0, 0.3, 0.9):
        assert not (s.x_start_m - E < x < s.x_end_m + E)
    assert s.x_start_m + E <= 0.6 <= s.x_end_m - E


def test_automatic_placement_two_steps_ahead_is_the_same_foot():
    t = make(expected_step_length_m=0.35, default_length_m=0.35, auto_place_steps_ahead=2)
    assert t.request(req(x_start=math.nan), standing(), 0.0).accepted
    first, _, _ = swing(t, 0.0, 0.35, apex=0.1)
    assert first[1] == 'placed'
    assert t.section.landing_side == 'right'
    assert (t.section.x_start_m + t.section.x_end_m) / 2 == pytest.approx(0.35 + 0.7)


def test_passed_then_a_new_event_is_accepted():
    t = make()
    assert t.request(req(depth=0.1, length=0.3, x_start=0.3), standing(), 0.0).accepted
    assert not t.request(req(depth=0.05, x_start=2.0), standing(), 0.0).accepted
    # Feet beyond the end (0.6) by more than the foot half extent.
    assert t.update(standing(0.65, 0.75), DT) is None  # left foot's heel still over it
    ch = t.update(standing(0.71, 0.75), 2 * DT)
    assert ch.what == 'passed' and t.phase is Phase.PASSED
    d = t.request(req(depth=0.05, x_start=2.0), standing(0.71, 0.75), 3 * DT)
    assert d.accepted, d.reason
    assert t.section.x_start_m == 2.0 and t.current_depth_m == 0.05


# --- rejections ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    'bad, why',
    [
        (dict(depth=math.nan), 'finite'),
        (dict(depth=math.inf), 'finite'),
        (dict(depth=-0.01), '>= 0'),
        (dict(depth=0.3000001), 'max_depth'),
        (dict(kind=7), 'unknown kind'),
        (dict(length=-0.3), 'length'),
        (dict(length=-math.inf), 'length'),
        (dict(length=0.1), 'length'),  # shorter than a foot
        (dict(length=1e6), 'length'),
        (dict(x_start=math.inf), 'x_start'),
        (dict(x_start=-0.2), 'under the left foot'),  # section [-0.2, 0.1] under both feet
        (dict(x_start=400.0), 'more than'),
    ],
)
def test_bad_events_are_rejected_and_nothing_changes(bad, why):
    t = make(max_depth_m=0.3)
    before = snapshot(t)
    d = t.request(req(**bad), standing(), 0.0)
    assert not d.accepted
    assert why in d.reason
    assert snapshot(t) == before


def test_boundary_depths_are_accepted():
    for h in (0.0, 0.3):
        t = make(max_depth_m=0.3)
        assert t.request(req(depth=h), standing(), 0.0).accepted


def test_event_under_way_is_rejected_and_nothing_changes():
    for first in (req(kind=Kind.UNPLANNED), req(kind=Kind.PLANNED), req(x_start=math.nan)):
        t = make()
        assert t.request(first, standing(), 0.0).accepted
        before = snapshot(t)
        d = t.request(req(depth=0.05, x_start=3.0), standing(), 0.0)
        assert not d.accepted and 'under way' in d.reason
        assert snapshot(t) == before


def test_curb_blocks_further_events():
    t = make()
    assert t.request(req(length=math.inf, x_start=0.3), standing(), 0.0).accepted
    t.update(standing(5.0, 5.0), DT)  # feet far ahead: a curb is never passed
    d = t.request(req(x_start=7.0), standing(5.0, 5.0), 2 * DT)
    assert not d.accepted


def test_params_are_validated():
    with pytest.raises(ValueError, match='default_length_m'):
        TerrainParams(default_length_m=0.1)
    with pytest.raises(ValueError, match='auto_place_steps_ahead'):
        TerrainParams(auto_place_steps_ahead=0)
    with pytest.raises(ValueError, match='max_depth_m'):
        TerrainParams(max_depth_m=math.nan)


def test_a_long_section_is_placed_ahead_of_the_landing_foot_not_under_it():
    """Centred on the expected foothold a 0.45 m section would reach under the landing foot (0.3
    m steps); it starts PLACEMENT_CLEARANCE_M beyond that foot's front edge instead, and the
    expected foothold is inside it."""
    from cassie_mujoco_bridge.terrain import PLACEMENT_CLEARANCE_M

    L = 0.3
    t = make(expected_step_length_m=L, default_length_m=0.45, auto_place_steps_ahead=1)
    assert t.request(req(kind=Kind.PLANNED, depth=0.1, x_start=math.nan), standing(), 0.0).accepted
    first, _, _ = swing(t, 0.0, L, apex=0.1, n=800, stance_x=0.0)
    assert first is not None and first[1] == 'placed'
    s = t.section
    assert s.x_end_m - s.x_start_m == pytest.approx(0.45)
    assert s.x_start_m == pytest.approx(L + E + PLACEMENT_CLEARANCE_M)
    assert s.x_start_m + E <= 2 * L <= s.x_end_m - E
