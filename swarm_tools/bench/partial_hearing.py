"""Forming under partial hearing (issue 15 §3): the distributed law at Rc = 2R, 1.5R, R, 0.6R.

    python -m swarm_tools.bench.partial_hearing [--seeds 20] [--n 25 50] [--workers 2] [--out DIR]

The paper's case (N = 25, R = 150 m, Vmax = 5 m/s, 1 s steps, the line path) with only the
communication range changed, at each swarm size of ``--n``. Writes ``partial_hearing.json``
and ``partial_hearing.md`` to ``--out`` (default docs/benchmarks) after every column, so a
run stopped early keeps the columns it finished.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from swarm_common.config import load_model
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.bench.formation_quality import BASE, ROWS, _cell, run_suite
from swarm_tools.formation_sim.config import FormationSimConfig

FACTORS = (2.0, 1.5, 1.0, 0.6)


def suites(
    factors: tuple[float, ...] = FACTORS, sizes: tuple[int, ...] = (25,)
) -> dict[str, dict[str, Any]]:
    """Name → overrides of the paper config: the line path at Rc = factor × R, per size."""
    base = load_model(BASE, FormationSimConfig).model_dump()
    law = base["distributed"]
    line = {"line": base["missions"]["line"]}
    return {
        f"N = {n}, Rc = {f:g}R": {
            "mode": "distributed",
            "n": n,
            "distributed": {**law, "comm_range": f * law["radius"]},
            "missions": line,
        }
        for n in sizes
        for f in factors
    }


def markdown(results: dict[str, Any], seeds: int, command: str) -> str:
    """The results as a table, one column per size and range."""
    cols = list(results)
    lines = [
        "# Partial hearing",
        "",
        f"Produced by `{command}` ({seeds} seeded starts per column, the same starts in every",
        "column of a size): R = 150 m, the line path, only N and Rc changed. Goal (issue 15 §3):",
        "every run forms at Rc = R within 1.5 × T*.",
        "",
        "| metric | " + " | ".join(cols) + " |",
        "|" + "---|" * (len(cols) + 1),
    ]
    for label, key, stat in ROWS:
        cells = [_cell(results[c]["missions"]["line"]["aggregate"], key, stat) for c in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Wall time per column (s): "
        + ", ".join(f"{c}: {r['wall_time_s']:.0f}" for c, r in results.items()),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--factors", type=float, nargs="+", default=list(FACTORS))
    ap.add_argument("--n", type=int, nargs="+", default=[25], help="swarm sizes")
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sizes = " ".join(str(n) for n in args.n)
    command = f"python -m swarm_tools.bench.partial_hearing --seeds {args.seeds} --n {sizes}"
    results = {}
    for name, overrides in suites(tuple(args.factors), tuple(args.n)).items():
        results[name] = run_suite(overrides, args.seeds, args.workers)
        agg = results[name]["missions"]["line"]["aggregate"]
        print(
            f"{name}: formed {agg['formed_fraction']:.3f}, ratio median "
            f"{_cell(agg, 'form_ratio', 'median')} worst {_cell(agg, 'form_ratio', 'worst')}",
            flush=True,
        )
        (args.out / "partial_hearing.json").write_text(json.dumps(jsonable(results), indent=1))
        (args.out / "partial_hearing.md").write_text(markdown(results, args.seeds, command))
    print(f"wrote {args.out / 'partial_hearing.md'}")


if __name__ == "__main__":
    main()
