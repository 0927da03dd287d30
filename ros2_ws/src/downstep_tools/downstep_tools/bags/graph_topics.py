"""The topics of the node graph (GRAPH.md): type and QoS of each, no ROS."""

from dataclasses import dataclass


@dataclass(frozen=True)
class TopicQos:
    """The QoS a topic's publisher offers, in the terms the recorder and replayer need."""

    reliable: bool = True  # reliable (True) or best effort (False) [-]
    transient_local: bool = False  # transient_local (True) or volatile durability [-]
    depth: int = 10  # keep_last history depth [messages]

    def __post_init__(self):
        if not isinstance(self.depth, int) or self.depth < 1:
            raise ValueError(f'TopicQos.depth must be an integer >= 1, got {self.depth!r}')

    def to_metadata(self) -> str:
        """rosbag2's `offered_qos_profiles` channel metadata (YAML list of one profile)."""
        return (
            '- history: 1\n'
            f'  depth: {self.depth}\n'
            f'  reliability: {1 if self.reliable else 2}\n'
            f'  durability: {1 if self.transient_local else 2}\n'
            '  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n'
            '  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n'
            '  liveliness: 1\n'
            '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
            '  avoid_ros_namespace_conventions: false\n'
        )

    @classmethod
    def from_metadata(cls, text: str) -> 'TopicQos | None':
        """Parse rosbag2's `offered_qos_profiles` (first profile); None if absent or unreadable.

        rosbag2 writes reliability 1 = reliable, 2 = best effort and durability
        1 = transient_local, 2 = volatile (rmw enum values); newer versions may write names.
        """
        import yaml

        try:
            profiles = yaml.safe_load(text)
            profile = profiles[0]
        except Exception:
            return None
        if not isinstance(profile, dict):
            return None
        reliability = str(profile.get('reliability', 1)).lower()
        durability = str(profile.get('durability', 2)).lower()
        depth = profile.get('depth', 10)
        return cls(
            reliable=reliability not in ('2', 'best_effort'),
            transient_local=durability in ('1', 'transient_local'),
            depth=depth if isinstance(depth, int) and depth >= 1 else 10,
        )


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the graph."""

    name: str  # topic name, absolute
    type_name: str  # 'pkg/msg/Type'
    qos: TopicQos


_RELIABLE_1 = TopicQos(depth=1)
_RELIABLE_10 = TopicQos(depth=10)
_LATCHED_1 = TopicQos(depth=1, transient_local=True)

GRAPH_TOPICS: dict[str, TopicSpec] = {
    spec.name: spec
    for spec in (
        TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', _RELIABLE_1),
        TopicSpec('/cassie/state', 'downstep_msgs/msg/CassieState', _RELIABLE_1),
        TopicSpec('/cassie/state/low_rate', 'downstep_msgs/msg/CassieState', _RELIABLE_10),
        # commands without the run's token (the controller's are on the run's channel topic,
        # /cassie/torque_command/run_<token>, recorded when discovered)
        TopicSpec('/cassie/torque_command', 'downstep_msgs/msg/TorqueCommand', _RELIABLE_1),
        TopicSpec(
            '/cassie/command_channel',
            'downstep_msgs/msg/CommandChannel',
            TopicQos(depth=10, transient_local=True),
        ),
        TopicSpec('/cassie/odom', 'nav_msgs/msg/Odometry', _RELIABLE_10),
        TopicSpec('/cassie/joint_states', 'sensor_msgs/msg/JointState', _RELIABLE_10),
        TopicSpec('/cassie/foot_wrench/left', 'geometry_msgs/msg/WrenchStamped', _RELIABLE_10),
        TopicSpec('/cassie/foot_wrench/right', 'geometry_msgs/msg/WrenchStamped', _RELIABLE_10),
        TopicSpec('/cassie/foot_force_peak', 'geometry_msgs/msg/Vector3Stamped', _RELIABLE_10),
        TopicSpec('/cassie/release', 'std_msgs/msg/Empty', _RELIABLE_1),
        TopicSpec('/downstep/inject', 'downstep_msgs/msg/DownstepEvent', _RELIABLE_10),
        TopicSpec(
            '/downstep/announce',
            'downstep_msgs/msg/DownstepEvent',
            TopicQos(depth=10, transient_local=True),
        ),
        TopicSpec('/downstep/terrain', 'downstep_msgs/msg/TerrainState', _RELIABLE_10),
        TopicSpec('/downstep/decision', 'downstep_msgs/msg/DownstepDecision', TopicQos(depth=100)),
        # for viewers (Foxglove, RViz): body frames, the URDF (latched), the terrain as markers
        TopicSpec('/tf', 'tf2_msgs/msg/TFMessage', TopicQos(depth=100)),
        TopicSpec('/tf_static', 'tf2_msgs/msg/TFMessage', _LATCHED_1),
        TopicSpec('/robot_description', 'std_msgs/msg/String', _LATCHED_1),
        TopicSpec('/downstep/terrain_marker', 'visualization_msgs/msg/MarkerArray', _RELIABLE_10),
        TopicSpec(
            '/planner/reference',
            'downstep_msgs/msg/PlannerReference',
            TopicQos(depth=10, transient_local=True),
        ),
        TopicSpec('/planner/ack', 'downstep_msgs/msg/PlannerAck', _RELIABLE_10),
        TopicSpec(
            '/controller/status',
            'downstep_msgs/msg/ControllerStatus',
            TopicQos(reliable=False, depth=10),
        ),
    )
}

# The start gate (the bridge's wait_for_recorder): the recorder publishes one latched
# std_msgs/Empty here once it has received a message of each START_TOPICS topic it records.
RECORDER_READY_TOPIC = '/recorder/ready'
# What the graph (bridge, planner and controller) publishes again and again before its first
# step: the bridge's state 0 with its low-rate topics, re-published until the first command is
# taken, and the controller's command and the planner's ack answering each copy. A message of
# each proves that its writer reaches the recorder, so that nothing stepped is published before
# it can be. Not waited for: /controller/status (the controller answers a repeated state with
# its command only: a status missed once never comes again before the first step) and the
# transient local topics (/planner/reference, /tf_static, /robot_description: the recorder gets
# their history when it matches).
START_TOPICS = (
    '/clock',
    '/cassie/state',
    '/cassie/state/low_rate',
    '/cassie/odom',
    '/cassie/joint_states',
    '/cassie/foot_wrench/left',
    '/cassie/foot_wrench/right',
    '/cassie/foot_force_peak',
    '/downstep/terrain',
    '/tf',
    '/downstep/terrain_marker',
    '/planner/ack',
)
# ... and the controller's command, on the run's channel topic (its name is the run's token:
# Recorder.start_topics_missing looks for any received command_channel.is_channel_topic).
START_COMMAND = '/cassie/torque_command/run_<token>'

# Topics every process has that a recording of the graph does not want.
IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events', RECORDER_READY_TOPIC})


def adapt_qos(offered: list[TopicQos]) -> TopicQos:
    """A subscription QoS compatible with every publisher offered (rosbag2's adaptation).

    Reliable only if every publisher is reliable; transient_local only if every one is (a
    transient_local reader does not match a volatile writer); depth the largest offered.
    """
    if not offered:
        raise ValueError('adapt_qos needs at least one offered QoS')
    return TopicQos(
        reliable=all(q.reliable for q in offered),
        transient_local=all(q.transient_local for q in offered),
        depth=max(q.depth for q in offered),
    )
