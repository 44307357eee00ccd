"""``swarm report RECORDING --out DIR``: metrics, plots and an animation of a flight."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", help="recording folder (states.csv, events.csv, meta.json)")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF")


def main(args: argparse.Namespace) -> int:
    from swarm_tools.fleet.report import main as report

    return report(args.recording, args.out, not args.no_animation)
