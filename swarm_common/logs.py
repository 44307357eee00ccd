"""Logging as every ``swarm`` command sets it up: a level from the config, moved by -v/-q."""

from __future__ import annotations

import argparse
import logging
from typing import Literal

LogLevel = Literal["debug", "info", "warning", "error"]
LEVELS: tuple[LogLevel, ...] = ("debug", "info", "warning", "error")
FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


def verbosity_arguments(p: argparse.ArgumentParser) -> None:
    """``-v`` (more, repeatable) and ``-q`` (less, repeatable), on any parser."""
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv)")
    p.add_argument("-q", "--quiet", action="count", default=0, help="less log output (-qq)")


def effective_level(configured: LogLevel, verbose: int = 0, quiet: int = 0) -> LogLevel:
    """``configured`` moved one step down per ``-v`` and up per ``-q``, within LEVELS."""
    i = LEVELS.index(configured) - verbose + quiet
    return LEVELS[min(max(i, 0), len(LEVELS) - 1)]


def setup_logging(args: argparse.Namespace, configured: LogLevel = "info") -> LogLevel:
    """Configure the root logger from ``configured`` and ``args``' -v/-q; returns the level."""
    level = effective_level(
        configured, getattr(args, "verbose", 0) or 0, getattr(args, "quiet", 0) or 0
    )
    logging.basicConfig(level=level.upper(), format=FORMAT, force=True)
    return level
