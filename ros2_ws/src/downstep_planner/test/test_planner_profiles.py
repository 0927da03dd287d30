"""Swing profile of a step from the terrain model, not from the (possibly rising) foot height."""

from downstep_common.reference_sample import Leg
from downstep_planner import placement
from downstep_planner.params import PlannerParams
from downstep_planner.stepping import Step
from downstep_planner.swing import SwingProfile
from downstep_planner.terrain_belief import TerrainBelief
import numpy as np
import pytest

FOOT = 0.02  # planner.yaml foot_height_m [m]


def step(x_lift, z_lift_foot, x_target):
    return Step(
        index=5,
        stance=Leg.LEFT,
        t_start=3.0,
        t_ssp=0.35,
        t_dsp=0.1,
        p_stance=np.array([x_lift + 0.13, 0.1, FOOT]),
        p_liftoff=np.array([x_lift, -0.15, z_lift_foot]),
        p_target=np.array([x_target, -0.15, FOOT]),
        z_ground_stance=0.0,
        z_ground_target=0.0,
    )


def terrain(section=None) -> TerrainBelief:
    """The ground at 0, with an announced section (depth, x_start, length)."""
    tb = TerrainBelief()
    tb.z_ground0_m = 0.0
    if section is not None:
        tb.announce(*section)
    return tb


def set_ground_target(tb: TerrainBelief, st: Step) -> None:
    """The planner's vertical target of `st` (no previous step yet)."""
    placement.set_ground_target(st, tb, PlannerParams(use_surfaces=False), 0.0)


@pytest.mark.parametrize('rising_m', [0.0, 0.015, 0.03, 0.06])
def test_flat_step_is_nominal_even_if_the_foot_already_rose(rising_m):
    tb = terrain()
    st = step(1.0, FOOT + rising_m, 1.26)
    set_ground_target(tb, st)
    assert st.profile == SwingProfile.NOMINAL
    assert st.slope_rad == 0.0
    assert st.p_target[2] == pytest.approx(FOOT)


@pytest.mark.parametrize('rising_m', [0.0, 0.03])
def test_step_from_the_lowered_section_is_a_step_up(rising_m):
    h = 0.1
    tb = terrain((h, 1.75, 0.3))  # section [1.75, 2.05), 10 cm down
    st = step(1.93, FOOT - h + rising_m, 2.3)
    set_ground_target(tb, st)
    assert st.profile == SwingProfile.STEP_UP
    assert st.slope_rad > 0.0  # up: theta = atan(+h / u)
    assert st.slope_rad == pytest.approx(np.arctan2(h, np.hypot(2.3 - 2.06, -0.25)))


def test_step_into_the_section_is_a_downstep_and_a_foot_on_the_edge_counts_low():
    h = 0.1
    tb = terrain((h, 1.75, 0.3))
    st = step(1.63, FOOT + 0.03, 1.9)  # level lift-off (rising), target in the section
    set_ground_target(tb, st)
    assert st.profile == SwingProfile.DOWNSTEP and st.slope_rad < 0.0
    assert st.p_target[2] == pytest.approx(FOOT - h)
    # a foot that rests on the riser corner (measured at the level height) inside the section:
    # the lower ground is taken, so the swing clears the riser as a step up
    st = step(2.0, FOOT, 2.3)
    set_ground_target(tb, st)
    assert st.profile == SwingProfile.STEP_UP
