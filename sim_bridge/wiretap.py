"""Every message in and out of every vehicle, with timestamps, for tests and for people."""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from sim_bridge.mavlink import Message


@dataclass(frozen=True)
class TapRecord:
    """One message crossing a vehicle's link (``direction`` is "in" or "out")."""

    sim_time: float
    vehicle: int
    direction: str
    link: str
    msg: Message

    @property
    def msg_type(self) -> str:
        return str(self.msg.get_type())


class WireTap:
    """A bounded in-memory record (newest kept) and, optionally, a JSON-lines file."""

    def __init__(
        self, capacity: int = 200_000, path: str | Path | None = None, line_buffered: bool = False
    ) -> None:
        """``line_buffered``: one write per record, so several processes appending to one
        file (simulator workers) never split a line."""
        self.capacity = capacity
        self._records: deque[TapRecord] = deque(maxlen=max(capacity, 1))
        buffering = 1 if line_buffered else -1
        self._file: IO[str] | None = (
            open(path, "a", encoding="utf-8", buffering=buffering) if path else None  # noqa: SIM115
        )

    @property
    def enabled(self) -> bool:
        return self.capacity > 0 or self._file is not None

    def record(
        self, sim_time: float, vehicle: int, direction: str, link: str, msg: Message
    ) -> None:
        rec = TapRecord(sim_time, vehicle, direction, link, msg)
        if self.capacity > 0:
            self._records.append(rec)
        if self._file is not None:
            self._file.write(json.dumps(_line(rec)) + "\n")

    def records(
        self,
        vehicle: int | None = None,
        direction: str | None = None,
        msg_type: str | None = None,
        link: str | None = None,
    ) -> list[TapRecord]:
        """Records matching every filter given (oldest first)."""
        return [
            r for r in list(self._records)
            if (vehicle is None or r.vehicle == vehicle)
            and (direction is None or r.direction == direction)
            and (msg_type is None or r.msg_type == msg_type)
            and (link is None or r.link == link)
        ]  # fmt: skip

    def rate(
        self,
        msg_type: str,
        vehicle: int,
        direction: str,
        since: float,
        until: float,
        link: str | None = None,
    ) -> float:
        """Messages per second of simulated time over [since, until)."""
        n = sum(
            1
            for r in self.records(vehicle, direction, msg_type, link)
            if since <= r.sim_time < until
        )
        return n / max(until - since, 1e-9)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _line(rec: TapRecord) -> dict[str, Any]:
    fields = rec.msg.to_dict()
    for k, v in list(fields.items()):
        if isinstance(v, bytes | bytearray):
            fields[k] = v.hex()
    return {
        "t": round(rec.sim_time, 4),
        "vehicle": rec.vehicle,
        "dir": rec.direction,
        "link": rec.link,
        "src": [rec.msg.get_srcSystem(), rec.msg.get_srcComponent()],
        **fields,
    }
