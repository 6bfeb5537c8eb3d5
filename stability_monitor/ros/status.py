"""A ``/diagnostics`` status that does not flap: raised levels are held, changes paced."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: A raised level is held at least this long before a lower one is shown [s].
HOLD = 0.5
#: Level changes are published at most this often [s] (five a second).
MIN_INTERVAL = 0.2
#: Longest message kept [characters].
MAX_MESSAGE = 500


class HeldStatus:
    """The level and message of one status, held and paced for publishing.

    A higher level shows at once (at the next publishing slot); a lower one only after the
    higher has been shown for :data:`HOLD`, so a condition flapping at the sample rate
    reads as its worst level, not as a stream of level changes.

    Args:
        level: The initial level.
        message: The initial message.
        merge: Keep different messages of one level seen within :data:`HOLD` together
            (the node's input problems); else the latest replaces the former (balance).
    """

    def __init__(self, level: int, message: str, *, merge: bool = True) -> None:
        self.merge = merge
        self.level = level
        self.message = message
        self.raised_at = -float('inf')
        self.updated_at = -float('inf')
        self.published_level: int | None = None
        self.published_at = -float('inf')

    def set(self, level: int, message: str, now: float) -> None:
        """A new observation at ``now`` [s, monotonic].

        Messages of the same level within :data:`HOLD` of each other are kept together
        (a dropped wrench and the stale wrench it causes), once each.
        """
        if level > self.level:
            self.level, self.message, self.raised_at = level, message, now
        elif level == self.level:
            recent = now - self.updated_at < HOLD
            if self.merge and recent and message not in self.message:
                self.message = f'{self.message}; {message}'[:MAX_MESSAGE]
            elif not (self.merge and recent):
                self.message = message
        elif now - self.raised_at >= HOLD:
            self.level, self.message = level, message
        else:
            return
        self.updated_at = now

    def due(self, now: float) -> bool:
        """Whether a level change waits to be published and its slot has come."""
        return self.level != self.published_level and now - self.published_at >= MIN_INTERVAL

    def published(self, now: float) -> None:
        """Record that the current level went out at ``now``."""
        self.published_level = self.level
        self.published_at = now


def diagnostics_array(name: str, inputs: HeldStatus, balance: HeldStatus,
                      counters: dict[str, int], events: dict[str, object]) -> DiagnosticArray:
    """The node's ``/diagnostics``: ``<name>: inputs`` and ``<name>: balance``.

    The inputs status carries the counters, the balance status the stability events
    (the count of each kind that ended, the last one).
    """
    first = DiagnosticStatus(level=bytes([inputs.level]), name=f'{name}: inputs',
                             message=inputs.message[:MAX_MESSAGE], hardware_id=name)
    first.values = [KeyValue(key=key, value=str(value)) for key, value in counters.items()]
    second = DiagnosticStatus(level=bytes([balance.level]), name=f'{name}: balance',
                              message=balance.message[:MAX_MESSAGE], hardware_id=name)
    second.values = [KeyValue(key=key, value=str(value)) for key, value in events.items()]
    return DiagnosticArray(status=[first, second])
