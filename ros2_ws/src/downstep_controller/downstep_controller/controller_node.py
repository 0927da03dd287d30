"""controller_node: answers every /cassie/state tick with a TorqueCommand from the TSC (thin).

Subscribes /cassie/state (raw CDR, decoded with np.frombuffer: conversions.StateDecoder) and
/planner/reference (kept in a downstep_common.reference.ReferenceBuffer, the active one
evaluated every tick); publishes /cassie/torque_command (the tick of the state it answers) and
/controller/status, both as CDR bytes. Before the first reference it stands (CoM over the middle
of the feet at its start height); when the core raises or returns a non-finite torque, the
tick is still answered, with joint damping (zero torque if the state cannot be decoded).
Parameters: every ControllerParams field (defaults from `params_file`), plus `params_file`,
`model_path` and `force_embedding` (NODE_PARAMS). QoS depth 2 on the state and command topics:
see cassie_mujoco_bridge.bridge_node (pipelined lockstep).
"""

from __future__ import annotations

from dataclasses import fields, replace
import math
from pathlib import Path
import signal
import sys
import time

from downstep_common import reference_msg
from downstep_common.reference import ReferenceBuffer, evaluate
from downstep_msgs.msg import CassieState, PlannerReference, TorqueCommand
from downstep_msgs.msg import ControllerStatus as StatusMsg
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from downstep_controller import conversions as conv
from downstep_controller.controller import ControllerStatus, TaskSpaceController
from downstep_controller.params import ControllerParams
from downstep_controller.standing import StandingReference

NODE_NAME = 'controller_node'
PACKAGE = 'downstep_controller'
# Parameters of the node itself (the rest are the fields of ControllerParams).
NODE_PARAMS = {
    'params_file': '',  # ControllerParams YAML; '' = the package's config/controller.yaml
    'model_path': '',  # MJCF of the controller's model; '' = the project's (model_paths)
    'force_embedding': True,  # false: no GRF band (grf_band_enabled forced off) [-]
}


def qos(depth: int, reliable: bool = True) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=(ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT),
    )


def default_params_file() -> Path:
    """config/controller.yaml of the installed package, else of the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(PACKAGE)) / 'config' / 'controller.yaml'
        if path.is_file():
            return path
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'


def resolve_model_path(model_path: str) -> str:
    """'' or 'project' -> the project's scene; 'reference' -> Menagerie; else a path."""
    from cassie_description import model_paths

    return str(model_paths.scene_path(model_path or 'project'))


def declare_params(node: Node) -> tuple[ControllerParams, dict]:
    """Declare the node's parameters and every ControllerParams field (defaults from the
    params file) as ROS parameters; returns (validated ControllerParams, node parameters).

    Dynamic typing, so an integer is accepted for a float; an unknown parameter is an error
    naming the accepted ones.
    """
    dyn = ParameterDescriptor(dynamic_typing=True)
    for name, value in NODE_PARAMS.items():
        node.declare_parameter(name, value, dyn)
    extra = {name: node.get_parameter(name).value for name in NODE_PARAMS}
    path = extra['params_file'] or str(default_params_file())
    defaults = ControllerParams.from_yaml(path)
    names = [f.name for f in fields(ControllerParams)]
    for name in names:
        node.declare_parameter(name, getattr(defaults, name), dyn)
    overrides = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(overrides - set(names) - set(NODE_PARAMS) - {'use_sim_time'})
    if unknown:
        raise ValueError(
            f'unknown parameter(s) {unknown}; accepted: {sorted(names + list(NODE_PARAMS))}'
        )
    values = {}
    for name in names:
        v, d = node.get_parameter(name).value, getattr(defaults, name)
        values[name] = float(v) if isinstance(d, float) and isinstance(v, int) else v
    params = ControllerParams(**values)
    if not extra['force_embedding']:
        params = replace(params, grf_band_enabled=False)
    extra['params_file'] = path
    return params, extra


class ControllerNode(Node):
    """TaskSpaceController behind /cassie/state -> /cassie/torque_command (GRAPH.md)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.log = self.get_logger()
        self.p, extra = declare_params(self)
        self.model_path = resolve_model_path(extra['model_path'])
        self.ctl = TaskSpaceController(self.p, self.model_path)
        self.log.info(
            f'model {self.model_path}; params {extra["params_file"]}; force embedding '
            f'{"on" if self.p.grf_band_enabled else "off"}'
        )
        self.decoder = conv.StateDecoder()
        self.cmd = conv.CommandWriter()
        self.status = conv.StatusWriter()
        self.buffer = ReferenceBuffer()
        self.standing = StandingReference()  # until the first reference arrives
        # depth 2: answering state k + 1 before a pipelined bridge took command k must not
        # replace command k (GRAPH.md: keep_last 1 in strict lockstep, where it changes nothing)
        self.pub_cmd = self.create_publisher(TorqueCommand, '/cassie/torque_command', qos(2))
        self.pub_status = self.create_publisher(
            StatusMsg, '/controller/status', qos(10, reliable=False)
        )
        # depth 2: a pipelined bridge (command_latency_ticks 1) publishes two states back to
        # back when its pipeline starts; neither may be lost
        self.create_subscription(CassieState, '/cassie/state', self.on_state, qos(2), raw=True)
        self.create_subscription(
            PlannerReference, '/planner/reference', self.on_reference, qos(10)
        )
        self._dq = self.ctl.dyn.idx.actuated_dof
        self.n_ticks = 0
        self.n_references = 0
        self.n_errors = 0
        self.n_fallback = 0
        self.n_standing = 0  # ticks answered with the start-up standing reference
        self.last_tick = -1
        self._tick_times = np.zeros(4000)  # ring of recent callback times [s]
        self.t_first_state = math.nan

    # --- callbacks -----------------------------------------------------------------------------

    def on_reference(self, msg: PlannerReference) -> None:
        try:
            ref = reference_msg.from_msg(msg)
            ref.validate()
        except ValueError as e:
            self.log.error(f'reference of step {msg.step_index} ignored: {e}')
            return
        if self.n_references == 0:
            self.log.info(
                f'first reference (step {ref.step_index}, mode {ref.mode}) at '
                f't = {ref.stamp:.4f} s'
            )
        self.buffer.add(ref)
        self.n_references += 1

    def on_state(self, raw: bytes) -> None:
        t0 = time.perf_counter()
        try:
            sec, nsec, tick = self.decoder.stamp_and_tick(raw)
        except Exception as e:  # not even the tick: nothing can answer it
            self.n_errors += 1
            self.log.error(
                f'unreadable /cassie/state ({len(raw)} bytes): {e}', throttle_duration_sec=1.0
            )
            return
        obs = None
        try:
            obs, _mode = self.decoder.decode(raw)
            tau, status = self.compute(obs)
        except Exception as e:  # never leave a tick unanswered: joint damping (or zero)
            self.n_errors += 1
            self.log.error(
                f'tick {tick}: controller failed ({type(e).__name__}: {e}); '
                'answering with joint damping',
                throttle_duration_sec=1.0,
            )
            tau = (
                np.zeros(conv.N_TORQUE)
                if obs is None
                else -self.p.fallback_kd * obs.qvel[self._dq]
            )
            status = ControllerStatus(fallback_in_use=True)
        self.pub_cmd.publish(self.cmd.pack(sec, nsec, tick, tau.tolist()))
        dt = time.perf_counter() - t0
        self.pub_status.publish(self.status.pack(sec, nsec, tick, status, tick_time_s=dt))
        if self.n_ticks == 0:
            self.t_first_state = time.monotonic()
            self.log.info(f'first state (tick {tick}); answering every tick')
        self._tick_times[self.n_ticks % len(self._tick_times)] = dt
        self.n_ticks += 1
        self.last_tick = tick

    def compute(self, obs) -> tuple[np.ndarray, ControllerStatus]:
        """Torques and status for one state: the active reference, or standing before one."""
        active = self.buffer.active(obs.t_s)
        if active is None:
            ref = self.standing(obs)
            self.n_standing += 1
        else:
            ref = evaluate(active, obs.t_s)
        tau, status = self.ctl.step(obs, ref)
        if not conv.torque_is_finite(tau):  # the core's clip keeps NaN: damp instead
            self.n_errors += 1
            tau = -self.p.fallback_kd * obs.qvel[self._dq]
            status.fallback_in_use = True
        if status.fallback_in_use:
            self.n_fallback += 1
        return tau, status

    def summary(self) -> str:
        n = min(self.n_ticks, len(self._tick_times))
        t = self._tick_times[:n] * 1e6
        timing = (
            f'callback median {np.median(t):.0f} us, p99 {np.percentile(t, 99):.0f} us (last {n})'
            if n
            else 'no ticks'
        )
        return (
            f'{self.n_ticks} ticks answered (last {self.last_tick}), {self.n_references} '
            f'references, {self.n_standing} standing ticks before the first, '
            f'{self.n_fallback} fallback, {self.n_errors} errors; {timing}'
        )


def main(args=None) -> int:
    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    rc = 0
    try:
        node = ControllerNode()
        executor = EventsExecutor()
        executor.add_node(node)
        t_report = time.monotonic() + 10.0
        while stop['signal'] is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if node.n_ticks and time.monotonic() >= t_report:
                node.log.info(node.summary())
                t_report = time.monotonic() + 10.0
        if stop['signal'] is not None:
            node.log.info(f'signal {signal.Signals(stop["signal"]).name}: shutting down')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as e:  # bad parameters or model: say what, exit 2
        print(f'{NODE_NAME}: {e}', file=sys.stderr, flush=True)
        rc = 2
    finally:
        if node is not None:
            node.log.info(f'done: {node.summary()}')
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
