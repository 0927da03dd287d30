"""The bridge's stepping decisions (scheduler.Scheduler) without ROS or a simulator.

A fake plant is a tick counter: the test steps it by what each decision says, as the node does.
"""

import math

from cassie_mujoco_bridge.params import BridgeParams
from cassie_mujoco_bridge.scheduler import Scheduler
import numpy as np
import pytest

DT = 0.0005
TAU = np.zeros(10)


class Plant:
    """The scheduler's view of the simulation: the tick, stepped by the decisions."""

    def __init__(self, sched: Scheduler):
        self.sched, self.tick, self.stepped = sched, 0, []

    def command(self, tick, now, torque=TAU):
        d = self.sched.on_command(tick, torque, now, self.tick)
        self.stepped += [self.sched.torque_tick] * d.steps
        self.tick += d.steps
        return d

    def poll(self, now):
        d = self.sched.poll(now, self.tick)
        self.tick += d.steps
        return d


def plant(**params) -> Plant:
    return Plant(Scheduler(BridgeParams(**params), DT))


def test_discovery_republishes_until_the_first_command():
    p = plant()
    p.sched.published(10.0)
    assert not p.poll(10.05).republish
    assert p.sched.timeout_s(10.05) == pytest.approx(0.01)
    assert p.sched.timeout_s(10.095) == pytest.approx(0.005)
    assert p.poll(10.11).republish and p.tick == 0
    p.command(0, 10.2)
    assert not p.poll(10.5).republish


def test_strict_lockstep_steps_one_tick_per_answer_and_ignores_duplicates():
    p = plant(mode='lockstep', command_latency_ticks=0)
    d = p.command(0, 1.0)
    assert d.accepted and d.first and d.steps == 1 and p.tick == 1
    d = p.command(0, 1.001)  # the same answer again
    assert not d.accepted and p.tick == 1 and p.sched.stats['ignored_commands'] == 1
    for k in range(1, 6):
        d = p.command(k, 1.0 + k * 1e-3)
        assert d.accepted and not d.first and d.steps == 1
    assert p.stepped == [0, 1, 2, 3, 4, 5]
    assert not p.command(7, 1.1).accepted  # an answer to a state not published yet
    assert p.poll(1.2).steps == 0  # lockstep does not follow the wall clock
    assert p.sched.timeout_s(1.2) == 0.01


def test_pipelined_start_steps_two_ticks_then_one_per_answer():
    """L = 1: tick k is stepped with the command of state k - 1; at the start state -1 does
    not exist, so the first command steps ticks 0 and 1."""
    p = plant(command_latency_ticks=1)
    d = p.command(0, 1.0)
    assert d.accepted and d.steps == 2 and p.tick == 2
    assert p.command(1, 1.001).steps == 1 and p.tick == 3
    assert p.command(2, 1.002).steps == 1
    assert p.stepped == [0, 0, 1, 2]
    assert not p.command(2, 1.003).accepted  # duplicate


def test_pipelined_resync_accepts_the_previous_state_once():
    """A first command may answer state k - 1 (discovery re-published state k meanwhile)."""
    p = plant(command_latency_ticks=1)
    p.tick = 1
    assert not p.command(5, 1.0).accepted  # outside [tick - L, tick]: no resync
    d = p.command(0, 1.0)
    assert d.accepted and d.steps == 1 and p.tick == 2  # tick 1 needs state 0
    assert p.command(1, 1.001).steps == 1


def test_lockstep_stops_at_max_sim_time():
    p = plant(command_latency_ticks=1, max_sim_time_s=2 * DT)
    assert p.command(0, 1.0).steps == 2
    assert p.sched.stop_due(p.tick)
    assert p.command(1, 1.001).steps == 0


def test_watchdog_damps_steps_on_the_wall_clock_and_a_fresh_command_resyncs():
    p = plant(watchdog_lockstep_s=2.0)
    p.command(0, 1.0)
    assert p.poll(2.9).watchdog_s is None and not p.sched.damping
    d = p.poll(3.5)
    assert d.watchdog_s == pytest.approx(2.5) and p.sched.damping and d.steps == 1
    assert p.sched.stats['watchdog_trips'] == 1
    assert p.poll(3.5 + 10.25 * DT).steps == 10  # one tick per dt of wall time
    k = p.tick  # 12
    # too old to count as fresh (more than realtime_max_catchup_ticks behind)
    assert not p.command(k - 21, 3.6).accepted and p.sched.damping
    # fresh, but strict lockstep needs the command of the current tick: damping ends, the
    # command is not taken, the bridge waits for command k
    d = p.command(k - 1, 3.6)
    assert d.left_damping and not d.accepted and not p.sched.damping and p.tick == k
    assert p.poll(3.61).steps == 0  # no wall-clock stepping once damping is over
    d = p.command(k, 3.61)
    assert d.accepted and not d.first and d.steps == 1


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_damping_ends_only_with_an_answer_to_a_state_published_since_it_began(mode):
    """Fresh = a tick in [max(damping start, k - realtime_max_catchup_ticks), k]: never a tick
    not published yet (k + 1 and beyond), nor an answer to a state from before the damping."""
    p = plant(mode=mode, watchdog_lockstep_s=2.0, watchdog_realtime_s=2.0)
    p.command(0, 1.0)
    p.poll(1.0 + 4.25 * DT)  # realtime: ticks 0 .. 4 (lockstep: tick 0 only)
    k0 = p.tick
    assert p.poll(3.5).watchdog_s is not None and p.sched.damping_tick == k0
    p.poll(3.5 + 5.25 * DT)  # a few damping ticks
    k = p.tick
    assert k > k0 + 1
    for tick in (k + 1, k + 1000, 2**63, k0 - 1):
        d = p.command(tick, 3.6)
        assert not d.accepted and not d.left_damping and p.sched.damping, tick
    assert p.sched.stats['ignored_commands'] == 4
    assert p.command(k0, 3.6).left_damping and not p.sched.damping


def test_a_command_for_a_state_not_published_yet_is_ignored_in_realtime_too():
    p = plant(mode='realtime')
    p.command(0, 1.0)
    p.poll(1.0 + 2.25 * DT)
    d = p.command(p.tick + 1, 1.0 + 2.5 * DT)
    assert not d.accepted and p.sched.torque_tick == 0
    assert p.sched.stats['ignored_commands'] == 1


@pytest.mark.parametrize('answered,steps', [(0, 2), (-1, 1)])
def test_pipelined_restart_after_damping(answered, steps):
    """After damping the pipeline restarts from the first fresh command in [k - L, k]: one
    answering the current state k steps ticks k and k + 1 (state k - 1 went unanswered), one
    answering state k - 1 steps tick k."""
    p = plant(command_latency_ticks=1, watchdog_lockstep_s=2.0)
    p.command(0, 1.0)
    p.poll(3.5)  # damping, one tick on the wall clock
    k = p.tick  # 3
    d = p.command(k + answered, 3.6)
    assert d.left_damping and d.accepted and d.steps == steps and p.tick == k + steps
    assert p.stepped[-steps:] == [k + answered] * steps
    assert p.command(p.tick - 1, 3.601).steps == 1  # then one tick per answer again


def test_realtime_follows_the_wall_clock_and_counts_late_ticks():
    p = plant(mode='realtime', watchdog_realtime_s=0.05)
    p.sched.published(0.0)
    d = p.command(0, 1.0)
    assert d.accepted and d.first and d.steps == 0  # realtime steps in poll only
    assert p.poll(1.0).steps == 1 and p.sched.stats['late_ticks'] == 0
    assert p.poll(1.0 + 3.25 * DT).steps == 3  # ticks 1, 2, 3 with the command of state 0
    assert p.sched.stats['late_ticks'] == 3 and p.sched.stats['stale_ticks'] == 2
    assert p.sched.timeout_s(1.0 + 3.25 * DT) == pytest.approx(0.75 * DT)
    p.command(4, 1.0 + 3.5 * DT)
    assert p.poll(1.0 + 4.25 * DT).steps == 1 and p.sched.stats['late_ticks'] == 3


def test_realtime_overrun_restarts_the_clock():
    p = plant(mode='realtime', realtime_max_catchup_ticks=20, watchdog_realtime_s=10.0)
    p.command(0, 1.0)
    d = p.poll(2.0)  # one second behind: 20 ticks, then the clock restarts from now
    assert d.steps == 20 and p.sched.stats['overruns'] == 1
    assert p.poll(2.0).steps == 1


def test_realtime_watchdog():
    p = plant(mode='realtime', watchdog_realtime_s=0.05)
    p.command(0, 1.0)
    p.poll(1.0)
    assert p.poll(1.06).watchdog_s == pytest.approx(0.06) and p.sched.damping


def test_bad_commands_are_counted_and_change_nothing():
    p = plant()
    d = p.command(0, 1.0, torque=None)
    assert d.bad and not d.accepted and p.tick == 0 and not p.sched.got_command
    assert p.sched.stats['bad_commands'] == 1 and p.sched.t_last_command == math.inf


# --- lockstep with the planner (wait_for_planner) --------------------------------------------

N_LOW = 10  # 200 Hz low-rate states at 2 kHz


class PlannedPlant(Plant):
    """The plant with the planner's answers, and the planner answer each state carries."""

    def __init__(self, sched: Scheduler):
        super().__init__(sched)
        self.carried = {0: (sched.planner_tick, sched.planner_references)}

    def _advance(self, steps: int, now: float = 0.0) -> None:
        for _ in range(steps):
            self.sched.before_step(self.tick, now)
            self.stepped.append(self.sched.torque_tick)  # the command this tick applies
            self.tick += 1
            self.carried[self.tick] = (self.sched.planner_tick, self.sched.planner_references)

    def command(self, tick, now, torque=TAU):
        d = self.sched.on_command(tick, torque, now, self.tick)
        self._advance(d.steps, now)
        return d

    def answer(self, tick, references, now):
        steps = self.sched.on_planner_answer(tick, references, now, self.tick)
        self._advance(steps, now)
        return steps

    def poll(self, now):
        d = self.sched.poll(now, self.tick)
        self._advance(d.steps, now)
        return d


def planned(**params) -> PlannedPlant:
    return PlannedPlant(Scheduler(BridgeParams(wait_for_planner=True, **params), DT))


@pytest.mark.parametrize('latency', [0, 1])
def test_a_low_rate_tick_waits_for_the_planner_in_any_order(latency):
    """Whether the command or the planner's answer comes first, tick k (a low-rate tick) is
    stepped once both are in hand, and every state carries the answer to the last low-rate
    tick before it: the same stream whatever the arrival order."""
    streams = []
    for planner_first in (False, True):
        p = planned(command_latency_ticks=latency)
        assert p.carried[0] == (-1, 0)  # gated from the start: no reference yet
        refs = 0
        t = 1.0
        while p.tick < 3 * N_LOW + 1:
            k = p.tick
            low = k % N_LOW == 0 and p.sched.ack_tick < k
            cmd_tick = p.sched.needed_tick(k) if p.sched.got_command else k
            if low and planner_first:
                refs += k // N_LOW % 2  # one reference every other low-rate state
                assert p.answer(k, refs, t) == 0  # no command yet
            d = p.command(cmd_tick, t)
            if low and not planner_first:
                assert d.accepted and d.steps == 0 and p.tick == k  # waits for the planner
                assert p.sched.blocked_on_planner(k)
                refs += k // N_LOW % 2
                assert p.answer(k, refs, t + 1e-4) >= 1
            t += 1e-3
        for j, carried in p.carried.items():
            last_low = (j - 1) // N_LOW * N_LOW if j > 0 else -1
            expected_refs = sum(m // N_LOW % 2 for m in range(0, last_low + 1, N_LOW))
            assert carried == ((last_low, expected_refs) if j > 0 else (-1, 0)), j
        streams.append((p.stepped, p.carried))
        assert p.sched.stats['planner_waits'] == (0 if planner_first else 4)
    assert streams[0] == streams[1]


def test_pipelined_the_next_command_during_a_wait_for_the_planner_is_kept():
    """L = 1: tick 10 waits for the planner with command 9 in hand; the controller answers
    state 10 meanwhile. The answer arrives: ticks 10 and 11 are stepped with commands 9, 10."""
    p = planned(command_latency_ticks=1)
    p.answer(0, 1, 1.0)
    p.command(0, 1.0)
    for k in range(1, 10):
        assert p.command(k, 1.0 + k * 1e-3).steps == (0 if k == 9 else 1)
    assert p.tick == 10 and p.sched.blocked_on_planner(10)
    d = p.command(10, 1.02)  # the answer to state 10 before the planner's
    assert d.accepted and d.steps == 0 and p.sched.stats['ignored_commands'] == 0
    assert p.answer(10, 1, 1.03) == 2 and p.tick == 12
    assert p.stepped == [0, 0, *range(1, 11)]
    assert p.command(11, 1.04).steps == 1 and p.stepped[-1] == 11


def test_without_wait_for_planner_nothing_waits_and_states_are_not_gated():
    p = PlannedPlant(Scheduler(BridgeParams(), DT))
    for k in range(25):
        assert p.command(k, 1.0 + k * 1e-3).steps == 1
    assert p.tick == 25 and set(p.carried.values()) == {(-1, -1)}


def test_realtime_ignores_wait_for_planner():
    s = Scheduler(BridgeParams(mode='realtime', wait_for_planner=True), DT)
    assert not s.wait_planner and (s.planner_tick, s.planner_references) == (-1, -1)


def test_waiting_for_the_planner_republishes_and_names_a_silent_planner():
    """While the bridge holds the command of a low-rate tick and waits for the planner, it
    re-publishes the state; after watchdog_lockstep_s (0.5 s by default) the planner, not the
    controller, is the silent peer: named, damping, the simulation stepped on the wall clock."""
    p = planned()
    assert p.sched.watchdog_s == 0.5
    p.command(0, 0.0)
    assert p.poll(0.9).silent_peer is None  # armed by the planner's first answer only
    p.answer(0, 1, 0.9)
    for k in range(1, 10):
        p.command(k, 0.9 + k * 1e-3)
    p.sched.published(1.0)
    d = p.command(10, 1.0)
    assert d.accepted and d.steps == 0 and p.sched.blocked_on_planner(10)
    d = p.poll(1.05)
    assert not d.republish and d.silent_peer is None
    d = p.poll(1.11)
    assert d.republish and d.silent_peer is None  # a late planner gets state 0
    p.sched.published(1.11)
    assert p.poll(1.45).silent_peer is None and not p.sched.damping
    d = p.poll(1.52)
    assert d.silent_peer == 'planner' and d.watchdog_s == pytest.approx(0.52)
    assert p.sched.damping and d.steps == 1 and p.tick == 11
    assert p.sched.hung_peer == dict(node='planner', tick=10, silent_s=pytest.approx(0.52))
    assert p.sched.stats['planner_timeouts'] == 1 and p.sched.stats['watchdog_trips'] == 1
    assert p.poll(1.52 + 10.25 * DT).steps == 10 and p.poll(1.6).silent_peer is None
    # the controller answers, the planner is still silent: damping goes on
    k = p.tick
    d = p.command(k, 1.6)
    assert not d.accepted and not d.left_damping and p.sched.damping
    # the planner answers a recent state: the next fresh command ends damping and resyncs
    p.answer(k // N_LOW * N_LOW, 1, 1.61)
    assert p.sched.damping
    d = p.command(p.tick, 1.62)
    assert d.left_damping and not p.sched.damping
    assert p.sched.hung_peer['node'] == 'planner'  # the first silence of the run stays
    # an answer ends the wait, and the command watchdog starts afresh
    p2 = planned()
    p2.command(0, 1.0)
    assert p2.answer(0, 1, 1.4) == 1 and p2.tick == 1 and not p2.sched.blocked_on_planner(1)
    assert p2.poll(1.85).watchdog_s is None
    assert p2.poll(1.91).silent_peer == 'controller'


def test_a_silent_controller_is_named_after_half_a_second_in_lockstep():
    p = plant()
    p.command(0, 1.0)
    assert p.poll(1.49).silent_peer is None and not p.sched.damping
    d = p.poll(1.51)
    assert d.silent_peer == 'controller' and d.watchdog_s == pytest.approx(0.51)
    assert p.sched.damping and p.sched.hung_peer == dict(
        node='controller', tick=1, silent_s=pytest.approx(0.51)
    )
    assert p.poll(1.6).silent_peer is None  # named once, at the trip


def test_a_silent_controller_is_named_in_realtime():
    p = plant(mode='realtime')
    w = BridgeParams().watchdog_realtime_s  # the default: a shorter silence is a deadline miss
    p.command(0, 1.0)
    p.poll(1.0)
    assert p.poll(1.0 + w - 0.01).silent_peer is None
    d = p.poll(1.0 + w + 0.01)
    assert d.silent_peer == 'controller' and p.sched.hung_peer['node'] == 'controller'


def test_longest_wait_is_the_longest_gap_that_did_not_trip():
    p = plant()
    p.command(0, 1.0)
    p.command(1, 1.001)
    p.command(2, 1.301)  # a 0.3 s pause of the controller
    p.command(3, 1.302)
    assert p.sched.longest_wait_s == pytest.approx(0.3) and p.sched.hung_peer is None
    q = planned()
    q.command(0, 1.0)
    q.answer(0, 1, 1.2)  # the planner took 0.2 s
    assert q.sched.longest_wait_s == pytest.approx(0.2)


def test_repeated_planner_answers_are_ignored():
    p = planned()
    p.command(0, 1.0)
    assert p.answer(0, 2, 1.0) == 1
    assert p.answer(0, 2, 1.1) == 0 and p.tick == 1


# --- realtime deadlines ----------------------------------------------------------------------


def rt_plant(**params) -> PlannedPlant:
    return PlannedPlant(Scheduler(BridgeParams(mode='realtime', **params), DT))


def test_realtime_books_every_tick_on_time_or_missed():
    p = rt_plant(watchdog_realtime_s=1.0)
    t0 = 10.0
    p.command(0, t0)
    p.poll(t0)  # tick 0 due at t0, stepped at t0 with command 0: on time
    p.command(1, t0 + 0.2 * DT)
    p.poll(t0 + 1.1 * DT)  # tick 1 due at t0 + dt, command 1 in hand: on time
    # tick 2: the command of state 2 is late; the step applies command 1
    p.poll(t0 + 2.05 * DT)
    p.command(2, t0 + 2.5 * DT)
    p.poll(t0 + 3.1 * DT)  # tick 3 with command 2: tick 3 missed, tick 2 answered late
    books = p.sched.deadlines.record(t0 + 3.2 * DT)
    assert books['on_time_ticks'] == 2 and books['missed_ticks'] == 2
    assert books['deadline_ticks'] == p.tick == 4
    # tick 2's deadline was t0 + 3 dt; command 2 was applied at t0 + 3.1 dt
    # tick 3 is pending (no answer applied yet): lower bound t_end - (t0 + 4 dt) < 0
    assert books['unanswered_ticks'] == 1
    assert books['worst_lateness_ms'] == pytest.approx(1e3 * 0.1 * DT)
    assert books['on_time_fraction'] == pytest.approx(0.5)


def test_realtime_a_step_after_the_next_deadline_is_missed_even_with_its_command():
    p = rt_plant(watchdog_realtime_s=1.0)
    p.command(0, 1.0)
    p.poll(1.0)
    p.command(1, 1.0 + 0.1 * DT)
    # the bridge comes back 3.5 dt late: ticks 1..3 are due; tick 1 has its command but is
    # stepped 2.5 dt after its deadline, ticks 2 and 3 apply command 1
    assert p.poll(1.0 + 4.5 * DT).steps == 4
    books = p.sched.deadlines.record(1.0 + 4.5 * DT)
    assert books['on_time_ticks'] == 1 and books['missed_ticks'] == 4
    assert books['worst_lateness_ms'] == pytest.approx(1e3 * 2.5 * DT)
    assert books['unanswered_ticks'] == 3


def test_realtime_overrun_is_booked_not_hidden():
    p = rt_plant(realtime_max_catchup_ticks=20, watchdog_realtime_s=10.0)
    p.command(0, 1.0)
    d = p.poll(2.0)  # one second behind: 20 ticks, each booked against its own deadline
    assert d.steps == 20 and p.sched.stats['overruns'] == 1
    books = p.sched.deadlines.record(2.0)
    assert books['deadline_ticks'] == 20 and books['on_time_ticks'] == 0
    assert books['worst_lateness_ms'] == pytest.approx(1e3 * (1.0 - DT))  # tick 0's deadline


def test_realtime_damping_ticks_are_missed():
    p = rt_plant(watchdog_realtime_s=0.05)
    p.command(0, 1.0)
    p.poll(1.0)
    d = p.poll(1.06)  # watchdog: damping, the ticks apply no command
    assert p.sched.damping and d.steps >= 1
    books = p.sched.deadlines.record(1.06)
    assert books['on_time_ticks'] == 1 and books['missed_ticks'] == books['deadline_ticks'] - 1
    assert books['missed_ticks'] >= 1


def test_lockstep_keeps_no_deadline_books():
    assert Scheduler(BridgeParams(), DT).deadlines is None
