"""A second, plain MuJoCo loop: MuJoCo step <- TaskSpaceController(observation, reference).

Its simulator keeps its own held start (keyframe `home`, pelvis held by a soft PD wrench
through xfrc_applied until `HoldParams.release_s`, torques = gear * ctrl) and hands the
controller only what downstep_msgs/CassieState carries (`Observation`). The closed-loop tests
and the TSC and push benches run on it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from cassie_description.constants import HOME_KEYFRAME, CassieIndices
from downstep_common.reference_sample import ReferenceSample
from downstep_common.state import Observation
from downstep_controller.controller import ControllerStatus, TaskSpaceController
import mujoco
import numpy as np


@dataclass(frozen=True)
class HoldParams:
    """Start-up hold of the pelvis (what the bridge's MODE_HELD does)."""

    release_s: float = 0.7  # sim time of the release [s]
    kp_lin: float = 5000.0  # [N/m]
    kd_lin: float = 300.0  # [N s/m]
    kp_rot: float = 500.0  # [N m/rad]
    kd_rot: float = 30.0  # [N m s/rad]


class CassieSim:
    """MuJoCo Cassie with reset / observation / step(torque); the pelvis held until release."""

    def __init__(self, model_path: str, hold: HoldParams | None = None):
        self.model = mujoco.MjModel.from_xml_path(str(model_path))
        self.data = mujoco.MjData(self.model)
        self.idx = CassieIndices.from_model(self.model)
        self.hold = hold or HoldParams()
        self._foot_geoms = np.array([self.idx.foot_geom['left'], self.idx.foot_geom['right']])
        self._foot_geom_ids = [int(g) for g in self._foot_geoms]
        self.reset()

    def reset(self) -> None:
        m, d = self.model, self.data
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, HOME_KEYFRAME)
        mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_forward(m, d)
        self.p_hold = d.xpos[self.idx.pelvis_body].copy()
        self.R_hold = d.xmat[self.idx.pelvis_body].reshape(3, 3).copy()
        self.tick = 0

    @property
    def held(self) -> bool:
        return self.data.time < self.hold.release_s

    def contact_flags(self) -> np.ndarray:
        d = self.data
        if not d.ncon:
            return np.zeros(2, dtype=bool)
        touching = set(d.contact.geom[: d.ncon].ravel().tolist())
        return np.array([g in touching for g in self._foot_geom_ids])

    def observation(self) -> Observation:
        d = self.data
        pelvis = self.idx.pelvis_body
        mujoco.mj_subtreeVel(self.model, d)
        feet = [d.geom_xpos[g].copy() for g in self._foot_geoms]
        return Observation(
            t_s=float(d.time),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
            p_com_in_world=d.subtree_com[pelvis].copy(),
            v_com_in_world=d.subtree_linvel[pelvis].copy(),
            p_left_foot_in_world=feet[0],
            p_right_foot_in_world=feet[1],
            contact=self.contact_flags(),
            tick=self.tick,
        )

    def _hold_wrench(self) -> np.ndarray:
        d, h = self.data, self.hold
        b = self.idx.pelvis_body
        v = d.qvel[self.idx.free_dof[:3]]
        R = d.xmat[b].reshape(3, 3)
        w = R @ d.qvel[self.idx.free_dof[3:]]  # free-joint angular velocity is in the body frame
        E = R @ self.R_hold.T
        e = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        f = h.kp_lin * (self.p_hold - d.xpos[b]) - h.kd_lin * v
        t = -h.kp_rot * e - h.kd_rot * w
        return np.concatenate([f, t])

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques (actuator order, N m) for one timestep."""
        d = self.data
        d.ctrl[self.idx.actuator_ids] = np.asarray(tau) / self.idx.gear
        d.xfrc_applied[self.idx.pelvis_body] = self._hold_wrench() if self.held else 0.0
        mujoco.mj_step(self.model, d)
        self.tick += 1


@dataclass
class RunLog:
    """Per-tick records of a closed-loop run (simulated data, not the controller's belief)."""

    t_s: list = field(default_factory=list)
    pelvis_pos: list = field(default_factory=list)  # [m]
    pelvis_rpy: list = field(default_factory=list)  # [rad]
    com: list = field(default_factory=list)  # [m]
    com_vel: list = field(default_factory=list)  # [m/s]
    contact: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    status: list = field(default_factory=list)
    ref_domain: list = field(default_factory=list)
    fell: bool = False
    t_fall_s: float = np.nan

    def arrays(self) -> dict:
        return {
            k: np.asarray(v)
            for k, v in self.__dict__.items()
            if isinstance(v, list) and k != 'status'
        }


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def run(
    sim: CassieSim,
    controller: TaskSpaceController,
    reference: Callable[[Observation], ReferenceSample],
    duration_s: float,
    fall_height_m: float = 0.6,
    keep_status: bool = True,
    on_tick: Callable[[Observation, ReferenceSample, np.ndarray, ControllerStatus], None]
    | None = None,
) -> RunLog:
    """Run the lockstep loop for duration_s of sim time; stop early when the pelvis falls."""
    log = RunLog()
    n = int(round(duration_s / sim.model.opt.timestep))
    idx = sim.idx
    for _ in range(n):
        obs = sim.observation()
        ref = reference(obs)
        tau, status = controller.step(obs, ref)
        if on_tick is not None:
            on_tick(obs, ref, tau, status)
        qf = obs.qpos[idx.free_qpos]
        log.t_s.append(obs.t_s)
        log.pelvis_pos.append(qf[:3])
        log.pelvis_rpy.append(quat_to_rpy(qf[3:]))
        log.com.append(obs.p_com_in_world)
        log.com_vel.append(obs.v_com_in_world)
        log.contact.append(obs.contact)
        log.tau.append(tau)
        log.ref_domain.append(int(ref.domain))
        if keep_status:
            log.status.append(status)
        sim.step(tau)
        if qf[2] < fall_height_m:
            log.fell, log.t_fall_s = True, obs.t_s
            break
    return log


class PlannerReference:
    """Reference source from the project's planner: Planner at planner_rate_hz, evaluated per tick.

    What the planner node and the controller node do over ROS (GRAPH.md): the planner sees the
    low-rate state, the controller keeps the latest StepReference per step (ReferenceBuffer)
    and evaluates the active one every tick.
    """

    def __init__(self, planner_params=None, planner_rate_hz: float = 200.0):
        from downstep_common.reference import ReferenceBuffer, evaluate
        from downstep_planner.planner import Planner

        self._evaluate = evaluate
        self.planner = Planner(planner_params)
        self.buffer = ReferenceBuffer()
        self.period_s = 1.0 / planner_rate_hz
        self._t_next = -np.inf
        self.published = []  # (t, StepReference)

    def __call__(self, obs: Observation) -> ReferenceSample:
        if obs.t_s >= self._t_next - 1e-9:
            self._t_next = obs.t_s + self.period_s
            for ref in self.planner.update(obs):
                self.buffer.add(ref)
                self.published.append((obs.t_s, ref))
        active = self.buffer.active(obs.t_s)
        return self._evaluate(active, obs.t_s)


def touchdowns(
    t_s: np.ndarray, contact: np.ndarray, t_from_s: float = -np.inf, min_air_s: float = 0.05
) -> list[tuple[float, int, int, float]]:
    """Contact onsets (time, leg 0/1, sample index, air time before) at or after t_from_s, in
    time order; an onset counts when the foot was off the ground longer than min_air_s before
    (contact: (n, 2) flags, left and right)."""
    out = []
    for leg in (0, 1):
        t_off = None
        for i in range(1, len(t_s)):
            if not contact[i, leg]:
                t_off = t_s[i] if t_off is None else t_off
            else:
                if t_off is not None and t_s[i] - t_off > min_air_s and t_s[i] >= t_from_s:
                    out.append((float(t_s[i]), leg, i, float(t_s[i] - t_off)))
                t_off = None
    return sorted(out)


def walking_summary(
    log: RunLog, t_from_s: float, v_cmd_mps: float, heading_rad: float = 0.0
) -> dict:
    """Figures of a walking run from the simulated data: speed, heading, height, contacts.

    Mean speed = CoM displacement along the heading over [t_from_s, end] / duration.
    """
    a = log.arrays()
    t = a['t_s']
    s = t >= t_from_s
    if s.sum() < 2:
        return {'fell': log.fell, 't_fall_s': log.t_fall_s, 'valid': False}
    h = np.array([np.cos(heading_rad), np.sin(heading_rad)])
    d = a['com'][s][-1, :2] - a['com'][s][0, :2]
    dur = t[s][-1] - t[s][0]
    v = float(d @ h / dur)
    lateral = float(d @ np.array([-h[1], h[0]]))
    yaw_err = np.angle(np.exp(1j * (a['pelvis_rpy'][s, 2] - heading_rad)))
    contacts = a['contact'][s].astype(int)
    touchdowns = int(np.sum(np.diff(contacts, axis=0) == 1))
    return {
        'valid': True,
        'fell': bool(log.fell),
        't_fall_s': float(log.t_fall_s),
        't_end_s': float(t[-1]),
        'mean_speed_mps': v,
        'speed_error': (v - v_cmd_mps) / v_cmd_mps,
        'lateral_drift_m': lateral,
        'max_heading_error_deg': float(np.degrees(np.abs(yaw_err).max())),
        'pelvis_z_min_m': float(a['pelvis_pos'][s, 2].min()),
        'com_z_range_m': [float(a['com'][s, 2].min()), float(a['com'][s, 2].max())],
        'touchdowns': touchdowns,
        'distance_m': float(d @ h),
    }
