"""A tlog of the MAVSDK driver's link, which MAVSDK itself does not write.

MAVSDK owns the sockets, so the log taps them: a second, ``raw://`` connection with
forwarding on both, whose "bytes to be sent" are written as a tlog (each frame as an
8-byte big-endian µs timestamp and the frame, as pymavlink's tlogs). MAVSDK forwards to it
everything the autopilot sends, and sends it its own messages to every connection that
has the target system: so that includes the raw one, :meth:`MavsdkTlog.claim` hands it
one PING of that system id (targeted at nobody: system 250, dropped by every autopilot).
What MAVSDK sends before the claim (only what it asks right after discovery) is missing.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from mavsdk.enums import ForwardingOption
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.diag_file import DiagnosticFile

NOBODY = 250  # the PING's target system and component: no autopilot answers it
_CLAIM_COMPONENT = 250  # the PING's source component (not the autopilot's own)


class MavsdkTlog:
    """The tlog of one MAVSDK instance's link (callbacks on MAVSDK's thread)."""

    def __init__(self, sdk: Any, path: str) -> None:
        self._file: DiagnosticFile | None = DiagnosticFile(path, "tlog")
        self._lock = threading.Lock()
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._sdk = sdk
        self.claimed: int | None = None
        self.frames = 0
        sdk.add_any_connection_with_forwarding("raw://", ForwardingOption.ON)
        sdk.subscribe_raw_bytes_to_be_sent(self._write)

    def claim(self, sysid: int) -> None:
        """Make MAVSDK send what it sends to ``sysid`` to the log as well (once per id)."""
        if self.claimed == sysid:
            return
        enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=_CLAIM_COMPONENT)
        self._sdk.pass_received_raw_bytes(bytes(enc.ping_encode(0, 0, NOBODY, NOBODY).pack(enc)))
        self.claimed = sysid

    def _write(self, data: bytes) -> None:
        usec = int(time.time() * 1e6) & ~3
        with self._lock:
            if self._file is None:
                return
            for msg in self._parser.parse_buffer(bytes(data)) or []:
                if msg.get_type() != "BAD_DATA":
                    self._file.write(struct.pack(">Q", usec) + bytes(msg.get_msgbuf()))
                    self.frames += 1

    def flush(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.flush()

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
