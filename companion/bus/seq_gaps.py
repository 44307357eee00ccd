"""Neighbours' states lost on the way: the gaps in each sender's sequence numbers.

Counted over every sample drained from the bus (not only the one a tick uses: a sender's
older states superseded within one drain arrived, they were not lost), from the boot and
sequence read straight from the payload (:func:`companion.bus.codec.sender_sequence`). A
new boot starts a new sequence; a repeat or an older one (a replay, an urgent copy after
its ring copy) is neither heard nor missed. What Zenoh's ring dropped before our drain
counts as lost too: it never reached us. Pure, bounded.
"""

from __future__ import annotations

from collections.abc import Iterable

from companion.plausibility import serial_newer

MAX_GAP = 1000  # states counted missed between two of a sender's at most
MAX_SENDERS = 1024  # senders remembered; past that the table starts afresh


class SequenceGaps:
    """Per sender, its last (boot, sequence) heard."""

    def __init__(self) -> None:
        self._last: dict[int, tuple[int, int]] = {}

    def count(self, sender: int, idents: Iterable[tuple[int, int] | None]) -> tuple[int, int]:
        """``sender``'s samples of one drain, in arrival order, as (boot, sequence) (None: a
        payload that is no state): how many of them were heard, and how many states were
        missed before and between them."""
        last = self._last.get(sender)
        heard = missed = 0
        for ident in idents:
            if ident is None:
                continue
            if last is not None and last[0] == ident[0]:
                if not serial_newer(ident[1], last[1]):
                    continue
                missed += min((ident[1] - last[1] - 1) & 0xFFFFFFFF, MAX_GAP)
            heard += 1
            last = ident
        if last is not None:
            if sender not in self._last and len(self._last) >= MAX_SENDERS:
                self._last.clear()
            self._last[sender] = last
        return heard, missed
