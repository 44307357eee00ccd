"""A state's two copies taken in different drains: the second is a duplicate, not a replay.

A state that may be urgent is published on its sender's state key and again, the same bytes,
on its urgent key (:mod:`companion.bus.zenoh_bus`). The urgent copy comes by a callback, the
state through Zenoh's ring: either can be taken a drain before the other (the urgent copy
overtaking its ring copy, or a drain falling between the two), and the later one then reached
the neighbour table as an old sequence number and counted once as ``replayed``. Here the copy
taken first is kept (one per key, bounded) and the first copy of exactly those bytes from the
*other* source is dropped and counted as a duplicate. Only those bytes, only from the other
key, only once: a replay of an older state (other bytes), or of the same bytes again, goes on
to the table, which refuses it as ``replayed``.
"""

from __future__ import annotations

MAX_KEPT = 256  # keys remembered (a flood of keys is bounded; the oldest go first)


class Overtaken:
    """Per state key, the copy taken whose twin (same bytes, the other key) has not come."""

    def __init__(self, cap: int = MAX_KEPT) -> None:
        self._taken: dict[str, tuple[bytes, bool]] = {}  # key → (bytes, from the urgent key)
        self._cap = cap
        self.duplicates = 0  # second copies dropped

    def __bool__(self) -> bool:
        return bool(self._taken)

    def took(self, key: str, data: bytes, urgent: bool) -> None:
        """A copy of state key ``key`` was taken (``urgent``: from its urgent key) without
        its twin from the other key (the same bytes held already: kept as they were)."""
        taken = self._taken
        held = taken.get(key)
        if held is not None and held[0] == data:
            return  # already held, from the key it came on first
        if taken.pop(key, None) is None and len(taken) >= self._cap:
            del taken[next(iter(taken))]
        taken[key] = (data, urgent)

    def twin(self, key: str, data: bytes, urgent: bool) -> bool:
        """Whether ``data`` (``urgent``: from the urgent key) is the twin of the copy taken
        from the other key (then it is forgotten: a third copy is no twin)."""
        if self._taken.get(key) != (data, not urgent):
            return False
        del self._taken[key]
        self.duplicates += 1
        return True
