"""Shared small scenes for the Python tests (units: σ = m = g = 1)."""

import pytest

import granular as gr


@pytest.fixture
def gas_scene():
    """A small elastic gas: 256 smooth grains at φ = 0.3."""
    return gr.Scene.elastic_gas(n=256, packing_fraction=0.3, seed=3)


@pytest.fixture
def layer_scene():
    """A small rough vibrated layer: 12σ × 4σ, 3 deep (144 grains), Γ = 3, f* = 0.3."""
    return gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, gamma=3.0, f_star=0.3, seed=2)
