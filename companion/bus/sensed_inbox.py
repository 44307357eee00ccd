"""The sensed-obstacle messages heard between two ticks: newest per sender, bounded.

Zenoh's callback only copies (:meth:`SensedInbox.arrive`, under a lock); the daemon's
tick decodes (:meth:`SensedInbox.drain`): a bad payload is dropped and counted, never
raised. At most ``MAX_SENSED_SENDERS`` senders are kept between two drains, and a payload
longer than the format allows is counted without being copied.
"""

from __future__ import annotations

import threading
from collections import Counter

from companion.bus.codec import PayloadError
from companion.bus.sensed_codec import MAX_SENSED_BYTES, decode_sensed
from companion.bus.vocabulary import SwarmKeys
from companion.mission.sensing import Sensed

MAX_SENSED_SENDERS = 256


class SensedInbox:
    """The newest payload per ``sensed/<id>`` key, decoded once per drain."""

    def __init__(self, keys: SwarmKeys, vehicle: int) -> None:
        self.keys, self.vehicle = keys, vehicle
        self._lock = threading.Lock()
        self._newest: dict[str, bytes | None] = {}  # None: too long, counted
        self._dropped = 0

    def arrive(self, key: str, size: int, data: bytes | None) -> None:
        """One sample (``data`` None when ``size`` exceeds the format: not copied)."""
        with self._lock:
            if key not in self._newest and len(self._newest) >= MAX_SENSED_SENDERS:
                self._dropped += 1
                return
            self._newest[key] = data if size <= MAX_SENSED_BYTES else None

    def drain(self) -> tuple[dict[int, list[Sensed]], Counter[str]]:
        """Per sender (not us), what it shares; and the rejects by reason."""
        with self._lock:
            newest, self._newest = self._newest, {}
            dropped, self._dropped = self._dropped, 0
        rejects: Counter[str] = Counter()
        if dropped:
            rejects["reject_excess_sensed"] += dropped
        out: dict[int, list[Sensed]] = {}
        for key, data in newest.items():
            vid = self.keys.vehicle_in(key, "sensed")
            if vid is None:
                rejects["reject_key"] += 1
                continue
            if vid == self.vehicle:
                continue
            if data is None:
                rejects["reject_sensed_oversize"] += 1
                continue
            try:
                out[vid] = decode_sensed(data, vid)
            except PayloadError as err:
                rejects[f"reject_sensed_{err.reason}"] += 1
        return out, rejects
