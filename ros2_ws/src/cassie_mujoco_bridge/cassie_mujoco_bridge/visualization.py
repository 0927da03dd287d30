"""What viewers draw, as messages: /tf and /tf_static bytes, /robot_description, terrain markers.

- `TfWriter`: serialized tf2_msgs/TFMessage for a fixed list of (parent, child) frames, filled
  from numpy in place (XCDR1 little endian, as `downstep_common.cdr`): one message of the 23
  moving frames costs a few microseconds against about 200 us through rclpy's message classes
  (test/test_visualization.py compares every byte with rclpy's serialize_message).
- `terrain_markers`: visualization_msgs/MarkerArray of the terrain of a TerrainState: the
  level ground before and after the section (grey), the section at its current depth (red, with
  its riser walls), and a label with the kind, the depth and when it dropped.

No rclpy node code: the node publishes what these build (bytes: rclpy's serialize_message).
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .frames import WORLD_FRAME

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little endian


class TfWriter:
    """tf2_msgs/TFMessage bytes for the frames `names` [(parent, child), ...], every transform
    stamped alike."""

    def __init__(self, names):
        self.names = [(str(p), str(c)) for p, c in names]
        buf = bytearray()  # the payload (after the encapsulation header)

        def align(n: int) -> None:
            buf.extend(b'\x00' * ((-len(buf)) % n))

        def string(s: str) -> None:
            align(4)
            data = s.encode() + b'\x00'
            buf.extend(len(data).to_bytes(4, 'little'))
            buf.extend(data)

        buf.extend(len(self.names).to_bytes(4, 'little'))
        stamps, doubles = [], []
        for parent, child in self.names:
            align(4)
            stamps.append(len(buf))
            buf.extend(b'\x00' * 8)  # sec, nanosec
            string(parent)
            string(child)
            align(8)
            doubles.append(len(buf))
            buf.extend(b'\x00' * 56)  # translation x y z, rotation x y z w
        self._payload = buf
        self._sec = np.array(stamps) // 4  # uint32 index of each stamp's sec (nanosec follows)
        self._nsec = self._sec + 1
        first = np.array(doubles)[:, None] // 8  # float64 index of each translation x
        self._pos = first + np.arange(3)  # translation x y z
        self._quat = first + np.array([6, 3, 4, 5])  # w x y z in the message's x y z w
        self._u32 = np.frombuffer(buf, dtype='<u4', count=len(buf) // 4)
        self._f64 = np.frombuffer(buf, dtype='<f8', count=len(buf) // 8)

    def pack(self, t_ns: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> bytes:
        """The message: transform i = (pos[i], quat_wxyz[i]) of names[i], stamped t_ns."""
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        self._u32[self._sec] = sec
        self._u32[self._nsec] = nsec
        self._f64[self._pos] = pos
        self._f64[self._quat] = quat_wxyz
        return ENCAPSULATION + bytes(self._payload)


# --- terrain -----------------------------------------------------------------------------------

TERRAIN_NS = 'downstep_terrain'
GROUND_RGBA = (0.55, 0.58, 0.62, 1.0)
SECTION_RGBA = (0.75, 0.2, 0.2, 1.0)  # as the simulator's section box (sim._TERRAIN_RGBA)
TEXT_RGBA = (1.0, 1.0, 1.0, 1.0)
SLAB_M = 0.02  # thickness of the drawn ground surfaces [m]
WIDTH_M = 1.5  # width of the drawn ground along y [m]
GROUND_DRAWN_M = 10.0  # level ground drawn before and after the section [m]
CURB_DRAWN_M = 20.0  # length drawn of a curb (a section without end) [m]
KIND_NAMES = {0: 'planned', 1: 'unplanned'}


def _color(rgba) -> ColorRGBA:
    r, g, b, a = rgba
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _box(mid: int, stamp, x0: float, x1: float, z_top: float, height: float, rgba) -> Marker:
    m = Marker()
    m.header.frame_id = WORLD_FRAME
    m.header.stamp = stamp
    m.ns, m.id = TERRAIN_NS, mid
    m.type, m.action = Marker.CUBE, Marker.ADD
    m.pose.position.x = 0.5 * (x0 + x1)
    m.pose.position.z = z_top - 0.5 * height
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = float(x1 - x0), WIDTH_M, float(height)
    m.color = _color(rgba)
    m.lifetime = Duration()  # until replaced
    m.frame_locked = False
    return m


def terrain_label(kind: int, depth_m: float, current_depth_m: float, drop_time_s: float) -> str:
    """The label of a section, e.g. 'unplanned 10.0 cm: dropped at 5.213 s'."""
    name = KIND_NAMES.get(int(kind), f'kind {kind}')
    text = f'{name} {100 * depth_m:.1f} cm'
    if math.isfinite(drop_time_s):
        return f'{text}: dropped at {drop_time_s:.3f} s'
    if current_depth_m > 0.0:
        return f'{text}: lowered'
    return f'{text}: level until the swing foot approaches'


def terrain_markers(
    stamp,
    active: bool,
    kind: int,
    depth_m: float,
    current_depth_m: float,
    x_start_m: float,
    x_end_m: float,
    drop_time_s: float,
) -> MarkerArray:
    """The MarkerArray of a TerrainState's fields (stamp: builtin_interfaces/Time).

    Ids are fixed (0 ground before, 1 section, 2 ground after, 3 label, 4/5 the riser walls), so
    each message replaces the previous drawing; without a section only the DELETEALL marker and
    a level ground strip around x = 0 remain.
    """
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = WORLD_FRAME
    clear.header.stamp = stamp
    clear.ns, clear.action = TERRAIN_NS, Marker.DELETEALL
    out.markers.append(clear)
    if not active or not math.isfinite(x_start_m):
        level = _box(0, stamp, -GROUND_DRAWN_M, GROUND_DRAWN_M, 0.0, SLAB_M, GROUND_RGBA)
        out.markers.append(level)
        return out
    x_end = x_end_m if math.isfinite(x_end_m) else x_start_m + CURB_DRAWN_M
    d = max(float(current_depth_m), 0.0)
    ms = out.markers
    ms.append(_box(0, stamp, x_start_m - GROUND_DRAWN_M, x_start_m, 0.0, SLAB_M, GROUND_RGBA))
    ms.append(_box(1, stamp, x_start_m, x_end, -d, SLAB_M, SECTION_RGBA))
    if math.isfinite(x_end_m):
        ms.append(_box(2, stamp, x_end_m, x_end_m + GROUND_DRAWN_M, 0.0, SLAB_M, GROUND_RGBA))
    if d > 0.0:  # the risers: the drop at the start, the step up at the end
        ms.append(_box(4, stamp, x_start_m - SLAB_M, x_start_m, 0.0, d, GROUND_RGBA))
        if math.isfinite(x_end_m):
            ms.append(_box(5, stamp, x_end_m, x_end_m + SLAB_M, 0.0, d, GROUND_RGBA))
    label = Marker()
    label.header.frame_id = WORLD_FRAME
    label.header.stamp = stamp
    label.ns, label.id = TERRAIN_NS, 3
    label.type, label.action = Marker.TEXT_VIEW_FACING, Marker.ADD
    label.pose.position = Point(x=0.5 * (x_start_m + x_end), y=0.0, z=0.25)
    label.pose.orientation.w = 1.0
    label.scale.z = 0.08  # text height [m]
    label.color = _color(TEXT_RGBA)
    label.text = terrain_label(kind, depth_m, current_depth_m, drop_time_s)
    ms.append(label)
    return out


def _terrain_fields(m) -> tuple:
    return (m.active, m.kind, m.depth, m.current_depth, m.x_start, m.x_end, m.drop_time)


def terrain_marker_array(m) -> MarkerArray:
    """`terrain_markers` of a downstep_msgs/TerrainState message."""
    return terrain_markers(m.header.stamp, *_terrain_fields(m))


class TerrainMarkers:
    """The serialized MarkerArray of the latest TerrainState, rebuilt only when the terrain's
    fields change (a rebuild costs about 0.5 ms; the bridge publishes the terrain at 10 Hz).
    The markers keep the stamp of the TerrainState that last changed them."""

    def __init__(self):
        self._key = None
        self._bytes = b''

    def bytes_of(self, m) -> bytes:
        """For a downstep_msgs/TerrainState message `m`."""
        key = tuple(repr(v) for v in _terrain_fields(m))  # repr: NaN equals NaN
        if key != self._key:
            from rclpy.serialization import serialize_message

            self._key = key
            self._bytes = serialize_message(terrain_marker_array(m))
        return self._bytes
