"""Shared fixtures. `simulated(kind, seed, storeys=2)` gives (cloud, truth) of a simulated building,
each simulated once per test session; treat the returned objects as read-only."""
from __future__ import annotations

import functools

import pytest


@functools.lru_cache(maxsize=None)
def _simulate(kind: str, seed: int, storeys: int = 2):
    from engine.synthetic import realistic_building, simple_building
    make = {"simple": simple_building, "realistic": realistic_building}[kind]
    return make(seed, storeys)


@pytest.fixture(scope="session")
def simulated():
    """simulated(kind "simple" | "realistic", seed, storeys=2) -> (cloud, truth), cached per session."""
    return _simulate
