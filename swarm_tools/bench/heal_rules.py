"""The heal benchmark's pure part: which pairs a cut separates, what each node's report says
about a pair after the heal, and the table (:mod:`swarm_tools.bench.zenoh_heal` does the I/O).

A node's report (one JSON line of :mod:`swarm_tools.bench.zenoh_heal_node`) has ``last`` and
``resumed`` (sender id -> wall time), ``alive`` (ids whose token it holds) and ``peers`` (Zenoh
ids of its open transports). ``i<-j`` is the ordered pair "i hears j".
"""

from __future__ import annotations

import re
import statistics
from dataclasses import dataclass, field
from typing import Any

Pair = tuple[int, int]  # (hearer, sender)
FLOWING_S = 0.5  # a sender heard within this is flowing


def halves(n: int) -> tuple[list[int], list[int]]:
    """The two sides of the cut: the first ``n // 2`` vehicles and the rest."""
    return list(range(n // 2)), list(range(n // 2, n))


def cross_pairs(n: int) -> list[Pair]:
    """Every ordered pair the cut separates."""
    a, b = halves(n)
    return [(i, j) for i in a for j in b] + [(j, i) for i in a for j in b]


def all_pairs(n: int) -> list[Pair]:
    return [(i, j) for i in range(n) for j in range(n) if i != j]


def _get(d: dict[Any, float], j: int) -> float | None:
    v = d.get(j, d.get(str(j)))
    return None if v is None else float(v)


def flowing(report: dict[str, Any], sender: int, now: float) -> bool:
    """The report's node heard ``sender`` within :data:`FLOWING_S` of ``now``."""
    last = _get(report.get("last", {}), sender)
    return last is not None and now - last <= FLOWING_S


def resumed_after(report: dict[str, Any], sender: int, heal: float) -> float | None:
    """s from ``heal`` to the first sample of ``sender`` after its silence; None: not yet."""
    t = _get(report.get("resumed", {}), sender)
    return None if t is None or t < heal else t - heal


def sees_token(report: dict[str, Any], sender: int) -> bool:
    return sender in report.get("alive", [])


def dials(ss_out: str, own: str, listen_port: int, address_of: dict[str, int]) -> set[Pair]:
    """``(i, j)``: host ``i`` (address ``own``) dialed ``j``, from ``ss -Htn`` output (a link
    whose local port is not ``i``'s listening port is one ``i`` opened)."""
    me = address_of.get(own)
    out: set[Pair] = set()
    for line in ss_out.splitlines():
        cols = line.split()
        if len(cols) < 4 or me is None:
            continue
        local, peer = cols[-2], cols[-1]
        if not local.startswith(own + ":") or local.endswith(f":{listen_port}"):
            continue
        j = address_of.get(peer.rpartition(":")[0])
        if j is not None:
            out.add((me, j))
    return out


def loopback_dials(ss_out: str, pid_of: dict[int, int], port_of: dict[int, int]) -> set[Pair]:
    """``(i, j)``: node ``i`` (its pid in ``pid_of``) dialed ``j`` (its listening port in
    ``port_of``), from ``ss -Htnp`` output of processes on one host."""
    out: set[Pair] = set()
    for line in ss_out.splitlines():
        cols = line.split()
        pid = re.search(r"pid=(\d+)", line)
        if len(cols) < 5 or pid is None or int(pid.group(1)) not in pid_of:
            continue
        local, peer = cols[2], cols[3]
        i, j = pid_of[int(pid.group(1))], port_of.get(int(peer.rpartition(":")[2]))
        if j is not None and int(local.rpartition(":")[2]) not in port_of:
            out.add((i, j))
    return out


def mutual(dialed: set[Pair]) -> list[Pair]:
    """The pairs each of whose ends dialed the other (``i < j``)."""
    return sorted((i, j) for i, j in dialed if i < j and (j, i) in dialed)


@dataclass
class Cycle:
    """One cut and heal: per cross pair the s to data again (None: not in the window)."""

    setting: str
    cut_s: float
    cycle: int
    recovery: dict[Pair, float | None]
    detail: list[dict[str, Any]] = field(default_factory=list)  # the unrecovered pairs
    dialed: set[Pair] = field(default_factory=set)  # open links by who opened them, at the end

    @property
    def split(self) -> bool:
        return any(v is None for v in self.recovery.values())

    def to_json(self) -> dict[str, Any]:
        return {
            "setting": self.setting, "cut_s": self.cut_s, "cycle": self.cycle,
            "split": self.split,
            "recovery": {f"{i}<-{j}": v for (i, j), v in sorted(self.recovery.items())},
            "unrecovered": self.detail,
            "dialed": [f"{i}->{j}" for i, j in sorted(self.dialed)],
            "mutual": [f"{i}<->{j}" for i, j in mutual(self.dialed)],
        }  # fmt: skip


def describe(pair: Pair, reports: dict[int, dict[str, Any]], zids: dict[int, str],
             now: float) -> dict[str, Any]:  # fmt: skip
    """A pair still without data: who hears whom, who holds whose token, who has a transport."""
    i, j = pair
    ri, rj = reports.get(i, {}), reports.get(j, {})
    return {
        "pair": f"{i}<-{j}",
        "i_hears_j": flowing(ri, j, now), "j_hears_i": flowing(rj, i, now),
        "i_sees_j_token": sees_token(ri, j), "j_sees_i_token": sees_token(rj, i),
        "i_has_transport_to_j": zids.get(j) in ri.get("peers", []),
        "j_has_transport_to_i": zids.get(i) in rj.get("peers", []),
    }  # fmt: skip


def summary(cycles: list[Cycle]) -> list[dict[str, Any]]:
    """One row per (setting, cut): cycles, splits, unrecovered pairs, one-sided ones, times."""
    groups: dict[tuple[str, float], list[Cycle]] = {}
    for c in cycles:
        groups.setdefault((c.setting, c.cut_s), []).append(c)
    rows = []
    for (setting, cut), cs in groups.items():
        times = [v for c in cs for v in c.recovery.values() if v is not None]
        lost = [d for c in cs for d in c.detail]
        rows.append({
            "setting": setting, "cut_s": cut, "cycles": len(cs),
            "splits": sum(c.split for c in cs), "pairs_lost": len(lost),
            "mutual_pairs_max": max(len(mutual(c.dialed)) for c in cs),
            "one_sided": sum(d["i_hears_j"] != d["j_hears_i"] for d in lost),
            "recovery_p50_s": statistics.median(times) if times else None,
            "recovery_max_s": max(times) if times else None,
        })  # fmt: skip
    return rows


def _s(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table."""
    out = [
        "| gossip | cut s | cycles | cycles with a split | pairs never back | one-sided "
        "| data back p50 s | max s | pairs dialed both ways (most) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['setting']} | {r['cut_s']:g} | {r['cycles']} | {r['splits']} | "
            f"{r['pairs_lost']} | {r['one_sided']} | {_s(r['recovery_p50_s'])} | "
            f"{_s(r['recovery_max_s'])} | {r['mutual_pairs_max']} |"
        )
    return "\n".join(out) + "\n"
