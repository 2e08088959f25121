"""Hard cases from Python: a layer resting on a still plate (Γ = 0)."""

import numpy as np

import granular as gr


def test_layer_on_a_still_plate_stays_above_it():
    # Small on purpose: once at rest, a layer costs up to 1/t_c events per grain and unit time.
    scene = gr.Scene.vibrated_layer(lx=6, ly=6, depth=2, gamma=0.0, seed=2)
    assert scene.amplitude == 0.0 and scene.gamma == 0.0
    sim = gr.Simulation(scene)

    def check():
        snap = sim.snapshot()
        assert snap.plate_height == 0.0 and snap.plate_velocity == 0.0
        assert np.all(np.isfinite(snap.positions))
        assert np.all(snap.positions[:, 2] - snap.radii >= snap.plate_height - 1e-9)
        assert sim.largest_overlap()[0] < 1e-9
        assert sim.largest_plate_overlap() < 1e-9

    for _ in range(12):
        sim.run(time=1.0)
        check()
    # the layer has settled: little kinetic energy left, nothing lost
    assert sim.kinetic_energy()[0] / sim.n < 0.01
    # and it stays put through many resting contacts
    for _ in range(3):
        sim.run(events=200_000)
        check()
    assert sim.kinetic_energy()[0] / sim.n < 0.01
    assert sim.n == scene.n == 72
    assert sim.counters["plate_collisions"] > 0
    assert sim.diagnostics["largest_pair_overlap"] < 1e-9
    assert sim.diagnostics["largest_wall_overlap"] < 1e-9


def test_grains_created_touching_the_plate_and_each_other():
    positions = np.array([[1.0, 1.0, 0.5], [2.0, 1.0, 0.5], [1.5, 1.0, 0.5 + np.sqrt(0.75)]])
    scene = gr.Scene.vibrated_layer(lx=6, ly=6, depth=1, gamma=0.0, positions=positions)
    sim = gr.Simulation(scene)
    sim.run(time=5.0)
    snap = sim.snapshot()
    assert np.all(snap.positions[:, 2] - 0.5 >= -1e-9)
    assert sim.largest_overlap()[0] < 1e-9
