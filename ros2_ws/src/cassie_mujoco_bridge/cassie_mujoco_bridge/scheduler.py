"""When the bridge steps the simulation: lockstep (strict and pipelined), realtime, watchdog.

Pure (no ROS): times are float seconds of a monotonic wall clock, passed in by the caller; the
simulation tick is passed in too, and every decision comes back as a value (how many ticks to
step, whether to re-publish, whether the watchdog tripped). The bridge node applies them.

Lockstep: tick k is stepped with the command answering state k - L, L = command_latency_ticks.
L = 0 (strict): state k is published, the bridge waits for command k, steps. L = 1 (pipelined):
state k is published, then tick k is stepped with command k - 1 while the controller computes
command k from state k. Where state k - L does not exist (the first ticks, and after a damping
episode) the pipeline restarts from the first accepted command: `resync` accepts a command for
any of the last L + 1 states and makes its tick the base, so tick k needs the command of state
max(base, k - L); the command in hand then steps every tick it is needed for (two at a
pipelined restart).

Lockstep with the planner (`wait_for_planner`): a low-rate tick k (k a multiple of the
low-rate decimation) is stepped only once the planner's answer to state k (/planner/ack: its
tick and the count of references published so far) is in hand, as the command is; stepping tick
k takes that answer as the confirmed one, which every later state carries (`planner_tick`,
`planner_references`) until the next low-rate tick is stepped. So state j carries the answer to
the last low-rate tick before j, whatever the machine load, and the controller evaluates exactly
the references that answer counted. While the bridge waits for the planner it re-publishes the
current state every `discovery_period_s` (a planner that joined late gets it).

Realtime: the first command starts a wall clock of one tick per dt; each poll steps the ticks
that are due with the latest command (at most `realtime_max_catchup_ticks` at once; further
behind is an overrun and the clock restarts from now). Every stepped tick goes into the
`deadlines.DeadlineBook` (on time, missed, lateness). The planner is not waited for.

Watchdog (peer silence): the peer the bridge waits for is silent for `watchdog_lockstep_s`
(lockstep) or `watchdog_realtime_s` (realtime) of wall time -> that peer is named
(`PollDecision.silent_peer`, `hung_peer`: the first silence of the run) and the bridge enters
damping: the simulation is stepped on the wall clock with the damping law. The peer is the
controller (no accepted command), or in lockstep with the planner, the planner while the
bridge holds the command of a low-rate tick and waits for its answer (armed by the planner's
first answer, as the command watchdog is by the first command). A silent controller's
damping ends with a fresh command: one answering a state published since damping began, of
the last `realtime_max_catchup_ticks` ticks, never a later one; a silent planner's only once
it answered a state again, then with a fresh command; lockstep then resynchronises as at the
start. In every mode a command for a tick not published yet is ignored. `longest_wait_s` is
the longest wall time the bridge waited for a peer without tripping (the margin of the
watchdog).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .deadlines import DeadlineBook
from .params import BridgeParams

STAT_NAMES = (
    'ignored_commands',  # duplicate, stale, for a tick not published yet, or not fresh in damping
    'bad_commands',  # a torque that is not finite
    'late_ticks',  # realtime: stepped with a command for an older state than the current one
    'stale_ticks',  # realtime: ... older than the previous one (more than one tick of delay)
    'overruns',  # realtime/damping: more than realtime_max_catchup_ticks behind the clock
    'watchdog_trips',  # times damping mode was entered
    'planner_waits',  # wait_for_planner: times a command was in hand before the planner's answer
    'planner_timeouts',  # wait_for_planner: the planner silent for watchdog_lockstep_s
)
PEERS = ('controller', 'planner')  # whom the bridge waits for


@dataclass(frozen=True)
class CommandDecision:
    """What to do with one command."""

    accepted: bool  # the command is taken (its torques step the ticks it answers) [-]
    bad: bool = False  # rejected: its torques are not finite [-]
    left_damping: bool = False  # the command ended damping mode (even when not accepted) [-]
    first: bool = False  # the first accepted command of the run [-]
    steps: int = 0  # lockstep: ticks to step now with `Scheduler.torque` [-]


@dataclass(frozen=True)
class PollDecision:
    """What to do at one poll of the wall clock."""

    republish: bool = False  # discovery: publish the current state again [-]
    watchdog_s: float | None = None  # the watchdog tripped: wall time since a command [s]
    steps: int = 0  # ticks to step now with `Scheduler.torque` (realtime, damping) [-]
    silent_peer: str | None = None  # the watchdog tripped on this peer's silence (PEERS) [-]


class Scheduler:
    """The stepping decisions of the bridge (see the module docstring)."""

    def __init__(self, p: BridgeParams, dt_s: float) -> None:
        self.dt_s = dt_s  # simulation tick [s]
        self.lockstep = p.mode == 'lockstep'
        self.latency = p.command_latency_ticks if self.lockstep else 0  # L [ticks]
        self.watchdog_s = p.watchdog_lockstep_s if self.lockstep else p.watchdog_realtime_s
        self.discovery_period_s = p.discovery_period_s
        self.max_catchup = p.realtime_max_catchup_ticks
        self.max_sim_time_s = p.max_sim_time_s
        self.damping = False  # damping mode (the node mirrors it into the simulation) [-]
        self.damping_tick = 0  # the tick damping mode began at [-]
        self.got_command = False
        self.torque: np.ndarray | None = None  # latest accepted command's torques [N m]
        self.torque_tick = -1  # the state that command answers [-]
        self._held: dict[int, np.ndarray] = {}  # lockstep: accepted commands for later ticks
        self.base_tick = 0  # lockstep: tick k needs the command of max(base_tick, k - L)
        self.resync = True  # lockstep: the next command in range restarts the pipeline
        self.t_last_command = math.inf  # wall time of the last accepted command [s]
        self.t_last_publish = -math.inf  # wall time of the last state publication [s]
        self.t_next = math.nan  # wall time of the next tick on the wall clock [s]
        self.stats = dict.fromkeys(STAT_NAMES, 0)
        # lockstep with the planner
        self.n_low = p.decimation('low_rate_hz')  # ticks between low-rate states [-]
        self.wait_planner = p.wait_for_planner and self.lockstep
        self.ack_tick, self.ack_references = -1, 0  # the latest planner answer received
        # the answer confirmed at the last low-rate tick stepped, carried by every state [-]
        self.planner_tick, self.planner_references = (-1, 0) if self.wait_planner else (-1, -1)
        self.t_blocked = math.nan  # wall time the bridge began waiting for the planner [s]
        self.silent: str | None = None  # damping: the peer whose silence tripped it [-]
        # the first peer silence of the run: {'node', 'tick', 'silent_s'} [-, -, s]
        self.hung_peer: dict | None = None
        self.longest_wait_s = 0.0  # the longest wait for a peer that did not trip [s wall]
        # realtime: the due time of each tick granted by poll, in order, and the books
        self._due: list[float] = []
        self.deadlines = DeadlineBook(dt_s) if not self.lockstep else None

    # --- queries ---------------------------------------------------------------------------

    def needed_tick(self, sim_tick: int) -> int:
        """Lockstep: the state whose command steps tick `sim_tick`."""
        return max(self.base_tick, sim_tick - self.latency)

    def planner_ready(self, sim_tick: int) -> bool:
        """Tick `sim_tick` may be stepped as far as the planner is concerned."""
        return not self.wait_planner or sim_tick % self.n_low != 0 or self.ack_tick >= sim_tick

    def blocked_on_planner(self, sim_tick: int) -> bool:
        """Lockstep holds the command for tick `sim_tick` and waits for the planner only."""
        return (
            self.wait_planner
            and self.got_command
            and not self.damping
            and not self.resync
            and (
                self.torque_tick == self.needed_tick(sim_tick)
                or self.needed_tick(sim_tick) in self._held
            )
            and not self.planner_ready(sim_tick)
            and not self.stop_due(sim_tick)
        )

    def damping_from_tick(self, sim_tick: int) -> int:
        """Damping: the oldest state a command may answer to end it at `sim_tick` (the newest
        is `sim_tick`): published since damping began and at most realtime_max_catchup_ticks
        old."""
        return max(self.damping_tick, sim_tick - self.max_catchup)

    def stop_due(self, sim_tick: int) -> bool:
        """max_sim_time_s (when >= 0) is reached at tick `sim_tick`."""
        return 0.0 <= self.max_sim_time_s <= sim_tick * self.dt_s

    def timeout_s(self, now: float) -> float:
        """How long the executor may block before `poll` has work [s]."""
        if not self.got_command:
            return max(0.0, min(0.01, self.t_last_publish + self.discovery_period_s - now))
        if self.lockstep and not self.damping:
            return 0.01
        return max(0.0, min(0.01, self.t_next - now))

    # --- inputs ----------------------------------------------------------------------------

    def published(self, now: float) -> None:
        """The node published a state at wall time `now` (discovery timing)."""
        self.t_last_publish = now

    def on_command(
        self, tick: int, torque: np.ndarray | None, now: float, sim_tick: int
    ) -> CommandDecision:
        """A command answering state `tick` arrived at `now`; the simulation is at `sim_tick`.

        `torque` is None when the command's torques are not finite (the command is rejected).
        """
        if torque is None:
            self.stats['bad_commands'] += 1
            return CommandDecision(accepted=False, bad=True)
        if tick > sim_tick:  # answers a state not published yet: not the controller's
            self.stats['ignored_commands'] += 1
            return CommandDecision(accepted=False)
        left_damping = False
        if self.damping:
            # fresh = answers a state published since damping began, of the last
            # realtime_max_catchup_ticks; or the planner is silent still
            if tick < self.damping_from_tick(sim_tick) or self.silent == 'planner':
                self.stats['ignored_commands'] += 1
                return CommandDecision(accepted=False)
            self.damping = False
            self.silent = None
            left_damping = True
            self.t_last_command = now
        elif self.got_command and math.isnan(self.t_blocked):
            self.longest_wait_s = max(self.longest_wait_s, now - self.t_last_command)
        if self.lockstep:
            if self.resync and sim_tick - self.latency <= tick <= sim_tick:
                self.base_tick = int(tick)
                self.resync = False
            need = self.needed_tick(sim_tick)
            if tick != need:
                if need < tick <= sim_tick and not self.resync and tick not in self._held:
                    # pipelined, the step of tick `need` waits for the planner: the next
                    # command is kept for the tick after it
                    self._held[int(tick)] = torque
                    self.t_last_command = now
                    return CommandDecision(accepted=True, left_damping=left_damping)
                self.stats['ignored_commands'] += 1  # duplicate or stale answer
                return CommandDecision(accepted=False, left_damping=left_damping)
        first = not self.got_command
        if first:
            self.got_command = True
            if not self.lockstep:
                self.t_next = now
        self.t_last_command = now
        self.torque, self.torque_tick = torque, int(tick)
        steps = 0
        if self.lockstep:
            steps = self._lockstep_steps(sim_tick)
            if self._note_block(sim_tick + steps, now):
                self.stats['planner_waits'] += 1
        return CommandDecision(accepted=True, left_damping=left_damping, first=first, steps=steps)

    def on_planner_answer(self, tick: int, references: int, now: float, sim_tick: int) -> int:
        """The planner answered low-rate state `tick`, having published `references` references
        so far; returns the ticks to step now with `Scheduler.torque` (lockstep)."""
        if tick <= self.ack_tick:
            return 0  # a repeated answer (the state was re-published)
        self.ack_tick, self.ack_references = int(tick), int(references)
        if self.silent == 'planner' and tick + self.max_catchup >= sim_tick:
            self.silent = None  # the planner answers again: a fresh command ends damping
        if not math.isnan(self.t_blocked):
            self.longest_wait_s = max(self.longest_wait_s, now - self.t_blocked)
        if not self.wait_planner or self.damping or not self.got_command or self.resync:
            return 0
        was_blocked = not math.isnan(self.t_blocked)
        steps = self._lockstep_steps(sim_tick) if self.torque_tick >= 0 else 0
        self._note_block(sim_tick + steps, now)
        if was_blocked and steps:
            self.t_last_command = now  # the command watchdog restarts with the stepping
        return steps

    def before_step(self, sim_tick: int, now: float) -> None:
        """The node steps tick `sim_tick` now: the planner answer it confirms (a low-rate tick),
        and realtime's books (the due time granted by `poll`)."""
        if sim_tick % self.n_low == 0 and self.wait_planner:
            self.planner_tick, self.planner_references = self.ack_tick, self.ack_references
        if self._held and not self.damping:
            need = self.needed_tick(sim_tick)
            if self.torque_tick != need and need in self._held:
                self.torque, self.torque_tick = self._held.pop(need), need
            for stale in [t for t in self._held if t <= self.torque_tick]:
                del self._held[stale]
        if self.deadlines is not None and self._due:
            command = -1 if self.damping else self.torque_tick
            self.deadlines.step(sim_tick, command, self._due.pop(0), now)

    def poll(self, now: float, sim_tick: int) -> PollDecision:
        """Discovery, watchdog, and wall-clock stepping (realtime, or damping) at `now`."""
        if not self.got_command:
            return PollDecision(republish=now - self.t_last_publish >= self.discovery_period_s)
        republish = False
        tripped, peer = None, None
        if not math.isnan(self.t_blocked):  # waiting for the planner's answer, not a command
            republish = now - self.t_last_publish >= self.discovery_period_s
            if self.ack_tick >= 0 and now - self.t_blocked > self.watchdog_s:
                tripped, peer = now - self.t_blocked, 'planner'
                self.stats['planner_timeouts'] += 1
                self.t_blocked = math.nan
        elif not self.damping and now - self.t_last_command > self.watchdog_s:
            tripped, peer = now - self.t_last_command, 'controller'
        if peer is not None:
            self.damping = True
            self.damping_tick = int(sim_tick)
            self.resync = True
            self._held.clear()
            self.stats['watchdog_trips'] += 1
            self.silent = peer
            self.t_next = now
            if self.hung_peer is None:
                self.hung_peer = dict(node=peer, tick=int(sim_tick), silent_s=tripped)
        if self.lockstep and not self.damping:
            return PollDecision(republish=republish)
        if math.isnan(self.t_next):
            self.t_next = now
        n = 0
        while now >= self.t_next and n < self.max_catchup:
            k = sim_tick + n
            if not self.lockstep and self.torque_tick < k:
                self.stats['late_ticks'] += 1
                if self.torque_tick < k - 1:
                    self.stats['stale_ticks'] += 1
            if self.deadlines is not None:
                self._due.append(self.t_next)
            self.t_next += self.dt_s
            n += 1
        if now - self.t_next > self.max_catchup * self.dt_s:
            self.stats['overruns'] += 1
            self.t_next = now
        return PollDecision(republish=republish, watchdog_s=tripped, silent_peer=peer, steps=n)

    # --- internals -------------------------------------------------------------------------

    def _lockstep_steps(self, sim_tick: int) -> int:
        """Ticks the command in hand (and a held next one) steps from `sim_tick`: one; two at a
        pipelined (re)start (the state before does not exist or went unanswered) or after a
        pipelined wait for the planner (the next command came meanwhile), which is why the
        state topic has a depth of 1 + L (a controller that has not taken state k + 1 yet when
        state k + 2 comes must not lose it). `before_step` puts the held command in hand."""
        k = sim_tick
        while (
            (self.torque_tick == self.needed_tick(k) or self.needed_tick(k) in self._held)
            and not self.stop_due(k)
            and self.planner_ready(k)
        ):
            k += 1
        return k - sim_tick

    def _note_block(self, sim_tick: int, now: float) -> bool:
        """Start or end the wait for the planner at tick `sim_tick`; True when it starts."""
        if self.blocked_on_planner(sim_tick):
            if math.isnan(self.t_blocked):
                self.t_blocked = now
                return True
            return False
        self.t_blocked = math.nan
        return False
