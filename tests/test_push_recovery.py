"""Push recovery on flat ground (scripts/bench_push.py, one process, no ROS).

150 N for 0.1 s at 0.6 m/s (the speed peaks at about 1.25 m/s, the size of a downstep's surge)
is recovered because the planner shortens the DSP of saturated steps (t_dsp_saturated_s;
planner README, "Gain schedule", "Saturated steps"); with the rule off (t_dsp_saturated_s =
t_dsp_s) it falls.
About 40 s of wall time.
"""

from pathlib import Path
import subprocess
import sys

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / 'scripts' / 'bench_push.py'


@pytest.mark.slow
def test_recovers_from_a_150_newton_push_at_0_6_mps():
    cmd = [sys.executable, str(SCRIPT), '--speed', '0.6', '--force', '150', '--duration', '12']
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert '[recovered]' in proc.stdout
