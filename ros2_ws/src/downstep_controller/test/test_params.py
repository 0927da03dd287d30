"""ControllerParams validation and loading from the node's ROS parameter file."""

from dataclasses import asdict
from pathlib import Path

from downstep_controller.params import ControllerNodeParams, ControllerParams, ros_parameters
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


def test_config_lists_every_field_with_its_default():
    """config/controller.yaml is the defaults, field for field (node parameters included)."""
    values = ros_parameters(CONFIG)
    expected = {**asdict(ControllerNodeParams()), **asdict(ControllerParams())}
    assert values.pop('use_sim_time') is False
    assert values == expected
    assert ControllerParams.from_yaml(CONFIG) == ControllerParams()


def test_yaml_overrides_unknown_keys_and_other_formats(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    kp_com_z: 40\n    model_path: x.xml\n')
    p = ControllerParams.from_yaml(f)
    assert p.kp_com_z == 40.0 and isinstance(p.kp_com_z, float)
    f.write_text('controller_node:\n  ros__parameters:\n    not_a_gain: 1.0\n')
    with pytest.raises(ValueError, match='not_a_gain'):
        ControllerParams.from_yaml(f)
    f.write_text('controller:\n  kp_com_z: 40.0\n')  # not a ROS parameter file
    with pytest.raises(ValueError, match='not a ROS parameter file'):
        ControllerParams.from_yaml(f)
