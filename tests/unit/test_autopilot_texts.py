"""The autopilot's STATUSTEXTs: logged once per burst, chunks joined, pre-arm words kept."""

from __future__ import annotations

import logging

import pytest

from companion.autopilot.statustext import AutopilotTexts, log_level, mav_severity_of_mavsdk


def test_a_prearm_text_is_logged_once_and_explains_not_ready(
    caplog: pytest.LogCaptureFixture,
) -> None:
    texts = AutopilotTexts("autopilot 3")
    with caplog.at_level(logging.INFO, logger="companion"):
        for t in (0.0, 1.0, 2.0):  # a refused arm retried: the same words each time
            texts.heard("PreArm: Need Position Estimate\x00", 2, t)
        texts.heard("PreArm: Need Position Estimate", 2, 20.0)  # later: logged again
    lines = [r for r in caplog.records if "says" in r.getMessage()]
    assert [r.getMessage() for r in lines] == [
        "autopilot 3 says: PreArm: Need Position Estimate"
    ] * 2
    assert lines[0].levelno == logging.WARNING and texts.repeats == 2
    why = texts.explain(False, "ArduPilot pre-arm checks fail")
    assert why.endswith("it says: PreArm: Need Position Estimate")
    assert texts.explain(True, "") == "" and texts.last_prearm == ""  # forgotten once ready
    texts.heard("Armed by command", 6, 21.0)
    assert texts.last_prearm == ""  # not a pre-arm failure


def test_chunks_are_joined_and_broken_ones_dropped(caplog: pytest.LogCaptureFixture) -> None:
    texts = AutopilotTexts()
    first = "Arming denied: Resolve system health failures firs"  # 50 bytes: more to come
    with caplog.at_level(logging.INFO, logger="companion"):
        texts.heard(first, 2, 0.0, text_id=7, seq=0)
        assert texts.heard_count == 0
        texts.heard("t", 2, 0.0, text_id=7, seq=1)
        texts.heard("lost its first chunk", 2, 0.0, text_id=8, seq=1)
    assert texts.last_prearm == "Arming denied: Resolve system health failures first"
    assert texts.heard_count == 1
    assert "lost its first chunk" not in caplog.text


def test_severities() -> None:
    assert log_level(0) == log_level(4) == logging.WARNING
    assert log_level(6) == logging.INFO and log_level(7) == logging.DEBUG
    assert mav_severity_of_mavsdk(5) == 2  # MAVSDK CRITICAL is MAV_SEVERITY_CRITICAL
    assert mav_severity_of_mavsdk(99) == 0
