"""The controller's only message code: raw CassieState CDR -> Observation, command/status -> CDR.

Fast paths for the 2 kHz loop, measured on this machine: decoding /cassie/state with
np.frombuffer from the serialized bytes takes about 12 us (rclpy's deserialize_message about
150 us); TorqueCommand / ControllerStatus are packed with one struct.pack each and published as
bytes: 7.5 and 10.6 us per publish, against 21 and 69 us for filling and publishing the
messages (no subscriber; 2000 publishes, best of 5).
Layouts follow the .msg files with XCDR1 alignment relative to the payload (after the 4-byte
encapsulation header), as cassie_mujoco_bridge.conversions.CdrWriter writes them; the tests
check every byte against rclpy's serialize_message.
"""

from __future__ import annotations

import struct

from downstep_common.reference_sample import Domain, Leg
from downstep_common.state import Observation
import numpy as np

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little endian, options 0
FRAME_ID = 'world'
N_TORQUE = 10  # TorqueCommand.torque is float64[10]
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


def _align(off: int, n: int) -> int:
    return off + (-off) % n


class StateDecoder:
    """Observation from the serialized bytes of downstep_msgs/CassieState.

    The offsets depend on the frame_id length and on nq, nv; they are computed from the first
    message and re-checked on every message (lengths at their offsets and the total size), so a
    message of another shape is decoded afresh rather than misread.
    """

    def __init__(self) -> None:
        self._key = None  # (total size, frame_id length, nq, nv) of the cached layout
        self._layout = None

    def _compute(self, raw: bytes):
        """Byte offsets (absolute, including the encapsulation header) of every field."""
        if len(raw) < 16 or raw[:2] != ENCAPSULATION[:2]:
            raise ValueError(
                f'not a little-endian CDR CassieState ({len(raw)} bytes, header {raw[:4]!r})'
            )
        base = 4
        off = 8  # payload offset after header.stamp (sec int32, nanosec uint32)
        (n_frame,) = _U32.unpack_from(raw, base + off)
        off += 4 + n_frame
        off = _align(off, 8)
        o_tick = off
        off += 8
        off = _align(off, 4)
        o_nq = off
        (nq,) = _U32.unpack_from(raw, base + off)
        off = _align(off + 4, 8)
        o_qpos = off
        off += 8 * nq
        off = _align(off, 4)
        o_nv = off
        (nv,) = _U32.unpack_from(raw, base + off)
        off = _align(off + 4, 8)
        o_qvel = off
        off += 8 * nv
        off = _align(off, 8)
        o_flat = off  # pose (7), twist (6), com (3 + 3), feet (3 + 3), wrenches (6 + 6)
        off += 8 * 37
        o_contact = off
        off += 2
        off = _align(off, 8)
        o_torque = off
        off += 8 * 10
        o_mode = off
        off += 1
        off = _align(off, 8)
        off += 8 * 3  # angular_momentum (not read here; part of the size check)
        size = base + off
        if len(raw) < size:
            raise ValueError(
                f'CassieState of {len(raw)} bytes, expected {size} for nq = {nq}, nv = {nv}'
            )
        key = (len(raw), n_frame, nq, nv)
        layout = dict(
            tick=base + o_tick,
            nq_at=base + o_nq,
            nv_at=base + o_nv,
            nq=nq,
            nv=nv,
            qpos=base + o_qpos,
            qvel=base + o_qvel,
            flat=base + o_flat,
            contact=base + o_contact,
            torque=base + o_torque,
            mode=base + o_mode,
            # float64 indices from qpos (all these offsets are 8-byte aligned)
            qvel_index=(o_qvel - o_qpos) // 8,
            flat_index=(o_flat - o_qpos) // 8,
        )
        return key, layout

    def layout(self, raw: bytes) -> dict:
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

    def decode(self, raw: bytes) -> tuple[Observation, int]:
        """(observation, CassieState.mode) of one serialized CassieState.

        qpos, qvel and the flat block are 8-byte aligned float64 runs with one 8-byte slot (nv
        and its padding) between qpos and qvel: one copy of the whole run, then views into it.
        """
        lay = self.layout(raw)
        sec, nsec = _STAMP.unpack_from(raw, 4)
        i_v, i_f = lay['qvel_index'], lay['flat_index']
        buf = np.frombuffer(raw, np.float64, i_f + 25, lay['qpos']).copy()
        c = raw[lay['contact'] : lay['contact'] + 2]
        obs = Observation(
            t_s=sec + 1e-9 * nsec,
            qpos=buf[: lay['nq']],
            qvel=buf[i_v : i_v + lay['nv']],
            p_com_in_world=buf[i_f + 13 : i_f + 16],
            v_com_in_world=buf[i_f + 16 : i_f + 19],
            p_left_foot_in_world=buf[i_f + 19 : i_f + 22],
            p_right_foot_in_world=buf[i_f + 22 : i_f + 25],
            contact=np.array([c[0] != 0, c[1] != 0]),
            tick=struct.unpack_from('<Q', raw, lay['tick'])[0],
        )
        return obs, raw[lay['mode']]

    @staticmethod
    def stamp_and_tick(raw: bytes) -> tuple[int, int, int]:
        """(sec, nanosec, tick) read straight from the bytes (for the command's header)."""
        sec, nsec = _STAMP.unpack_from(raw, 4)
        (n_frame,) = _U32.unpack_from(raw, 12)
        o_tick = 4 + _align(12 + n_frame, 8)
        return sec, nsec, struct.unpack_from('<Q', raw, o_tick)[0]


def _header_fmt(frame_id: str) -> tuple[list[str], int, bytes]:
    """struct format pieces of a std_msgs/Header, its payload size and the frame bytes."""
    frame = frame_id.encode() + b'\x00'
    return ['<4s', 'iI', 'I', f'{len(frame)}s'], 8 + 4 + len(frame), frame


class CommandWriter:
    """Serialized downstep_msgs/TorqueCommand: header (stamp = the state's), tick, torque[10]."""

    def __init__(self, frame_id: str = FRAME_ID):
        fmt, off, self._frame = _header_fmt(frame_id)
        pad = (-off) % 8
        if pad:
            fmt.append(f'{pad}x')
        fmt.append(f'Q{N_TORQUE}d')
        self._struct = struct.Struct(''.join(fmt))

    def pack(self, sec: int, nsec: int, tick: int, torque) -> bytes:
        return self._struct.pack(
            ENCAPSULATION, sec, nsec, len(self._frame), self._frame, tick, *torque
        )


class StatusWriter:
    """Serialized downstep_msgs/ControllerStatus from the core's ControllerStatus."""

    def __init__(self, frame_id: str = FRAME_ID):
        fmt, off, self._frame = _header_fmt(frame_id)

        def align(n):
            nonlocal off
            pad = (-off) % n
            if pad:
                fmt.append(f'{pad}x')
            off += pad

        align(8)
        fmt.append('Q')  # tick
        off += 8
        fmt.append('BB')  # domain, stance_leg
        off += 2
        align(4)
        fmt.append('ii')  # qp_status, qp_iterations
        off += 8
        align(8)
        fmt.append('dd??')  # qp_solve_time, tick_time, backup_in_use, fallback_in_use
        off += 18
        align(8)
        fmt.append('8d')  # grf_left_z .. z_com_actual
        self._struct = struct.Struct(''.join(fmt))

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
    """The ControllerStatus message's fields (for the slow path / tests)."""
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


def torque_is_finite(torque: np.ndarray) -> bool:
    return bool(np.isfinite(torque).all()) and torque.shape == (N_TORQUE,)
