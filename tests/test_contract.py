"""The public Python contract: names, types, shapes and dtypes."""

import json

import numpy as np
import pytest

import granular as gr

COUNTER_KEYS = {"events", "pair_collisions", "plate_collisions", "wall_collisions"}


def test_exports():
    assert {"Scene", "Simulation", "Snapshot", "SceneError"} <= set(gr.__all__)
    assert issubclass(gr.SceneError, ValueError)


def test_elastic_gas_scene():
    scene = gr.Scene.elastic_gas(n=4000, packing_fraction=0.3, seed=1)
    assert scene.n == 4000
    assert scene.periodic == (True, True, True)
    assert not scene.has_plate and not scene.is_rough
    assert scene.gravity == 0.0
    assert scene.gamma is None and scene.f_star is None and scene.amplitude is None
    assert scene.packing_fraction == pytest.approx(0.3)
    lx, ly, lz = scene.box_size
    assert lx == ly == lz == pytest.approx((4000 * np.pi / 6 / 0.3) ** (1 / 3))
    assert scene.grain_grain["restitution"] == 1.0 and scene.grain_grain["smooth"]
    text = repr(scene)
    assert "n=4000" in text and "box=" in text and "smooth" in text


def test_vibrated_layer_defaults_are_the_seed_layer():
    scene = gr.Scene.vibrated_layer()
    assert scene.n == round(4.45 * 200 * 10)
    assert scene.box_size[:2] == (200.0, 10.0)
    assert scene.periodic == (True, True, False)
    assert scene.has_plate and scene.is_rough
    assert scene.gamma == pytest.approx(3.0)
    assert scene.f_star == pytest.approx(0.3)
    assert scene.frequency == pytest.approx(0.3 / np.sqrt(4.45))
    assert scene.amplitude == pytest.approx(3.0 / (2 * np.pi * scene.frequency) ** 2)
    m = scene.grain_grain
    assert (m["restitution"], m["friction"], m["beta0"]) == (0.7, 0.5, 0.35)
    assert m["law"] == "velocity_dependent"
    assert scene.grain_wall == m
    text = repr(scene)
    for part in ("n=8900", "Γ=3", "f*=0.3", "e0=0.7", "μ=0.5", "β0=0.35"):
        assert part in text


def test_frictionless_layer_is_smooth():
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=2, friction=0.0)
    assert not scene.is_rough
    assert gr.Simulation(scene).snapshot().angular_velocities is None


def test_simulation_state_types(gas_scene, layer_scene):
    gas = gr.Simulation(gas_scene)
    assert gas.time == 0.0 and isinstance(gas.time, float)
    assert gas.cycles is None
    assert gas.n == 256 and isinstance(gas.n, int)
    assert gas.plate is None and gas.largest_plate_overlap() is None
    layer = gr.Simulation(layer_scene)
    assert layer.cycles == 0.0
    assert layer.n == layer_scene.n == 144
    layer.run(cycles=0.5)
    assert layer.cycles == pytest.approx(0.5)
    assert layer.time == pytest.approx(0.5 / layer_scene.frequency)
    height, velocity = layer.plate
    assert isinstance(height, float) and isinstance(velocity, float)


def test_counters_and_diagnostics(layer_scene):
    sim = gr.Simulation(layer_scene)
    assert COUNTER_KEYS <= set(sim.counters)
    assert all(v == 0 for v in sim.counters.values())
    sim.run(cycles=1)
    c = sim.counters
    assert all(isinstance(v, int) for v in c.values())
    assert c["events"] > 0 and c["pair_collisions"] > 0 and c["plate_collisions"] > 0
    assert c["wall_collisions"] == 0  # periodic sides, no lid
    assert c["events"] >= c["pair_collisions"] + c["plate_collisions"] + c["wall_collisions"]
    d = sim.diagnostics
    assert {"largest_pair_overlap", "largest_wall_overlap"} <= set(d)
    assert d["largest_pair_overlap"] < 1e-9


def test_energies_and_momentum(gas_scene, layer_scene):
    gas = gr.Simulation(gas_scene)
    translational, rotational = gas.kinetic_energy()
    assert translational == pytest.approx(1.5 * 256)  # T = 1: m⟨v²⟩ = 3
    assert rotational == 0.0
    assert np.allclose(gas.momentum(), 0.0, atol=1e-9)
    gas.run(time=2.0)
    assert gas.kinetic_energy()[0] == pytest.approx(1.5 * 256, rel=1e-9)
    assert gas.potential_energy() == 0.0
    layer = gr.Simulation(layer_scene)
    layer.run(cycles=1)
    t, r = layer.kinetic_energy()
    assert t > 0 and r > 0
    assert layer.potential_energy() > 0


def test_snapshot_arrays(gas_scene, layer_scene):
    for scene, rough in ((gas_scene, False), (layer_scene, True)):
        sim = gr.Simulation(scene)
        sim.run(time=1.0)
        snap = sim.snapshot()
        assert isinstance(snap, gr.Snapshot)
        n = sim.n
        for name in ("positions", "velocities"):
            a = getattr(snap, name)
            assert isinstance(a, np.ndarray) and a.shape == (n, 3) and a.dtype == np.float64
            assert a.flags.c_contiguous
        if rough:
            w = snap.angular_velocities
            assert isinstance(w, np.ndarray) and w.shape == (n, 3) and w.dtype == np.float64
        else:
            assert snap.angular_velocities is None
        assert snap.ids.dtype == np.uint32 and np.array_equal(snap.ids, np.arange(n))
        assert snap.species.dtype == np.uint32 and snap.species.shape == (n,)
        assert snap.diameters.dtype == np.float64 and np.all(snap.diameters == 1.0)
        assert snap.masses.dtype == np.float64 and np.all(snap.masses == 1.0)
        assert snap.time == sim.time == 1.0
        assert isinstance(snap.plate_height, float) and isinstance(snap.plate_velocity, float)
        if scene.has_plate:
            assert (snap.plate_height, snap.plate_velocity) == sim.plate
            assert snap.cycles == pytest.approx(sim.cycles)
        else:
            assert snap.plate_height == 0.0 and snap.cycles is None


def test_snapshot_box_and_points(gas_scene, layer_scene):
    for scene in (gas_scene, layer_scene):
        sim = gr.Simulation(scene)
        sim.run(time=1.5)
        snap = sim.snapshot()
        box = snap.box
        assert box.shape == (6,) and box.dtype == np.float64
        assert np.array_equal(box[3:], np.zeros(3))
        assert tuple(box[:3]) == snap.box_size
        assert np.array_equal(snap.points, snap.positions - box[:3] / 2)
        for axis, periodic in enumerate(scene.periodic):
            if periodic:
                half = box[axis] / 2
                assert np.all(snap.points[:, axis] >= -half) and np.all(snap.points[:, axis] < half)


def test_snapshot_is_a_copy(gas_scene):
    sim = gr.Simulation(gas_scene)
    snap = sim.snapshot()
    before = snap.positions.copy()
    sim.run(time=1.0)
    assert np.array_equal(snap.positions, before)
    assert not np.array_equal(sim.snapshot().positions, before)
    snap.positions[:] = 0.0  # writable, and nothing reaches the simulation
    assert np.any(sim.snapshot().positions != 0.0)


def test_scene_initial_grains(gas_scene):
    snap = gr.Simulation(gas_scene).snapshot()
    assert np.array_equal(gas_scene.positions, snap.positions)
    assert np.array_equal(gas_scene.velocities, snap.velocities)


def test_positions_by_hand():
    positions = np.array([[1.0, 1.0, 1.0], [3.0, 1.0, 1.0], [1.0, 3.0, 0.5]])
    velocities = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    scene = gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, gamma=0.0, positions=positions, velocities=velocities)
    assert scene.n == 3
    snap = gr.Simulation(scene).snapshot()
    assert np.array_equal(snap.positions, positions)
    assert np.array_equal(snap.velocities, velocities)
    # velocities default to zero; lists are accepted
    gas = gr.Scene.elastic_gas(n=256, packing_fraction=0.1, positions=positions.tolist())
    assert gas.n == 3 and np.array_equal(gas.velocities, np.zeros((3, 3)))
    again = gas.with_grains(positions[:2])
    assert again.n == 2


def test_scene_text_round_trip(gas_scene, layer_scene):
    for scene in (gas_scene, layer_scene, gr.Scene.vibrated_layer(lx=8, ly=5, depth=2, friction=0.0)):
        toml = scene.to_toml()
        assert isinstance(toml, str) and "[container]" in toml
        assert gr.Scene.from_toml(toml) == scene
        text = scene.to_json()
        json.loads(text)
        assert gr.Scene.from_json(text) == scene
        assert gr.Scene.from_json(gr.Scene.from_toml(toml).to_json()) == scene
        # a scene read back runs the same trajectory
        a, b = gr.Simulation(scene), gr.Simulation(gr.Scene.from_toml(toml))
        a.run(events=2000)
        b.run(events=2000)
        assert np.array_equal(a.snapshot().positions, b.snapshot().positions)


def test_scene_from_bad_text():
    with pytest.raises(ValueError, match="cannot read scene"):
        gr.Scene.from_toml("not = [a scene")
    with pytest.raises(ValueError, match="cannot read scene"):
        gr.Scene.from_json("{}")


def test_simulation_repr_and_scene(gas_scene):
    sim = gr.Simulation(gas_scene)
    assert "n=256" in repr(sim)
    assert sim.scene == gas_scene
    with pytest.raises(TypeError):
        gr.Simulation("scene")


def test_pair_virial_gives_the_equilibrium_pressure():
    scene = gr.Scene.elastic_gas(n=500, packing_fraction=0.3, seed=5)
    sim = gr.Simulation(scene)
    assert sim.pair_virial == 0.0
    sim.run(time=2.0)
    start_virial, start_time = sim.pair_virial, sim.time
    assert start_virial > 0.0
    sim.run(time=30.0)
    volume = float(np.prod(scene.box_size))
    density = scene.n / volume
    # zero total momentum: 3(n − 1)/2 T is the kinetic energy
    temperature = 2.0 * sim.kinetic_energy()[0] / (3.0 * (scene.n - 1))
    pressure = density * temperature + (sim.pair_virial - start_virial) / (3.0 * volume * (sim.time - start_time))
    phi = 0.3
    # Kolafa–Labík–Malijevský, good to 1e-4 here (Carnahan–Starling lies 0.26% below it).
    reference = (1 + phi + phi**2 - 2 / 3 * phi**3 * (1 + phi)) / (1 - phi) ** 3
    # about 7.5e4 collisions; over seeds 5–10, Z scatters by 0.2%: 0.8% is 3.5 standard deviations
    assert pressure / (density * temperature) == pytest.approx(reference, rel=0.008)
