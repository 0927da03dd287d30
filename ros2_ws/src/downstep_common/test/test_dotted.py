"""Dotted parameter names <-> nested dicts."""

from downstep_common.dotted import nest_dotted, set_dotted


def test_nest_dotted_builds_the_parents_and_keeps_plain_names():
    assert nest_dotted({'a.b': 1, 'a.c.d': 2, 'e': 3}) == {'a': {'b': 1, 'c': {'d': 2}}, 'e': 3}


def test_set_dotted_overrides_one_leaf_and_keeps_its_siblings():
    d = {'terrain': {'default_length_m': 0.3, 'friction': 1.0}}
    set_dotted(d, 'terrain.default_length_m', 0.45)
    assert d == {'terrain': {'default_length_m': 0.45, 'friction': 1.0}}
