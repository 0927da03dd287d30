"""controller_node: answers every /cassie/state tick with a TorqueCommand from the TSC (wiring).

Subscribes /cassie/state (CDR bytes, decoded by downstep_common.cdr.StateDecoder),
/planner/reference (kept in a downstep_common.reference.ReferenceBuffer, the active one
evaluated every tick) and the bridge's latched /cassie/command_channel; publishes the
TorqueCommand (the tick of the state it answers) on the channel's topic
(/cassie/torque_command/run_<token>, the only one the bridge takes commands from) and
/controller/status, both as CDR bytes. Until the channel is in hand the latest state waits (the
bridge re-publishes it until the first command); a second, different channel (another bridge
on the domain) is refused with an error. Lockstep with the planner (GRAPH.md): a state carries
the count of planner references the bridge confirmed; the buffer holds exactly those
(downstep_common.reference.ReferenceGate), and a state whose references have not all arrived
is queued until they have (states are answered in order). A state of the tick answered last
(re-published by a waiting bridge) gets the same command again, without a second solve, so
the controller's answers depend on the states alone. Before the first reference it stands (CoM
over the middle of the feet at its start height); when the core raises or returns a non-finite
torque, the tick is still answered, with joint damping (zero torque if the state cannot be
decoded).
Parameters: every field of ControllerParams and ControllerNodeParams (config/controller.yaml
lists them with their defaults; `--ros-args --params-file` / `-p` override them).
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
import math
import sys
import time

from cassie_description import model_paths
from downstep_common import cdr, command_channel, reference_msg
from downstep_common.reference import ReferenceBuffer, ReferenceGate, evaluate
from downstep_common.ros import (
    LATCHED_QOS,
    LOCKSTEP_PEER_QOS,
    STATUS_QOS,
    declare_parameters,
    run_node,
)
from downstep_msgs.msg import CassieState, CommandChannel, PlannerReference, TorqueCommand
from downstep_msgs.msg import ControllerStatus as StatusMsg
import numpy as np
from rclpy.node import Node

from downstep_controller.controller import ControllerStatus, TaskSpaceController
from downstep_controller.params import ControllerNodeParams, ControllerParams
from downstep_controller.standing import StandingReference

REFERENCE_WAIT_WARN_S = 1.0  # a state queued this long for its references is an error [s wall]
CHANNEL_WAIT_WARN_S = 2.0  # states without the bridge's command channel this long: a warning [s]


class ControllerNode(Node):
    """TaskSpaceController behind /cassie/state -> /cassie/torque_command (GRAPH.md)."""

    NODE_NAME = 'controller_node'

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.log = self.get_logger()
        self.p, opts = declare_parameters(self, ControllerParams(), ControllerNodeParams())
        if not opts.force_embedding:
            self.p = replace(self.p, grf_band_enabled=False)
        self.model_path = str(model_paths.scene_path(opts.model_path or 'project'))
        self.ctl = TaskSpaceController(self.p, self.model_path)
        self.log.info(
            f'model {self.model_path}; force embedding '
            f'{"on" if self.p.grf_band_enabled else "off"}'
        )
        self.decoder = cdr.StateDecoder()
        self.cmd = cdr.CommandWriter()
        self.status = cdr.StatusWriter()
        self.buffer = ReferenceBuffer()
        self.gate = ReferenceGate(self.buffer)
        self.queue: deque[bytes] = deque()  # states waiting for their references
        self.t_queued = math.nan  # wall time the oldest queued state came [s]
        self.n_queued = 0  # states that had to wait for references [-]
        self._last_cmd: tuple[int, bytes] | None = None  # (tick, command bytes) answered last
        self.standing = StandingReference()  # until the first reference arrives
        self.pub_cmd = None  # on the command channel's topic, once the bridge announced it
        self.channel: CommandChannel | None = None
        self._unpaired_state: bytes | None = None  # the latest state before the channel came
        self.t_unpaired = math.nan  # wall time the first state without a channel came [s]
        self.create_subscription(
            CommandChannel, command_channel.CHANNEL_TOPIC, self.on_channel, LATCHED_QOS
        )
        self.pub_status = self.create_publisher(StatusMsg, '/controller/status', STATUS_QOS)
        self.create_subscription(
            CassieState, '/cassie/state', self.on_state, LOCKSTEP_PEER_QOS, raw=True
        )
        self.sub_ref = self.create_subscription(
            PlannerReference, '/planner/reference', self.on_reference, LATCHED_QOS
        )
        self._planner_matched = False  # a /planner/reference publisher was matched once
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
        self.gate.add(ref, msg.sequence)
        self.n_references += 1
        self.drain()

    def on_channel(self, msg: CommandChannel) -> None:
        """The bridge's command channel: publish the commands on its topic from now on."""
        why = command_channel.check_channel(msg.token, msg.topic)
        if why:
            self.log.error(f'command channel ignored: {why}')
            return
        if self.channel is not None:
            if msg.topic != self.channel.topic:
                self.log.error(
                    f'a second command channel {msg.topic} ignored: this controller answers '
                    f'the bridge of {self.channel.topic} (two bridges on one domain?)'
                )
            return
        self.channel = msg
        # depth 2 both ways (GRAPH.md): a pipelined bridge publishes two states back to back
        # when its pipeline starts, and answering state k + 1 before it took command k must
        # not replace command k
        self.pub_cmd = self.create_publisher(TorqueCommand, msg.topic, LOCKSTEP_PEER_QOS)
        self.log.info(f'command channel {msg.topic}: answering the states on it')
        if self._unpaired_state is not None:
            raw, self._unpaired_state = self._unpaired_state, None
            self.on_state(raw)

    def on_state(self, raw: bytes) -> None:
        if self.pub_cmd is None:  # no channel yet: the bridge re-publishes until answered
            self._unpaired_state = raw
            if math.isnan(self.t_unpaired):
                self.t_unpaired = time.monotonic()
            return
        if self.queue or not self.references_ready(raw):
            if not self.queue:
                self.t_queued = time.monotonic()
            self.queue.append(raw)
            self.n_queued += 1
            return
        self.answer(raw)

    def references_ready(self, raw: bytes) -> bool:
        """The references this state may use are all in hand. A gated state (lockstep with the
        planner) also waits until the planner's publisher was matched once: at the start the
        planner answers the bridge's first state before this node may have discovered it (the
        references then come from the transient-local history)."""
        try:
            n_refs = self.decoder.planner_gate(raw)[1]
        except Exception:  # unreadable: answer() says so
            return True
        if n_refs >= 0 and not self._planner_matched:
            self._planner_matched = self.sub_ref.get_publisher_count() > 0
            if not self._planner_matched:
                return False
        return self.gate.ready(n_refs)

    def drain(self) -> None:
        """Answer the queued states whose references are in hand, in order."""
        while self.queue and self.references_ready(self.queue[0]):
            self.answer(self.queue.popleft())
        self.t_queued = time.monotonic() if self.queue else math.nan

    def answer(self, raw: bytes) -> None:
        """Answer one state (its references are in hand) with a command and a status."""
        t0 = time.perf_counter()
        try:
            sec, nsec, tick = self.decoder.stamp_and_tick(raw)
        except Exception as e:  # not even the tick: nothing can answer it
            self.n_errors += 1
            self.log.error(
                f'unreadable /cassie/state ({len(raw)} bytes): {e}', throttle_duration_sec=1.0
            )
            return
        if self._last_cmd is not None and self._last_cmd[0] == tick:
            self.pub_cmd.publish(self._last_cmd[1])  # the same state again: the same answer
            return
        obs = None
        try:
            self.gate.release(self.decoder.planner_gate(raw)[1])
            obs = self.decoder.decode(raw)
            tau, status = self.compute(obs)
        except Exception as e:  # never leave a tick unanswered: joint damping (or zero)
            self.n_errors += 1
            self.log.error(
                f'tick {tick}: controller failed ({type(e).__name__}: {e}); '
                'answering with joint damping',
                throttle_duration_sec=1.0,
            )
            tau = (
                np.zeros(cdr.N_TORQUE) if obs is None else -self.p.fallback_kd * obs.qvel[self._dq]
            )
            status = ControllerStatus(fallback_in_use=True)
        cmd = self.cmd.pack(sec, nsec, tick, tau.tolist())
        self.pub_cmd.publish(cmd)
        self._last_cmd = (tick, cmd)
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
        if not cdr.torque_is_finite(tau):  # the core's clip keeps NaN: damp instead
            self.n_errors += 1
            tau = -self.p.fallback_kd * obs.qvel[self._dq]
            status.fallback_in_use = True
        if status.fallback_in_use:
            self.n_fallback += 1
        return tau, status

    def after_spin(self, now: float) -> bool:
        """Answer what can be answered (the planner's publisher may have been matched); say
        loudly when a state has waited for its references (or the channel) too long."""
        if self.pub_cmd is None and now - self.t_unpaired > CHANNEL_WAIT_WARN_S:
            self.log.warn(
                f'states arrive but no command channel on {command_channel.CHANNEL_TOPIC} '
                'yet: unanswered (is the bridge of another version?)',
                throttle_duration_sec=5.0,
            )
        if self.queue:
            t_queued = self.t_queued
            self.drain()
            if self.queue:
                self.t_queued = t_queued  # still the same wait
        if not self.queue or now - self.t_queued <= REFERENCE_WAIT_WARN_S:
            return True
        n = self.decoder.planner_gate(self.queue[0])[1]
        if not self._planner_matched:
            self.log.warn(
                f'state {self.decoder.stamp_and_tick(self.queue[0])[2]} waits for the planner: '
                'no /planner/reference publisher matched yet (the state is gated: the bridge '
                'runs with wait_for_planner)',
                throttle_duration_sec=5.0,
            )
        else:
            self.log.error(
                f'state {self.decoder.stamp_and_tick(self.queue[0])[2]} has waited '
                f'{now - self.t_queued:.1f} s for planner references {self.gate.missing(n)} '
                f'(the bridge confirmed {n}; {len(self.queue)} states queued): is the '
                '/planner/reference path down?',
                throttle_duration_sec=2.0,
            )
        return True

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
            f'{self.n_fallback} fallback, {self.n_errors} errors, {self.n_queued} states waited '
            f'for references; {timing}'
        )

    def periodic_summary(self) -> str | None:
        return self.summary() if self.n_ticks else None


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
