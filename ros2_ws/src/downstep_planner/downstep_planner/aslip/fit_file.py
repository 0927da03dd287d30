"""The aSLIP fit's result on disk: K(L), D and the fitted trajectories of every condition.

One .npz (derived numbers only, small enough to commit; the human data stay outside the tree):
    stiffness_poly (3,)        K(L) = k0 + k1 L + k2 L^2 [N/m]
    damping ()                 D [N s/m]
    mass_kg ()                 the point mass [kg]
    leg_length_range (2,)      [min, max] of the rest length L over the flat-ground fit [m]
    conditions (n,)            condition keys, 'exp00' ... 'unexp100'
    <cond>/t_s (k,)            time from the first VLO [s]
    <cond>/events_s (7,)       the gait events of the fit (human_data.PHASE_EVENTS), within the
                               fit's duration bound of the data's [s]
    <cond>/z_m (k,)            fitted vertical CoM [m]
    <cond>/grf_a_n (k,)        fitted vertical GRF of leg A (stands at the first VLO) [N]
    <cond>/grf_b_n (k,)        fitted vertical GRF of leg B (meets the downstep) [N]
    <cond>/converged ()        the solver reported success
Optional per condition (written by aslip.fit; enough to re-check the collocation, absent in
files written without them):
    <cond>/state (k, 4)        x, z, x', z' of the mass at the nodes [m, m/s]
    <cond>/rest_a (k, 3)       L, L', L'' of leg A's rest length (NaN in the air) [m, m/s, m/s^2]
    <cond>/rest_b (k, 3)       the same for leg B
    <cond>/feet_m (3, 2)       foot points (x, z) of the contacts A1, B, A2 [m]
    <cond>/z_data_m (k,)       the human z at the nodes (same phase fraction) [m]
    <cond>/data_events_s (7,)  the data's events (events_s holds the fitted ones) [s]
    <cond>/cost ()             the optimum of Eq. direct_collocation
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from downstep_planner.aslip.model import AslipParams


@dataclass(frozen=True)
class FittedCondition:
    """The fitted aSLIP trajectory of one human condition."""

    t_s: np.ndarray
    events_s: np.ndarray
    z_m: np.ndarray
    grf_a_n: np.ndarray
    grf_b_n: np.ndarray
    converged: bool
    state: np.ndarray | None = None
    rest_a: np.ndarray | None = None
    rest_b: np.ndarray | None = None
    feet_m: np.ndarray | None = None
    z_data_m: np.ndarray | None = None
    data_events_s: np.ndarray | None = None
    cost: float | None = None


_REQUIRED = ('t_s', 'events_s', 'z_m', 'grf_a_n', 'grf_b_n')
_OPTIONAL = ('state', 'rest_a', 'rest_b', 'feet_m', 'z_data_m', 'data_events_s', 'cost')


@dataclass(frozen=True)
class AslipFit:
    """K(L) and D (as AslipParams), the flat-ground L range, and the fitted conditions."""

    params: AslipParams
    leg_length_range: tuple[float, float]
    conditions: dict[str, FittedCondition]

    def save(self, path: str | Path) -> None:
        arrays = {
            'stiffness_poly': np.asarray(self.params.stiffness_poly, float),
            'damping': np.asarray(self.params.damping, float),
            'mass_kg': np.asarray(self.params.mass_kg, float),
            'leg_length_range': np.asarray(self.leg_length_range, float),
            'conditions': np.asarray(sorted(self.conditions)),
        }
        for key, c in self.conditions.items():
            for name in _REQUIRED:
                arrays[f'{key}/{name}'] = np.asarray(getattr(c, name), float)
            for name in _OPTIONAL:
                if getattr(c, name) is not None:
                    arrays[f'{key}/{name}'] = np.asarray(getattr(c, name), float)
            arrays[f'{key}/converged'] = np.asarray(bool(c.converged))
        np.savez_compressed(Path(path), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> AslipFit:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f'no aSLIP fit at {path} (scripts/fit_aslip.py writes it)')
        with np.load(path) as z:
            try:
                params = AslipParams(
                    stiffness_poly=tuple(float(v) for v in z['stiffness_poly']),
                    damping=float(z['damping']),
                    mass_kg=float(z['mass_kg']),
                )
                conditions = {}
                for key in z['conditions']:
                    fields = {name: z[f'{key}/{name}'] for name in _REQUIRED}
                    for name in _OPTIONAL:
                        if f'{key}/{name}' in z.files:
                            fields[name] = z[f'{key}/{name}']
                    if 'cost' in fields:
                        fields['cost'] = float(fields['cost'])
                    conditions[str(key)] = FittedCondition(
                        converged=bool(z[f'{key}/converged']), **fields
                    )
                lo, hi = (float(v) for v in z['leg_length_range'])
            except KeyError as e:
                raise ValueError(f'{path} is not an aSLIP fit file: missing {e}') from None
        return cls(params=params, leg_length_range=(lo, hi), conditions=conditions)
