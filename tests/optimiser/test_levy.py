"""Levy steps: Mantegna's sigma, the lambda scale, and heavy tails."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bee_gcs.optimiser.levy import levy_steps, mantegna_sigma


def test_mantegna_sigma_matches_the_formula_and_known_values() -> None:
    beta = 1.5
    expected = (
        math.gamma(1 + beta)
        * math.sin(math.pi * beta / 2)
        / (math.gamma((1 + beta) / 2) * beta * 2 ** ((beta - 1) / 2))
    ) ** (1 / beta)
    assert mantegna_sigma(beta) == pytest.approx(expected, rel=1e-12)
    assert mantegna_sigma(1.5) == pytest.approx(0.6965745025576968, rel=1e-9)
    # At beta = 1 Mantegna's form is the paper's u / |v| with u, v ~ N(0, 1).
    assert mantegna_sigma(1.0) == pytest.approx(1.0, rel=1e-12)


def test_steps_are_mantegnas_ratio_with_sigma_on_the_numerator() -> None:
    beta, weight = 1.5, 3.0
    steps = levy_steps(np.random.default_rng(3), 1000, weight=weight, beta=beta)
    u, v = np.random.default_rng(3).standard_normal((2, 1000, 2))
    expected = weight * mantegna_sigma(beta) * u / np.abs(v) ** (1 / beta)
    np.testing.assert_allclose(steps, expected, rtol=1e-12)


def test_beta_one_is_cauchy_and_lambda_scales_linearly() -> None:
    rng = np.random.default_rng(7)
    steps = levy_steps(rng, 500_000, weight=3.0, beta=1.0, dims=1).ravel()
    # The ratio of two standard normals is standard Cauchy: median |X| = 1.
    assert np.median(np.abs(steps)) == pytest.approx(3.0, rel=0.02)


def test_tail_decays_as_a_power_law_with_exponent_beta() -> None:
    rng = np.random.default_rng(11)
    beta = 1.5
    steps = np.abs(levy_steps(rng, 1_000_000, weight=1.0, beta=beta, dims=1).ravel())
    p10 = np.mean(steps > 10.0)
    p100 = np.mean(steps > 100.0)
    slope = math.log10(p100 / p10)  # per decade
    assert slope == pytest.approx(-beta, abs=0.15)


def test_heavier_tailed_than_a_gaussian_of_the_same_median() -> None:
    rng = np.random.default_rng(5)
    steps = np.abs(levy_steps(rng, 200_000, weight=1.0, beta=1.5, dims=1).ravel())
    gauss = np.abs(rng.standard_normal(200_000))
    far_levy = np.mean(steps > 10.0 * np.median(steps))
    far_gauss = np.mean(gauss > 10.0 * np.median(gauss))  # P(|Z| > 6.7) ~ 1e-11
    assert far_levy > 0.01
    assert far_gauss == 0.0


def test_steps_are_finite_deterministic_and_shaped() -> None:
    a = levy_steps(np.random.default_rng(1), 1000, weight=3.0, beta=0.3)
    b = levy_steps(np.random.default_rng(1), 1000, weight=3.0, beta=0.3)
    assert a.shape == (1000, 2)
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
