"""StepReference <-> downstep_msgs/PlannerReference (reference_msg): every field survives the
round trip and the evaluated reference is the same (needs the built messages: run under
scripts/env.sh; skipped, and reported as skipped, without them)."""

import numpy as np
import pytest

pytest.importorskip('downstep_msgs.msg', reason='downstep_msgs not built/sourced')

from downstep_common import reference_msg  # noqa: E402
from downstep_common.reference import MODE_STAND, MODE_WALK, StepReference, evaluate  # noqa: E402
from downstep_common.reference_sample import Leg  # noqa: E402

pytestmark = pytest.mark.ros


def walk_ref():
    return StepReference(
        stamp=12.3456789,
        step_index=7,
        stance_leg=Leg.RIGHT,
        mode=MODE_WALK,
        t_step_start=12.3,
        t_ssp=0.35,
        t_dsp=0.1,
        swing_bezier_x=np.linspace(0, 1, 6),
        swing_bezier_y=np.linspace(0.1, 0.2, 6),
        swing_bezier_z=np.array([0.02, 0.02, 0.2, 0.2, 0.03, 0.02]),
        knot_tau=np.array([0.0, 0.35, 0.45]),
        z_com=np.array([0.85, 0.84, 0.85]),
        dz_com=np.array([0.0, 0.1, 0.0]),
        grf_stance=np.array([320.0, 330.0, 0.0]),
        dgrf_stance=np.zeros(3),
        grf_swing=np.array([0.0, 0.0, 320.0]),
        dgrf_swing=np.zeros(3),
        heading=0.1,
        velocity_x=0.4,
        velocity_y=-0.1,
        ground_height=-0.05,
        slope=-0.2,
        downstep_status=2,
        downstep_depth=0.05,
        steps_since_downstep=0,
    )


def test_walk_reference_round_trip():
    ref = walk_ref()
    back = reference_msg.from_msg(reference_msg.to_msg(ref))
    for name in (
        'step_index',
        'stance_leg',
        'mode',
        't_step_start',
        't_ssp',
        't_dsp',
        'heading',
        'velocity_x',
        'velocity_y',
        'ground_height',
        'slope',
        'downstep_status',
        'downstep_depth',
        'steps_since_downstep',
    ):
        assert getattr(back, name) == pytest.approx(getattr(ref, name)), name
    assert back.stamp == pytest.approx(ref.stamp, abs=1e-9)
    for t in (12.31, 12.5, 12.7):
        a, b = evaluate(ref, t), evaluate(back, t)
        np.testing.assert_allclose(a.p_swing, b.p_swing)
        assert a.z_com == b.z_com and a.domain == b.domain
        np.testing.assert_array_equal(np.isnan(a.grf_z), np.isnan(b.grf_z))


def test_stand_reference_carries_the_com_bezier():
    ref = StepReference(
        mode=MODE_STAND,
        t_step_start=1.0,
        t_ssp=0.8,
        knot_tau=np.array([0.0]),
        z_com=np.array([0.85]),
        dz_com=np.zeros(1),
        grf_stance=np.array([163.0]),
        dgrf_stance=np.zeros(1),
        grf_swing=np.array([163.0]),
        dgrf_swing=np.zeros(1),
        p_com_xy_stand=np.array([[0.0, 0.0]] * 3 + [[0.01, 0.09]] * 3),
    )
    m = reference_msg.to_msg(ref)
    assert len(m.swing_bezier_x) == 6 and len(m.swing_bezier_z) == 0
    back = reference_msg.from_msg(m)
    np.testing.assert_allclose(evaluate(back, 1.8).xy_com, [0.01, 0.09])
