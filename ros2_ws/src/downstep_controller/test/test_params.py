"""ControllerParams validation and YAML loading."""

from pathlib import Path

from downstep_controller.params import ControllerParams
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'


def test_defaults_valid():
    ControllerParams()


@pytest.mark.parametrize(
    'field,value',
    [
        ('mu', 0.0),
        ('grf_c', 1.0),
        ('grf_c', 0.0),
        ('kp_com_z', -1.0),
        ('w_torque', float('nan')),
        ('osqp_max_iter', 0),
        ('grf_band_enabled', 1),
    ],
)
def test_invalid_values_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerParams(**{field: value})


def test_yaml_round_trip_and_unknown_key(tmp_path):
    p = ControllerParams.from_yaml(CONFIG)
    assert isinstance(p, ControllerParams)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller:\n  not_a_gain: 1.0\n')
    with pytest.raises(ValueError, match='not_a_gain'):
        ControllerParams.from_yaml(bad)
