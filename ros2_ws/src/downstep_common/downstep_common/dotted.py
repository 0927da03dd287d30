"""Dotted parameter names ('terrain.default_length_m') <-> nested dicts, as ROS parameters of
nested parameter dataclasses come and as their YAML files hold them (pure)."""

from __future__ import annotations


def set_dotted(nested: dict, name: str, value) -> None:
    """Set `a.b.c` = value in nested dicts, creating the parents."""
    *parents, leaf = name.split('.')
    d = nested
    for p in parents:
        d = d.setdefault(p, {})
    d[leaf] = value


def nest_dotted(flat: dict) -> dict:
    """{'a.b': 1, 'c': 2} -> {'a': {'b': 1}, 'c': 2}."""
    nested: dict = {}
    for name, value in flat.items():
        set_dotted(nested, name, value)
    return nested
