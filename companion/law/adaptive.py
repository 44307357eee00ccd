"""Self-adaptive weights (the paper's α and β switching), with hysteresis.

The paper switches α_A/α_R on the mean neighbour distance and β_G/β_T on the spread of
neighbour distances, with a single threshold each. A single threshold chatters whenever the
measured value hovers near it, so here each switch is a Schmitt trigger: a mode is entered
past ``enter`` and left only once the value is back past ``enter·release`` (release < 1).
The mode is state the caller carries from one tick to the next.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Int8Array = NDArray[np.int8]
Threshold = float | FloatArray  # one per ego, or shared

# α modes: which side of the topology force dominates.
ALPHA_REPULSION = -1
ALPHA_BALANCED = 0
ALPHA_ATTRACTION = 1
# (α_A, α_R) per mode, as in the paper's MATLAB: 0.1/0.9, 0.5/0.5, 0.9/0.1.
ALPHA_WEIGHTS = {
    ALPHA_REPULSION: (0.1, 0.9),
    ALPHA_BALANCED: (0.5, 0.5),
    ALPHA_ATTRACTION: (0.9, 0.1),
}

# β modes: guidance-dominant while the neighbourhood is far from formed, balanced once
# the spacing is locally even (then topology corrects spacing against the real neighbours).
BETA_BALANCED = 0
BETA_GUIDANCE = 1
BETA_WEIGHTS = {BETA_BALANCED: (0.5, 0.5), BETA_GUIDANCE: (0.9, 0.1)}


def alpha_mode(
    mode: Int8Array,
    mean_excess: FloatArray,
    th_attract: Threshold,
    th_repel: Threshold,
    release: float,
) -> Int8Array:
    """Next α mode from ``mean_excess`` = mean neighbour distance − desired distance.

    Enter attraction when the excess exceeds ``th_attract`` (neighbours too far), repulsion
    when it is below ``−th_repel`` (too close); leave either once back within
    ``release`` times its threshold. NaN (no neighbour) keeps the current mode.
    """
    x = np.nan_to_num(mean_excess, nan=0.0)
    known = np.isfinite(mean_excess)
    out = mode.copy()
    out = np.where(known & (x > th_attract), ALPHA_ATTRACTION, out)
    out = np.where(known & (x < -th_repel), ALPHA_REPULSION, out)
    leave_attract = (mode == ALPHA_ATTRACTION) & (x < th_attract * release) & ~(x < -th_repel)
    leave_repel = (mode == ALPHA_REPULSION) & (x > -th_repel * release) & ~(x > th_attract)
    out = np.where(known & (leave_attract | leave_repel), ALPHA_BALANCED, out)
    return out.astype(np.int8)


def beta_mode(
    mode: Int8Array,
    spread: FloatArray,
    mean_excess: FloatArray,
    th_spread: Threshold,
    th_mean: Threshold,
    release: float,
) -> Int8Array:
    """Next β mode from the spread (std) and mean excess of the neighbour distances.

    Balanced is entered when ``spread < th_spread·release`` and ``|mean_excess| <
    th_mean·release`` (locally formed); guidance is re-entered when either exceeds its
    threshold. Between the two the mode is kept. NaN keeps guidance.
    """
    known = np.isfinite(spread) & np.isfinite(mean_excess)
    s = np.nan_to_num(spread, nan=np.inf)
    m = np.abs(np.nan_to_num(mean_excess, nan=np.inf))
    calm = known & (s < th_spread * release) & (m < th_mean * release)
    rough = ~known | (s > th_spread) | (m > th_mean)
    out = np.where(calm, BETA_BALANCED, mode)
    out = np.where(rough, BETA_GUIDANCE, out)
    return out.astype(np.int8)


def weights(
    mode: Int8Array, table: dict[int, tuple[float, float]]
) -> tuple[FloatArray, FloatArray]:
    """Per-ego (first, second) weights for the given modes."""
    keys = np.array(sorted(table))
    first = np.array([table[k][0] for k in keys])
    second = np.array([table[k][1] for k in keys])
    idx = np.searchsorted(keys, mode)
    return first[idx], second[idx]
