"""α and β switching and their hysteresis."""

from __future__ import annotations

import numpy as np

from companion.law import adaptive as ad


def test_alpha_follows_the_papers_rule() -> None:
    mode = np.zeros(3, dtype=np.int8)
    out = ad.alpha_mode(mode, np.array([10.0, -10.0, 0.0]), 5.0, 5.0, 0.5)
    assert list(out) == [ad.ALPHA_ATTRACTION, ad.ALPHA_REPULSION, ad.ALPHA_BALANCED]


def test_alpha_does_not_chatter_around_its_threshold() -> None:
    mode = np.zeros(1, dtype=np.int8)
    switches = 0
    for x in 5.0 + 0.4 * np.sin(np.arange(200)):  # hovers around the 5.0 threshold
        new = ad.alpha_mode(mode, np.array([x]), 5.0, 5.0, 0.5)
        switches += int(new[0] != mode[0])
        mode = new
    assert switches == 1  # entered attraction once, never left


def test_alpha_leaves_a_mode_only_past_the_release_level() -> None:
    mode = np.array([ad.ALPHA_ATTRACTION], dtype=np.int8)
    assert ad.alpha_mode(mode, np.array([3.0]), 5.0, 5.0, 0.5)[0] == ad.ALPHA_ATTRACTION
    assert ad.alpha_mode(mode, np.array([2.0]), 5.0, 5.0, 0.5)[0] == ad.ALPHA_BALANCED
    assert ad.alpha_mode(mode, np.array([-6.0]), 5.0, 5.0, 0.5)[0] == ad.ALPHA_REPULSION


def test_alpha_without_neighbours_keeps_its_mode() -> None:
    mode = np.array([ad.ALPHA_REPULSION], dtype=np.int8)
    assert ad.alpha_mode(mode, np.array([np.nan]), 5.0, 5.0, 0.5)[0] == ad.ALPHA_REPULSION


def test_beta_hysteresis_between_guidance_and_balanced() -> None:
    guidance = np.array([ad.BETA_GUIDANCE], dtype=np.int8)
    balanced = np.array([ad.BETA_BALANCED], dtype=np.int8)
    calm, rough, between = np.array([1.0]), np.array([6.0]), np.array([4.0])
    zero = np.array([0.0])
    assert ad.beta_mode(guidance, calm, zero, 5.0, 5.0, 0.5)[0] == ad.BETA_BALANCED
    assert ad.beta_mode(guidance, between, zero, 5.0, 5.0, 0.5)[0] == ad.BETA_GUIDANCE
    assert ad.beta_mode(balanced, between, zero, 5.0, 5.0, 0.5)[0] == ad.BETA_BALANCED
    assert ad.beta_mode(balanced, rough, zero, 5.0, 5.0, 0.5)[0] == ad.BETA_GUIDANCE
    assert ad.beta_mode(balanced, np.array([np.nan]), zero, 5.0, 5.0, 0.5)[0] == ad.BETA_GUIDANCE


def test_weights_table() -> None:
    a, r = ad.weights(np.array([-1, 0, 1], dtype=np.int8), ad.ALPHA_WEIGHTS)
    np.testing.assert_allclose(a, [0.1, 0.5, 0.9])
    np.testing.assert_allclose(r, [0.9, 0.5, 0.1])
