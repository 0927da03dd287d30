"""The compiled backend (`tsc_backend: compiled`): the formulation in C++ (downstep_tsc_core).

`CompiledFormulation` computes what `CassieDynamics.update`, `tsc.pelvis_outputs`,
`tsc.com_outputs`, `tsc.swing_outputs` and `tsc.formulate` compute (paper Sec. IV-B: the
outputs, the exact elimination of (qdd, F_h), the cost and the constraints over tau) in two
calls per tick: `update` once per state, `formulate` once per plan. It works on the
CassieDynamics' own MjModel/MjData and writes the point table, rotation Jacobians, J_h,
Jdot_h qd and C into the CassieDynamics' arrays (`CassieDynamics.state_arrays`), so that
Python code reading `dyn` afterwards (the backup plan's swing reference, the status) sees this
tick's state. The index tables are CassieDynamics' (`index_tables`); the C++ side resolves no
names.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from downstep_controller import tsc
from downstep_controller.cassie_dynamics import CassieDynamics
from downstep_controller.params import ControllerParams

SIDE_INDEX = {'left': 0, 'right': 1}
COM_XY_NONE, COM_XY_TARGET, COM_XY_ZERO_ACC = 0, 1, 2  # the plan's horizontal CoM rows

# ControllerParams fields the compiled formulation reads (fixed at construction)
FORMULATION_PARAMS = (
    'kp_pelvis_rot',
    'kd_pelvis_rot',
    'w_pelvis_rot',
    'kp_com_z',
    'kd_com_z',
    'w_com_z',
    'kp_com_xy',
    'kd_com_xy',
    'w_com_xy',
    'kp_swing_pos',
    'kd_swing_pos',
    'w_swing_pos',
    'kp_swing_rot',
    'kd_swing_rot',
    'w_swing_rot',
    'w_dsp_com_acc',
    'w_torque',
    'w_force',
    'mu',
    'fz_min',
    'kd_contact',
    'kp_contact',
    'grf_band_enabled',
    'grf_c',
    'grf_delta_f',
)


class _StanceIndex(dict):
    """Stance sides -> their indices (0 left, 1 right), built once per tuple."""

    def __missing__(self, sides):
        value = self[sides] = [SIDE_INDEX[side] for side in sides]
        return value


class CompiledFormulation:
    """CassieDynamics.update + outputs + tsc.formulate of one CassieDynamics, in C++.

    `core` is the module `downstep_tsc_core.load()` returns (CoreUnavailableError when it is
    missing or was built against another MuJoCo).
    """

    def __init__(self, dyn: CassieDynamics, params: ControllerParams, core=None):
        if core is None:
            import downstep_tsc_core

            core = downstep_tsc_core.load()
        self.dyn, self.params = dyn, params
        p = dataclasses.asdict(params)
        self._core = core.Formulation(
            dyn.model,
            dyn.data,
            dyn.index_tables(),
            {k: p[k] for k in FORMULATION_PARAMS},
            dyn.state_arrays(),
        )
        if (self._core.n_holonomic, self._core.n_internal) != (dyn.n_holonomic, dyn.n_internal):
            raise ValueError(
                f'compiled core has {self._core.n_holonomic} holonomic rows '
                f'({self._core.n_internal} internal), CassieDynamics {dyn.n_holonomic} '
                f'({dyn.n_internal})'
            )
        self._n_internal = dyn.n_internal
        self._xy_none = (0.0, 0.0)
        self._stance_index = _StanceIndex()

    def update(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """The state's terms (CassieDynamics.update and the elimination of both feet)."""
        self._core.update(qpos, qvel)
        self.dyn.state_written()

    def formulate(
        self,
        stance_sides: tuple,
        swing_side: str | None,
        com_xy: int,
        xy_target,
        grf_desired,
        ref,
        swing_ref=None,
        w_tau_extra: dict | None = None,
        w_cop: float | None = None,
    ) -> tsc.QPMatrices:
        """One plan's QP (tsc.formulate's result; `outputs` is None, see `outputs()`).

        com_xy: COM_XY_NONE, COM_XY_TARGET (xy_target [m], STAND) or COM_XY_ZERO_ACC (DSP);
        grf_desired: F^d per stance side [N] (NaN: no band); ref: the ReferenceSample of the
        pelvis and CoM rows; swing_ref: that of the swing rows (default ref);
        w_tau_extra: at most one {actuator index: weight}; w_cop: default params.w_cop.
        """
        p = self.params
        s = ref if swing_ref is None else swing_ref
        values = [
            ref.z_com,
            ref.dz_com,
            ref.ddz_com,
            ref.pelvis_roll,
            ref.pelvis_pitch,
            ref.heading,
            s.swing_foot_pitch,
        ]
        for v in (s.p_swing, s.v_swing, s.a_swing):
            values += v.tolist() if isinstance(v, np.ndarray) else v
        extra_i, extra_w = -1, 0.0
        if w_tau_extra:
            if len(w_tau_extra) != 1:
                raise ValueError(f'one extra torque weight at most, got {w_tau_extra}')
            ((extra_i, extra_w),) = w_tau_extra.items()
        P, q, A, lb, ub, a0, A_tau, f0, F_tau, G, h, bounds = self._core.formulate(
            self._stance_index[stance_sides],
            -1 if swing_side is None else SIDE_INDEX[swing_side],
            com_xy,
            self._xy_none if xy_target is None else (xy_target[0], xy_target[1]),
            grf_desired,
            extra_i,
            extra_w,
            p.w_cop if w_cop is None else w_cop,
            values,
        )
        return tsc.QPMatrices(
            P,
            q,
            A,
            lb,
            ub,
            a0,
            A_tau,
            f0,
            F_tau,
            self._n_internal,
            G,
            h,
            None,
            tuple(stance_sides),
            bounds,
        )

    def outputs(self) -> tsc.Outputs:
        """The stacked outputs of the last formulate (labels empty)."""
        o = self._core.outputs()
        return tsc.Outputs(
            (),
            o['J'],
            o['jdot_qdot'],
            o['y_err'],
            o['dy_err'],
            o['ydd_d'],
            o['kp'],
            o['kd'],
            o['w'],
        )

    def com(self) -> tuple:
        """(p_com, v_com, J_com, Jdot_com qd) of the last update."""
        return self._core.com()
