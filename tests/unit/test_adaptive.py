"""α and β switching and their hysteresis."""

from __future__ import annotations

import math

import numpy as np

from companion.law import adaptive as ad


def test_alpha_follows_the_papers_rule() -> None:
    assert ad.alpha_next(0, 10.0, 5.0, 5.0, 0.5) == ad.ALPHA_ATTRACTION
    assert ad.alpha_next(0, -10.0, 5.0, 5.0, 0.5) == ad.ALPHA_REPULSION
    assert ad.alpha_next(0, 0.0, 5.0, 5.0, 0.5) == ad.ALPHA_BALANCED


def test_alpha_does_not_chatter_around_its_threshold() -> None:
    mode, switches = ad.ALPHA_BALANCED, 0
    for x in 5.0 + 0.4 * np.sin(np.arange(200)):  # hovers around the 5.0 threshold
        new = ad.alpha_next(mode, float(x), 5.0, 5.0, 0.5)
        switches += int(new != mode)
        mode = new
    assert switches == 1  # entered attraction once, never left


def test_alpha_leaves_a_mode_only_past_the_release_level() -> None:
    a = ad.ALPHA_ATTRACTION
    assert ad.alpha_next(a, 3.0, 5.0, 5.0, 0.5) == ad.ALPHA_ATTRACTION
    assert ad.alpha_next(a, 2.0, 5.0, 5.0, 0.5) == ad.ALPHA_BALANCED
    assert ad.alpha_next(a, -6.0, 5.0, 5.0, 0.5) == ad.ALPHA_REPULSION
    assert ad.alpha_next(ad.ALPHA_REPULSION, math.nan, 5.0, 5.0, 0.5) == ad.ALPHA_REPULSION


def test_beta_hysteresis_between_guidance_and_balanced() -> None:
    g, b = ad.BETA_GUIDANCE, ad.BETA_BALANCED
    assert ad.beta_next(g, 1.0, 0.0, 5.0, 5.0, 0.5) == b  # calm: balanced
    assert ad.beta_next(g, 4.0, 0.0, 5.0, 5.0, 0.5) == g  # in between: kept
    assert ad.beta_next(b, 4.0, 0.0, 5.0, 5.0, 0.5) == b
    assert ad.beta_next(b, 6.0, 0.0, 5.0, 5.0, 0.5) == g  # rough spread
    assert ad.beta_next(b, 1.0, 6.0, 5.0, 5.0, 0.5) == g  # mean far off
    assert ad.beta_next(b, math.nan, 0.0, 5.0, 5.0, 0.5) == g


def test_weights_follow_the_paper() -> None:
    assert ad.alpha_weights(ad.ALPHA_ATTRACTION) == (0.9, 0.1)
    assert ad.alpha_weights(ad.ALPHA_REPULSION) == (0.1, 0.9)
    assert ad.alpha_weights(ad.ALPHA_BALANCED) == (0.5, 0.5)
    assert ad.beta_weights(ad.BETA_GUIDANCE) == (0.9, 0.1)
    assert ad.beta_weights(ad.BETA_BALANCED) == (0.5, 0.5)
