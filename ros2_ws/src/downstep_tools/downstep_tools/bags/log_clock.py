"""The recorder's log time: the sim clock (the latest /clock received) at each message's
receipt, never decreasing; what is received before the first /clock waits for it (no ROS)."""

from collections.abc import Callable
from dataclasses import dataclass

LOG_TIMES = ('clock', 'receive')
# Messages held while no /clock has arrived; past this the bag uses the receive time [messages]
PENDING_LIMIT = 100_000

# write(channel_id, data, log_time_ns, publish_time_ns, sequence), as BagWriter.write
Write = Callable[[int, bytes, int, int, int | None], None]


@dataclass
class _Held:
    channel_id: int
    data: bytes
    t_receive_ns: int
    t_publish_ns: int
    sequence: int | None


class LogClock:
    """Gives every received message its log time and passes it on to `write`.

    mode 'clock': log_time = the largest /clock value received so far (`clock()` is called for
    each /clock message before that message itself is written, so a /clock message is logged
    at its own time). A /clock that goes back (a restarted simulator) does not move the log
    time back; it is counted in `clock_regressions`. Messages received before the first /clock
    are held and written, in the order received, at the first /clock's time, so a bag's
    timeline is the span of /clock it holds. If no /clock arrives before `finish()` or more
    than `pending_limit` messages wait for one, the held messages and every later one are
    written at their receive time (wall clock): `mode` becomes 'receive' and `fallback` says
    why.

    mode 'receive': log_time = the receive time (wall clock) of each message.
    """

    def __init__(self, write: Write, mode: str = 'clock', pending_limit: int = PENDING_LIMIT):
        if mode not in LOG_TIMES:
            raise ValueError(f'log time {mode!r} not supported; accepted: {", ".join(LOG_TIMES)}')
        if pending_limit < 0:
            raise ValueError(f'pending_limit must be >= 0, got {pending_limit}')
        self._write = write
        self.mode = mode
        self.fallback: str | None = None
        self._pending_limit = pending_limit
        self._held: list[_Held] = []
        self.t_clock_ns: int | None = None  # the log time now (largest /clock so far) [ns]
        self.first_clock_ns: int | None = None  # [ns]
        self.clock_messages = 0
        self.clock_regressions = 0  # /clock values below an earlier one [-]
        self.held_before_clock = 0  # messages received before the first /clock [-]
        self.first_receive_ns: int | None = None  # wall receive time span of the messages [ns]
        self.last_receive_ns: int | None = None

    def clock(self, t_clock_ns: int) -> None:
        """A /clock message with this value was received [ns]."""
        self.clock_messages += 1
        if self.mode != 'clock':
            return
        if self.t_clock_ns is None:
            self.t_clock_ns = self.first_clock_ns = t_clock_ns
            held, self._held = self._held, []
            for h in held:
                self._write(h.channel_id, h.data, t_clock_ns, h.t_publish_ns, h.sequence)
        elif t_clock_ns < self.t_clock_ns:
            self.clock_regressions += 1
        else:
            self.t_clock_ns = t_clock_ns

    def message(
        self,
        channel_id: int,
        data: bytes,
        t_receive_ns: int,
        t_publish_ns: int,
        sequence: int | None,
    ) -> None:
        """One received message: written now, or held until the first /clock."""
        if self.first_receive_ns is None:
            self.first_receive_ns = t_receive_ns
        self.last_receive_ns = t_receive_ns
        if self.mode == 'receive':
            self._write(channel_id, data, t_receive_ns, t_publish_ns, sequence)
        elif self.t_clock_ns is not None:
            self._write(channel_id, data, self.t_clock_ns, t_publish_ns, sequence)
        else:
            self.held_before_clock += 1
            self._held.append(_Held(channel_id, data, t_receive_ns, t_publish_ns, sequence))
            if len(self._held) > self._pending_limit:
                self._fall_back(
                    f'more than {self._pending_limit} messages received before any /clock'
                )

    def finish(self) -> None:
        """Write what is still held (no /clock arrived): at the receive time."""
        if self._held:
            self._fall_back('no /clock received')

    def _fall_back(self, why: str) -> None:
        self.mode, self.fallback = 'receive', why
        held, self._held = self._held, []
        for h in held:
            self._write(h.channel_id, h.data, h.t_receive_ns, h.t_publish_ns, h.sequence)

    def facts(self) -> dict:
        """What the counts JSON says about the time axes of the bag."""
        return {
            'log_time': 'sim_clock' if self.mode == 'clock' else 'receive',
            'log_time_fallback': self.fallback,
            'clock_messages': self.clock_messages,
            'clock_regressions': self.clock_regressions,
            'held_before_first_clock': self.held_before_clock,
            'first_clock_ns': self.first_clock_ns,
            'receive_start_time_ns': self.first_receive_ns,
            'receive_end_time_ns': self.last_receive_ns,
        }
