"""The section timer of the companion CPU benchmark counts calls and CPU, and reports them."""

from __future__ import annotations

import importlib

from swarm_tools.bench import sections


class _Owner:
    def work(self, n: int) -> int:
        return sum(i * i for i in range(n))


def test_a_wrapped_section_counts_its_calls_and_cpu_and_returns_the_result() -> None:
    sections.cpu_ns.clear(), sections.calls.clear()
    sections._wrap(_Owner, "work", "work")
    sections._wrap(_Owner, "absent", "absent")  # not in this tree: left alone
    assert [_Owner().work(200_000) for _ in range(3)] == [sum(i * i for i in range(200_000))] * 3
    assert sections.calls["work"] == 3 and sections.cpu_ns["work"] > 0
    assert "absent" not in sections.calls and not hasattr(_Owner, "absent")


def test_every_section_named_exists_and_the_table_reads_per_second_and_per_call() -> None:
    for module_name, names in sections.SECTIONS.items():
        module = importlib.import_module(module_name)
        for dotted in names:
            owner, _, attr = dotted.rpartition(".")
            assert hasattr(getattr(module, owner) if owner else module, attr), dotted
    timed = {"tick": {"cpu_s": 0.4, "calls": 200}, "select": {"cpu_s": 0.1, "calls": 1000}}
    result = {"window_s": 10.0, "main_cpu_s": 0.5, "sections": timed}
    lines = sections.table(result)
    assert lines[0].startswith("main thread: 5.00 %")
    assert lines[1].split()[:4] == ["tick", "4.00", "%", "20.0/s"] and "2000.0 µs/call" in lines[1]
    assert lines[2].split()[0] == "select"
