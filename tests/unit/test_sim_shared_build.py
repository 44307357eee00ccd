"""A message due on several links in one step is built once and packed per link: each
link's frames (sequence numbers and content) are byte for byte those of one build per link,
and signing off packs as the signing wrapper did."""

from __future__ import annotations

import types
from typing import Any

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.link import outgoing
from sim_bridge.mavlink import mav
from sim_bridge.mavlink_handler import MavlinkHandler
from sim_bridge.personas import PERSONAS
from sim_bridge.signing import VehicleSigning
from sim_bridge.wiretap import WireTap
from swarm_common.geodesy import GeoPoint

STEPS, DT = 400, 0.02


def _one_build_per_link(self: MavlinkHandler, now: float) -> None:
    """The send path before the shared build (session 8's ``send_due``)."""
    self.flight.now = now
    if self.flight.rebooting:
        return
    if now + 1e-9 >= self.next_heartbeat:
        self.next_heartbeat = max(self.next_heartbeat + 1.0, now + 0.5)
        self._emit(telemetry.HEARTBEAT)
    for name, msg in self.missions.resend_due(self.encoder, now):
        if name in self.links:
            self._send(msg, name)
    if self.flight.faults.telemetry_frozen:
        return
    for name, lk in self.links.items():
        for msg_id in lk.streams.due(now):
            self._emit(msg_id, name)


def _frames(shared: bool) -> tuple[dict[str, list[bytes]], int]:
    persona = PERSONAS["px4"]()
    ap = Autopilot(3, persona, GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(seed=7), 0.0)
    tap, out, seqs = WireTap(0), {"api": [], "gcs": []}, {"api": 0, "gcs": 0}
    signing = VehicleSigning(None) if shared else None  # its pack: the fast path when off
    builds = [0]
    if not shared:
        ap.mavlink.send_due = types.MethodType(_one_build_per_link, ap.mavlink)  # type: ignore[method-assign]

    def sender(name: str) -> Any:
        def send(msg: Any) -> None:
            builds[0] += 1
            now = ap.flight.now
            out[name].append(outgoing(msg, ap, tap, 2, name, now, seqs[name], signing))
            seqs[name] = (seqs[name] + 1) % 256

        return send

    ap.add_link("api", telemetry.Streams(persona.api_stream_hz, 50.0, 0.25), sender("api"))
    ap.add_link("gcs", telemetry.Streams(persona.gcs_stream_hz, 50.0, 0.75), sender("gcs"))
    for k in range(1, STEPS + 1):
        ap.tick(k * DT, DT)
    return out, builds[0]


def test_shared_build_sends_the_bytes_of_one_build_per_link() -> None:
    new, _ = _frames(shared=True)
    old, _ = _frames(shared=False)
    assert len(new["api"]) > 1000 and len(new["gcs"]) > 200
    assert new == old  # every frame of every link: same order, seq, content
    parser = mav.MAVLink(None)
    gcs = [parser.parse_char(b) for b in new["gcs"]]
    assert [m.get_seq() for m in gcs] == [k % 256 for k in range(len(gcs))]
    assert {m.get_type() for m in gcs} >= {"ATTITUDE", "GLOBAL_POSITION_INT", "HEARTBEAT"}


def test_a_message_due_on_both_links_is_built_once() -> None:
    persona = PERSONAS["px4"]()
    ap = Autopilot(3, persona, GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(), 0.0)
    got: dict[str, list[Any]] = {"api": [], "gcs": []}
    ap.add_link("api", telemetry.Streams(persona.api_stream_hz, 50.0), got["api"].append)
    ap.add_link("gcs", telemetry.Streams(persona.gcs_stream_hz, 50.0), got["gcs"].append)
    ap.tick(DT, DT)  # every stream's first send is due now, on both links
    api = {m.get_type(): m for m in got["api"]}
    gcs = {m.get_type(): m for m in got["gcs"]}
    assert api["ATTITUDE"] is gcs["ATTITUDE"] and api["VFR_HUD"] is gcs["VFR_HUD"]
