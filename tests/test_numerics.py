"""The numerical settings that trade speed against error, as a scene carries them."""

import pytest

import granular as gr


def test_numerics_defaults_and_round_trip(gas_scene):
    assert gas_scene.numerics == {"cell_width": 1.0, "root_tolerance": 1e-12, "sort_interval": 20.0,
                                  "neighbour_skin": "auto"}
    wide = gas_scene.with_numerics(cell_width=2.0, root_tolerance=1e-8, sort_interval=0,
                                   neighbour_skin=0)
    assert wide.numerics == {"cell_width": 2.0, "root_tolerance": 1e-8, "sort_interval": 0.0,
                             "neighbour_skin": 0.0}
    assert gr.Scene.from_toml(wide.to_toml()).numerics == wide.numerics
    assert wide.with_numerics(neighbour_skin="auto").numerics["neighbour_skin"] == "auto"
    assert gas_scene.numerics["cell_width"] == 1.0, "the original scene is unchanged"


@pytest.mark.parametrize("name, value", [("cell_width", 0.5), ("cell_width", float("nan")),
                                         ("root_tolerance", 0.0), ("root_tolerance", 0.1),
                                         ("sort_interval", -1.0), ("neighbour_skin", 1.5),
                                         ("neighbour_skin", -0.1), ("neighbour_skin", "wide"),
                                         ("neighbour_skin", float("nan"))])
def test_bad_numerics_are_named(gas_scene, name, value):
    with pytest.raises(ValueError, match=name):
        gas_scene.with_numerics(**{name: value})


def test_wide_cells_cross_less_and_keep_the_gas_elastic(gas_scene):
    runs = {}
    for width in (1.0, 2.0):
        sim = gr.Simulation(gas_scene.with_numerics(cell_width=width))
        before = sum(sim.kinetic_energy())
        sim.run(events=20_000)
        assert sum(sim.kinetic_energy()) == pytest.approx(before, rel=1e-10)
        assert sim.largest_overlap()[0] < 1e-9
        runs[width] = sim.counters["cell_crossings"]
    assert runs[2.0] < 0.6 * runs[1.0]


def test_dense_gases_run_on_neighbour_lists_with_the_same_physics():
    dense = gr.Scene.elastic_gas(n=2000, packing_fraction=0.45, seed=4)
    runs = {}
    for skin in ("auto", 0, 0.1):
        sim = gr.Simulation(dense.with_numerics(neighbour_skin=skin))
        before = sum(sim.kinetic_energy())
        sim.run(events=40_000)
        assert sum(sim.kinetic_energy()) == pytest.approx(before, rel=1e-10)
        assert sim.largest_overlap()[0] < 1e-9
        runs[skin] = sim
    assert runs["auto"].neighbour_skin == 0.3 and runs[0.1].neighbour_skin == 0.1
    assert runs[0].neighbour_skin == 0 and runs[0].counters["list_rebuilds"] == 0
    assert runs["auto"].counters["cell_crossings"] == 0 < runs["auto"].counters["list_rebuilds"]
    # A smaller skin is left more often.
    assert runs[0.1].counters["list_rebuilds"] > runs["auto"].counters["list_rebuilds"]


def test_neighbour_lists_are_refused_where_they_do_not_fit(layer_scene):
    with pytest.raises(ValueError, match="numerics.neighbour_skin = 0.2: neighbour lists need a box periodic"):
        layer_scene.with_numerics(neighbour_skin=0.2)
    assert gr.Simulation(layer_scene).neighbour_skin == 0


def test_sorting_in_memory_changes_no_bit_of_the_run(layer_scene):
    def final(scene):
        sim = gr.Simulation(scene)
        sim.run(events=30_000)
        return sim.snapshot().positions.tobytes(), sim.counters

    assert final(layer_scene.with_numerics(sort_interval=0)) == final(
        layer_scene.with_numerics(sort_interval=0.5))


def test_plate_gap_is_reported_within_the_root_tolerance(layer_scene):
    sim = gr.Simulation(layer_scene.with_numerics(root_tolerance=1e-6))
    sim.run(cycles=3)
    assert 0.0 <= sim.diagnostics["largest_plate_gap"] <= 1e-6 + 1e-12


def test_bytes_per_grain_counts_the_rotation_a_rough_scene_stores(gas_scene, layer_scene):
    smooth = gr.Simulation(gas_scene).bytes_per_grain
    rough = gr.Simulation(layer_scene).bytes_per_grain
    assert 100 < smooth < rough < 400
