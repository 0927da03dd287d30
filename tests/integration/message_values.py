"""Fill any ROS 2 message with distinct non-default values; compare messages field by field.

Driven by `get_fields_and_field_types()`, so a field added to a message is covered without
touching the tests.
"""

from dataclasses import dataclass
import importlib
import itertools
import math
import re

import numpy as np

_INTEGER_RANGES = {
    'int8': (-(2**7), 2**7 - 1),
    'uint8': (0, 2**8 - 1),
    'int16': (-(2**15), 2**15 - 1),
    'uint16': (0, 2**16 - 1),
    'int32': (-(2**31), 2**31 - 1),
    'uint32': (0, 2**32 - 1),
    'int64': (-(2**63), 2**63 - 1),
    'uint64': (0, 2**64 - 1),
    'char': (0, 2**8 - 1),
    'byte': (0, 2**8 - 1),
}
_FLOATS = ('float', 'double', 'float32', 'float64', 'long double')
_SEQUENCE_RE = re.compile(r'^sequence<(.+?)(?:,\s*(\d+))?>$')
_ARRAY_RE = re.compile(r'^(.+)\[(\d+)\]$')
_STRING_RE = re.compile(r'^w?string(?:<=(\d+))?$')


@dataclass(frozen=True)
class FieldType:
    """A parsed `get_fields_and_field_types()` type string."""

    base: str  # basic type name, 'string', or 'pkg/Name'
    kind: str  # 'scalar', 'array', 'sequence'
    size: int | None = None  # array size or sequence bound
    string_bound: int | None = None

    @classmethod
    def parse(cls, text: str) -> 'FieldType':
        match = _SEQUENCE_RE.match(text)
        if match:
            inner = cls.parse(match.group(1))
            return cls(
                inner.base,
                'sequence',
                int(match.group(2)) if match.group(2) else None,
                inner.string_bound,
            )
        match = _ARRAY_RE.match(text)
        if match:
            inner = cls.parse(match.group(1))
            return cls(inner.base, 'array', int(match.group(2)), inner.string_bound)
        match = _STRING_RE.match(text)
        if match:
            return cls('string', 'scalar', None, int(match.group(1)) if match.group(1) else None)
        return cls(text, 'scalar')

    @property
    def nested(self) -> bool:
        return '/' in self.base


def message_class(type_name: str):
    """'pkg/Name' or 'pkg/msg/Name' -> the Python class."""
    parts = type_name.split('/')
    package, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f'{package}.msg'), name)


class DistinctValues:
    """A source of scalar values that differ from each other and from the type's default."""

    def __init__(self, start: int = 1):
        self._counter = itertools.count(start)

    def scalar(self, base: str, string_bound: int | None = None):
        k = next(self._counter)
        if base == 'boolean' or base == 'bool':
            return True  # the only non-default value
        if base in _FLOATS:
            return k + 0.25  # exact in float32 and float64
        if base == 'octet':
            return bytes([k % 255 + 1])
        if base in _INTEGER_RANGES:
            low, high = _INTEGER_RANGES[base]
            return (k % (high - max(low, 0))) + 1 if low >= 0 else (k % high) + 1
        if base == 'string':
            text = f'v{k}'
            return text if string_bound is None else text[:string_bound] or 'x'
        raise ValueError(f'unknown basic type {base!r}')


def fill(msg, values: DistinctValues | None = None, sequence_length: int = 3):
    """Set every field of `msg` (recursively) to distinct non-default values; returns `msg`."""
    values = values or DistinctValues()
    for name, type_text in msg.get_fields_and_field_types().items():
        field_type = FieldType.parse(type_text)
        if field_type.kind == 'scalar':
            if field_type.nested:
                fill(getattr(msg, name), values, sequence_length)
            else:
                setattr(msg, name, values.scalar(field_type.base, field_type.string_bound))
            continue
        n = (
            field_type.size
            if field_type.kind == 'array'
            else min(sequence_length, field_type.size or sequence_length)
        )
        if field_type.nested:
            cls = message_class(field_type.base)
            setattr(msg, name, [fill(cls(), values, sequence_length) for _ in range(n)])
        elif field_type.base in ('boolean', 'bool'):
            # Two values only: a pattern that is not all default.
            setattr(msg, name, [i % 2 == 0 for i in range(n)])
        else:
            setattr(
                msg,
                name,
                [values.scalar(field_type.base, field_type.string_bound) for _ in range(n)],
            )
    return msg


def leaves(msg, prefix: str = ''):
    """(path, value) of every basic-typed value in `msg`, arrays element by element."""
    for name, type_text in msg.get_fields_and_field_types().items():
        field_type = FieldType.parse(type_text)
        value = getattr(msg, name)
        path = f'{prefix}{name}'
        if field_type.kind == 'scalar':
            if field_type.nested:
                yield from leaves(value, path + '.')
            else:
                yield path, value
        else:
            items = list(value)
            yield f'{path}.__len__', len(items)
            for i, item in enumerate(items):
                if field_type.nested:
                    yield from leaves(item, f'{path}[{i}].')
                else:
                    yield f'{path}[{i}]', item


def _same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float) or isinstance(a, np.floating):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def differences(expected, actual) -> list[str]:
    """Every leaf path where `actual` differs from `expected` (empty: equal)."""
    exp, act = dict(leaves(expected)), dict(leaves(actual))
    out = [
        f'{path}: expected {exp.get(path)!r}, got {act.get(path)!r}'
        for path in sorted(set(exp) | set(act))
        if path not in exp or path not in act or not _same(exp[path], act[path])
    ]
    return out
