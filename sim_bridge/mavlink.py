"""The one import of the MAVLink dialect (MAVLink 2, ardupilotmega ⊃ common).

pymavlink ships no type information, so its messages and encoders are typed as ``Any`` here.
pymavlink 2.4.50's dialects lack PROTOCOL_VERSION (300); :class:`ProtocolVersion` packs it
by hand from the common.xml definition.
"""

from __future__ import annotations

import struct
from typing import Any, ClassVar, TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mav

Message: TypeAlias = Any
Encoder: TypeAlias = Any  # a mav.MAVLink: packs messages with one system's ids and sequence

PROTOCOL_VERSION_ID = 300
# CRC_EXTRA of PROTOCOL_VERSION, as generated from common.xml (mavlink_msg_protocol_version.h:
# MAVLINK_MSG_ID_PROTOCOL_VERSION_CRC 217, length 22).
PROTOCOL_VERSION_CRC_EXTRA = 217


class ProtocolVersion(mav.MAVLink_message):
    """PROTOCOL_VERSION: version, min_version, max_version (uint16, MAVLink version × 100),
    spec_version_hash and library_version_hash (8 bytes each)."""

    id = PROTOCOL_VERSION_ID
    msgname = "PROTOCOL_VERSION"
    fieldnames: ClassVar[list[str]] = [
        "version", "min_version", "max_version", "spec_version_hash", "library_version_hash",
    ]  # fmt: skip
    ordered_fieldnames: ClassVar[list[str]] = fieldnames
    crc_extra = PROTOCOL_VERSION_CRC_EXTRA
    unpacker = struct.Struct("<HHH8s8s")

    def __init__(
        self, version: int, min_version: int, max_version: int, spec_hash: bytes,
        library_hash: bytes,
    ) -> None:  # fmt: skip
        mav.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = list(spec_hash[:8].ljust(8, b"\0"))
        self.library_version_hash = list(library_hash[:8].ljust(8, b"\0"))

    def pack(self, mav_: Any, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.version, self.min_version, self.max_version, bytes(self.spec_version_hash),
            bytes(self.library_version_hash),
        )  # fmt: skip
        return bytes(self._pack(mav_, self.crc_extra, payload, force_mavlink1=force_mavlink1))


__all__ = ["Encoder", "Message", "ProtocolVersion", "mav"]
