"""TaskSpaceController: one tick = dynamics, outputs, QP (primary, backup), fallback -> torques.

Paper Sec. IV-B: time-based domain switching from the reference (STAND / SSP / DSP); in DSP,
when the QP fails or the contact flags contradict the domain (early lift-off, delayed impact),
a single-support QP is the backup; when every QP fails, a safe fallback law answers (the
unconstrained minimiser of the same cost, clipped to the torque limits, plus joint damping),
never the last torque. The formulation runs in C++ (`tsc_backend: compiled`, downstep_tsc_core,
the default) or in Python (`tsc_backend: python`, the reference); both build the same QP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time

from cassie_description.constants import ACTUATOR_NAMES, SIDES, SPRING_LEG_JOINTS
from downstep_common.reference_sample import Domain, Leg, ReferenceSample
from downstep_common.state import Observation
import numpy as np

from downstep_controller import tsc
from downstep_controller.blas_threads import limit_blas_threads
from downstep_controller.cassie_dynamics import CassieDynamics
from downstep_controller.compiled_tsc import (
    COM_XY_NONE,
    COM_XY_TARGET,
    COM_XY_ZERO_ACC,
    CompiledFormulation,
)
from downstep_controller.params import ControllerParams
from downstep_controller.qp_solver import (
    STATUS_EXCEPTION,
    DenseQPSolver,
    EmbeddedQPSolver,
    QPResult,
)

_NAN2 = np.full(2, np.nan)


@dataclass
class ControllerStatus:
    """Report of one tick (fields of downstep_msgs/ControllerStatus, plus the time split)."""

    domain: Domain = Domain.STAND  # domain of the QP that answered
    stance_leg: Leg = Leg.LEFT
    qp_status: int = 0  # OSQP status_val of the answering (or last tried) solve
    qp_iterations: int = 0
    qp_solve_time_s: float = 0.0  # OSQP update + solve, all attempts of this tick [s]
    tick_time_s: float = 0.0  # whole controller tick [s]
    t_dynamics_s: float = 0.0  # CassieDynamics.update [s]
    t_assembly_s: float = 0.0  # outputs + formulate, all attempts [s]
    backup_in_use: bool = False
    fallback_in_use: bool = False
    grf_z: np.ndarray = field(default_factory=_NAN2.copy)  # QP GRF L, R [N]
    grf_lower: np.ndarray = field(default_factory=_NAN2.copy)  # band [N]
    grf_upper: np.ndarray = field(default_factory=_NAN2.copy)  # band [N]
    z_com_desired: float = np.nan  # [m]
    z_com_actual: float = np.nan  # [m]
    attempts: int = 0  # QPs tried this tick


_STATUS_TEMPLATE = ControllerStatus().__dict__


def _new_status(stance_leg: Leg, z_com_desired: float) -> ControllerStatus:
    """ControllerStatus(stance_leg=..., z_com_desired=...), built faster than the dataclass
    constructor (fresh arrays)."""
    st = ControllerStatus.__new__(ControllerStatus)
    d = dict(_STATUS_TEMPLATE)
    d['stance_leg'], d['z_com_desired'] = stance_leg, z_com_desired
    d['grf_z'], d['grf_lower'], d['grf_upper'] = _NAN2.copy(), _NAN2.copy(), _NAN2.copy()
    st.__dict__ = d
    return st


@dataclass
class _Plan:
    domain: Domain
    stance: tuple  # stance sides, e.g. ('left',) or ('left', 'right')
    swing: str | None
    backup: bool


def _plan_table() -> dict:
    """(domain, stance leg) -> the plans of `TaskSpaceController._plans`: STAND and SSP a list
    of one, DSP (dsp, keep_old: the delayed impact of the new foot, take_new: the early lift-off
    of the old foot)."""
    out = {}
    for leg in Leg:
        st, other = leg.side, leg.other.side
        both = ('left', 'right')
        out[Domain.STAND, leg] = [_Plan(Domain.STAND, both, None, False)]
        out[Domain.SSP, leg] = [_Plan(Domain.SSP, (st,), other, False)]
        out[Domain.DSP, leg] = (
            _Plan(Domain.DSP, both, None, False),
            _Plan(Domain.SSP, (st,), other, True),
            _Plan(Domain.SSP, (other,), st, True),
        )
    return out


_PLANS = _plan_table()


class TaskSpaceController:
    """The paper's contact-force-embedded TSC (Sec. IV-B) for Cassie, one QP over tau per tick."""

    def __init__(self, params: ControllerParams, model_path: str):
        """`params.tsc_backend` 'compiled' needs the built downstep_tsc_core: a missing or
        mismatched extension raises downstep_tsc_core.CoreUnavailableError (no silent fallback)."""
        limit_blas_threads(1)
        self.params = params
        self.dyn = CassieDynamics(model_path)
        self._compiled = None  # compiled_tsc.CompiledFormulation of self.dyn ('compiled')
        if params.tsc_backend == 'compiled':
            self._compiled = CompiledFormulation(self.dyn, params)
        nu = len(self.dyn.idx.actuated_dof)
        kw = dict(
            max_iter=params.osqp_max_iter,
            eps_abs=params.osqp_eps_abs,
            eps_rel=params.osqp_eps_rel,
            rho=params.osqp_rho,
            polish=params.osqp_polish,
        )
        # one workspace per number of stance feet (fixed dense sparsity each): OSQP's embedded
        # solver compiled into downstep_tsc_core for the compiled backend (the same ADMM as the
        # wheel's, no polishing), the wheel's for the python one
        solver = EmbeddedQPSolver if self._compiled is not None else DenseQPSolver
        self._solvers = {n: solver(nu, nu + tsc.ROWS_PER_FOOT * n, **kw) for n in (1, 2)}
        self._tau_max = self.dyn.idx.torque_limit
        self._tau_min = -self._tau_max
        self._x_warm = np.zeros(nu)  # OSQP warm start: the last solution of a QP [N m]
        # actuator index of each foot motor (ACTUATOR_NAMES order)
        self._foot_actuator = {side: ACTUATOR_NAMES.index(f'{side}-foot') for side in SIDES}
        self._knee_actuator = {side: ACTUATOR_NAMES.index(f'{side}-knee') for side in SIDES}
        # CassieIndices.spring_dof (resolved by name): per side in SIDES order, SPRING_LEG_JOINTS
        springs = self.dyn.idx.spring_dof.reshape(len(SIDES), len(SPRING_LEG_JOINTS))
        shin = SPRING_LEG_JOINTS.index('shin')
        self._shin_dof = {side: int(springs[k, shin]) for k, side in enumerate(SIDES)}
        self._com_world = self.dyn.data.subtree_com[self.dyn.idx.pelvis_body]  # a view [m]
        # knee actuator and shin-spring dof per side, for _spring_damping
        self._knee_shin = {
            side: (self._knee_actuator[side], self._shin_dof[side]) for side in SIDES
        }
        self._damping = np.zeros(nu)  # _spring_damping's torque [N m]
        self._xy_target = None
        self._t_last = None
        self._last_swing = {}  # side -> last swing reference (p, v) from an SSP sample
        self.last_qp: tsc.QPMatrices | None = None
        self._domain_key = None
        self._touchdown_latched = False
        self._old_off_ticks = 0

    # ------------------------------------------------------------------ outputs per domain
    def _outputs(self, plan: _Plan, ref: ReferenceSample) -> tsc.Outputs:
        p, dyn = self.params, self.dyn
        ob = tsc.OutputBuilder()
        tsc.pelvis_outputs(ob, dyn, ref, p)
        xy = self._xy_target if plan.domain == Domain.STAND else None
        tsc.com_outputs(ob, dyn, ref, p, xy, constant_xy_velocity=plan.domain == Domain.DSP)
        if plan.swing is not None:
            tsc.swing_outputs(ob, dyn, self._swing_ref(plan, ref), plan.swing, p)
        return ob.build()

    def _swing_ref(self, plan: _Plan, ref: ReferenceSample) -> ReferenceSample:
        """The swing target: the reference's in its own SSP; in a backup SSP, the last SSP
        target's x, y with the foot pressed onto the expected ground (delayed impact), or the
        foot held where it is (early lift-off of the old stance foot)."""
        if not plan.backup:
            return ref
        last = self._last_swing.get(plan.swing)
        r = ReferenceSample(**{**ref.__dict__})
        if last is None or plan.swing == ref.stance_leg.side:
            r.p_swing = self.dyn.foot_center(plan.swing)
        else:
            r.p_swing = last.copy()
            r.p_swing[2] = ref.ground_height + self.dyn.foot_radius[plan.swing] - 0.01
        r.v_swing = np.zeros(3)
        r.a_swing = np.zeros(3)
        return r

    def _plans(self, obs: Observation, ref: ReferenceSample) -> list:
        del obs  # the contact state is tracked in _update_contacts
        plans = _PLANS[ref.domain, ref.stance_leg]
        if ref.domain != Domain.DSP:
            return plans
        # DSP: weight moves from the stance leg to the other. The new foot's touchdown is
        # latched for the rest of the DSP (contact flags chatter at impact); the old foot counts
        # as lifted only after `liftoff_ticks` ticks without contact.
        dsp, keep_old, take_new = plans
        new_down = self._touchdown_latched
        old_up = self._old_off_ticks >= self.params.liftoff_ticks
        if new_down and not old_up:
            return [dsp, take_new, keep_old]
        if new_down:
            return [take_new, dsp]
        return [keep_old, dsp]

    def _update_contacts(self, obs: Observation, ref: ReferenceSample) -> None:
        key = (ref.domain, ref.stance_leg)
        if key != self._domain_key:
            self._domain_key = key
            self._touchdown_latched = False
            self._old_off_ticks = 0
        if ref.domain == Domain.DSP:
            if obs.contact[int(ref.stance_leg.other)]:
                self._touchdown_latched = True
            old_down = obs.contact[int(ref.stance_leg)]
            self._old_off_ticks = 0 if old_down else self._old_off_ticks + 1

    def _formulate(self, plan: _Plan, ref: ReferenceSample) -> tsc.QPMatrices:
        """The plan's QP, from the Python formulation or the compiled one."""
        p = self.params
        grf_l, grf_r = ref.grf_z.tolist()
        grf = [grf_l if s == 'left' else grf_r for s in plan.stance]
        extra, w_cop = None, p.w_cop
        if plan.domain == Domain.SSP:
            # H-LIP stepping: a (nearly) passive stance ankle, the CoP left free
            extra = {self._foot_actuator[plan.stance[0]]: p.w_stance_ankle}
            w_cop = p.w_cop_ssp
        if self._compiled is None:
            outputs = self._outputs(plan, ref)
            return tsc.formulate(self.dyn, outputs, plan.stance, grf, p, extra, w_cop)
        com_xy, xy = COM_XY_NONE, None
        if plan.domain == Domain.STAND:
            com_xy, xy = COM_XY_TARGET, self._xy_target
        elif plan.domain == Domain.DSP:
            com_xy = COM_XY_ZERO_ACC
        swing_ref = self._swing_ref(plan, ref) if plan.swing is not None else None
        return self._compiled.formulate(
            plan.stance, plan.swing, com_xy, xy, grf, ref, swing_ref, extra, w_cop
        )

    # ------------------------------------------------------------------ tick
    def step(self, obs: Observation, ref: ReferenceSample) -> tuple[np.ndarray, ControllerStatus]:
        """Torques (10, actuator order, N m) and the status for one state tick."""
        t0 = time.perf_counter()
        dyn = self.dyn
        status = _new_status(ref.stance_leg, ref.z_com)
        if self._compiled is None:
            dyn.update(obs.qpos, obs.qvel)
        else:
            self._compiled.update(obs.qpos, obs.qvel)
        t1 = time.perf_counter()
        status.t_dynamics_s = t1 - t0
        dt = 0.0 if self._t_last is None else max(0.0, obs.t_s - self._t_last)
        self._t_last = obs.t_s
        self._update_targets(ref, dt)
        self._update_contacts(obs, ref)

        tau = None
        swing = None  # swing side of the plan that answered
        stance: tuple = ()  # its stance sides
        self.last_qp = None
        for plan in self._plans(obs, ref):
            ta = time.perf_counter()
            try:
                qp = self._formulate(plan, ref)
            except (np.linalg.LinAlgError, ValueError):
                status.t_assembly_s += time.perf_counter() - ta
                status.qp_status = STATUS_EXCEPTION
                continue
            status.t_assembly_s += time.perf_counter() - ta
            self.last_qp = qp
            res: QPResult = self._solvers[len(plan.stance)].solve(
                qp.P, qp.q, qp.A, qp.lb, qp.ub, x_warm=self._x_warm
            )
            status.attempts += 1
            status.qp_status, status.qp_iterations = res.status, res.iterations
            status.qp_solve_time_s += res.solve_time_s
            if res.ok:
                tau = res.x
                self._x_warm = res.x.copy()  # the QP's own solution, without the spring damping
                swing, stance = plan.swing, tuple(plan.stance)
                status.domain, status.backup_in_use = plan.domain, plan.backup
                self._report_grf(status, qp, tau)
                break
        if tau is None:
            tau = self._fallback(obs)
            status.fallback_in_use = True
            status.domain = ref.domain
        else:
            tau = tau + self._spring_damping(obs, swing, stance)
        tau = np.maximum(tau, self._tau_min)  # = np.clip, cheaper
        np.minimum(tau, self._tau_max, out=tau)
        status.z_com_actual = float(self._com_world[2])
        status.tick_time_s = time.perf_counter() - t0
        return tau, status

    def _spring_damping(self, obs: Observation, swing: str | None, stance: tuple) -> np.ndarray:
        """Active damping of the shin springs: tau_knee = kd * shin-spring rate, per leg.

        The QP's model holds the springs rigid (the paper's "rigid model"), so it neither sees nor
        damps their modes; the knee motor drives the link the shin spring hangs on, so a knee
        torque along the spring's rate takes energy out of them (zero with a spring at rest; added
        after the QP). Swing leg (`kd_swing_spring`): the shin/heel mode (about 22 Hz, model
        damping 0.1 N m s/rad) that rings after lift-off and that the swing-foot feedback,
        measured across the springs, pumps without it. Stance legs (`kd_stance_spring`): with
        the spring in series between motor and load, this is the force-rate feedback of a
        series-elastic actuator (tau_s = -k q_s, so the term is -(kd / k) d tau_s / dt);
        without it the body bounces on the springs and the measured GRF overshoots the QP's
        (README, "Spring damping on the knees"). The result is a buffer the next call reuses.
        """
        p = self.params
        out = self._damping
        out.fill(0.0)
        qvel, knee_shin = obs.qvel, self._knee_shin
        for side in stance:
            knee, shin = knee_shin[side]
            out[knee] = p.kd_stance_spring * qvel[shin]
        if swing is not None:
            knee, shin = knee_shin[swing]
            out[knee] = p.kd_swing_spring * qvel[shin]
        return out

    def _update_targets(self, ref: ReferenceSample, dt: float) -> None:
        if ref.domain == Domain.STAND:
            target = np.asarray(ref.xy_com, dtype=float)
            if self._xy_target is None:
                self._xy_target = self.dyn.data.subtree_com[self.dyn.idx.pelvis_body, :2].copy()
            step = target - self._xy_target
            n = np.linalg.norm(step)
            max_step = self.params.stand_com_rate * dt
            if n > max_step:
                step *= max_step / n
            self._xy_target = self._xy_target + step
        else:
            self._xy_target = None
        if ref.domain == Domain.SSP:
            self._last_swing[ref.stance_leg.other.side] = np.array(ref.p_swing, dtype=float)

    def _report_grf(self, status: ControllerStatus, qp: tsc.QPMatrices, tau: np.ndarray) -> None:
        # qp.contact_forces(tau), flat: F_h's contact rows, CONTACT_ROWS_PER_FOOT per stance foot
        F = (qp.f0 + qp.F_tau @ tau).tolist()
        r = qp.n_internal
        grf = [0.0, 0.0]
        lo, hi = status.grf_lower, status.grf_upper
        for (b_lo, b_hi), side in zip(qp.grf_bounds.tolist(), qp.stance_sides, strict=True):
            i = 0 if side == 'left' else 1
            fz = F[r + tsc.F1_Z] + F[r + tsc.F2_Z]
            grf[i] = 0.0 if fz != fz else fz  # NaN: 0
            lo[i], hi[i] = b_lo, b_hi
            r += tsc.CONTACT_ROWS_PER_FOOT
        status.grf_z[:] = grf

    def _fallback(self, obs: Observation) -> np.ndarray:
        """Safe law: unconstrained minimiser of this tick's cost (clipped) plus joint damping.

        Only a cost formulated from this tick's state is used; without one, damping alone.
        """
        dq = obs.qvel[self.dyn.idx.actuated_dof]
        damping = -self.params.fallback_kd * dq
        qp = self.last_qp
        if qp is not None:
            try:
                tau = np.linalg.solve(qp.P, -qp.q)
                if np.all(np.isfinite(tau)):
                    return tau + damping
            except np.linalg.LinAlgError:
                pass
        return damping
