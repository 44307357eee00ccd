"""The one import of the MAVLink dialect (MAVLink 2, ardupilotmega ⊃ common).

pymavlink ships no type information, so its messages and encoders are typed as ``Any`` here.
"""

from __future__ import annotations

from typing import Any, TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mav

Message: TypeAlias = Any
Encoder: TypeAlias = Any  # a mav.MAVLink: packs messages with one system's ids and sequence

__all__ = ["Encoder", "Message", "mav"]
