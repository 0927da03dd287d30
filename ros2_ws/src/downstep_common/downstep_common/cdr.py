"""The graph's CDR codec: CassieState, TorqueCommand, ControllerStatus and /clock as bytes.

Pure (no rclpy, no message classes): bytes <-> numpy / `state.Observation`. The 2 kHz topics are
published and taken as serialized bytes, because rclpy's message conversion costs far more than
the loop can spend: publishing a filled CassieState costs about 40 us against about 4 us for its
bytes, and deserialize_message about 150 us against about 12 us for `StateDecoder.decode` (the
timing in test/test_cdr.py measures the codec itself).

Layouts follow the .msg files, XCDR1 little endian: a 4-byte encapsulation header, then the
payload with every primitive aligned to its size relative to the payload start. The CassieState
layout is built once per (frame_id length, nq, nv) by `state_layout`, and both the writer (the
bridge) and the decoder (the controller) use it; the tests compare every byte with rclpy's
serialize_message.
"""

from __future__ import annotations

import struct

import numpy as np

from .reference_sample import Domain, Leg
from .state import Observation

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little endian, options 0
FRAME_ID = 'world'
N_TORQUE = 10  # TorqueCommand.torque and CassieState.applied_torque are float64[10]
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_STAMP = struct.Struct('<iI')
_PLANNER = struct.Struct('<qq')

# The flat state vector the writer packs from (one float64 vector per tick, the simulator's
# observation; qpos and qvel follow at STATE_FLAT_QPOS). Orientation w x y z (the message's
# geometry_msgs/Quaternion is x y z w; the writer reorders).
STATE_FLAT = dict(
    p_pelvis=slice(0, 3),  # pelvis_pose.position [m]
    quat_pelvis=slice(3, 7),  # pelvis_pose.orientation, w x y z [-]
    v_pelvis=slice(7, 10),  # pelvis_twist.linear [m/s]
    w_pelvis=slice(10, 13),  # pelvis_twist.angular [rad/s]
    p_com=slice(13, 16),  # com_position [m]
    v_com=slice(16, 19),  # com_velocity [m/s]
    feet=slice(19, 25),  # left_foot_position, right_foot_position [m]
    wrench=slice(25, 37),  # left_foot_wrench, right_foot_wrench (force, torque) [N, N m]
    contact=slice(37, 39),  # normal contact forces (not in the message) [N]
    torque=slice(39, 49),  # applied_torque [N m]
    angmom=slice(49, 52),  # angular_momentum [kg m^2/s]
)
STATE_FLAT_QPOS = 52  # qpos starts here, qvel follows it


def _align(off: int, n: int) -> int:
    return off + (-off) % n


class Layout:
    """A struct format and the absolute byte offset of each field, built field by field."""

    def __init__(self) -> None:
        self.fmt = ['<4s']  # the encapsulation header
        self.off = 0  # payload offset
        self.at: dict[str, int] = {}  # field -> absolute offset (header included) [bytes]

    def align(self, n: int) -> None:
        pad = (-self.off) % n
        if pad:
            self.fmt.append(f'{pad}x')
            self.off += pad

    def add(self, name: str, fmt: str, size: int, alignment: int = 1) -> None:
        self.align(alignment)
        self.at[name] = 4 + self.off
        self.fmt.append(fmt)
        self.off += size

    def header(self, n_frame: int) -> None:
        """std_msgs/Header with a frame_id of n_frame bytes (terminating NUL included)."""
        self.add('stamp', 'iI', 8, 4)
        self.add('frame_len', 'I', 4, 4)
        self.add('frame', f'{n_frame}s', n_frame)

    @property
    def size(self) -> int:
        """Serialized size, header included [bytes]."""
        return 4 + self.off

    def struct(self) -> struct.Struct:
        return struct.Struct(''.join(self.fmt))


def state_layout(n_frame: int, nq: int, nv: int) -> Layout:
    """downstep_msgs/CassieState for a frame_id of n_frame bytes and nq, nv (the one layout)."""
    lay = Layout()
    lay.header(n_frame)
    lay.add('tick', 'Q', 8, 8)
    lay.add('nq', 'I', 4, 4)
    lay.add('qpos', f'{nq}d', 8 * nq, 8)  # nq, nv > 0 (an empty sequence is not aligned)
    lay.add('nv', 'I', 4, 4)
    lay.add('qvel', f'{nv}d', 8 * nv, 8)
    # pose (7), twist (6), com (3 + 3), feet (3 + 3), wrenches (6 + 6)
    lay.add('flat', '37d', 8 * 37, 8)
    lay.add('contact', '??', 2)
    lay.add('torque', f'{N_TORQUE}d', 8 * N_TORQUE, 8)
    lay.add('mode', 'B', 1)
    lay.add('angmom', '3d', 24, 8)
    lay.add('planner', 'qq', 16, 8)  # planner_tick, planner_references
    return lay


def _frame_bytes(frame_id: str) -> bytes:
    return frame_id.encode() + b'\x00'


# --- CassieState and /clock ------------------------------------------------------------------


class StateWriter:
    """Serialized /clock and /cassie/state, one struct.pack each."""

    def __init__(self, dt_s: float, nq: int, nv: int, frame_id: str = FRAME_ID):
        self.dt_ns = round(dt_s * 1e9)
        self.nq, self.nv = nq, nv
        self.clock = struct.Struct('<4siI')
        self._frame = _frame_bytes(frame_id)
        self.layout = state_layout(len(self._frame), nq, nv)
        self.state = self.layout.struct()

    def clock_bytes(self, tick: int) -> bytes:
        """rosgraph_msgs/Clock at tick * dt."""
        sec, nsec = divmod(tick * self.dt_ns, 1_000_000_000)
        return self.clock.pack(ENCAPSULATION, sec, nsec)

    def pack(
        self,
        tick: int,
        flat: np.ndarray,
        contact,
        mode: int,
        planner_tick: int = -1,
        planner_references: int = -1,
    ) -> bytes:
        """CassieState of tick `tick` (stamp tick * dt) from the flat vector (STATE_FLAT, then
        qpos, qvel), the contact flags (left, right), the mode and the planner answer the bridge
        confirmed (-1, -1: not gated)."""
        sec, nsec = divmod(tick * self.dt_ns, 1_000_000_000)
        v = flat.tolist()
        q0 = STATE_FLAT_QPOS + self.nq
        w, x, y, z = v[3:7]
        return self.state.pack(
            ENCAPSULATION,
            sec,
            nsec,
            len(self._frame),
            self._frame,
            tick,
            self.nq,
            *v[STATE_FLAT_QPOS:q0],
            self.nv,
            *v[q0:],
            v[0],
            v[1],
            v[2],
            x,
            y,
            z,
            w,
            *v[7:37],
            contact[0],
            contact[1],
            *v[39:49],
            mode,
            *v[49:52],
            planner_tick,
            planner_references,
        )


class StateDecoder:
    """Observation from the serialized bytes of downstep_msgs/CassieState.

    The offsets depend on the frame_id length and on nq, nv; they are computed from the first
    message and re-checked on every message (lengths at their offsets and the total size), so a
    message of another shape is decoded afresh rather than misread.
    """

    def __init__(self) -> None:
        self._key = None  # (total size, frame_id length, nq, nv) of the cached layout
        self._layout = None

    @staticmethod
    def _compute(raw: bytes):
        """The layout of this message: (key, offsets)."""
        if len(raw) < 16 or raw[:2] != ENCAPSULATION[:2]:
            raise ValueError(
                f'not a little-endian CDR CassieState ({len(raw)} bytes, header {raw[:4]!r})'
            )
        (n_frame,) = _U32.unpack_from(raw, 12)
        probe = state_layout(n_frame, 0, 0)
        (nq,) = _U32.unpack_from(raw, probe.at['nq'])
        probe = state_layout(n_frame, nq, 0)
        (nv,) = _U32.unpack_from(raw, probe.at['nv'])
        lay = state_layout(n_frame, nq, nv)
        if len(raw) < lay.size:
            raise ValueError(
                f'CassieState of {len(raw)} bytes, expected {lay.size} for nq = {nq}, nv = {nv}'
            )
        at = lay.at
        offsets = dict(
            at,
            nq_at=at['nq'],
            nv_at=at['nv'],
            nq=nq,
            nv=nv,
            # float64 indices from qpos (all these offsets are 8-byte aligned)
            qvel_index=(at['qvel'] - at['qpos']) // 8,
            flat_index=(at['flat'] - at['qpos']) // 8,
        )
        return (len(raw), n_frame, nq, nv), offsets

    def layout(self, raw: bytes) -> dict:
        """The field offsets of `raw` (cached while the shape stays the same)."""
        lay = self._layout
        if (
            lay is None
            or len(raw) != self._key[0]
            or _U32.unpack_from(raw, lay['nq_at'])[0] != lay['nq']
            or _U32.unpack_from(raw, lay['nv_at'])[0] != lay['nv']
            or _U32.unpack_from(raw, 12)[0] != self._key[1]
        ):
            self._key, self._layout = self._compute(raw)
        return self._layout

    def decode(self, raw: bytes) -> Observation:
        """The observation of one serialized CassieState (mode included; angular momentum not
        read: l_com_in_world None).

        qpos, qvel and the flat block are 8-byte aligned float64 runs with one 8-byte slot (nv
        and its padding) between qpos and qvel: one copy of the whole run, then views into it.
        """
        lay = self.layout(raw)
        sec, nsec = _STAMP.unpack_from(raw, 4)
        i_v, i_f = lay['qvel_index'], lay['flat_index']
        buf = np.frombuffer(raw, np.float64, i_f + 25, lay['qpos']).copy()
        c = raw[lay['contact'] : lay['contact'] + 2]
        return Observation(
            t_s=sec + 1e-9 * nsec,
            qpos=buf[: lay['nq']],
            qvel=buf[i_v : i_v + lay['nv']],
            p_com_in_world=buf[i_f + 13 : i_f + 16],
            v_com_in_world=buf[i_f + 16 : i_f + 19],
            p_left_foot_in_world=buf[i_f + 19 : i_f + 22],
            p_right_foot_in_world=buf[i_f + 22 : i_f + 25],
            contact=np.array([c[0] != 0, c[1] != 0]),
            tick=_U64.unpack_from(raw, lay['tick'])[0],
            mode=raw[lay['mode']],
        )

    def planner_gate(self, raw: bytes) -> tuple[int, int]:
        """(planner_tick, planner_references) of a serialized CassieState: the planner answer
        the bridge confirmed, (-1, -1) when the controller is not gated."""
        return _PLANNER.unpack_from(raw, self.layout(raw)['planner'])

    @staticmethod
    def stamp_and_tick(raw: bytes) -> tuple[int, int, int]:
        """(sec, nanosec, tick) read straight from the bytes (for the command's header)."""
        sec, nsec = _STAMP.unpack_from(raw, 4)
        (n_frame,) = _U32.unpack_from(raw, 12)
        o_tick = 4 + _align(12 + n_frame, 8)
        return sec, nsec, _U64.unpack_from(raw, o_tick)[0]


# --- TorqueCommand ---------------------------------------------------------------------------


def command_layout(n_frame: int) -> Layout:
    """downstep_msgs/TorqueCommand: header (stamp = the state's), tick, torque[10]."""
    lay = Layout()
    lay.header(n_frame)
    lay.add('tick', 'Q', 8, 8)
    lay.add('torque', f'{N_TORQUE}d', 8 * N_TORQUE, 8)
    return lay


class CommandWriter:
    """Serialized downstep_msgs/TorqueCommand."""

    def __init__(self, frame_id: str = FRAME_ID):
        self._frame = _frame_bytes(frame_id)
        self._struct = command_layout(len(self._frame)).struct()

    def pack(self, sec: int, nsec: int, tick: int, torque) -> bytes:
        return self._struct.pack(
            ENCAPSULATION, sec, nsec, len(self._frame), self._frame, tick, *torque
        )


def decode_command(raw: bytes) -> tuple[int, np.ndarray]:
    """(tick, torque[10]) of a serialized TorqueCommand; ValueError when it is not one."""
    if len(raw) < 16 or raw[:2] != ENCAPSULATION[:2]:
        raise ValueError(
            f'not a little-endian CDR TorqueCommand ({len(raw)} bytes, header {raw[:4]!r})'
        )
    (n_frame,) = _U32.unpack_from(raw, 12)
    o_tick = 4 + _align(12 + n_frame, 8)
    if len(raw) < o_tick + 8 + 8 * N_TORQUE:
        raise ValueError(f'TorqueCommand of {len(raw)} bytes, expected {o_tick + 88}')
    tick = _U64.unpack_from(raw, o_tick)[0]
    return tick, np.frombuffer(raw, np.float64, N_TORQUE, o_tick + 8).copy()


def decode_command_checked(raw: bytes) -> tuple[int, np.ndarray | None, str]:
    """(tick, torque[10] or None, why None): None when the bytes are not a TorqueCommand (tick
    -1) or a torque is not finite."""
    try:
        tick, torque = decode_command(raw)
    except ValueError as e:
        return -1, None, str(e)
    if not torque_is_finite(torque):
        return tick, None, 'its torques are not finite'
    return tick, torque, ''


def torque_is_finite(torque: np.ndarray) -> bool:
    """Ten finite torques."""
    return bool(np.isfinite(torque).all()) and torque.shape == (N_TORQUE,)


# --- ControllerStatus ------------------------------------------------------------------------


def status_layout(n_frame: int) -> Layout:
    """downstep_msgs/ControllerStatus."""
    lay = Layout()
    lay.header(n_frame)
    lay.add('tick', 'Q', 8, 8)
    lay.add('domain_leg', 'BB', 2)  # domain, stance_leg
    lay.add('qp', 'ii', 8, 4)  # qp_status, qp_iterations
    lay.add('times', 'dd', 16, 8)  # qp_solve_time, tick_time
    lay.add('flags', '??', 2)  # backup_in_use, fallback_in_use
    lay.add('forces', '8d', 64, 8)  # grf_left_z .. z_com_actual
    return lay


class StatusWriter:
    """Serialized downstep_msgs/ControllerStatus from the controller core's ControllerStatus."""

    def __init__(self, frame_id: str = FRAME_ID):
        self._frame = _frame_bytes(frame_id)
        self._struct = status_layout(len(self._frame)).struct()

    def pack(self, sec: int, nsec: int, tick: int, s, tick_time_s: float | None = None) -> bytes:
        """`s`: downstep_controller.controller.ControllerStatus; `tick_time_s` overrides
        s.tick_time_s (e.g. with the node's whole callback time)."""
        gz, lo, hi = s.grf_z.tolist(), s.grf_lower.tolist(), s.grf_upper.tolist()
        return self._struct.pack(
            ENCAPSULATION,
            sec,
            nsec,
            len(self._frame),
            self._frame,
            tick,
            int(s.domain),
            int(s.stance_leg),
            int(s.qp_status),
            int(s.qp_iterations),
            float(s.qp_solve_time_s),
            float(s.tick_time_s if tick_time_s is None else tick_time_s),
            bool(s.backup_in_use),
            bool(s.fallback_in_use),
            gz[0],
            gz[1],
            lo[0],
            hi[0],
            lo[1],
            hi[1],
            float(s.z_com_desired),
            float(s.z_com_actual),
        )


def status_fields(s) -> dict:
    """The ControllerStatus message's fields of a core ControllerStatus (the slow path)."""
    return dict(
        domain=int(Domain(s.domain)),
        stance_leg=int(Leg(s.stance_leg)),
        qp_status=int(s.qp_status),
        qp_iterations=int(s.qp_iterations),
        qp_solve_time=float(s.qp_solve_time_s),
        tick_time=float(s.tick_time_s),
        backup_in_use=bool(s.backup_in_use),
        fallback_in_use=bool(s.fallback_in_use),
        grf_left_z=float(s.grf_z[0]),
        grf_right_z=float(s.grf_z[1]),
        grf_left_lower=float(s.grf_lower[0]),
        grf_left_upper=float(s.grf_upper[0]),
        grf_right_lower=float(s.grf_lower[1]),
        grf_right_upper=float(s.grf_upper[1]),
        z_com_desired=float(s.z_com_desired),
        z_com_actual=float(s.z_com_actual),
    )
