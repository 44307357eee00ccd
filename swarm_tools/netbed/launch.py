"""The launcher of a bed flight, as a process of its own on the ``operator`` host.

``ip netns exec <prefix>-operator python -m swarm_tools.netbed.launch JOB`` runs the fleet's
:class:`~swarm_tools.fleet.flight.Flight` (recorder, progress, operator commands) and steps
the scenario's :class:`~swarm_tools.netbed.schedule.Timeline`. It is a process, not a
thread moved with ``setns(2)``: Zenoh's runtime threads are made once per process, and
they open every connection in the namespace they were made in. A launcher session opened
in a process whose runtime already existed elsewhere heard nobody ("not every vehicle
became ready: ['', ...]"), and a runtime first made in the operator's namespace stayed
there after the bed was gone. A whole process started in the namespace has neither problem.

JOB (JSON): ``fleet`` (a :class:`BedFleetConfig`), ``scenario``, ``prefix``, ``routers``,
``out``. Each progress line and fault is one JSON line on stdout; the result is written
to ``out/launcher.json``. SIGINT or SIGTERM stops the flight in order. :func:`launch`
starts it from the test process and relays its lines to the caller's callbacks.
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path as FsPath
from typing import IO, Any

from swarm_tools.fleet.flight import Flight, FlightResult
from swarm_tools.fleet.processes import _die_with_parent
from swarm_tools.fleet.progress import SwarmSummary
from swarm_tools.fleet.recording import Recorder
from swarm_tools.fleet.supervisor import Fault
from swarm_tools.fleet.watcher import SwarmWatcher
from swarm_tools.netbed.fleet import BedFleetConfig
from swarm_tools.netbed.ip import in_netns
from swarm_tools.netbed.plan import Plan, make_plan
from swarm_tools.netbed.schedule import Scenario, Timeline
from swarm_tools.netbed.wrap import HostWrap

RESULT = "launcher.json"
Show = Callable[[SwarmSummary, float, float | None], None]


class BedFlight(Flight):
    """The fleet's flight, keeping its recorder (for the recording's clock) and giving the
    timeline the operator's command sender."""

    recorder: Recorder | None = None
    timeline: Timeline | None = None

    def _mission(
        self, watcher: SwarmWatcher, recorder: Recorder, stop: threading.Event
    ) -> FlightResult:
        self.recorder = recorder
        if self.timeline is not None:
            self.timeline.send = watcher.send
        return super()._mission(watcher, recorder, stop)


def scenario_from(data: dict[str, Any]) -> Scenario:
    """A :class:`Scenario` from its JSON form (vehicle keys of ``clock_offsets`` as text)."""
    offsets = {int(k): float(v) for k, v in data.get("clock_offsets", {}).items()}
    return Scenario(**{**data, "clock_offsets": offsets})


def summary_json(summary: SwarmSummary) -> dict[str, Any]:
    return {**asdict(summary), "states": dict(summary.states)}


def result_from(data: dict[str, Any]) -> FlightResult:
    """A :class:`FlightResult` from its JSON form."""
    faults = [Fault(**f) for f in data.get("faults", [])]
    return FlightResult(**{**data, "faults": faults})


def _relay(line: str, show: Show, say: Callable[[str], None]) -> None:
    try:
        msg = json.loads(line)
    except ValueError:
        say(line.rstrip())
        return
    if "say" in msg:
        say(str(msg["say"]))
    elif "progress" in msg:
        data = msg["progress"]
        show(SwarmSummary(**{**data, "states": Counter(data["states"])}), msg["elapsed"],
             msg["remaining"])  # fmt: skip


def _lines(stream: IO[str], into: queue.Queue[str | None]) -> None:
    for line in stream:
        into.put(line)
    into.put(None)


def _finish(child: subprocess.Popen[str]) -> None:
    if child.poll() is None:
        child.terminate()  # the launcher stops its flight in order
        try:
            child.wait(60.0)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def launch(
    plan: Plan, job: dict[str, Any], stop: threading.Event, show: Show,
    say: Callable[[str], None],
) -> tuple[FlightResult, dict[str, float]]:  # fmt: skip
    """Run the launcher of ``job`` on ``plan``'s operator host until its flight ends (or
    ``stop``: then it is interrupted); its result and events (s on the recording's clock)."""
    out = FsPath(job["out"])
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / RESULT).unlink(missing_ok=True)
    (out / "launcher_job.json").write_text(json.dumps(job))
    me = [sys.executable, "-P", "-m", "swarm_tools.netbed.launch", str(out / "launcher_job.json")]
    log_path = out / "logs" / "launcher.log"
    lines: queue.Queue[str | None] = queue.Queue()
    with (
        open(log_path, "wb") as log,
        subprocess.Popen(
            in_netns(plan.host("operator").netns, me), stdout=subprocess.PIPE, stderr=log,
            text=True, start_new_session=True, preexec_fn=_die_with_parent,
        ) as child,
    ):  # fmt: skip
        try:
            assert child.stdout is not None
            threading.Thread(target=_lines, args=(child.stdout, lines), daemon=True).start()
            asked = False
            while (line := _next(lines, 0.2)) != "":
                if stop.is_set() and not asked:
                    child.send_signal(signal.SIGINT)
                    asked = True
                if line is not None:
                    _relay(line, show, say)
            child.wait()
        finally:
            _finish(child)
    try:
        data = json.loads((out / RESULT).read_text())
    except (OSError, ValueError):
        tail = log_path.read_text(errors="replace").splitlines()[-8:]
        why = f"the launcher ended ({child.returncode}) without a result; {log_path} ends:"
        return FlightResult(False, "".join([why, *(f"\n    {t}" for t in tail)])), {}
    return result_from(data["result"]), {k: float(v) for k, v in data["events"].items()}


def _next(lines: queue.Queue[str | None], timeout: float) -> str | None:
    """The next line; None when there is none yet; "" once the stream has ended."""
    try:
        line = lines.get(timeout=timeout)
    except queue.Empty:
        return None
    return "" if line is None else line


def _emit(message: dict[str, Any]) -> None:
    print(json.dumps(message), flush=True)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    job = json.loads(FsPath(args[0]).read_text())
    cfg = BedFleetConfig.model_validate(job["fleet"])
    sc = scenario_from(job["scenario"])
    plan = make_plan(cfg.vehicles, int(job["routers"]), str(job["prefix"]))
    out = FsPath(job["out"])
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    timeline = Timeline(sc, plan, cfg.vehicles)

    def on_progress(summary: SwarmSummary, elapsed: float, remaining: float | None) -> None:
        timeline.step(summary)
        _emit({"progress": summary_json(summary), "elapsed": elapsed, "remaining": remaining})

    flight = BedFlight(
        cfg, out, on_progress, lambda line: _emit({"say": line}), HostWrap(plan, sc.clock_offsets)
    )
    flight.timeline = timeline
    result = flight.run(stop)
    t0 = flight.recorder.t0 if flight.recorder is not None else 0.0
    events = {what: round(t - t0, 3) for what, t in timeline.events}
    record = {"result": asdict(result), "events": events}
    (out / RESULT).write_text(json.dumps(record, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
