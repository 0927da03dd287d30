"""Frozen, validated parameters of the simulator, the terrain and the bridge node, from YAML."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from pathlib import Path
import typing

from downstep_common.dotted import nest_dotted
import yaml

MODES = ('lockstep', 'realtime')


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')


@dataclass(frozen=True)
class TerrainParams:
    """The downstep section (see terrain.py and the README's `## Terrain`)."""

    max_depth_m: float = 0.3  # deepest accepted section [m]
    expected_step_length_m: float = 0.3  # foothold-to-next-foothold distance along x [m]
    default_length_m: float = 0.3  # section length when the event says 0/NaN: one step [m]
    min_length_m: float = 0.25  # shortest accepted finite section (> foot length 0.2 m) [m]
    approach_height_m: float = 0.05  # unplanned drop: swing foot bottom below this height [m]
    auto_place_steps_ahead: int = 1  # automatic placement: footholds after the touchdown [-]
    min_swing_s: float = 0.1  # a foot must be airborne this long for a landing to count [s]
    ground_half_length_m: float = 500.0  # half length of each ground box along x [m]
    ground_half_width_m: float = 50.0  # half width of the ground boxes along y [m]
    ground_thickness_m: float = 1.0  # thickness of the ground boxes [m]

    def __post_init__(self) -> None:
        _positive('terrain.max_depth_m', self.max_depth_m)
        _positive('terrain.expected_step_length_m', self.expected_step_length_m)
        _positive('terrain.min_length_m', self.min_length_m)
        _positive('terrain.approach_height_m', self.approach_height_m)
        _non_negative('terrain.min_swing_s', self.min_swing_s)
        _positive('terrain.ground_half_width_m', self.ground_half_width_m)
        _positive('terrain.ground_thickness_m', self.ground_thickness_m)
        if not (
            math.isfinite(self.default_length_m) and self.default_length_m >= self.min_length_m
        ):
            raise ValueError(
                f'terrain.default_length_m must be finite and >= min_length_m '
                f'({self.min_length_m} m), got {self.default_length_m!r}'
            )
        if self.auto_place_steps_ahead < 1:
            raise ValueError(
                f'terrain.auto_place_steps_ahead must be an integer >= 1, '
                f'got {self.auto_place_steps_ahead!r}'
            )
        if not (math.isfinite(self.ground_half_length_m) and self.ground_half_length_m >= 10.0):
            raise ValueError(
                f'terrain.ground_half_length_m must be finite and >= 10 m, '
                f'got {self.ground_half_length_m!r}'
            )


@dataclass(frozen=True)
class SimParams:
    """CassieSim: model, start-up hold and the watchdog's damping law."""

    model_path: str = ''  # MJCF scene to load; '' = the project's model (model_paths.py) [-]
    timestep_s: float = 0.0005  # MuJoCo timestep, 2 kHz [s]
    keyframe: str = 'home'  # keyframe the simulation starts from [-]
    hold_kp_n_per_m: float = 20000.0  # pelvis hold: position stiffness [N/m]
    hold_kd_ns_per_m: float = 1500.0  # pelvis hold: linear damping [N s/m]
    hold_kr_nm_per_rad: float = 2000.0  # pelvis hold: orientation stiffness [N m/rad]
    hold_dr_nms_per_rad: float = 50.0  # pelvis hold: angular damping [N m s/rad]
    # Damping mode (watchdog): tau = -kd * joint velocity per actuated joint, same gains on both
    # legs, in the order hip roll, hip yaw, hip pitch, knee, foot [N m s/rad].
    damping_kd_nms_per_rad: tuple[float, ...] = (20.0, 20.0, 20.0, 20.0, 5.0)

    def __post_init__(self) -> None:
        if abs(self.timestep_s - 0.0005) > 1e-12:
            raise ValueError(
                f'sim.timestep_s must be 0.0005 s (the 2 kHz loop), got {self.timestep_s!r}'
            )
        if not self.keyframe:
            raise ValueError('sim.keyframe must name a keyframe of the model, got an empty string')
        for name in (
            'hold_kp_n_per_m',
            'hold_kd_ns_per_m',
            'hold_kr_nm_per_rad',
            'hold_dr_nms_per_rad',
        ):
            _non_negative(f'sim.{name}', getattr(self, name))
        if len(self.damping_kd_nms_per_rad) != 5:
            raise ValueError(
                'sim.damping_kd_nms_per_rad must hold 5 gains (hip roll, hip yaw, hip pitch, '
                f'knee, foot), got {len(self.damping_kd_nms_per_rad)}'
            )
        for kd in self.damping_kd_nms_per_rad:
            _non_negative('each of sim.damping_kd_nms_per_rad', kd)


@dataclass(frozen=True)
class BridgeParams:
    """The bridge node: stepping mode, publication rates, watchdog, release."""

    mode: str = 'lockstep'  # 'lockstep' (wait for the command of each tick) or 'realtime' [-]
    low_rate_hz: float = 200.0  # /cassie/state/low_rate, sim time; must divide 2000 [Hz]
    ground_truth_rate_hz: float = 200.0  # odom, joint_states, foot wrenches; divides 2000 [Hz]
    terrain_rate_hz: float = 10.0  # /downstep/terrain (also on change); divides 2000 [Hz]
    release_after_s: float = 1.0  # release the pelvis hold at this sim time; < 0 = never [s]
    # peer silence: the controller (realtime; lockstep) or the planner (lockstep with
    # wait_for_planner) silent this long -> named, damping + pelvis hold [s wall]
    watchdog_realtime_s: float = 0.25  # realtime: a shorter silence is a deadline miss [s wall]
    watchdog_lockstep_s: float = 0.5  # lockstep: sim time stops while a peer is silent [s wall]
    discovery_period_s: float = 0.1  # lockstep: re-publish state until the 1st command [s wall]
    realtime_max_catchup_ticks: int = 20  # realtime: most ticks stepped at once when late [-]
    max_sim_time_s: float = -1.0  # stop the node at this sim time; < 0 = run until signalled [s]
    # lockstep: tick k is stepped with the command answering state k - command_latency_ticks:
    # 0 = strict lockstep; 1 = pipelined (state k is published, then tick k is stepped with the
    # command of state k - 1, so simulator and controller compute in parallel). Realtime: unused.
    command_latency_ticks: int = 0  # [ticks]
    # lockstep: step past a low-rate tick only once the planner answered that state
    # (/planner/ack), so the controller evaluates the same references whatever the load; the
    # graph's scripts set it, runs without a planner leave it off. Realtime: unused.
    wait_for_planner: bool = False  # [-]
    # start gate: take no command (step nothing) until the recorder says, on /recorder/ready,
    # that it receives the states this bridge re-publishes before its first step, so the bag
    # holds the run from tick 0; the run script sets it when it starts its recorder
    wait_for_recorder: bool = False  # [-]
    stats_path: str = ''  # at exit, write the run's statistics (JSON) here; '' = do not [-]
    sim: SimParams = field(default_factory=SimParams)
    terrain: TerrainParams = field(default_factory=TerrainParams)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')
        for name in ('low_rate_hz', 'ground_truth_rate_hz', 'terrain_rate_hz'):
            self.decimation(name)  # raises when the rate does not divide the tick rate
        if not math.isfinite(self.release_after_s):
            raise ValueError(
                f'release_after_s must be finite (< 0 = never), got {self.release_after_s!r}'
            )
        _positive('watchdog_realtime_s', self.watchdog_realtime_s)
        _positive('watchdog_lockstep_s', self.watchdog_lockstep_s)
        _positive('discovery_period_s', self.discovery_period_s)
        if self.realtime_max_catchup_ticks < 1:
            raise ValueError(
                'realtime_max_catchup_ticks must be an integer >= 1, got '
                f'{self.realtime_max_catchup_ticks!r}'
            )
        if self.command_latency_ticks not in (0, 1):
            raise ValueError(
                'command_latency_ticks must be 0 (strict lockstep) or 1 (pipelined: '
                f'tick k stepped with the command of state k - 1), got '
                f'{self.command_latency_ticks!r}'
            )
        if not math.isfinite(self.max_sim_time_s):
            raise ValueError(
                f'max_sim_time_s must be finite (< 0 = no limit), got {self.max_sim_time_s!r}'
            )

    def decimation(self, rate_name: str) -> int:
        """Ticks between two publications of the rate `rate_name` (must divide 1/timestep)."""
        rate = getattr(self, rate_name)
        _positive(rate_name, rate)
        ratio = 1.0 / (rate * self.sim.timestep_s)
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6:
            raise ValueError(
                f'{rate_name} = {rate} Hz must divide the tick rate {1.0 / self.sim.timestep_s:g} '
                f'Hz (e.g. 2000, 1000, 500, 200, 100, 10)'
            )
        return n

    # --- loading -----------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, values: dict) -> BridgeParams:
        """Build from a nested dict (as in the YAML's ros__parameters); unknown keys are errors."""
        return _from_dict(cls, values, prefix='')

    @classmethod
    def from_flat(cls, values: dict) -> BridgeParams:
        """Build from dotted names ('sim.model_path': ...) as ROS parameters come."""
        return cls.from_dict(nest_dotted(values))

    @classmethod
    def from_yaml(cls, path: str | Path, node_name: str = 'bridge_node') -> BridgeParams:
        """Load a ROS params file: the `ros__parameters` of `/**` and of `node_name`, merged."""
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        values: dict = {}
        for key in ('/**', node_name, '/' + node_name):
            block = doc.get(key)
            if block is not None:
                if 'ros__parameters' not in block:
                    raise ValueError(f'{path}: section {key!r} has no ros__parameters')
                _merge(values, block['ros__parameters'] or {})
        if not values and doc:
            raise ValueError(
                f'{path}: no section /** or {node_name} with ros__parameters found '
                f'(sections: {list(doc)})'
            )
        return cls.from_dict(values)

    def to_flat(self) -> dict:
        """Dotted names and ROS-compatible values (lists for tuples), to declare ROS parameters."""
        out: dict = {}
        _flatten(self, '', out)
        return out


def _merge(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = v


def _flatten(obj, prefix: str, out: dict) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            _flatten(v, f'{prefix}{f.name}.', out)
        else:
            out[prefix + f.name] = list(v) if isinstance(v, tuple) else v


def _coerce(name: str, tp, value):
    """Convert a YAML/ROS value to the field type; ints are accepted where floats are."""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{name} must be a number, got {value!r}')
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ValueError(f'{name} must be an integer, got {value!r}')
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f'{name} must be a string, got {value!r}')
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f'{name} must be true or false, got {value!r}')
        return value
    if typing.get_origin(tp) is tuple:
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            raise ValueError(f'{name} must be a list of numbers, got {value!r}')
        return tuple(_coerce(name, float, v) for v in value)
    raise TypeError(f'{name}: unsupported field type {tp!r}')


def _from_dict(cls, values: dict, prefix: str):
    if not isinstance(values, dict):
        raise ValueError(f'{prefix or "parameters"} must be a mapping, got {values!r}')
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(
            f'unknown parameter(s) {[prefix + u for u in unknown]}; accepted: '
            f'{sorted(prefix + k for k in known)}'
        )
    kwargs = {}
    for name, value in values.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _from_dict(tp, value, f'{prefix}{name}.')
        else:
            kwargs[name] = _coerce(prefix + name, tp, value)
    return cls(**kwargs)
