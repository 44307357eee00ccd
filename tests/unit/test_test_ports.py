"""The integration tests' ports: one allocator, blocks apart, none in the ephemeral range.

Two tests once shared a base and the second found its router port held by the first's
lingering connection; a literal port in an integration test is how that starts again."""

from __future__ import annotations

import re
from pathlib import Path

from tests.integration import ports as alloc

INTEGRATION = Path(__file__).resolve().parents[1] / "integration"
EPHEMERAL = range(32768, 61000)  # Linux's default ip_local_port_range


def test_blocks_lie_below_the_ephemeral_range_and_their_uses_do_not_overlap() -> None:
    block = alloc.PortBlock(alloc.FIRST)
    n = alloc.MAX_VEHICLES
    uses = {
        "api_local": range(block.api_local, block.api_local + n),
        "api_remote": range(block.api_remote, block.api_remote + n),
        "gcs_remote": range(block.gcs_remote, block.gcs_remote + 1),
        "gcs_local": range(block.gcs_local, block.gcs_local + n),
        "tcp": range(block.tcp, block.tcp + 50),
        "control": range(block.control, block.control + 1),
        "zenoh": range(block.zenoh, block.zenoh + 30),
        "spare": range(block.spare(0), block.spare(9) + 1),
    }
    taken: dict[int, str] = {}
    for name, ports in uses.items():
        for p in ports:
            assert p not in taken, (name, taken.get(p), p)
            assert block.base <= p < block.base + alloc.BLOCK, (name, p)
            taken[p] = name
    assert EPHEMERAL.start > alloc.LAST


def test_take_never_hands_out_a_block_twice_until_all_were_used() -> None:
    seen = [alloc.take().base for _ in range(5)]
    assert len(set(seen)) == 5


def test_no_integration_test_names_a_port_in_the_ephemeral_range() -> None:
    found = []
    for f in sorted(set(INTEGRATION.glob("*.py")) - {Path(alloc.__file__)}):
        for i, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            for m in re.finditer(r"(?<![\w.])(\d{5})(?![\w.])", code):
                if int(m.group(1)) in EPHEMERAL:
                    found.append(f"{f.name}:{i}: {line.strip()}")
    assert found == [], "take ports from the `ports` fixture:\n" + "\n".join(found)
