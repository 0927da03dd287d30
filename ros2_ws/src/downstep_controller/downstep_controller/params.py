"""Parameters of the task-space controller and of its node: frozen dataclasses, validated, loaded
from the node's ROS parameter file (config/controller.yaml)."""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from pathlib import Path

import yaml

NODE_NAME = 'controller_node'
TSC_BACKENDS = ('compiled', 'python')  # ControllerParams.tsc_backend


@dataclass(frozen=True)
class ControllerParams:
    """Gains, weights and limits of the TSC QP (paper Sec. IV-B)."""

    # Output PD gains: ydd_t = -Kp (y_a - y_d) - Kd (yd_a - yd_d)
    kp_pelvis_rot: float = 100.0  # pelvis roll/pitch/yaw [1/s^2]
    kd_pelvis_rot: float = 20.0  # [1/s]
    kp_com_z: float = 50.0  # vertical CoM [1/s^2]
    kd_com_z: float = 10.0  # [1/s]
    kp_com_xy: float = 60.0  # horizontal CoM, STAND only [1/s^2]
    kd_com_xy: float = 16.0  # [1/s]
    kp_swing_pos: float = 200.0  # swing foot x, y, z [1/s^2]
    kd_swing_pos: float = 20.0  # [1/s]
    kp_swing_rot: float = 50.0  # swing foot pitch and yaw [1/s^2]
    kd_swing_rot: float = 10.0  # [1/s]
    # Knee torque += kd * shin-spring rate, after the QP (README "Spring damping on the knees";
    # 0: off): on the swing leg, and on each stance leg
    kd_swing_spring: float = 10.0  # [N m s/rad]
    kd_stance_spring: float = 10.0  # [N m s/rad]

    # Output weights in ||ydd_a - ydd_d - ydd_t||^2_W
    w_pelvis_rot: float = 10.0  # [-]
    w_com_z: float = 10.0  # [-]
    w_com_xy: float = 10.0  # [-]
    w_swing_pos: float = 1.0  # [-]
    w_swing_rot: float = 0.01  # [-]

    # Regularisation: w_torque ||tau||^2 + w_force ||F_contact||^2
    w_torque: float = 1e-4  # [1/(N m)^2 scale-free weight]
    w_force: float = 1e-6  # [1/N^2]
    w_stance_ankle: float = 1.0  # SSP: extra weight on the stance foot torque [1/(N m)^2]
    # DSP: weight of a zero horizontal CoM acceleration (the H-LIP DSP, paper Sec. III-B;
    # README "Parameters and the choices behind them"; 0: off) [-]
    w_dsp_com_acc: float = 0.0
    w_cop: float = 1e-4  # STAND/DSP CoP centring, (f_toe_z - f_heel_z)^2 per foot [1/N^2]
    w_cop_ssp: float = 0.0  # the same in SSP (centring there brakes the H-LIP walk) [1/N^2]

    # Contact
    mu: float = 0.6  # friction pyramid coefficient [-]
    fz_min: float = 5.0  # minimum normal force per ground point [N]
    kd_contact: float = 50.0  # stance-point velocity damping in the holonomic rows [1/s]
    kp_contact: float = 400.0  # stance-foot flatness (toe/heel height) feedback [1/s^2]

    # Force embedding (1-c) F^d - dF <= S F_h <= (1+c) F^d + dF on each foot's vertical GRF
    grf_band_enabled: bool = True  # switch the embedding off for comparison [-]
    grf_c: float = 0.3  # relaxation c in (0, 1) [-]
    grf_delta_f: float = 30.0  # additional width dF [N]

    # DSP: the old stance foot counts as lifted off after this many ticks without contact [-]
    liftoff_ticks: int = 10

    # STAND: the horizontal CoM target moves at most this fast [m/s]
    stand_com_rate: float = 0.1

    # OSQP
    osqp_max_iter: int = 200  # bounded iterations per tick [-]
    osqp_eps_abs: float = 1e-5  # [-]
    osqp_eps_rel: float = 1e-5  # [-]
    osqp_rho: float = 0.1  # initial ADMM step [-]
    osqp_polish: bool = False  # [-]

    # Fallback law when every QP fails: joint damping on the actuated joints [N m s/rad]
    fallback_kd: float = 5.0

    # Formulation backend: 'compiled' (C++, downstep_tsc_core) or 'python' (the reference) [-]
    tsc_backend: str = 'compiled'

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ('bool', bool):
                if not isinstance(v, bool):
                    raise ValueError(f'{f.name} must be true or false, got {v!r}')
                continue
            if f.type in ('str', str):
                continue
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f'{f.name} must be a finite number, got {v!r}')
            if v < 0:
                raise ValueError(f'{f.name} must be >= 0, got {v!r}')
        if not 0.0 < self.grf_c < 1.0:
            raise ValueError(f'grf_c must be in (0, 1), got {self.grf_c!r}')
        if self.mu <= 0.0:
            raise ValueError(f'mu must be > 0, got {self.mu!r}')
        if int(self.liftoff_ticks) != self.liftoff_ticks:
            raise ValueError(f'liftoff_ticks must be an integer, got {self.liftoff_ticks!r}')
        if self.tsc_backend not in TSC_BACKENDS:
            raise ValueError(
                f'tsc_backend must be one of {list(TSC_BACKENDS)}, got {self.tsc_backend!r}'
            )
        if self.osqp_max_iter < 1 or int(self.osqp_max_iter) != self.osqp_max_iter:
            raise ValueError(f'osqp_max_iter must be an integer >= 1, got {self.osqp_max_iter!r}')

    @classmethod
    def from_dict(cls, values: dict) -> ControllerParams:
        """Build from a mapping (integers accepted for floats); an unknown key is an error
        naming the accepted ones."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f'unknown controller parameters {unknown}; accepted: {sorted(known)}')
        typed = {}
        for name, v in values.items():
            is_float = known[name].type in ('float', float)
            typed[name] = float(v) if is_float and type(v) is int else v
        return cls(**typed)

    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = NODE_NAME) -> ControllerParams:
        """The ControllerParams of a ROS parameter file: the `ros__parameters` of `/**` and of
        `node_name`, merged (use_sim_time and the ControllerNodeParams fields are the node's)."""
        values = ros_parameters(path, node_name)
        for name in ('use_sim_time', *(f.name for f in fields(ControllerNodeParams))):
            values.pop(name, None)
        return cls.from_dict(values)


@dataclass(frozen=True)
class ControllerNodeParams:
    """The controller node's own parameters (the others are ControllerParams')."""

    # MJCF of the controller's model: '' or 'project' = the project's scene, 'reference' = the
    # Menagerie model, or a path [-]
    model_path: str = ''
    force_embedding: bool = True  # false: no GRF band (grf_band_enabled forced off) [-]


def ros_parameters(path: str | Path, node_name: str = NODE_NAME) -> dict:
    """The `ros__parameters` of the sections `/**` and `node_name` of a ROS parameter file."""
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    values: dict = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        block = doc.get(key)
        if block is None:
            continue
        if not isinstance(block, dict) or 'ros__parameters' not in block:
            raise ValueError(f'{path}: section {key!r} has no ros__parameters')
        values.update(block['ros__parameters'] or {})
        found = True
    if not found:
        raise ValueError(
            f'{path}: not a ROS parameter file (no section /** or {node_name} with '
            f'ros__parameters; sections: {list(doc)})'
        )
    return values
