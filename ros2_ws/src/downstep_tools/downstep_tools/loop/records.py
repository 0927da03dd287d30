"""Per-tick records of a closed-loop run and the figures the tests and benches judge from them.

Simulated data (the bridge's observation before each tick's step), not the controller's
belief: `TickLog` keeps one row per 2 kHz tick; `walking_summary` and `tick_touchdowns` read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TickLog:
    """One row per tick, appended by the loop; `arrays()` stacks them."""

    t_s: list = field(default_factory=list)  # sim time [s]
    pelvis_pos: list = field(default_factory=list)  # pelvis origin, world [m]
    pelvis_quat: list = field(default_factory=list)  # pelvis orientation w x y z [-]
    com: list = field(default_factory=list)  # whole-body CoM, world [m]
    com_vel: list = field(default_factory=list)  # [m/s]
    feet: list = field(default_factory=list)  # (2, 3) left, right foot capsule centres [m]
    fz: list = field(default_factory=list)  # (2,) vertical ground force on each foot [N]
    contact: list = field(default_factory=list)  # (2,) left, right touch the terrain [-]
    tau: list = field(default_factory=list)  # (10,) commanded torque, actuator order [N m]
    ref_domain: list = field(default_factory=list)  # reference sample's Domain [-]
    status: list = field(default_factory=list)  # ControllerStatus (None: exception), if kept

    def add(self, o, ref, tau, status, keep_status: bool) -> None:
        """Append the tick of bridge observation o with its reference, torque and status."""
        self.t_s.append(o.t_s)
        self.pelvis_pos.append(o.p_pelvis_in_world.copy())
        self.pelvis_quat.append(o.quat_pelvis_wxyz.copy())
        self.com.append(o.p_com_in_world.copy())
        self.com_vel.append(o.v_com_in_world.copy())
        self.feet.append(o.p_feet_in_world.copy())
        self.fz.append(o.wrench_feet_in_world[:, 2].copy())
        self.contact.append(o.contact)
        self.tau.append(np.array(tau, dtype=float))
        self.ref_domain.append(int(ref.domain))
        if keep_status:
            self.status.append(status)

    def arrays(self) -> dict:
        """Every list but `status` as an array, and pelvis_rpy from the quaternions [rad]."""
        out = {
            k: np.asarray(v)
            for k, v in self.__dict__.items()
            if isinstance(v, list) and k != 'status'
        }
        q = out['pelvis_quat'].reshape(-1, 4)
        out['pelvis_rpy'] = quat_to_rpy(q.T).T if len(q) else np.zeros((0, 3))
        out['contact'] = out['contact'].astype(bool).reshape(-1, 2)
        return out


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (Z-Y-X Euler angles) of quaternion(s) w x y z (first axis) [rad]."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def tick_touchdowns(a: dict, t_from_s: float = -np.inf) -> list[tuple[float, int, int, float]]:
    """(time, leg 0/1, tick index, time unloaded before) of every touchdown at or after t_from_s,
    in time order, from `TickLog.arrays()`: `downstep_tools.series.touchdowns` (the one
    detector: the vertical foot force rises above CONTACT_FZ_N after at least DEBOUNCE_S
    below it) on each foot's force."""
    from downstep_tools import series

    t, fz = a['t_s'], a['fz']
    out = []
    for leg in (0, 1):
        loaded = fz[:, leg] > series.CONTACT_FZ_N
        for i in series.touchdowns(t, fz[:, leg]):
            if t[i] >= t_from_s:
                last = np.flatnonzero(loaded[:i])[-1]  # the last loaded tick before
                out.append((float(t[i]), leg, int(i), float(t[i] - t[last + 1])))
    return sorted(out)


def walking_summary(result, t_from_s: float, v_cmd_mps: float, heading_rad: float = 0.0) -> dict:
    """Figures of a walking run (a LoopResult with its TickLog): speed, heading, height, contacts.

    Mean speed = CoM displacement along the heading over [t_from_s, end] / duration.
    """
    a = result.ticks.arrays()
    t = a['t_s']
    s = t >= t_from_s
    if s.sum() < 2:
        return {'fell': result.fell, 't_fall_s': result.t_fall_s, 'valid': False}
    h = np.array([np.cos(heading_rad), np.sin(heading_rad)])
    d = a['com'][s][-1, :2] - a['com'][s][0, :2]
    dur = t[s][-1] - t[s][0]
    v = float(d @ h / dur)
    lateral = float(d @ np.array([-h[1], h[0]]))
    yaw_err = np.angle(np.exp(1j * (a['pelvis_rpy'][s, 2] - heading_rad)))
    return {
        'valid': True,
        'fell': bool(result.fell),
        't_fall_s': float(result.t_fall_s),
        't_end_s': float(t[-1]),
        'mean_speed_mps': v,
        'speed_error': (v - v_cmd_mps) / v_cmd_mps,
        'lateral_drift_m': lateral,
        'max_heading_error_deg': float(np.degrees(np.abs(yaw_err).max())),
        'pelvis_z_min_m': float(a['pelvis_pos'][s, 2].min()),
        'com_z_range_m': [float(a['com'][s, 2].min()), float(a['com'][s, 2].max())],
        'touchdowns': len(tick_touchdowns(a, t_from_s)),
        'distance_m': float(d @ h),
    }
