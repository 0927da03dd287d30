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
