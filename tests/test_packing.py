"""Dense packings from Python: φ ≥ 0.6 for one size and for a 50/50 mixture of size ratio
1.4, checked from the grains' own volumes and the box; no overlaps; the composition asked
for; the same seed giving the same positions; a layer that runs on its plate; a target beyond
jamming and bad input refused by name.

Units: σ = m = g = 1.
"""

import re

import numpy as np
import pytest

import granular as gr

N = 1000
MIXTURE = dict(species=[gr.Species(1.0), gr.Species(1.4)], composition=[0.5, 0.5])


def assert_names(error: pytest.ExceptionInfo, name: str, value: str) -> None:
    """The error is a SceneError whose message names the field and the value."""
    message = str(error.value)
    assert isinstance(error.value, gr.SceneError) and isinstance(error.value, ValueError), message
    assert re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w(])", message), message
    assert value.lower() in message.lower(), message


def measured_packing_fraction(snap: gr.Snapshot) -> float:
    """Σ(π/6)σᵢ³ over the box volume."""
    return float(np.sum(np.pi / 6 * snap.diameters**3)) / float(np.prod(snap.box_size))


@pytest.mark.parametrize("kinds", [{}, MIXTURE], ids=["one size", "ratio 1.4, 50/50"])
def test_dense_gas_reaches_0_62_without_overlap(kinds):
    scene = gr.Scene.dense_packing(N, 0.62, seed=4, **kinds)
    assert scene.n == N and scene.periodic == (True, True, True) and not scene.has_plate
    assert scene.gravity == 0.0 and scene.grain_grain["restitution"] == 1.0 and not scene.is_rough
    sim = gr.Simulation(scene)
    snap = sim.snapshot()
    assert measured_packing_fraction(snap) == pytest.approx(0.62, rel=1e-12)
    assert scene.packing_fraction >= 0.6
    assert sim.largest_overlap()[0] <= 1e-12
    if kinds:
        assert np.bincount(snap.species).tolist() == [N // 2, N // 2]
        assert sorted(set(snap.diameters)) == [1.0, 1.4]
    # At temperature 1: Σ m v²/2 = 3N/2, no drift; the dense gas then runs without overlap.
    assert sim.kinetic_energy()[0] == pytest.approx(1.5 * N, rel=1e-12)
    assert np.abs(sim.momentum()).max() < 1e-9
    sim.run(events=5000)
    assert sim.largest_overlap()[0] <= 1e-10
    assert sim.kinetic_energy()[0] == pytest.approx(1.5 * N, rel=1e-9)


def test_composition_is_counted_by_largest_remainder():
    scene = gr.Scene.dense_packing(301, 0.55, species=[gr.Species(1.0), gr.Species(1.2, density=2.0)],
                                   composition=[0.8, 0.2], seed=2)
    snap = gr.Simulation(scene).snapshot()
    assert np.bincount(snap.species).tolist() == [241, 60]
    assert snap.masses[snap.species == 1] == pytest.approx(2.0 * 1.2**3)


def test_the_same_seed_gives_the_same_positions():
    first = gr.Scene.dense_packing(500, 0.6, seed=9, **MIXTURE)
    again = gr.Scene.dense_packing(500, 0.6, seed=9, **MIXTURE)
    other = gr.Scene.dense_packing(500, 0.6, seed=10, **MIXTURE)
    np.testing.assert_array_equal(first.positions, again.positions)
    assert first == again and first.to_json() == again.to_json()
    assert not np.array_equal(first.positions, other.positions)
    assert gr.Scene.from_toml(first.to_toml()) == first


def test_a_layer_packing_runs_on_a_plate():
    scene = gr.Scene.dense_packing(600, 0.58, container="layer", lx=10, ly=10, temperature=0.0,
                                   restitution=0.7, friction=0.5, beta0=0.35, seed=3)
    assert scene.has_plate and scene.gravity == 1.0 and scene.lid is None
    assert scene.periodic == (True, True, False) and scene.box_size[:2] == (10.0, 10.0)
    assert scene.is_rough and scene.grain_wall["friction"] == 0.5 and scene.grain_grain["law"] == "constant"
    assert np.all(scene.velocities == 0.0)
    z = scene.positions[:, 2]
    assert z.min() >= 0.5 - 1e-12
    # The grains fill lx·ly·h at φ = 0.58: h = 600·(π/6)/(0.58·100).
    assert scene.box_size[2] == pytest.approx(600 * np.pi / 6 / (0.58 * 100), rel=1e-12)
    shaken = scene.with_schedule([gr.Change(0, frequency=0.3), gr.Change(0, gamma=3.0)])
    for run in (scene, shaken):
        sim = gr.Simulation(run)
        sim.run(events=20_000)
        assert sim.counters["plate_collisions"] > 0 and sim.counters["pair_collisions"] > 1000
        assert sim.largest_overlap()[0] <= 1e-9 and sim.diagnostics["largest_pair_overlap"] <= 1e-9
        assert sim.largest_plate_overlap() <= 1e-9


def test_materials_in_full():
    wall = {"restitution": 0.9, "law": "velocity_dependent", "crossover_velocity": 2.0}
    scene = gr.Scene.dense_packing(300, 0.5, restitution=0.8, grain_wall=wall, seed=1)
    assert scene.grain_grain["restitution"] == 0.8 and scene.grain_grain["law"] == "constant"
    assert scene.grain_wall["law"] == "velocity_dependent" and scene.grain_wall["crossover_velocity"] == 2.0


def test_a_target_beyond_jamming_is_refused():
    for kinds, phi in (({}, 0.66), (MIXTURE, 0.69)):
        with pytest.raises(gr.SceneError) as e:
            gr.Scene.dense_packing(500, phi, seed=1, **kinds)
        assert_names(e, "packing_fraction", str(phi))
        assert "jammed" in str(e.value)


@pytest.mark.parametrize("kwargs, name, value", [
    (dict(n=0), "n", "0"),
    (dict(n=8), "n", "8"),
    (dict(n=2.5), "n", "2.5"),
    (dict(packing_fraction=0.8), "packing_fraction", "0.8"),
    (dict(packing_fraction=0.0), "packing_fraction", "0"),
    (dict(container="cube"), "container", "cube"),
    (dict(container="layer", ly=10), "lx", "None"),
    (dict(container="layer", lx=2, ly=10), "lx", "2"),
    (dict(container="layer", lx=10, ly=-1), "ly", "-1"),
    (dict(lx=10), "lx", "10"),
    (dict(species=[gr.Species(1.0), gr.Species(-1.4)], composition=[0.5, 0.5]), "species[1].diameter", "-1.4"),
    (dict(species=[gr.Species(1.0), gr.Species(1.4)]), "composition", "[]"),
    (dict(species=[gr.Species(1.0), gr.Species(1.4)], composition=[0.5, 0.6]), "composition", "1.1"),
    (dict(species=[]), "species", "[]"),
    (dict(temperature=-1.0), "temperature", "-1"),
    (dict(restitution=1.5), "restitution", "1.5"),
    (dict(friction=-0.1, beta0=0.3), "friction", "-0.1"),
    (dict(friction=0.5), "beta0", "None"),
    (dict(friction=0.5, beta0=2.0), "beta0", "2"),
    (dict(grain_grain={"restitution": 2.0}), "grain_grain.restitution", "2"),
    (dict(grain_grain={"restitution": 1.0}, grain_wall={"restitution": 1.0}, restitution=0.5), "restitution", "0.5"),
    (dict(seed=-1), "seed", "-1"),
])
def test_bad_input_is_refused_naming_the_field(kwargs, name, value):
    arguments = {"n": 500, "packing_fraction": 0.6, **kwargs}
    with pytest.raises(gr.SceneError) as e:
        gr.Scene.dense_packing(**arguments)
    assert_names(e, name, value)
