"""downstep_common.ros: parameters declared from frozen dataclasses, on a real rclpy node."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

rclpy = pytest.importorskip('rclpy', reason='needs the ROS environment (scripts/env.sh)')
from downstep_common import ros  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


@dataclass(frozen=True)
class Inner:
    gain: float = 2.0  # a gain [1/s]
    gains: tuple[float, ...] = (1.0, 2.0)  # per joint [N m/rad]


@dataclass(frozen=True)
class Outer:
    rate_hz: float = 200.0  # publication rate [Hz]
    # how many ticks the command lags
    latency: int = 0  # [ticks]
    name: str = 'x'
    enabled: bool = True  # switch [-]
    inner: Inner = field(default_factory=Inner)

    def __post_init__(self):
        if self.rate_hz <= 0:
            raise ValueError(f'rate_hz must be > 0, got {self.rate_hz}')


@dataclass(frozen=True)
class Extra:
    model: str = ''  # model file [-]


@pytest.fixture
def make_node():
    ctx = Context()
    rclpy.init(context=ctx)
    nodes = []

    def make(*overrides: Parameter) -> Node:
        n = Node('ros_test', context=ctx, parameter_overrides=list(overrides))
        nodes.append(n)
        return n

    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_defaults_and_descriptions(make_node):
    node = make_node()
    assert ros.declare_parameters(node, Outer()) == Outer()
    described = {
        name: node.describe_parameter(name).description
        for name in ('rate_hz', 'latency', 'inner.gain', 'inner.gains', 'name')
    }
    assert described == {
        'rate_hz': 'publication rate [Hz]',
        'latency': 'how many ticks the command lags [ticks]',
        'inner.gain': 'a gain [1/s]',
        'inner.gains': 'per joint [N m/rad]',
        'name': '',
    }


def test_overrides_are_typed_like_the_defaults(make_node):
    node = make_node(
        Parameter('rate_hz', value=100),  # an integer for a float
        Parameter('inner.gains', value=[3.0, 4.0, 5.0]),
        Parameter('enabled', value=False),
        Parameter('model', value='m.xml'),
        Parameter('use_sim_time', value=True),
    )
    outer, extra = ros.declare_parameters(node, Outer(), Extra())
    assert outer.rate_hz == 100.0 and isinstance(outer.rate_hz, float)
    assert outer.inner == Inner(gains=(3.0, 4.0, 5.0)) and outer.enabled is False
    assert extra == Extra(model='m.xml')


def test_unknown_and_invalid_parameters_are_errors(make_node):
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['inner.gian'\].*inner.gain"):
        ros.declare_parameters(make_node(Parameter('inner.gian', value=1.0)), Outer())
    with pytest.raises(ValueError, match='rate_hz must be > 0'):
        ros.declare_parameters(make_node(Parameter('rate_hz', value=-1.0)), Outer())


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    assert ros.LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert ros.STATUS_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert [ros.lockstep_qos(n).depth for n in (0, 1)] == [1, 2]
    assert ros.DEFAULT_QOS.depth == 10 and ros.DEFAULT_QOS.durability == DurabilityPolicy.VOLATILE
