"""Which vehicles send their state at an update: the companion's ``publish_every`` offline.

The rule is the companion's own (:func:`companion.publish_rule.publish_due`): every N-th
update, and at once a state that is urgent or changed (phase, waypoint or the formed flag,
or nothing sent yet). Urgent, as in the daemon's ``_publish``: a surprise (the pose departs
from the last sent state's prediction by more than the companion's ``SURPRISE_M`` or
``SURPRISE_MPS``, :meth:`~companion.publisher.StatePublisher.surprised`), or entering the
influence distance of a neighbour it was not within at its last send
(:func:`~companion.urgency.entering`, on the positions last heard of them). With
``publish_repeat`` an urgent or changed state goes out once more at the next update
(:func:`~companion.publish_rule.repeat_next`). Those two tests
exist twice: the companion's run per vehicle on raw telemetry (latitude, longitude) and
its neighbour table, these on every vehicle at once in the swarm frame (2-D: the vertical
clearance always holds), with the same thresholds. Receivers need nothing new: they keep
the newest state heard and extrapolate it by velocity × age, as the daemon does.

Not modelled: the daemon's early publish between ticks (a surprise seen in telemetry
between two ticks); the suites run one step per update, so there is no between.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.publish_rule import publish_due, repeat_next
from companion.publisher import SURPRISE_M, SURPRISE_MPS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class Sender:
    """Per vehicle: the last state sent, the states held back since, whom it was near."""

    def __init__(self, n: int, every: int, influence: float, repeat: bool = False) -> None:
        self.every = every
        self.repeat = repeat  # publish_repeat: an urgent or changed state once more, next update
        self.pending = np.zeros(n, dtype=bool)  # a repeat due at the next update
        self.influence = influence
        self.held = np.zeros(n, dtype=np.int64)
        self.sent_once = np.zeros(n, dtype=bool)
        self.at = np.zeros(n)
        self.pos = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.phase = np.zeros(n, dtype=np.int64)
        self.waypoint = np.zeros(n, dtype=np.int64)
        self.formed = np.zeros(n, dtype=bool)
        self.near = np.zeros((n, n), dtype=bool)  # [sender, other] at its last send
        self.count = 0  # states sent

    def surprised(self, t: float, pos: FloatArray, vel: FloatArray) -> BoolArray:
        """Each vehicle's pose departs from its last sent state's prediction."""
        off = pos - (self.pos + self.vel * (t - self.at)[:, None])
        dv = vel - self.vel
        departs = (np.hypot(off[:, 0], off[:, 1]) > SURPRISE_M) | (
            np.hypot(dv[:, 0], dv[:, 1]) > SURPRISE_MPS
        )
        return self.sent_once & departs

    def near_now(self, pos: FloatArray, heard: FloatArray, have: BoolArray) -> BoolArray:
        """[sender, other]: ``other``, where the sender last heard it (``heard`` (N, N, 2),
        ``have`` (N, N)), lies within the influence distance of the sender's ``pos``."""
        d = heard - pos[:, None, :]
        near = have & (np.hypot(d[..., 0], d[..., 1]) < self.influence)
        np.fill_diagonal(near, False)
        return near

    def due(
        self, t: float, update: BoolArray, pos: FloatArray, vel: FloatArray, phase: IntArray,
        waypoint: IntArray, formed: BoolArray, heard: FloatArray | None = None,
        have: BoolArray | None = None,
    ) -> BoolArray:  # fmt: skip
        """Which of the vehicles updating at ``t`` (``update``) send their state; ``heard``
        and ``have`` as :meth:`near_now` (needed when ``every`` > 1)."""
        if self.every <= 1:
            self.count += int(update.sum())
            return update
        assert heard is not None and have is not None
        near = self.near_now(pos, heard, have)
        entered = (near & ~self.near).any(axis=1)
        urgent = self.surprised(t, pos, vel) | entered
        changed = (
            ~self.sent_once | (phase != self.phase) | (waypoint != self.waypoint)
            | (formed != self.formed)
        )  # fmt: skip
        send = update & publish_due(self.every, self.held, urgent, changed, self.pending)
        self.pending[update] = repeat_next(self.repeat, send, urgent, changed)[update]
        self.held[update & ~send] += 1
        self.held[send] = 0
        self.sent_once |= send
        self.at[send] = t
        self.pos[send], self.vel[send] = pos[send], vel[send]
        self.phase[send], self.waypoint[send] = phase[send], waypoint[send]
        self.formed[send] = formed[send]
        self.near[send] = near[send]
        self.count += int(send.sum())
        return np.asarray(send, dtype=bool)
