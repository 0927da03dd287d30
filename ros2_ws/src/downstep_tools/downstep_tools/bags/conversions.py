"""The ROS side of the bag tools: QoS profiles, message classes, DownstepEvent messages."""

import importlib
import math

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from .graph_topics import TopicQos
from .schema import TypeName


def qos_profile(qos: TopicQos, depth: int | None = None) -> QoSProfile:
    """An rclpy QoSProfile (keep_last) for a TopicQos; `depth` overrides the history depth."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth if depth is None else depth,
        reliability=(
            ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def topic_qos_of_endpoint(endpoint_qos: QoSProfile) -> TopicQos:
    """What a discovered publisher offers (from Node.get_publishers_info_by_topic)."""
    depth = endpoint_qos.depth
    return TopicQos(
        reliable=endpoint_qos.reliability != ReliabilityPolicy.BEST_EFFORT,
        transient_local=endpoint_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        depth=depth if isinstance(depth, int) and depth >= 1 else 10,
    )


def message_class(type_name: str):
    """The Python class of 'pkg/msg/Type' (or 'pkg/Type'); ValueError if not importable."""
    parsed = TypeName.parse(type_name)
    try:
        module = importlib.import_module(f'{parsed.package}.{parsed.namespace}')
        return getattr(module, parsed.name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(
            f'message type {type_name} is not importable here: is its package '
            'built and the workspace sourced (scripts/env.sh)?'
        ) from exc


def has_leading_stamp(msg_class) -> bool:
    """True if the first field is a std_msgs/Header or a builtin_interfaces/Time."""
    fields = list(msg_class.get_fields_and_field_types().values())
    return bool(fields) and fields[0] in ('std_msgs/Header', 'builtin_interfaces/Time')


def downstep_event_message(request):
    """A downstep_msgs/DownstepEvent from a validated `DownstepRequest` (stamp zero: now)."""
    from downstep_msgs.msg import DownstepEvent

    msg = DownstepEvent()
    msg.kind = (
        DownstepEvent.KIND_PLANNED if request.kind == 'planned' else DownstepEvent.KIND_UNPLANNED
    )
    msg.depth = float(request.height_m)
    msg.length = 0.0 if request.length_m is None else float(request.length_m)
    msg.x_start = math.nan if request.x_start_m is None else float(request.x_start_m)
    return msg
