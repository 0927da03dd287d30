"""Cheap reads from serialized CDR messages (no decoding): the leading time stamp."""

import struct

_LE = struct.Struct('<iI')
_BE = struct.Struct('>iI')
# Encapsulation identifiers (first 2 bytes): CDR_BE, CDR_LE, PL_CDR_BE, PL_CDR_LE.
_LITTLE_ENDIAN_IDS = (b'\x00\x01', b'\x00\x03')
_BIG_ENDIAN_IDS = (b'\x00\x00', b'\x00\x02')


def leading_stamp_ns(data: bytes) -> int | None:
    """The builtin_interfaces/Time at the start of a message's CDR payload, in ns; None if short.

    Valid for types whose first field is a std_msgs/Header or a builtin_interfaces/Time (the
    stamp's int32 sec and uint32 nanosec follow the 4-byte encapsulation header).
    """
    if len(data) < 12:
        return None
    kind = data[:2]
    if kind in _LITTLE_ENDIAN_IDS:
        sec, nanosec = _LE.unpack_from(data, 4)
    elif kind in _BIG_ENDIAN_IDS:
        sec, nanosec = _BE.unpack_from(data, 4)
    else:
        return None
    return sec * 1_000_000_000 + nanosec
