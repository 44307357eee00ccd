"""The command-line options every operator-side tool shares to join a secure swarm."""

from __future__ import annotations

import argparse

from companion.bus.security import ZenohSecurity
from swarm_common.config import ConfigError, cli_number


def security_arguments(
    p: argparse.ArgumentParser, roster: bool = False, required: bool = True
) -> None:
    """``--keys DIR`` (mutual TLS with the swarm's certificates) or ``--insecure``."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--keys", help="keys directory made by `swarm keys` (mutual TLS)")
    g.add_argument("--insecure", action="store_true", help="plain Zenoh, no identities (warned)")
    if roster:
        p.add_argument(
            "--vehicles", type=cli_number(1, 244, integer=True), default=None,
            help="vehicles 0..N-1 belong to the swarm (needed with --keys)",
        )  # fmt: skip


def security_from_args(args: argparse.Namespace) -> ZenohSecurity:
    """The security the options ask for (``--keys`` or ``--insecure`` must be given)."""
    if not args.keys and not args.insecure:
        raise ConfigError("command line", [("--keys", "a keys directory, or --insecure")])
    if args.insecure:
        return ZenohSecurity(mode="plain")
    vehicles = getattr(args, "vehicles", None)
    roster = list(range(vehicles)) if vehicles else []
    return ZenohSecurity(mode="tls", keys=args.keys, roster=roster)
