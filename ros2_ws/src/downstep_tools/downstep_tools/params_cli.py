"""Command-line NAME=VALUE overrides of a frozen parameter dataclass, typed from its fields."""

from __future__ import annotations

from dataclasses import fields


def dataclass_overrides(items: list[str], cls, prog: str = 'sim_downstep') -> dict:
    """NAME=VALUE strings -> overrides of a parameter dataclass, each value converted to its
    field's type (float, int, bool: 1/true/yes, else the string); an unknown name or a missing
    '=' ends the program with a message that names the item and the class (SystemExit)."""
    kinds = {f.name: f.type for f in fields(cls)}
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name not in kinds:
            raise SystemExit(f'{prog}: unknown parameter {item!r} for {cls.__name__}')
        kind = kinds[name]
        if kind in (float, 'float'):
            out[name] = float(value)
        elif kind in (int, 'int'):
            out[name] = int(value)
        elif kind in (bool, 'bool'):
            out[name] = value.lower() in ('1', 'true', 'yes')
        else:
            out[name] = value
    return out


def name_value_overrides(items: list[str]) -> tuple[dict, list[str]]:
    """NAME=VALUE strings -> ({name: float, or the string if it is not a number}, errors):
    untyped overrides of a node's ROS parameters; each malformed item gives one error."""
    out, errors = {}, []
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or not name:
            errors.append(f'needs NAME=VALUE, got {item!r}')
            continue
        try:
            out[name] = float(value)
        except ValueError:
            out[name] = value
    return out, errors
