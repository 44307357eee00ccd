"""``swarm config list|show NAME|copy NAME [DEST]``: the example configs the package ships."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from swarm_tools.configs import names, path_of, summary


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True)
    sub.add_parser("list", help="every shipped config, with its first comment line")
    show = sub.add_parser("show", help="print one config")
    show.add_argument("name", help="e.g. fleet_demo (see `swarm config list`)")
    copy = sub.add_parser("copy", help="copy one config to a file to edit")
    copy.add_argument("name", help="e.g. fleet_demo")
    copy.add_argument("dest", nargs="?", help="file or folder (default: ./NAME.yaml)")
    copy.add_argument("--force", action="store_true", help="overwrite an existing file")


def main(args: argparse.Namespace) -> int:
    if args.action == "list":
        for name in names():
            print(f"{name:<20} {summary(name)}")
        return 0
    try:
        src = path_of(args.name)
    except KeyError:
        print(f"swarm config: no config {args.name!r}; one of: {', '.join(names())}",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.action == "show":
        sys.stdout.write(src.read_text())
        return 0
    dest = Path(args.dest) if args.dest else Path(src.name)
    if dest.is_dir():
        dest = dest / src.name
    if dest.exists() and not args.force:
        print(f"swarm config: {dest} exists (--force to overwrite)", file=sys.stderr)
        return 2
    shutil.copyfile(src, dest)
    print(f"wrote {dest}")
    return 0
