"""downstep_common.command_channel: tokens, the topic they name, the channel check."""

from __future__ import annotations

from downstep_common import command_channel as cc
import pytest


def test_tokens_are_random_64_bit_and_never_zero():
    tokens = {cc.new_token() for _ in range(1000)}
    assert len(tokens) == 1000  # 1000 draws of 64 bits: a repeat would be a broken source
    assert all(0 < t < 2**64 for t in tokens)
    assert max(tokens) >= 2**60  # all 64 bits are drawn, not a small range


def test_the_topic_names_the_token_and_the_check_agrees():
    topic = cc.topic_of(0x1F)
    assert topic == '/cassie/torque_command/run_000000000000001f'
    assert topic.startswith(cc.UNPAIRED_TOPIC + '/')
    assert cc.check_channel(0x1F, topic) == ''
    assert 'does not name' in cc.check_channel(0x20, topic)
    for bad in ('/cassie/torque_command', topic + '0', topic.upper(), '/x/run_000000000000001f'):
        assert 'is not' in cc.check_channel(0x1F, bad), bad


@pytest.mark.parametrize('token', [0, -1, 2**64, 1.5, '1f'])
def test_a_bad_token_has_no_topic(token):
    with pytest.raises(ValueError, match='command token'):
        cc.topic_of(token)
