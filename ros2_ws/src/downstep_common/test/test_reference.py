"""StepReference evaluation: domains, C1 Hermite knots, swing derivatives, the reference buffer
and its gate (lockstep with the planner)."""

from downstep_common.bezier import bezier_fit
from downstep_common.reference import (
    MODE_STAND,
    MODE_WALK,
    ReferenceBuffer,
    ReferenceGate,
    StepReference,
    evaluate,
)
from downstep_common.reference_sample import Domain, Leg
import numpy as np
import pytest


def rest_to_rest(p0: float, pf: float) -> np.ndarray:
    """Quintic from p0 to pf with zero velocity and acceleration at both ends."""
    return np.array([p0, p0, p0, pf, pf, pf], dtype=float)


def lift_and_land(z0: float, apex: float, t_ssp: float, v_td: float) -> np.ndarray:
    """Quintic z: z0 at rest, apex at s = 0.5, back to z0 falling at v_td."""
    return bezier_fit(
        5,
        [(0.0, 0, z0), (0.0, 1, 0.0), (0.5, 0, apex), (0.5, 1, 0.0), (1.0, 0, z0)]
        + [(1.0, 1, -v_td * t_ssp)],
    )


def walk_ref(index=3, t0=10.0, t_ssp=0.35, t_dsp=0.1):
    knots = np.array([0.0, 0.1, t_ssp, t_ssp + t_dsp])
    return StepReference(
        stamp=t0,
        step_index=index,
        stance_leg=Leg.RIGHT,
        mode=MODE_WALK,
        t_step_start=t0,
        t_ssp=t_ssp,
        t_dsp=t_dsp,
        swing_bezier_x=rest_to_rest(0.1, 0.4),
        swing_bezier_y=rest_to_rest(0.13, 0.14),
        swing_bezier_z=lift_and_land(0.02, 0.12, t_ssp, 0.05),
        knot_tau=knots,
        z_com=np.array([0.85, 0.83, 0.84, 0.85]),
        dz_com=np.array([0.0, -0.1, 0.2, 0.0]),
        grf_stance=np.array([300.0, 350.0, 320.0, 0.0]),
        dgrf_stance=np.array([0, 100, -50, 0.0]),
        grf_swing=np.array([0.0, 0.0, 0.0, 320.0]),
        dgrf_swing=np.zeros(4),
    )


def test_domains_and_phase():
    r = walk_ref()
    assert evaluate(r, 10.1).domain == Domain.SSP
    assert evaluate(r, 10.1).phase == pytest.approx(0.1 / 0.35)
    s = evaluate(r, 10.4)
    assert s.domain == Domain.DSP and s.phase == pytest.approx(0.5)
    assert np.isfinite(s.grf_z).all()
    s = evaluate(r, 10.2)
    assert s.grf_z[Leg.RIGHT] > 0 and np.isnan(s.grf_z[Leg.LEFT])  # no band on the swing leg
    assert s.stance_leg == Leg.RIGHT


def test_hermite_is_c1_and_matches_knots():
    r = walk_ref()
    for tk, z, dz in zip(r.knot_tau, r.z_com, r.dz_com, strict=True):
        t = 10.0 + tk
        if 0.0 < tk < r.knot_tau[-1]:
            h = 1e-6
            a, b = evaluate(r, t - h), evaluate(r, t + h)
            assert a.z_com == pytest.approx(z, abs=1e-6) and b.z_com == pytest.approx(z, abs=1e-6)
            assert a.dz_com == pytest.approx(dz, abs=1e-4)
            assert b.dz_com == pytest.approx(dz, abs=1e-4)
    # derivatives are those of the value (finite differences inside intervals)
    for t in (10.05, 10.2, 10.4):
        h = 1e-6
        s, a, b = evaluate(r, t), evaluate(r, t - h), evaluate(r, t + h)
        assert s.dz_com == pytest.approx((b.z_com - a.z_com) / (2 * h), abs=1e-5)
        assert s.ddz_com == pytest.approx((b.dz_com - a.dz_com) / (2 * h), abs=1e-3)


def test_knot_derivatives_at_the_ends():
    r = walk_ref()
    r.dz_com = np.array([0.05, -0.1, 0.2, 0.3])
    s0 = evaluate(r, 10.0)
    assert s0.z_com == pytest.approx(r.z_com[0]) and s0.dz_com == pytest.approx(0.05)
    assert evaluate(r, 10.45).dz_com == pytest.approx(0.3)  # the last knot's rate
    assert evaluate(r, 10.46).dz_com == 0.0  # held after it
    assert evaluate(r, 9.99).dz_com == 0.0  # and before the first


def test_swing_velocity_is_time_derivative():
    r = walk_ref()
    for t in (10.01, 10.15, 10.3):
        h = 1e-6
        s, a, b = evaluate(r, t), evaluate(r, t - h), evaluate(r, t + h)
        np.testing.assert_allclose(s.v_swing, (b.p_swing - a.p_swing) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(s.a_swing, (b.v_swing - a.v_swing) / (2 * h), atol=1e-3)
    np.testing.assert_allclose(evaluate(r, 10.0).p_swing, [0.1, 0.13, 0.02])
    np.testing.assert_allclose(evaluate(r, 10.36).p_swing, [0.4, 0.14, 0.02])  # DSP: landed
    np.testing.assert_allclose(evaluate(r, 10.3499999).v_swing[2], -0.05, atol=1e-4)


def test_stand_reference_xy_bezier():
    r = StepReference(
        mode=MODE_STAND,
        t_step_start=1.0,
        t_ssp=0.8,
        knot_tau=np.array([0.0]),
        z_com=np.array([0.85]),
        dz_com=np.zeros(1),
        grf_stance=np.array([160.0]),
        dgrf_stance=np.zeros(1),
        grf_swing=np.array([160.0]),
        dgrf_swing=np.zeros(1),
        p_com_xy_stand=np.array([[0.0, 0.0]] * 3 + [[0.0, 0.09]] * 3),
    )
    assert evaluate(r, 1.0).xy_com == pytest.approx([0.0, 0.0])
    assert evaluate(r, 2.0).xy_com == pytest.approx([0.0, 0.09])
    assert evaluate(r, 1.4).domain == Domain.STAND


def test_buffer_picks_latest_started_step_and_replaces_replans():
    buf = ReferenceBuffer()
    stand = StepReference(mode=MODE_STAND)
    buf.add(stand)
    a, b = walk_ref(3, 10.0), walk_ref(4, 10.45)
    buf.add(a)
    buf.add(b)
    assert buf.active(9.0) is stand
    assert buf.active(10.2) is a
    assert buf.active(10.5) is b
    a2 = walk_ref(3, 10.0, t_ssp=0.3)
    buf.add(a2)
    assert buf.active(10.2) is a2


def test_validate_rejects_bad_arrays():
    r = walk_ref()
    r.z_com = r.z_com[:2]
    with pytest.raises(ValueError, match='z_com'):
        r.validate()


def test_gate_releases_exactly_the_confirmed_references_whatever_the_arrival_order():
    """The buffer at a state holds references 1..n of the state's count, never a later one,
    whichever order they arrived in; a state waits (ready False) until they all did."""
    refs = {i: walk_ref(i, 10.0 + 0.45 * i) for i in (1, 2, 3)}
    for order in ((1, 2, 3), (3, 1, 2), (2, 3, 1)):
        gate = ReferenceGate(ReferenceBuffer())
        assert gate.ready(0)
        gate.add(refs[order[0]], order[0])
        gate.add(refs[order[1]], order[1])
        held = sorted(order[:2])
        assert gate.ready(held[-1]) == (held == list(range(1, held[-1] + 1)))
        assert gate.missing(3) == [s for s in (1, 2, 3) if s not in held]
        gate.add(refs[order[2]], order[2])
        assert gate.ready(2) and gate.ready(3)
        gate.release(2)  # the state confirmed 2 of them: step 3 is not active yet
        assert gate.buffer.active(20.0) is refs[2]
        gate.release(3)
        assert gate.buffer.active(20.0) is refs[3]
        assert gate.released == 3 and gate.ready(3)


def test_gate_not_gated_and_unnumbered_references_go_straight_through():
    gate = ReferenceGate(ReferenceBuffer())
    a, b = walk_ref(1, 10.0), walk_ref(2, 10.45)
    gate.add(a, 0)  # not numbered: on arrival
    assert gate.buffer.active(20.0) is a
    gate.add(b, 7)
    assert gate.ready(-1) and not gate.ready(7)
    gate.release(-1)  # not gated: everything received
    assert gate.buffer.active(20.0) is b and gate.released == 7
    gate.add(walk_ref(1, 10.0), 5)  # older than what was released: dropped
    assert gate.buffer.active(20.0) is b
