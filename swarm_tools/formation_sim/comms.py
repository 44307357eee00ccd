"""Simulated neighbour messaging: publish, delay, loss, newest-kept per sender.

Each vehicle publishes its state when it updates. Every (receiver, sender) pair delivers a
message with probability 1 − loss after the delay (plus jitter); the receiver keeps the
newest message per sender, as the daemon's neighbour table does.

Without loss and delay jitter every receiver hears a sender's message at the same step, so
the network keeps one newest message per sender (``broadcast``: O(N) per step instead of
O(N²)); it still advances the random stream as the per-pair draws would, so a seed gives
the same run either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class Published:
    """Swarm state as published at one step (per sender)."""

    pos: FloatArray
    vel: FloatArray
    phase: IntArray
    s: FloatArray
    speed: FloatArray
    formed: BoolArray
    # Leader mode only (companion.mission.leader): each sender's leader view.
    leader: IntArray | None = None
    lead_age: FloatArray | None = None
    hop: IntArray | None = None
    centre: FloatArray | None = None
    centre_vel: FloatArray | None = None
    known: BoolArray | None = None
    slot: FloatArray | None = None  # each sender's slot bearing (ring relay), rad
    sensed: FloatArray | None = None  # (N, O) first sighting of each sensed obstacle, inf: none


class Network:
    """Message history and per-pair reception for N vehicles, in whole steps."""

    def __init__(
        self,
        n: int,
        dt: float,
        delay: float,
        delay_jitter: float,
        loss: float,
        horizon: float,
        rng: np.random.Generator,
    ) -> None:
        self.n = n
        # Zero delay: heard in the step it is published (the paper's synchronous update).
        self.delay_steps = round(delay / dt)
        self.jitter_steps = math.ceil(delay_jitter / dt)
        self.loss = loss
        self.rng = rng
        self.size = self.delay_steps + self.jitter_steps + math.ceil(horizon / dt) + 2
        self.history: dict[str, np.ndarray] = {}  # field → (size, n, …), made on first use
        self.broadcast = loss == 0.0 and self.jitter_steps == 0
        shape = (self.size, n) if self.broadcast else (self.size, n, n)
        self.pending = np.full(shape, -1, dtype=np.int64)  # [arrival, (rx,) tx] = step
        self.last = np.full(shape[1:], -1, dtype=np.int64)  # [(rx,) tx] step of newest received

    @property
    def last_rx(self) -> IntArray:
        """[rx, tx] the step of the newest message received (−1: none yet)."""
        return np.broadcast_to(self.last, (self.n, self.n)) if self.broadcast else self.last

    def publish(self, step: int, senders: BoolArray, state: Published) -> None:
        """Record the state of ``senders`` published at ``step`` and schedule deliveries."""
        slot = step % self.size
        for f in fields(state):
            value = getattr(state, f.name)
            if value is None:
                continue
            if f.name not in self.history:
                self.history[f.name] = np.zeros((self.size, *value.shape), dtype=value.dtype)
            self.history[f.name][slot] = value
        tx = np.flatnonzero(senders)
        if tx.size == 0:
            return
        if self.broadcast:
            self._skip(self.n * tx.size)  # the per-pair loss draws, all delivered
            due = (step + self.delay_steps) % self.size
            self.pending[due, tx] = np.maximum(self.pending[due, tx], step)
            return
        delivered = self.rng.random((self.n, tx.size)) >= self.loss
        extra = (
            self.rng.integers(0, self.jitter_steps + 1, size=(self.n, tx.size))
            if self.jitter_steps
            else np.zeros((self.n, tx.size), dtype=np.int64)
        )
        arrival = (step + self.delay_steps + extra) % self.size
        rx_idx, tx_col = np.nonzero(delivered)
        cells = (arrival[rx_idx, tx_col], rx_idx, tx[tx_col])
        np.maximum.at(self.pending, cells, step)

    def _skip(self, draws: int) -> None:
        bits = self.rng.bit_generator
        if hasattr(bits, "advance"):  # PCG64: one 64-bit output per double
            bits.advance(draws)
        else:
            self.rng.random(draws)

    def receive(self, step: int) -> None:
        """Deliver everything arriving at ``step``: keep the newest per (receiver, sender)."""
        slot = step % self.size
        np.maximum(self.last, self.pending[slot], out=self.last)
        self.pending[slot] = -1

    def view(
        self, step: int, dt: float, stale_after: float
    ) -> tuple[Published, FloatArray, BoolArray]:
        """Per (receiver, sender): the newest state received, its age (s) and freshness."""
        have = self.last_rx >= 0
        age = np.where(have, (step - self.last_rx) * dt, np.inf)
        fresh = have & (age <= stale_after)
        np.fill_diagonal(fresh, False)
        slot = np.where(have, self.last_rx, 0) % self.size
        cols = np.broadcast_to(np.arange(self.n), slot.shape)
        state = Published(**{name: h[slot, cols] for name, h in self.history.items()})
        return state, age, fresh

    def heard_pos(self, step: int) -> tuple[FloatArray, BoolArray]:
        """[rx, tx] the position in the newest state received (N, N, 2) and whether one was
        (N, N): what a receiver's neighbour table holds, stale or not, as far back as the
        history keeps (an older slot holds a later state, never heard: taken as none)."""
        have = np.array((self.last_rx >= 0) & (step - self.last_rx < self.size))
        if "pos" not in self.history:
            return np.zeros((self.n, self.n, 2)), np.zeros((self.n, self.n), dtype=bool)
        slot = np.where(have, self.last_rx, 0) % self.size
        cols = np.broadcast_to(np.arange(self.n), slot.shape)
        return self.history["pos"][slot, cols], have

    def sender_view(
        self, step: int, dt: float, stale_after: float
    ) -> tuple[Published, FloatArray, BoolArray]:
        """``broadcast`` only: per sender (N,), the newest state every receiver holds, its
        age (s) and freshness (a receiver ignores its own)."""
        have = self.last >= 0
        age = np.where(have, (step - self.last) * dt, np.inf)
        fresh = have & (age <= stale_after)
        slot = np.where(have, self.last, 0) % self.size
        cols = np.arange(self.n)
        state = Published(**{name: h[slot, cols] for name, h in self.history.items()})
        return state, age, fresh
