"""BridgeParams: config/bridge.yaml is complete and equal to the defaults; bad values rejected."""

from pathlib import Path

from cassie_mujoco_bridge.params import BridgeParams, SimParams
import pytest
import yaml

YAML = Path(__file__).resolve().parents[1] / 'config' / 'bridge.yaml'


def test_the_yaml_lists_every_parameter_with_its_default():
    p = BridgeParams.from_yaml(YAML)
    assert p == BridgeParams()
    doc = yaml.safe_load(YAML.read_text())['/**']['ros__parameters']
    flat = {}

    def walk(d, prefix=''):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f'{prefix}{k}.')
            else:
                flat[prefix + k] = v

    walk(doc)
    assert set(flat) == set(BridgeParams().to_flat())


def test_flat_round_trip_and_int_for_float():
    p = BridgeParams(mode='realtime', low_rate_hz=100.0, sim=SimParams(model_path='reference'))
    assert BridgeParams.from_flat(p.to_flat()) == p
    assert BridgeParams.from_flat({'low_rate_hz': 500}).low_rate_hz == 500.0


@pytest.mark.parametrize(
    'values, match',
    [
        ({'mode': 'fast'}, 'mode must be one of'),
        ({'low_rate_hz': 300.0}, 'must divide the tick rate'),
        ({'low_rate_hz': -1.0}, 'low_rate_hz'),
        ({'watchdog_realtime_s': 0.0}, 'watchdog_realtime_s'),
        ({'sim.timestep_s': 0.001}, 'timestep_s must be 0.0005'),
        ({'sim.damping_kd_nms_per_rad': [1.0, 2.0]}, '5 gains'),
        ({'terrain.max_depth_m': -0.1}, 'max_depth_m'),
        ({'terrain.typo_m': 1.0}, 'unknown parameter'),
        ({'mode': 3}, 'must be a string'),
        ({'release_after_s': 'soon'}, 'must be a number'),
    ],
)
def test_bad_values_are_rejected_with_a_reason(values, match):
    with pytest.raises(ValueError, match=match):
        BridgeParams.from_flat(values)
