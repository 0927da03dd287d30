"""The one ROS-facing helper module of the graph: parameters from a frozen dataclass, the QoS
profiles of GRAPH.md, and the node runner every node's `main()` uses.

Everything else in the packages' cores stays free of rclpy; node files import this module.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Sequence
import dataclasses
import functools
import inspect
import io
import signal
import sys
import textwrap
import time
import tokenize
import typing

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from downstep_common.dotted import nest_dotted

SUMMARY_PERIOD_S = 10.0  # nodes with periodic_summary() log it this often [s wall]
DEFAULT_SPIN_TIMEOUT_S = 0.1  # spin_once timeout of nodes without spin_timeout_s() [s wall]
ALWAYS_ACCEPTED = frozenset({'use_sim_time'})  # parameters every node takes besides its own

# --- QoS -------------------------------------------------------------------------------------


def qos(depth: int, *, reliable: bool = True, transient_local: bool = False) -> QoSProfile:
    """A keep-last profile of the graph (GRAPH.md lists which topic uses which)."""
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


DEPTH_DEFAULT = 10  # keep_last depth of the topics without a lockstep role [-]


def lockstep_qos(command_latency_ticks: int) -> QoSProfile:
    """/cassie/state and /cassie/torque_command at the bridge: keep_last 1 + L (see
    cassie_mujoco_bridge.scheduler: a pipelined restart publishes two states back to back)."""
    return qos(1 + command_latency_ticks)


LOCKSTEP_PEER_QOS = qos(2)  # the controller's end of /cassie/state and /cassie/torque_command
DEFAULT_QOS = qos(DEPTH_DEFAULT)  # reliable, volatile, keep_last 10
LATCHED_QOS = qos(DEPTH_DEFAULT, transient_local=True)  # /downstep/announce
STATUS_QOS = qos(DEPTH_DEFAULT, reliable=False)  # /controller/status: best effort
SINGLE_QOS = qos(1)  # /clock and /cassie/release
# /downstep/inject at the bridge: reliable keep_all, so a burst is held whole until the bridge
# takes it (a keep_last reader drops the oldest events of a burst longer than its depth)
EVENTS_QOS = QoSProfile(
    depth=DEPTH_DEFAULT,
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
DECISIONS_QOS = qos(100)  # /downstep/decision at the bridge: one per event, bursts of up to 100

# --- parameters ------------------------------------------------------------------------------


@functools.cache
def field_comments(cls: type) -> dict[str, str]:
    """Field name -> its comment in the class source (the trailing comment; with the comment
    lines just above when the trailing one is missing or a unit alone). {} without source."""
    try:
        src = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    lines = src.splitlines()
    trailing: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            trailing[tok.start[0]] = tok.string.lstrip('#').strip()
    out = {}
    body = ast.parse(src).body[0]
    for stmt in getattr(body, 'body', []):
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        row = stmt.lineno
        text = trailing.get(stmt.end_lineno, '')
        if not text or text.startswith('['):
            above = []
            r = row - 1
            while r >= 1 and lines[r - 1].lstrip().startswith('#'):
                above.insert(0, lines[r - 1].strip().lstrip('#').strip())
                r -= 1
            text = ' '.join([*above, text]).strip()
        if text:
            out[stmt.target.id] = text
    return out


def flat_fields(defaults, prefix: str = '') -> dict[str, tuple[object, str]]:
    """Dotted parameter name -> (ROS value, description) of every field, nested dataclasses
    as `outer.inner` (tuples become lists)."""
    out: dict[str, tuple[object, str]] = {}
    comments = field_comments(type(defaults))
    for f in dataclasses.fields(defaults):
        v = getattr(defaults, f.name)
        if dataclasses.is_dataclass(v):
            out.update(flat_fields(v, f'{prefix}{f.name}.'))
        else:
            value = list(v) if isinstance(v, tuple) else v
            out[prefix + f.name] = (value, f.metadata.get('description', comments.get(f.name, '')))
    return out


def _typed(default, value):
    """A ROS value in the type of the field's default (int -> float, array -> tuple)."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, tuple) and not isinstance(value, (str, bytes)):
        return tuple(float(x) if isinstance(x, int) else x for x in value)
    return value


def _typed_tree(defaults, values: dict) -> dict:
    """Nested values with each leaf in the type of its default (int -> float, list -> tuple)."""
    out = {}
    for name, value in values.items():
        d = getattr(defaults, name, None)
        if dataclasses.is_dataclass(d) and isinstance(value, dict):
            out[name] = _typed_tree(d, value)
        else:
            out[name] = _typed(d, value)
    return out


def build(cls: type, values: dict, defaults=None):
    """The dataclass `cls` from a nested dict of (possibly partial) values: through
    `cls.from_dict` when the class has one (its own validation and messages), else by
    constructing it (and its nested dataclasses) from the values."""
    defaults = cls() if defaults is None else defaults
    typed = _typed_tree(defaults, values)
    from_dict = getattr(cls, 'from_dict', None)
    if from_dict is not None:
        return from_dict(typed)
    hints = typing.get_type_hints(cls)
    kwargs = {
        name: build(hints[name], v, getattr(defaults, name))
        if dataclasses.is_dataclass(getattr(defaults, name, None)) and isinstance(v, dict)
        else v
        for name, v in typed.items()
    }
    return cls(**kwargs)


def overrides(node: Node) -> set[str]:
    """Names of the parameter overrides the node was started with (command line, params file).

    rclpy has no public accessor for them; this is the one place that reads its private table.
    """
    return set(getattr(node, '_parameter_overrides', {}))


def declare_parameters(node: Node, *defaults):
    """Declare every field of the frozen dataclass(es) `defaults` as ROS parameters (dotted
    names for nested ones; the field's comment as the description) and return the validated
    dataclass(es) built from their values (one object per default, a tuple when several).

    Dynamic typing, so that an integer is accepted for a float; a parameter override that no
    dataclass declares (a typo, or a parameter that is gone) is an error naming the accepted
    ones.
    """
    tables = [flat_fields(d) for d in defaults]
    accepted = set(ALWAYS_ACCEPTED)
    for table in tables:
        for name, (value, text) in table.items():
            node.declare_parameter(
                name, value, ParameterDescriptor(description=text, dynamic_typing=True)
            )
            accepted.add(name)
    unknown = sorted(overrides(node) - accepted)
    if unknown:
        raise ValueError(
            f'unknown parameter(s) {unknown}; accepted: {sorted(accepted - ALWAYS_ACCEPTED)}'
        )
    out = []
    for d, table in zip(defaults, tables, strict=True):
        values = {name: node.get_parameter(name).value for name in table}
        out.append(build(type(d), nest_dotted(values), d))
    return out[0] if len(out) == 1 else tuple(out)


# --- the node runner -------------------------------------------------------------------------
# A node may define (all optional):
#   spin_timeout_s(now) -> float   how long spin_once may block [s]; default 0.1
#   after_spin(now) -> bool        work after each spin_once; False ends the run
#   periodic_summary() -> str|None logged every SUMMARY_PERIOD_S
#   summary() -> str               logged as 'done: ...' at the end
#   shutdown()                     at the end, before destroy_node (files, resources)


def run_nodes(
    factories: Sequence[Callable[[], Node]], args: list[str] | None = None, name: str = 'node'
) -> int:
    """Init rclpy, build the nodes, spin them in one EventsExecutor until SIGINT/SIGTERM (or a
    node's after_spin says stop), then summarise, shut down and destroy them.

    Exit code 0; 2 when a node cannot be built or fails with ValueError / FileNotFoundError (bad
    parameters, a missing model or file), with the message on stderr prefixed by `name`.
    """
    stop: dict = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes: list[Node] = []
    rc = 0
    try:
        for factory in factories:
            nodes.append(factory())
        executor = EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        t_report = time.monotonic() + SUMMARY_PERIOD_S
        while stop['signal'] is None and rclpy.ok():
            now = time.monotonic()
            executor.spin_once(timeout_sec=_spin_timeout(nodes, now))
            now = time.monotonic()
            if not all([getattr(n, 'after_spin', _keep)(now) for n in nodes]):
                break
            if now >= t_report:
                for n in nodes:
                    text = getattr(n, 'periodic_summary', _none)()
                    if text:
                        n.get_logger().info(text)
                t_report = now + SUMMARY_PERIOD_S
        if stop['signal'] is not None:
            nodes[-1].get_logger().info(
                f'signal {signal.Signals(stop["signal"]).name}: shutting down'
            )
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as e:  # bad parameters or a missing file: exit 2
        print(f'{name}: {e}', file=sys.stderr, flush=True)
        rc = 2
    finally:
        for n in reversed(nodes):
            if hasattr(n, 'summary'):
                n.get_logger().info(f'done: {n.summary()}')
        for n in reversed(nodes):
            getattr(n, 'shutdown', _none)()
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown()
    return rc


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """`main()` of a node: run_nodes with one node, named after the factory."""
    return run_nodes([node_factory], args, getattr(node_factory, 'NODE_NAME', 'node'))


def _spin_timeout(nodes, now: float) -> float:
    return min(
        getattr(n, 'spin_timeout_s', lambda _now: DEFAULT_SPIN_TIMEOUT_S)(now) for n in nodes
    )


def _keep(_now: float) -> bool:
    return True


def _none():
    return None
