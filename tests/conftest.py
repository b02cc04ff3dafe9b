"""Shared test settings: small hypothesis budgets, tiny model helpers."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "pdgc", max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("pdgc")

MODEL_KEYS = ["model1", "model2", "model3", "model4"]


def may_growth(x, r=1.0, K=1.0, beta=0.25, c=0.1):
    """Model 1's yearly change without noise, written out by hand for known-truth checks."""
    return r * x * (1 - x / K) - beta * x**2 / (c**2 + x**2)


@pytest.fixture(params=MODEL_KEYS)
def model_key(request) -> str:
    return request.param
