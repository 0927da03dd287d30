"""The one description of the node graph: its nodes, their parameter files, the recorded topics.

The run script (`run.py`), the composed runner (`composed.py`), the loop bench (`loop_bench.py`)
and the integration tests (`testing.py`) start the graph from here:
- `NODES`: name, package, executable and parameter file of bridge, planner and controller, in
  the order a run starts them;
- `node_command(name, overrides)`: the command line of one node process (its installed
  executable, its parameter file, then the overrides);
- `composed_params(overrides, files)`: one parameter document with a section per node, for the
  three nodes in one process;
- `RECORDED_TOPICS`: the topics the recorder records, with their type and QoS
  (`bags.graph_topics.GRAPH_TOPICS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys

from downstep_common.dotted import set_dotted
import yaml

from downstep_tools.bags.graph_topics import GRAPH_TOPICS
from downstep_tools.launch import node_executable, ros_args, share_file


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph and where its parameters come from."""

    name: str  # node name, the section of its parameter file
    package: str  # ROS package that installs it
    executable: str  # console script in lib/<package>
    params_file: tuple[str, ...]  # its parameter file in the package's share directory
    sections: tuple[str, ...]  # the file's section names that hold ros__parameters, in order


BRIDGE = NodeSpec(
    'bridge_node',
    'cassie_mujoco_bridge',
    'bridge_node',
    ('config', 'bridge.yaml'),
    ('/**', 'bridge_node', '/bridge_node'),
)
PLANNER = NodeSpec(
    'planner_node',
    'downstep_planner',
    'planner_node',
    ('config', 'planner.yaml'),
    ('/**', 'planner_node', '/planner_node'),
)
CONTROLLER = NodeSpec(
    'controller_node',
    'downstep_controller',
    'controller_node',
    ('config', 'controller.yaml'),
    ('/**', 'controller_node', '/controller_node'),
)
NODES: dict[str, NodeSpec] = {spec.name: spec for spec in (BRIDGE, PLANNER, CONTROLLER)}

# The parameters every run gives the nodes on top of their files: the simulator owns /clock; the
# planner's and the controller's time is the stamp of each state, so neither subscribes to the
# 2 kHz /clock (each subscriber costs the bridge's publish and its own process CPU every tick).
# The graph has a planner, so a lockstep bridge waits for its answer at every low-rate tick
# (reproducible runs, GRAPH.md; realtime mode ignores it).
RUN_PARAMS: dict[str, dict] = {
    'bridge_node': {'wait_for_planner': True},
    'planner_node': {'use_sim_time': False},
    'controller_node': {'use_sim_time': False},
}

RECORDED_TOPICS = GRAPH_TOPICS  # name -> TopicSpec (type, QoS) of every topic a run records


def params_file(name: str) -> Path:
    """The installed parameter file of a node."""
    return share_file(NODES[name].package, *NODES[name].params_file)


def file_of(name: str, path: Path | None = None) -> Path:
    """The --params-file of a node: its installed one unless `path` is given."""
    return Path(path) if path is not None else params_file(name)


def node_command(name: str, overrides: dict | None = None, path: Path | None = None) -> list:
    """The command line of one node process: its installed executable, its parameter file,
    then `overrides` (later wins)."""
    spec = NODES[name]
    return [
        node_executable(spec.package, spec.executable),
        *ros_args(file_of(name, path), dict(overrides or {})),
    ]


def composed_command(params: dict[str, dict]) -> list:
    """The command line of the three nodes in one process (`composed.py`), with `params`
    ({node: {name: value}}) as its `-p NODE:NAME:=VALUE` overrides."""
    cmd = [sys.executable, '-m', 'downstep_tools.composed']
    for node, values in params.items():
        for key, value in values.items():
            if isinstance(value, bool):
                value = 'true' if value else 'false'
            cmd += ['-p', f'{node}:{key}:={value}']
    return cmd


def _section(doc: dict, names: tuple[str, ...], path: Path) -> dict:
    for key in names:
        if key in doc:
            return dict((doc[key] or {}).get('ros__parameters', {}) or {})
    raise ValueError(f'{path}: no section {names} with ros__parameters')


def composed_params(
    overrides: list[tuple[str, str, object]], files: dict[str, Path | None] | None = None
) -> dict:
    """One parameter document with a section per node: each node's file (`files[name]`, default
    its installed one), the run's parameters (`RUN_PARAMS`) where the file has none, then
    `overrides` [(node, dotted name, value)]."""
    files = files or {}
    doc = {}
    for name, spec in NODES.items():
        file = file_of(name, files.get(name))
        params = _section(yaml.safe_load(file.read_text()) or {}, spec.sections, file)
        for key, value in RUN_PARAMS[name].items():
            params.setdefault(key, value)
        doc[name] = params
    for node, name, value in overrides:
        set_dotted(doc[node], name, value)
    return {node: {'ros__parameters': params} for node, params in doc.items()}
