"""Read the human downstep trials (the authors' .mat means or a plain CSV per trial) into Trials.

Data caveats ($DOWNSTEP_SHARED/data/human-downstep/README.md, checked in
test/test_surfaces.py::test_data_caveats):
- `y` is the VERTICAL CoM position, `x` forward, `z` lateral; sampled at 250 Hz.
- The acceleration fields are not measurements (ddy = -9.807 constant): never used here.
- The 7 events of timeEvents.raw: 0 VLO, 1 touchdown on the lowered platform (end SSP1),
  2 lift-off (end DSP1), 3 inferred VLO (not a phase boundary: unused), 4 touchdown on the post
  platform (end SSP2), 5 lift-off (end DSP2), 6 VLO. phase1..3.timeMax(_SSP) confirm 1, 2, 4, 5.
- The vertical frame after the downstep: y is in the lab frame throughout (the platform after the
  lowered section is at the original level, and y returns to its starting value, within 2.5 cm,
  at event 6 for every depth); the downstep depth is therefore NOT to be added.

CSV format (one trial per file, comma separated, a header line, '#' comments allowed):
    t_s, x_com_m, z_com_m[, grf_a_n, grf_b_n][, event columns are not read]
with z_com_m the vertical CoM height above the pre-downstep floor, x forward, t from the VLO
before the downstep; grf_a_n / grf_b_n (optional) the vertical GRF of the leg that stands at the
start (A) and of the leg that meets the downstep (B). Events are given separately (`events_s`
argument or a sidecar line `# events_s: e0, e1, e2, e3, e4, e5, e6`).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np

#: Depths of the measured conditions [m] and their key suffixes in the .mat structs.
DEPTHS_M = (0.0, 0.025, 0.05, 0.075, 0.1)
DEPTH_SUFFIX = {0.0: '00', 0.025: '25', 0.05: '50', 0.075: '75', 0.1: '100'}
KINDS = ('planned', 'unplanned')
_PREFIX = {'planned': 'exp', 'unplanned': 'unexp'}
#: Phase boundaries among the 7 events: SSP1 [0, 1], DSP1 [1, 2], SSP2 [2, 4], DSP2 [4, 5],
#: SSP3 [5, 6].
PHASE_EVENTS = ((0, 1), (1, 2), (2, 4), (4, 5), (5, 6))
PHASE_NAMES = ('SSP1', 'DSP1', 'SSP2', 'DSP2', 'SSP3')


@dataclass(frozen=True)
class Trial:
    """One (mean) trial from VLO before the downstep to VLO after it."""

    kind: str  # 'planned' or 'unplanned'
    depth_m: float  # downstep depth, > 0 down [m]
    t_s: np.ndarray  # time from the first VLO [s]
    x_com_m: np.ndarray  # forward CoM position [m]
    z_com_m: np.ndarray  # vertical CoM position, lab frame [m]
    dz_com_mps: np.ndarray | None  # vertical CoM velocity if given [m/s]
    events_s: np.ndarray  # the 7 gait events [s]
    grf_a_n: np.ndarray | None = None  # measured vertical GRF, leg A (optional) [N]
    grf_b_n: np.ndarray | None = None  # measured vertical GRF, leg B (meets the downstep) [N]

    def phase_bounds(self, i: int) -> tuple[float, float]:
        """(start, end) time of phase i in PHASE_NAMES [s]."""
        a, b = PHASE_EVENTS[i]
        return float(self.events_s[a]), float(self.events_s[b])


def default_data_dir() -> Path:
    """$DOWNSTEP_SHARED/data/human-downstep, else <repo>/../shared/data/human-downstep."""
    shared = os.environ.get('DOWNSTEP_SHARED')
    if shared:
        return Path(shared) / 'data' / 'human-downstep'
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'ros2_ws').is_dir():
            return parent.parent / 'shared' / 'data' / 'human-downstep'
    raise FileNotFoundError(
        'no human data directory: set DOWNSTEP_SHARED (scripts/env.sh sets it; default '
        '<repo>/../shared) or pass the data path'
    )


def _loadmat(path: Path, name: str):
    import scipy.io

    if not path.is_file():
        raise FileNotFoundError(
            f'{path} not found (give the human data folder, or set '
            f'DOWNSTEP_SHARED to the shared folder)'
        )
    return scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)[name]


def load_mat_trials(data_dir: str | Path | None = None) -> dict[tuple[str, float], Trial]:
    """All 10 conditions of humanDataCoM.mat + timeEvents.mat, keyed by (kind, depth_m)."""
    d = Path(data_dir) if data_dir is not None else default_data_dir()
    com = _loadmat(d / 'humanDataCoM.mat', 'humanDataCoM')
    ev = _loadmat(d / 'timeEvents.mat', 'timeEvents')
    out = {}
    for kind in KINDS:
        for h in DEPTHS_M:
            key = _PREFIX[kind] + DEPTH_SUFFIX[h]
            c, e = getattr(com, key), getattr(ev, key)
            events = np.asarray(e.raw, dtype=float)
            if events.shape != (7,):
                raise ValueError(f'{key}: expected 7 events, got {events.shape}')
            out[(kind, h)] = Trial(
                kind=kind,
                depth_m=h,
                t_s=np.asarray(c.t, dtype=float),
                x_com_m=np.asarray(c.x, dtype=float),
                z_com_m=np.asarray(c.y, dtype=float),
                dz_com_mps=np.asarray(c.dy, dtype=float),
                events_s=events,
            )
    return out


def load_csv_trial(path: str | Path, kind: str, depth_m: float, events_s=None) -> Trial:
    """One trial from a CSV file (format in the module docstring)."""
    path = Path(path)
    events = events_s
    header, rows = None, []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith('# events_s:') and events is None:
                events = [float(v) for v in line.split(':', 1)[1].split(',')]
            if not line or line.startswith('#'):
                continue
            if header is None:
                header = [c.strip() for c in line.split(',')]
            else:
                rows.append([float(v) for v in line.split(',')])
    names = tuple(header or ())
    for col in ('t_s', 'x_com_m', 'z_com_m'):
        if col not in names:
            raise ValueError(
                f'{path}: missing column {col!r}; columns are {names}; need t_s, '
                f'x_com_m, z_com_m and optionally grf_a_n, grf_b_n'
            )
    table = np.array(rows, dtype=float).reshape(-1, len(names))
    data = {n: table[:, i] for i, n in enumerate(names)}
    if events is None:
        raise ValueError(f'{path}: no events (give events_s or a "# events_s: ..." line)')
    events = np.asarray(events, dtype=float)
    if events.shape != (7,) or np.any(np.diff(events) < 0):
        raise ValueError(f'{path}: need 7 non-decreasing event times, got {events}')
    if kind not in KINDS:
        raise ValueError(f'kind must be one of {KINDS}, got {kind!r}')
    grf_a = np.asarray(data['grf_a_n'], float) if 'grf_a_n' in names else None
    grf_b = np.asarray(data['grf_b_n'], float) if 'grf_b_n' in names else None
    return Trial(
        kind=kind,
        depth_m=float(depth_m),
        t_s=np.asarray(data['t_s'], float),
        x_com_m=np.asarray(data['x_com_m'], float),
        z_com_m=np.asarray(data['z_com_m'], float),
        dz_com_mps=None,
        events_s=events,
        grf_a_n=grf_a,
        grf_b_n=grf_b,
    )


def write_csv_trial(trial: Trial, path: str | Path) -> None:
    """Write a Trial in the CSV format that `load_csv_trial` reads."""
    cols = [trial.t_s, trial.x_com_m, trial.z_com_m]
    header = 't_s,x_com_m,z_com_m'
    if trial.grf_a_n is not None and trial.grf_b_n is not None:
        cols += [trial.grf_a_n, trial.grf_b_n]
        header += ',grf_a_n,grf_b_n'
    ev = ', '.join(f'{e:.6f}' for e in trial.events_s)
    with open(path, 'w') as f:
        f.write(f'# {trial.kind} downstep, depth {trial.depth_m} m\n# events_s: {ev}\n')
        f.write(header + '\n')
        np.savetxt(f, np.column_stack(cols), delimiter=',', fmt='%.6f')


def load_step_lengths(data_dir: str | Path | None = None) -> dict[tuple[str, float], np.ndarray]:
    """Mean step lengths (4 per condition) from Lstep_struct.mat [m] (no unplanned 0 cm)."""
    d = Path(data_dir) if data_dir is not None else default_data_dir()
    L = _loadmat(d / 'Lstep_struct.mat', 'Lstep_struct')
    out = {}
    for kind in KINDS:
        for h in DEPTHS_M:
            key = _PREFIX[kind] + DEPTH_SUFFIX[h]
            if hasattr(L, key):
                out[(kind, h)] = np.asarray(getattr(L, key).steps_mean, dtype=float)
    return out
