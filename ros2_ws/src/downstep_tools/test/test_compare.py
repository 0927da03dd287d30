"""downstep_tools.compare without bags: the table's pairing and the refusal of bad input.

The figure from real bags is checked in tests/integration/test_downsteps.py
(`test_comparison_figure_from_the_bags`).
"""

import math

from downstep_tools import compare as compare_downsteps
import numpy as np


def record(kind, depth, impact, loading=600.0, lowered=0.01):
    t = np.linspace(-1.0, 1.0, 401)
    return {
        'bag': f'{kind}_{depth}.mcap',
        'kind': kind,
        'depth_m': depth,
        'impact_n': impact,
        'loading_n': loading,
        'com_lowered_m': lowered,
        'pelvis_drop_m': depth,
        'series': {
            't_f': t,
            'fz': np.clip(400 * t, 0, None),
            't': t,
            'dz_com': -lowered * (t > -0.3),
        },
    }


def test_table_pairs_the_kinds_per_depth_and_takes_medians():
    recs = [
        record('planned', 0.1, 150.0),
        record('planned', 0.1, 170.0),
        record('planned', 0.1, 400.0),
        record('unplanned', 0.1, 300.0),
        record('unplanned', 0.05, 250.0),
    ]
    rows = compare_downsteps.table(recs)
    assert [r['depth_m'] for r in rows] == [0.05, 0.1]
    assert rows[1]['planned_impact_n'] == 170.0 and rows[1]['planned_runs'] == 3
    assert rows[1]['unplanned_impact_n'] == 300.0
    assert math.isnan(rows[0]['planned_impact_n']) and rows[0]['planned_runs'] == 0


def test_figure_is_written(tmp_path):
    recs = [record('planned', 0.1, 150.0, lowered=0.08), record('unplanned', 0.1, 300.0)]
    path = compare_downsteps.plot(recs, compare_downsteps.table(recs), tmp_path / 'c.png')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_missing_bag_is_refused(tmp_path, capsys):
    assert compare_downsteps.main([str(tmp_path / 'missing.mcap')]) == 2
    assert 'no such file' in capsys.readouterr().err
