"""`slope_in_references`: theta shapes z_com^d of a step that no surface window shapes (the H-LIP
slope line); off, theta changes nothing (README, "Slope theta")."""

import math

from downstep_common.reference_sample import Leg
from downstep_planner import vertical
from downstep_planner.params import PlannerParams
from downstep_planner.stepping import Step
import numpy as np
import pytest

H, U = 0.1, 0.3  # drop and sagittal step [m]


def downstep(theta_rad: float) -> Step:
    """A step of U along the heading from level 0 into a section H deep, slope theta."""
    st = Step(
        index=4,
        stance=Leg.LEFT,
        t_start=2.0,
        t_ssp=0.35,
        t_dsp=0.1,
        p_stance=np.array([1.0, 0.1, 0.02]),
        p_liftoff=np.array([0.8, -0.15, 0.02]),
        p_target=np.array([1.0 + U, -0.15, 0.02 - H]),
        z_ground_stance=0.0,
        z_ground_target=-H,
    )
    st.slope_rad = theta_rad
    return st


def ref(st: Step, t: float, on: bool) -> np.ndarray:
    p = PlannerParams(use_surfaces=False, slope_in_references=on)
    return np.array(vertical.vertical(st, None, t, p, None, 0.0, t))


def test_the_slope_line_when_on():
    """z_com^d = z_stance + z0 + x tan(theta), x = U tau / T over the step; its rate the
    finite difference; F^d the nominal one; at the step end the CoM is z0 above the lower
    ground (theta = atan(-H / U))."""
    st = downstep(math.atan2(-H, U))
    p = PlannerParams(use_surfaces=False)
    T = st.t_ssp + st.t_dsp
    for tau in (0.05, 0.2, 0.4):
        t = st.t_start + tau
        r = ref(st, t, on=True)
        assert r[0] == pytest.approx(p.z_com_m - H * tau / T, abs=1e-12)
        assert r[1] == pytest.approx((ref(st, t + 1e-6, True)[0] - r[0]) / 1e-6, abs=1e-6)
        nominal = np.array(vertical.nominal_vertical(st, t, p))
        np.testing.assert_allclose(r[2:], nominal[2:])
    assert ref(st, st.t_end + 0.01, on=True)[0] == pytest.approx(p.z_com_m - H, abs=1e-12)
    assert ref(st, st.t_start - 0.01, on=True)[0] == pytest.approx(p.z_com_m, abs=1e-12)


def test_nothing_when_off_or_flat():
    """Off, the reference of a sloped step is the flat nominal one; on, a step with theta = 0
    too."""
    p = PlannerParams(use_surfaces=False)
    st = downstep(math.atan2(-H, U))
    flat = downstep(0.0)
    for t in np.linspace(st.t_start - 0.05, st.t_end + 0.05, 23):
        nominal = np.array(vertical.nominal_vertical(st, t, p))
        np.testing.assert_array_equal(ref(st, t, on=False), nominal)
        np.testing.assert_array_equal(ref(flat, t, on=True), nominal)
    assert PlannerParams().slope_in_references is False


def test_a_surface_window_keeps_its_reference():
    """A step an episode's surfaces shape keeps them: the slope line does not add to the human
    CoM over the drop."""
    from downstep_planner.episodes import Episode
    from downstep_planner.planner import Planner

    p_on = PlannerParams(slope_in_references=True)
    p_off = PlannerParams()
    surfaces = Planner(p_off).surfaces
    st = downstep(math.atan2(-H, U))
    st.n_ds = 0
    D = surfaces.phase_durations(0, H)
    ep = Episode(True, H, st.index, Leg.LEFT, st.t_start + 0.5 * st.t_ssp, D)
    for t in np.linspace(st.t_start, st.t_end, 9):
        on = vertical.vertical(st, ep, t, p_on, surfaces, 0.0, t)
        off = vertical.vertical(st, ep, t, p_off, surfaces, 0.0, t)
        np.testing.assert_array_equal(on, off)


def test_the_parameter_is_a_bool():
    with pytest.raises(ValueError, match='slope_in_references'):
        PlannerParams(slope_in_references='yes')
