"""The per-run command channel: the token the bridge draws at start and the topic it names.

Pure (no rclpy). The bridge takes torque commands from `topic_of(token)` only and latches
downstep_msgs/CommandChannel (token, topic) on CHANNEL_TOPIC; the controller publishes on the
topic of the channel it received. A topic of its own keeps the controller's command in a DDS
reader of its own: a publisher on any other topic is never matched with it, so neither its
messages nor its rate can evict the command from the bridge's keep_last queue (the
cassie_mujoco_bridge README, "Whose commands count").
"""

from __future__ import annotations

import re
import secrets

CHANNEL_TOPIC = '/cassie/command_channel'  # latched downstep_msgs/CommandChannel [-]
UNPAIRED_TOPIC = '/cassie/torque_command'  # commands here carry no token: counted, ignored [-]
_PREFIX = f'{UNPAIRED_TOPIC}/run_'
_TOPIC_RE = re.compile(rf'^{re.escape(_PREFIX)}([0-9a-f]{{16}})$')


def new_token() -> int:
    """A fresh per-run token: 64 random bits from the OS, never 0."""
    while True:
        token = secrets.randbits(64)
        if token:
            return token


def topic_of(token: int) -> str:
    """The command topic of `token`: /cassie/torque_command/run_<16 hex digits>."""
    if not (isinstance(token, int) and 0 < token < 2**64):
        raise ValueError(f'a command token is an integer in [1, 2^64), got {token!r}')
    return f'{_PREFIX}{token:016x}'


def is_channel_topic(topic: str) -> bool:
    """True for a command channel topic of any run (/cassie/torque_command/run_<16 hex>)."""
    return _TOPIC_RE.match(topic) is not None


def check_channel(token: int, topic: str) -> str:
    """'' when (token, topic) is a well-formed channel (the topic is token's), else why not."""
    m = _TOPIC_RE.match(topic)
    if m is None:
        return f'topic {topic!r} is not {_PREFIX}<16 hex digits>'
    if int(m.group(1), 16) != token or token == 0:
        return f'topic {topic!r} does not name token {token:#x}'
    return ''
