"""Self-adaptive weights (the paper's α and β switching), with hysteresis.

The paper switches α_A/α_R on the mean neighbour distance and β_G/β_T on the spread of
neighbour distances, each with a single threshold. A single threshold chatters whenever
the measured value hovers near it, so here each switch is a Schmitt trigger: a mode is
entered past its threshold and left only once the value is back inside ``release`` times
it (release < 1). The mode is state the caller carries from one tick to the next.
"""

from __future__ import annotations

import math

from companion.law.jit import kernel

# α modes: which side of the topology force dominates; (α_A, α_R) as in the paper's MATLAB.
ALPHA_REPULSION = -1
ALPHA_BALANCED = 0
ALPHA_ATTRACTION = 1

# β modes: guidance-dominant while the neighbourhood is far from formed (the slot already
# encodes the spacing, so flying to it is the fast path); balanced once the spacing is
# locally even, so that topology corrects spacing against the actual neighbours.
BETA_BALANCED = 0
BETA_GUIDANCE = 1


@kernel
def alpha_next(mode: int, excess: float, th_attract: float, th_repel: float, release: float) -> int:
    """Next α mode from ``excess`` = mean neighbour distance − desired distance.

    Attraction is entered when the excess exceeds ``th_attract`` (neighbours too far),
    repulsion when it is below ``−th_repel`` (too close); either is left once the excess is
    back within ``release`` times its threshold. NaN (no neighbour) keeps the mode.
    """
    if not math.isfinite(excess):
        return mode
    if excess > th_attract:
        return ALPHA_ATTRACTION
    if excess < -th_repel:
        return ALPHA_REPULSION
    if mode == ALPHA_ATTRACTION and excess < th_attract * release:
        return ALPHA_BALANCED
    if mode == ALPHA_REPULSION and excess > -th_repel * release:
        return ALPHA_BALANCED
    return mode


@kernel
def beta_next(
    mode: int, spread: float, excess: float, th_spread: float, th_mean: float, release: float
) -> int:
    """Next β mode from the spread (std) and mean excess of the neighbour distances.

    Balanced is entered when both are within ``release`` times their thresholds (locally
    formed); guidance when either exceeds its threshold or is unknown. In between the mode
    is kept.
    """
    if not (math.isfinite(spread) and math.isfinite(excess)):
        return BETA_GUIDANCE
    if spread > th_spread or abs(excess) > th_mean:
        return BETA_GUIDANCE
    if spread < th_spread * release and abs(excess) < th_mean * release:
        return BETA_BALANCED
    return mode


@kernel
def alpha_weights(mode: int) -> tuple[float, float]:
    """(α_A, α_R) of an α mode."""
    if mode == ALPHA_ATTRACTION:
        return 0.9, 0.1
    if mode == ALPHA_REPULSION:
        return 0.1, 0.9
    return 0.5, 0.5


@kernel
def beta_weights(mode: int) -> tuple[float, float]:
    """(β_G, β_T) of a β mode."""
    if mode == BETA_GUIDANCE:
        return 0.9, 0.1
    return 0.5, 0.5
