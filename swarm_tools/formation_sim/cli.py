"""``swarm formation --config FILE --out DIR``: the offline swarm simulator of the law."""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm_common.config import cli_number, load_model, model_from_mapping
from swarm_common.logs import setup_logging
from swarm_tools.formation_sim.config import FormationSimConfig


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="YAML experiment file")
    p.add_argument("--mode", choices=["paper", "distributed"], help="override the law mode")
    p.add_argument("--seeds", type=cli_number(1, integer=True), help="number of seeded starts")
    p.add_argument("--n", type=cli_number(2, 2000, integer=True), help="number of vehicles")
    p.add_argument("--out", required=True, help="output folder (metrics.json, PNG plots)")
    p.add_argument("--no-plots", action="store_true", help="metrics only")


def main(args: argparse.Namespace) -> int:
    from swarm_tools.formation_sim.runner import run_experiment

    cfg = load_model(args.config, FormationSimConfig)
    overrides = {
        k: getattr(args, k) for k in ("mode", "seeds", "n") if getattr(args, k) is not None
    }
    if overrides:
        cfg = model_from_mapping(
            {**cfg.model_dump(), **overrides}, FormationSimConfig, "command line"
        )
    setup_logging(args, cfg.log_level)
    out = Path(args.out)
    result = run_experiment(cfg, out, plot=not args.no_plots)
    formed = [m["aggregate"]["formed_fraction"] for m in result["missions"].values()]
    print(f"wrote {out / 'metrics.json'}; formed fraction per mission: {formed}")
    return 0 if all(f == 1.0 for f in formed) else 1
