"""Entropy helpers against closed forms and independent estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cce_wrappers import (
    categorical_entropy,
    diagonal_gaussian_entropy,
    gaussian_entropy,
    tanh_gaussian_entropy,
)

log_stds = arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(1, 5)),
                  elements=st.floats(-3.0, 2.0))


@settings(max_examples=50, deadline=None)
@given(log_std=log_stds)
def test_diagonal_gaussian_equals_full_covariance_form(log_std):
    covariance = np.stack([np.diag(np.exp(2 * row)) for row in log_std])
    np.testing.assert_allclose(diagonal_gaussian_entropy(log_std), gaussian_entropy(covariance),
                               rtol=1e-10, atol=1e-10)


def test_diagonal_gaussian_matches_torch():
    log_std = torch.tensor([[-0.5, 0.3], [0.1, -1.2]])
    expected = torch.distributions.Normal(torch.zeros(2, 2), log_std.exp()).entropy().sum(-1)
    np.testing.assert_allclose(diagonal_gaussian_entropy(log_std), expected.numpy(), rtol=1e-6)


def test_standard_normal_value_and_sign():
    # 0.5 * log((2 pi e)^N): positive for a unit Gaussian (the paper's eq. 4 sign is a typo).
    expected = 1.5 * math.log(2 * math.pi * math.e)
    assert diagonal_gaussian_entropy(np.zeros(3)) == pytest.approx(expected)
    assert diagonal_gaussian_entropy(np.zeros(3)) > 0


def test_full_covariance_matches_torch():
    covariance = torch.tensor([[2.0, 0.3], [0.3, 0.5]], dtype=torch.float64)
    expected = torch.distributions.MultivariateNormal(torch.zeros(2, dtype=torch.float64),
                                                      covariance).entropy()
    assert gaussian_entropy(covariance) == pytest.approx(float(expected))


def test_tanh_gaussian_matches_a_direct_monte_carlo_of_minus_log_pi():
    mean, log_std = np.array([0.3, -1.0]), np.array([-0.2, 0.4])
    estimate = tanh_gaussian_entropy(mean, log_std, num_samples=20_000, seed=1)
    normal = torch.distributions.Normal(torch.tensor(mean), torch.tensor(log_std).exp())
    torch.manual_seed(2)
    u = normal.sample((200_000,))
    log_prob = (normal.log_prob(u) - torch.log1p(-torch.tanh(u) ** 2 + 1e-12)).sum(-1)
    assert estimate == pytest.approx(float(-log_prob.mean()), abs=0.01)


def test_tanh_gaussian_is_seeded_batched_and_scaled():
    mean, log_std = np.zeros((3, 2)), np.full((3, 2), -0.5)
    first = tanh_gaussian_entropy(mean, log_std, seed=4)
    np.testing.assert_array_equal(first, tanh_gaussian_entropy(mean, log_std, seed=4))
    assert first.shape == (3,)
    scaled = tanh_gaussian_entropy(mean, log_std, seed=4, action_scale=np.array([2.0, 2.0]))
    np.testing.assert_allclose(scaled, first + 2 * math.log(2.0))


def test_narrow_tanh_gaussian_near_zero_is_close_to_the_gaussian():
    h = tanh_gaussian_entropy(np.zeros(2), np.full(2, -4.0), num_samples=1000)
    assert h == pytest.approx(diagonal_gaussian_entropy(np.full(2, -4.0)), abs=1e-3)


@settings(max_examples=50, deadline=None)
@given(logits=arrays(np.float64, st.tuples(st.integers(1, 3), st.integers(2, 6)),
                     elements=st.floats(-30.0, 30.0)))
def test_categorical_matches_torch(logits):
    expected = torch.distributions.Categorical(logits=torch.tensor(logits)).entropy().numpy()
    np.testing.assert_allclose(categorical_entropy(logits), expected, atol=1e-9)


def test_single_state_gives_a_float_and_tensors_are_accepted():
    assert isinstance(diagonal_gaussian_entropy(torch.zeros(2, requires_grad=True)), float)
    assert isinstance(categorical_entropy([0.0, 1.0]), float)
