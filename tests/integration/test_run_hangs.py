"""A node that stops answering (SIGSTOP) mid-run: the bridge names it and holds the robot, the
run ends with exit 4.

Claims, for the controller and the planner of a standing run (lockstep, wait_for_planner):
- the bridge's watchdog names the silent node in its log and in its statistics (`hung_peer`)
  within watchdog_lockstep_s (0.5 s) of wall time of the SIGSTOP (plus the wait for the next
  low-rate tick, for the planner);
- the run ends with exit 4, the node named on stderr, in the one-line summary
  (`[STALLED: <node> silent]`) and in the summary JSON (`outcome` stalled, `hung_node`);
- the robot, released and standing on the controller, did not fall (the bridge's safe mode:
  damping, the pelvis held where it was).
"""

from __future__ import annotations

import json
import os
import signal
import time

from downstep_tools.gait import FALL_HEIGHT_M
from downstep_tools.testing import finish_run, pid_of, start_standing_run, wait_for_log
import pytest

pytestmark = [pytest.mark.ros]

SILENCE_S = 0.5  # the bridge's watchdog_lockstep_s [s wall]
SLACK_S = 0.1  # the bridge's 10 ms poll, and for the planner the wait for a low-rate tick [s]


@pytest.mark.parametrize('node', ['controller', 'planner'])
def test_a_hung_node_is_named_within_half_a_second_and_the_run_ends_with_4(
    node, ros_env, ros_domain, tmp_path
):
    bag = tmp_path.resolve() / f'{node}-hung.mcap'
    logs = bag.parent / f'{node}-hung-logs'
    proc = start_standing_run(ros_env, ros_domain, bag)
    pid = None
    try:
        wait_for_log(logs / 'controller.log', 'first reference', proc, 120.0)
        wait_for_log(logs / 'bridge.log', 'pelvis released', proc, 120.0)
        time.sleep(1.0)  # the controller stands the robot on its own
        pid = pid_of(f'{node}_node', logs / 'ros')
        t_stop = time.time()
        os.kill(pid, signal.SIGSTOP)
        rc, out, err = finish_run(proc)
    finally:
        if pid is not None:
            try:
                os.kill(pid, signal.SIGCONT)
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            proc.kill()
    report = f'rc {rc}\n{out}\n{err}'
    assert rc == 4, report
    assert f'run_downstep: {node} silent for' in err, report
    assert f'[STALLED: {node} silent]' in out, report
    assert f'watchdog: {node} silent for' in (logs / 'bridge.log').read_text(), report
    summary = json.loads(bag.with_suffix('.json').read_text())
    assert summary['outcome'] == 'stalled' and summary['hung_node'] == node, summary
    assert summary['exit_code'] == 4 and summary['dead_nodes'] == []
    hung = summary['bridge']['hung_peer']
    assert hung['node'] == node and hung['silent_s'] < SILENCE_S + 0.02, hung
    detected_after_s = hung['detected_unix_s'] - t_stop
    print(f'{node}: named {detected_after_s:.3f} s after the SIGSTOP; {hung}')
    assert 0.0 < detected_after_s < SILENCE_S + SLACK_S, hung
    assert not summary['fell'], summary
    assert summary['pelvis_height_end_m'] > FALL_HEIGHT_M, summary
