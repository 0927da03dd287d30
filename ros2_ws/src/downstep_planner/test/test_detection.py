"""Unplanned-downstep detection on synthetic swing-foot streams (200 Hz)."""

from downstep_planner.detection import PenetrationDetector
import numpy as np
import pytest

DT = 0.005  # planner rate 200 Hz
Z_EXP = 0.02  # expected foot-point height at touchdown (ground 0 + capsule radius)


def swing_stream(drop_m, v_down=0.5, noise=0.0, seed=0):
    """Foot point: apex 0.12 m, down to the expected ground at t = 0.35 s with 0.05 m/s, then on
    at v_down through the missing ground until it reaches -drop (contact there)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 0.7, DT)
    z = np.where(t < 0.35, Z_EXP + 0.1 * np.sin(np.pi * t / 0.35) ** 2, 0.0)
    after = t >= 0.35
    z[after] = Z_EXP - v_down * (t[after] - 0.35)
    z = np.maximum(z, Z_EXP - drop_m) + noise * rng.standard_normal(t.size)
    contact = z <= Z_EXP - drop_m + 1e-4 if drop_m > 0 else np.abs(z - Z_EXP) < 2e-3
    contact &= t > 0.3
    return t, z, contact


@pytest.mark.parametrize('drop', [0.03, 0.08])
def test_detects_at_the_right_tick_and_measures_depth(drop):
    det = PenetrationDetector(threshold_m=0.015)
    t, z, contact = swing_stream(drop)
    first = None
    for k in range(t.size):
        st = det.update(t[k], z[k], Z_EXP, bool(contact[k]), 0.2)
        if st.detected and first is None:
            first = k
        if contact[k]:
            break
    expected = int(np.argmax((Z_EXP - z > 0.015) & ~contact))  # first tick past the threshold
    assert first == expected
    assert st.final and st.depth_m == pytest.approx(drop, abs=1e-6)
    assert st.slope_rad == pytest.approx(np.arctan2(-drop, 0.2))


@pytest.mark.parametrize('seed', range(5))
def test_clean_stream_never_detects(seed):
    det = PenetrationDetector(threshold_m=0.015)
    t, z, contact = swing_stream(0.0, noise=0.003, seed=seed)  # lands on the expected ground
    z = np.maximum(z, Z_EXP - 0.006)  # contact noise of a few mm
    for k in range(t.size):
        assert not det.update(t[k], z[k], Z_EXP, bool(contact[k]), 0.2).detected


def test_depth_estimate_grows_while_descending_and_is_capped():
    det = PenetrationDetector(threshold_m=0.015, max_depth_m=0.1)
    depths = []
    for k, zf in enumerate(np.linspace(Z_EXP, Z_EXP - 0.3, 60)):
        depths.append(det.update(k * DT, zf, Z_EXP, False, 0.2).depth_m)
    assert np.all(np.diff(depths) >= 0) and depths[-1] == pytest.approx(0.1)
    with pytest.raises(ValueError, match='threshold_m'):
        PenetrationDetector(threshold_m=0.0)
