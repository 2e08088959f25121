"""Shared small scenes for the Python tests (units: σ = m = g = 1)."""

import signal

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


@pytest.fixture
def late_changes_scene():
    """A small layer whose frequency changes half way through cycles 232, 239, 246 and 253,
    past t = 1024, where the clock counts from a moved origin."""
    f0 = gr.Scene.vibrated_layer(lx=10, ly=6, depth=2).frequency
    changes = [gr.Change(k, 0.5, frequency=f0 * (1.0 + 0.1 * (k % 3))) for k in (232, 239, 246, 253)]
    return gr.Scene.vibrated_layer(lx=10, ly=6, depth=2, seed=5).with_schedule(changes)


@pytest.fixture
def ctrl_c():
    """Ctrl-C raising KeyboardInterrupt, as in an interactive session. A shell without job
    control starts background commands with SIGINT ignored, and Python then leaves it so:
    `_thread.interrupt_main` would do nothing, and a test waiting for it would wait for ever."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
