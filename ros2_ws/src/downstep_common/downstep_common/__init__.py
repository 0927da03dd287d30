"""Shared contracts of the downstep packages.

- `reference`, `reference_sample`, `reference_msg`, `bezier`: the step reference, its
  evaluation, its message form and the curve algebra (pure, except `reference_msg`).
- `state`: `Observation`, the one mirror of downstep_msgs/CassieState.
- `cdr`: the CDR codec of CassieState, TorqueCommand, ControllerStatus and /clock (pure).
- `command_channel`: the per-run token of the bridge and the command topic it names (pure).
- `ros`: the only ROS-facing helpers: parameters declared from frozen dataclasses, the graph's
  QoS profiles (GRAPH.md), and `run_node`, the `main()` of every node.
"""
