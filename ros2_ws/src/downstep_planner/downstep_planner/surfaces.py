"""C1 surfaces z_com^d(t, h) and F^d(t, h) from the human trials (Sec. II-B, Fig. 3), and Cassie's.

Layout: for kind in (planned, unplanned), phase i in (SSP1, DSP1, SSP2, DSP2, SSP3) (from the
VLO before the downstep to the VLO after it, human_data.PHASE_EVENTS), depth node h_j in
(0, 2.5, 5, 7.5, 10) cm and a uniform grid of phase coordinates phi_n in [0, 1], we store the
values and TIME derivatives of z_com, F_A (leg standing at the first VLO) and F_B (leg meeting
the downstep), sampled from one smoothing spline per trial (grf.py), and the phase durations
T_i(h_j). The per-leg forces (`leg_forces`) are either 'smoothstep', F = m (g + z'') split by
grf.leg_split, or 'per_leg', the forces the trials carry (the aSLIP fit's, Sec. II-C:
grf.trials_with_fitted_grf; data/surfaces_aslip.npz) as grf.per_leg_sampler splines: zero in
the air, value and rate 0 at every touchdown and lift-off (F_sw(t0) = 0, F_st(t_f) = 0).

Evaluation at (phase i, phi, h):
- in phi: cubic Hermite through the knots with slopes dX/dphi = (dX/dt) T_i(h)  (C1 in phi);
  since neighbouring phases share the boundary sample (value and time derivative) of the same
  spline, the surfaces are C1 in time across SSP/DSP boundaries;
- in h: cubic Hermite across the depth nodes with Catmull-Rom slopes (one-sided at the ends),
  C1 in h and exact at the measured depths. Beyond 10 cm: linear extrapolation with the end
  slope (C1 at 10 cm) up to `h_extrapolate_m` (default 12.5 cm), clamped beyond that, with a
  warning (once per depth bucket); h < 0 is clamped to 0.

CassieSurfaces applies the human-to-Cassie scaling (scaling.CassieScaling): time t_C = kappa t_H,
height offsets sigma (z_H - z_H(VLO)), forces (m_C / m_H) F_H.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import warnings

import numpy as np

from downstep_planner.grf import smoothing_spline, total_vertical_grf, trial_grf_sampler
from downstep_planner.human_data import DEPTHS_M, KINDS, PHASE_NAMES, Trial
from downstep_planner.scaling import CassieScaling, human_gait

CHANNELS = ('z', 'fa', 'fb')  # value arrays; derivatives are d<name>


def _h_weights(h: float, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights w, dw/dh with X(h) = w @ X_nodes: C1 Hermite with Catmull-Rom slopes."""
    n = len(nodes)
    w = np.zeros(n)
    dw = np.zeros(n)

    def slope_w(j):  # weights of the slope at node j
        s = np.zeros(n)
        if j == 0:
            s[0], s[1] = -1.0, 1.0
            return s / (nodes[1] - nodes[0])
        if j == n - 1:
            s[n - 2], s[n - 1] = -1.0, 1.0
            return s / (nodes[n - 1] - nodes[n - 2])
        s[j - 1], s[j + 1] = -1.0, 1.0
        return s / (nodes[j + 1] - nodes[j - 1])

    if h >= nodes[-1]:  # linear extrapolation with the end slope
        sw = slope_w(n - 1)
        w[n - 1] = 1.0
        w += sw * (h - nodes[-1])
        return w, sw
    j = int(np.searchsorted(nodes, h, side='right') - 1)
    j = min(max(j, 0), n - 2)
    dh = nodes[j + 1] - nodes[j]
    u = (h - nodes[j]) / dh
    h00, h10, h01, h11 = (
        2 * u**3 - 3 * u**2 + 1,
        u**3 - 2 * u**2 + u,
        -2 * u**3 + 3 * u**2,
        u**3 - u**2,
    )
    d00, d10, d01, d11 = (
        (6 * u**2 - 6 * u) / dh,
        3 * u**2 - 4 * u + 1,
        (-6 * u**2 + 6 * u) / dh,
        3 * u**2 - 2 * u,
    )
    s0, s1 = slope_w(j), slope_w(j + 1)
    w[j] += h00
    w[j + 1] += h01
    w += (h10 * s0 + h11 * s1) * dh
    dw[j] += d00
    dw[j + 1] += d01
    dw += d10 * s0 + d11 * s1
    return w, dw


@dataclass
class HumanSurfaces:
    """The fitted human surfaces (arrays indexed [kind, phase, depth, phi])."""

    depths_m: np.ndarray  # (H,) [m]
    phi: np.ndarray  # (N,) phase coordinate knots [-]
    durations_s: np.ndarray  # (2, 5, H) phase durations [s]
    z: np.ndarray  # (2, 5, H, N) vertical CoM [m]
    dz: np.ndarray  # its time derivative [m/s]
    fa: np.ndarray  # vertical GRF, leg A [N]
    dfa: np.ndarray  # [N/s]
    fb: np.ndarray  # vertical GRF, leg B [N]
    dfb: np.ndarray  # [N/s]
    mass_kg: float  # human mass used for F = m (g + z'') [kg]
    leg_mean_m: float = math.nan  # Lbar_H of the level trial (scaling.py) [m]
    leg_vlo_m: float = math.nan  # L_s,H, CoM height at VLO of the level trial [m]
    h_extrapolate_m: float = 0.125  # linear extrapolation above the deepest node up to this [m]
    leg_forces: str = 'smoothstep'  # 'smoothstep' (grf.leg_split) or 'per_leg' (the trials')
    # 'per_leg' only: the whole-body F = m (g + z'') of the CoM spline and its rate, which a
    # 'smoothstep' file holds as fa + fb (the 'relative' embedding's total, consistent with z)
    fz: np.ndarray | None = None  # [N]
    dfz: np.ndarray | None = None  # [N/s]

    def __post_init__(self) -> None:
        self._warned: set[int] = set()
        self._wcache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _weights(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Cached depth weights (the planner asks for the same few depths many times)."""
        w = self._wcache.get(h)
        if w is None:
            if len(self._wcache) > 256:
                self._wcache.clear()
            w = self._wcache[h] = _h_weights(h, self.depths_m)
        return w

    # ---- I/O -------------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            depths_m=self.depths_m,
            phi=self.phi,
            durations_s=self.durations_s,
            z=self.z,
            dz=self.dz,
            fa=self.fa,
            dfa=self.dfa,
            fb=self.fb,
            dfb=self.dfb,
            mass_kg=self.mass_kg,
            leg_mean_m=self.leg_mean_m,
            leg_vlo_m=self.leg_vlo_m,
            leg_forces=np.array(self.leg_forces),
            **({} if self.fz is None else {'fz': self.fz, 'dfz': self.dfz}),
            kinds=np.array(KINDS),
            phases=np.array(PHASE_NAMES),
        )

    @classmethod
    def load(cls, path: str | Path) -> HumanSurfaces:
        if not Path(path).is_file():
            raise FileNotFoundError(
                f'no surfaces file at {path} (scripts/fit_surfaces.py writes data/surfaces.npz, '
                'and data/surfaces_aslip.npz with --aslip-fit)'
            )
        d = np.load(path)
        return cls(
            depths_m=d['depths_m'],
            phi=d['phi'],
            durations_s=d['durations_s'],
            z=d['z'],
            dz=d['dz'],
            fa=d['fa'],
            dfa=d['dfa'],
            fb=d['fb'],
            dfb=d['dfb'],
            mass_kg=float(d['mass_kg']),
            leg_mean_m=float(d['leg_mean_m']),
            leg_vlo_m=float(d['leg_vlo_m']),
            leg_forces=str(d['leg_forces']) if 'leg_forces' in d else 'smoothstep',
            fz=d['fz'] if 'fz' in d else None,
            dfz=d['dfz'] if 'dfz' in d else None,
        )

    # ---- evaluation ------------------------------------------------------------------------

    def effective_depth(self, h_m: float) -> float:
        """h clamped to [0, h_extrapolate_m]; warns once when beyond the measured range."""
        top = float(self.depths_m[-1])
        if h_m > top + 1e-9:
            bucket = int(h_m * 100)
            if bucket not in self._warned:
                self._warned.add(bucket)
                how = (
                    'extrapolated linearly'
                    if h_m <= self.h_extrapolate_m
                    else f'clamped to {self.h_extrapolate_m:.3f} m'
                )
                warnings.warn(
                    f'downstep depth {h_m:.3f} m is beyond the measured '
                    f'{top:.3f} m: surfaces {how}',
                    stacklevel=3,
                )
        return float(min(max(h_m, 0.0), self.h_extrapolate_m))

    def duration(self, kind: int, phase: int, h_m: float) -> float:
        """T_i(h) [s]."""
        w, _ = self._weights(self.effective_depth(h_m))
        return float(w @ self.durations_s[kind, phase])

    def sample(self, kind: int, phase: int, phi: float, h_m: float) -> dict[str, float]:
        """Values and time derivatives of z, fa, fb at (phase, phi, h); phi clipped to [0, 1]."""
        h = self.effective_depth(h_m)
        w, _ = self._weights(h)
        T = float(w @ self.durations_s[kind, phase])
        phi = min(max(phi, 0.0), 1.0)
        N = len(self.phi)
        n = min(int(phi * (N - 1)), N - 2)
        dphi = self.phi[n + 1] - self.phi[n]
        u = (phi - self.phi[n]) / dphi
        b = (
            2 * u**3 - 3 * u**2 + 1,
            (u**3 - 2 * u**2 + u) * dphi,
            -2 * u**3 + 3 * u**2,
            (u**3 - u**2) * dphi,
        )
        d = (
            (6 * u**2 - 6 * u) / dphi,
            3 * u**2 - 4 * u + 1,
            (-6 * u**2 + 6 * u) / dphi,
            3 * u**2 - 2 * u,
        )
        out = {}
        for name in CHANNELS if self.fz is None else (*CHANNELS, 'fz'):
            V = getattr(self, name)[kind, phase][:, n : n + 2].T @ w  # (2,) values at the knots
            D = getattr(self, 'd' + name)[kind, phase][:, n : n + 2].T @ w * T  # d/dphi
            val = b[0] * V[0] + b[1] * D[0] + b[2] * V[1] + b[3] * D[1]
            dval = d[0] * V[0] + d[1] * D[0] + d[2] * V[1] + d[3] * D[1]
            out[name] = float(val)
            out['d' + name] = float(dval / T)
        return out

    def locate(self, kind: int, t_since_vlo_s: float, h_m: float) -> tuple[int, float]:
        """(phase, phi) of a time since the first VLO (held at the end of SSP3)."""
        t = max(0.0, t_since_vlo_s)
        for i in range(5):
            T = self.duration(kind, i, h_m)
            if t < T or i == 4:
                return i, min(1.0, t / T)
            t -= T
        raise AssertionError('unreachable')

    def at_time(self, kind: int, t_since_vlo_s: float, h_m: float) -> dict[str, float]:
        i, phi = self.locate(kind, t_since_vlo_s, h_m)
        return self.sample(kind, i, phi, h_m)


def fit_surfaces(
    trials: dict[tuple[str, float], Trial],
    mass_kg: float,
    n_phi: int = 21,
    lam: float | None = 1e-6,
    g_mps2: float = 9.81,
) -> HumanSurfaces:
    """Sample each trial's smoothing spline and per-leg GRFs on the phase grid: the forces the
    trials carry (all of them: leg_forces 'per_leg') or F = m (g + z'') split by the
    smoothstep (none: 'smoothstep'); a mix is refused."""
    carry = {key: tr.grf_a_n is not None and tr.grf_b_n is not None for key, tr in trials.items()}
    if len(set(carry.values())) > 1:
        raise ValueError(
            'some trials carry per-leg GRFs and some do not: '
            f'{sorted(k for k, v in carry.items() if v)} do'
        )
    depths = np.array(DEPTHS_M)
    phi = np.linspace(0.0, 1.0, n_phi)
    H = len(depths)
    shape = (2, 5, H, n_phi)
    per_leg = all(carry.values())
    names = ('z', 'dz', 'fa', 'dfa', 'fb', 'dfb') + (('fz', 'dfz') if per_leg else ())
    arrs = {k: np.zeros(shape) for k in names}
    durations = np.zeros((2, 5, H))
    for ki, kind in enumerate(KINDS):
        for hi, h in enumerate(depths):
            tr = trials[(kind, float(h))]
            grf_at = trial_grf_sampler(tr, mass_kg, g_mps2, lam)
            sp = smoothing_spline(tr.t_s, tr.z_com_m, lam)
            for i in range(5):
                t0, t1 = tr.phase_bounds(i)
                durations[ki, i, hi] = t1 - t0
                ts = t0 + phi * (t1 - t0)
                arrs['z'][ki, i, hi] = sp(ts)
                arrs['dz'][ki, i, hi] = sp.derivative(1)(ts)
                FA, dFA, FB, dFB = grf_at(ts, phase=i)
                arrs['fa'][ki, i, hi], arrs['dfa'][ki, i, hi] = FA, dFA
                arrs['fb'][ki, i, hi], arrs['dfb'][ki, i, hi] = FB, dFB
                if per_leg:
                    F, dF = total_vertical_grf(sp, ts, mass_kg, g_mps2)
                    arrs['fz'][ki, i, hi], arrs['dfz'][ki, i, hi] = F, dF
    hg = human_gait(trials[('planned', 0.0)])
    return HumanSurfaces(
        depths_m=depths,
        phi=phi,
        durations_s=durations,
        mass_kg=mass_kg,
        leg_mean_m=hg.leg_mean_m,
        leg_vlo_m=hg.leg_vlo_m,
        leg_forces='per_leg' if per_leg else 'smoothstep',
        **arrs,
    )


def downstep_leg_peaks(hs: HumanSurfaces, kind: int, h_m: float, n: int = 200) -> dict:
    """Peaks of F_B, the force of the leg that meets the downstep, on the surfaces at depth h
    [N, human scale; x mu for Cassie, Eq. grf_scaling]: over DSP1 (the touchdown on the lowered
    ground, both legs in contact) and over the weight acceptance (DSP1 and the first half of
    SSP2), and where in DSP1 the first lies (phase coordinate)."""
    phi = np.linspace(0.0, 1.0, n)
    dsp1 = np.array([hs.sample(kind, 1, f, h_m)['fb'] for f in phi])
    ssp2 = np.array([hs.sample(kind, 2, f, h_m)['fb'] for f in phi[: n // 2]])
    return {
        'dsp1_max_n': float(dsp1.max()),
        'dsp1_argmax_phi': float(phi[int(np.argmax(dsp1))]),
        'acceptance_max_n': float(max(dsp1.max(), ssp2.max())),
    }


class CassieSurfaces:
    """Human surfaces scaled to Cassie by scaling.CassieScaling: t_C = kappa t_H (paper Eq.
    step_time_scaling), dz = sigma (z_H - z_H,VLO) (the leg-length equation), F = mu F_H (paper
    Eq. grf_scaling)."""

    def __init__(self, human: HumanSurfaces, scaling: CassieScaling) -> None:
        self.human, self.scaling = human, scaling
        self.kappa, self.sigma, self.mu = scaling.kappa, scaling.sigma, scaling.mu

    @classmethod
    def for_cassie(
        cls, human: HumanSurfaces, z_vlo_c_m: float, mass_c_kg: float
    ) -> CassieSurfaces:
        """Scaling with Lbar_C chosen so that Cassie's VLO CoM height is z_vlo_c_m."""
        return cls(
            human, CassieScaling.from_vlo_height(human, z_vlo_c_m, mass_c_kg, human.mass_kg)
        )

    def duration(self, kind: int, phase: int, h_m: float) -> float:
        """Cassie duration of phase i at depth h [s]."""
        return self.kappa * self.human.duration(kind, phase, h_m)

    def sample_phase(
        self, kind: int, phase: int, phi: float, h_m: float, t_phase_c_s: float | None = None
    ) -> dict[str, float]:
        """Cassie values at (phase, phi, h) with rates for a Cassie phase duration t_phase_c_s
        (default kappa T_H): dz_offset (from the VLO height) [m], its rate [m/s], fa, fb [N] and
        their rates [N/s]."""
        hs = self.human
        raw = hs.sample(kind, phase, phi, h_m)
        T_h = hs.duration(kind, phase, h_m)
        T_c = self.kappa * T_h if t_phase_c_s is None else t_phase_c_s
        r = T_h / T_c  # d/dt_C = (d/dt_H) T_H / T_C
        z_vlo = float(hs.z[kind, 0, :, 0] @ hs._weights(hs.effective_depth(h_m))[0])
        s, m = self.sigma, self.mu
        out = {
            'dz_offset': s * (raw['z'] - z_vlo),
            'ddz_offset': s * raw['dz'] * r,
            'fa': m * raw['fa'],
            'dfa': m * raw['dfa'] * r,
            'fb': m * raw['fb'],
            'dfb': m * raw['dfb'] * r,
        }
        if 'fz' in raw:  # m (g + z'') of the CoM ('per_leg' files), Eq. grf_scaling
            out['fz'], out['dfz'] = m * raw['fz'], m * raw['dfz'] * r
        return out

    def sample_time(self, kind: int, t_since_vlo_s: float, h_m: float) -> dict[str, float]:
        """Cassie values at a time since the first VLO with the scaled human timing."""
        i, phi = self.human.locate(kind, t_since_vlo_s / self.kappa, h_m)
        return self.sample_phase(kind, i, phi, h_m)

    def phase_durations(self, kind: int, h_m: float) -> np.ndarray:
        """Cassie durations of the 5 phases [s]."""
        return np.array([self.duration(kind, i, h_m) for i in range(5)])


def kind_index(planned: bool) -> int:
    return 0 if planned else 1


#: The package's surfaces file of each planner `grf_split` and the leg forces it must hold.
SURFACES_FILES = {'smoothstep': 'surfaces.npz', 'aslip': 'surfaces_aslip.npz'}
LEG_FORCES = {'smoothstep': 'smoothstep', 'aslip': 'per_leg'}


def default_surfaces_path(grf_split: str = 'smoothstep') -> Path:
    """The package's surfaces file of a `grf_split` (data/surfaces.npz: 'smoothstep',
    data/surfaces_aslip.npz: 'aslip'; source tree, else the installed share folder)."""
    if grf_split not in SURFACES_FILES:
        raise ValueError(f'grf_split must be one of {sorted(SURFACES_FILES)}, got {grf_split!r}')
    name = SURFACES_FILES[grf_split]
    src = Path(__file__).resolve().parents[1] / 'data' / name
    if src.is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('downstep_planner')) / 'data' / name
    except Exception:  # not installed: report the source path
        return src
