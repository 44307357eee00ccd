"""Build law inputs for tests: every vehicle's view of a synchronous swarm."""

from __future__ import annotations

import numpy as np

from companion.law import Egos, LawState, Neighbours, RingTarget


def swarm_views(
    pos: np.ndarray,
    vel: np.ndarray | None = None,
    centre: tuple[float, float] = (0.0, 0.0),
    centre_vel: tuple[float, float] = (0.0, 0.0),
    heard: np.ndarray | None = None,
    n_live: int | None = None,
) -> tuple[Egos, Neighbours, RingTarget, LawState]:
    """Each of N vehicles hears the others' current states (``heard[i, j]`` masks it)."""
    n = len(pos)
    vel = np.zeros((n, 2)) if vel is None else vel
    ids = np.arange(n, dtype=np.int64)
    mask = ~np.eye(n, dtype=bool) if heard is None else heard & ~np.eye(n, dtype=bool)
    live = mask.sum(axis=1) + 1 if n_live is None else np.full(n, n_live)
    return (
        Egos(pos.astype(float), vel.astype(float), ids),
        Neighbours(
            np.broadcast_to(pos, (n, n, 2)).astype(float),
            np.broadcast_to(vel, (n, n, 2)).astype(float),
            np.broadcast_to(ids, (n, n)).copy(),
            mask,
        ),
        RingTarget(
            np.broadcast_to(np.asarray(centre, float), (n, 2)).copy(),
            np.broadcast_to(np.asarray(centre_vel, float), (n, 2)).copy(),
            live.astype(np.int64),
        ),
        LawState.initial(n),
    )


def ring(n: int, radius: float, rotation: float = 0.0) -> np.ndarray:
    """Positions of n vehicles evenly spaced on a circle about the origin."""
    a = rotation + 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(a), np.sin(a)], axis=1)
