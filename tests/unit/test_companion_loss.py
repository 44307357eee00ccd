"""What each autopilot is set up to do when its companion dies: the profiles' parameters,
their wire encoding, and the one-at-a-time set-and-confirm bookkeeping."""

from __future__ import annotations

import struct

import pytest

from companion.autopilot.failsafe_setup import RETRY_AFTER_REFUSAL, FailsafeSetup
from companion.autopilot.profiles import UNIDENTIFIED, param_matches, profile_for
from companion.autopilot.profiles.base import PARAM_INT8, PARAM_INT16, PARAM_INT32, PARAM_REAL32
from companion.config import AutopilotConfig

PX4, AP = profile_for(12), profile_for(3)


def test_the_default_is_land_and_nothing_else_is_accepted() -> None:
    assert AutopilotConfig().on_companion_loss == "land"
    assert AutopilotConfig(on_companion_loss="hold").on_companion_loss == "hold"
    with pytest.raises(ValueError, match="on_companion_loss"):
        AutopilotConfig(on_companion_loss="hover")  # type: ignore[arg-type]


def test_px4_leaves_offboard_for_land_or_hold_after_one_second() -> None:
    assert PX4.companion_loss_params("land", 1) == {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 4}
    assert PX4.companion_loss_params("hold", 1) == {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5}
    assert PX4.param_type("COM_OBL_RC_ACT") == PARAM_INT32
    assert PX4.param_type("COM_OF_LOSS_T") == PARAM_REAL32


def test_ardupilot_lands_through_its_gcs_failsafe_fed_by_our_heartbeat() -> None:
    land = AP.companion_loss_params("land", 7)
    assert land == {
        "GUID_TIMEOUT": 1.0, "SYSID_MYGCS": 7, "FS_GCS_TIMEOUT": 3.0, "FS_GCS_ENABLE": 5,
    }  # fmt: skip
    assert list(land)[-1] == "FS_GCS_ENABLE"  # switched on only once it watches us
    assert AP.companion_loss_params("hold", 7) == {"GUID_TIMEOUT": 1.0}  # stop, then hover
    assert (AP.param_type("SYSID_MYGCS"), AP.param_type("FS_GCS_ENABLE")) == (
        PARAM_INT16, PARAM_INT8,
    )  # fmt: skip


def test_an_unknown_autopilot_is_asked_for_nothing() -> None:
    assert UNIDENTIFIED.companion_loss_params("land", 1) == {}
    assert profile_for(0).companion_loss_params("hold", 1) == {}


def test_px4_carries_integers_bytewise_and_ardupilot_by_c_cast() -> None:
    carried, kind = PX4.encode_param("COM_OBL_RC_ACT", 4.0)
    assert kind == PARAM_INT32 and struct.pack("<f", carried) == struct.pack("<i", 4)
    assert PX4.decode_param(carried, kind) == 4.0
    assert PX4.encode_param("COM_OF_LOSS_T", 1.0) == (1.0, PARAM_REAL32)
    assert AP.encode_param("FS_GCS_ENABLE", 5.0) == (5.0, PARAM_INT8)
    assert AP.decode_param(5.0, PARAM_INT8) == 5.0
    assert param_matches(0.1, struct.unpack("<f", struct.pack("<f", 0.1))[0])  # float32
    assert not param_matches(4.0, 5.0) and not param_matches(1.0, float("nan"))


def test_setup_sends_in_order_each_until_read_back() -> None:
    s = FailsafeSetup({"A": 1.0, "B": 4.0}, timeout=0.5, retries=1)
    assert s.why == "configuring failsafe: A" and not s.done
    assert s.due(0.0) == "A" and s.due(0.1) is None  # waits for its answer
    assert not s.answer("B", 0.0)  # a stale read-back of the next one: noted, not taken
    assert s.answer("A", 1.0) and s.current == "B"
    assert s.due(0.2) == "B"  # the next at once
    assert not s.answer("Z", 1.0)  # not ours
    assert s.answer("B", 4.0) and s.done and s.why == ""
    assert not s.answer("A", 0.0) and not s.done  # changed by someone: set again
    assert s.due(0.3) == "A"


def test_setup_gives_a_clear_reason_after_its_retries_then_tries_again() -> None:
    s = FailsafeSetup({"COM_OBL_RC_ACT": 4.0}, timeout=0.5, retries=1)
    assert s.due(0.0) == "COM_OBL_RC_ACT"
    s.answer("COM_OBL_RC_ACT", 0.0)  # refused: reads back the old value
    assert s.due(0.5) == "COM_OBL_RC_ACT"  # one retry
    assert s.due(1.0) is None
    assert s.why == (
        "failsafe not configured: the autopilot did not take COM_OBL_RC_ACT = 4 "
        "(it reads back 0); retrying"
    )
    assert s.due(1.0 + RETRY_AFTER_REFUSAL - 0.1) is None
    assert s.due(1.0 + RETRY_AFTER_REFUSAL) == "COM_OBL_RC_ACT"
    assert s.answer("COM_OBL_RC_ACT", 4.0) and s.done and not s.refused
