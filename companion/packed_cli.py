"""``swarm packed``: several vehicles' companions in one process, for rehearsals
(:mod:`companion.packed`); the arguments and entry point live beside ``swarm companion``'s."""

from companion.cli import add_packed_arguments as add_arguments
from companion.cli import packed_main as main

__all__ = ["add_arguments", "main"]
