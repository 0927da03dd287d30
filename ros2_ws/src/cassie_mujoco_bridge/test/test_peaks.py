"""peaks.WindowPeak: the maximum between low-rate samples, so that a short spike is not lost."""

from cassie_mujoco_bridge.peaks import WindowPeak
import numpy as np
import pytest


def test_holds_the_maximum_of_each_window_per_channel():
    p = WindowPeak(2)
    for v in ([1.0, 5.0], [7.0, 2.0], [3.0, 4.0]):
        p.add(v)
    np.testing.assert_array_equal(p.take(), [7.0, 5.0])
    p.add([0.5, -1.0])
    np.testing.assert_array_equal(p.take(), [0.5, -1.0])  # a new window after take()
    assert np.all(np.isneginf(p.take()))  # nothing added


def test_a_spike_between_samples_survives_where_sampling_loses_it():
    # 2 kHz force with a 3-tick spike between two 200 Hz samples (every 10th tick)
    f = np.full(40, 300.0)
    f[13:16] = 900.0
    p = WindowPeak(1)
    held, sampled = [], []
    for k, v in enumerate(f):
        p.add([v])
        if k % 10 == 0:
            held.append(p.take()[0])
            sampled.append(v)
    assert max(sampled) == 300.0 and max(held) == 900.0


def test_needs_a_channel():
    with pytest.raises(ValueError, match='at least one channel'):
        WindowPeak(0)
