"""Running: the one-of-three duration, determinism, progress bars and Ctrl-C."""

import _thread
import json
import threading

import numpy as np
import pytest

import granular as gr


def same_state(a: gr.Simulation, b: gr.Simulation) -> bool:
    sa, sb = a.snapshot(), b.snapshot()
    same = (
        sa.time == sb.time
        and np.array_equal(sa.positions, sb.positions)
        and np.array_equal(sa.velocities, sb.velocities)
        and a.counters == b.counters
    )
    if sa.angular_velocities is not None:
        same = same and np.array_equal(sa.angular_velocities, sb.angular_velocities)
    return same


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"time": 1.0, "events": 10}, {"time": 1.0, "cycles": 1.0}, {"cycles": 1.0, "events": 10},
     {"time": 1.0, "cycles": 1.0, "events": 10}],
)
def test_run_takes_exactly_one_duration(layer_scene, kwargs):
    sim = gr.Simulation(layer_scene)
    with pytest.raises(ValueError, match="exactly one of time=, cycles= or events="):
        sim.run(**kwargs)
    assert sim.counters["events"] == 0


@pytest.mark.parametrize(
    "kwargs, name",
    [({"time": -1.0}, "time"), ({"time": float("nan")}, "time"), ({"time": float("inf")}, "time"),
     ({"cycles": -2.0}, "cycles"), ({"events": -3}, "events"), ({"events": 1.5}, "events"),
     ({"time": "1"}, "time")],
)
def test_run_rejects_bad_durations(layer_scene, kwargs, name):
    sim = gr.Simulation(layer_scene)
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        sim.run(**kwargs)
    assert sim.counters["events"] == 0


def test_cycles_need_a_plate(gas_scene):
    with pytest.raises(ValueError, match=r"cycles.*plate"):
        gr.Simulation(gas_scene).run(cycles=1.0)


def test_run_events_is_exact(gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.run(events=1234)
    assert sim.counters["events"] == 1234
    sim.run(events=0)
    assert sim.counters["events"] == 1234
    sim.run(events=450_000)  # more than one native chunk
    assert sim.counters["events"] == 451_234


def test_run_time_and_cycles_land_on_the_target(layer_scene):
    sim = gr.Simulation(layer_scene)
    sim.run(time=2.5)
    assert sim.time == 2.5
    sim.run(cycles=1.0)
    assert sim.time == pytest.approx(2.5 + 1.0 / layer_scene.frequency, rel=1e-14)


@pytest.mark.parametrize("f_star, frequency", [(0.2, 1.0), (0.4, 0.2)])
def test_run_cycles_counts_through_a_scheduled_change_of_frequency(f_star, frequency):
    # A change at cycle 1 makes the cycles left faster or slower than when the call started.
    layer = gr.Scene.vibrated_layer(lx=5, ly=5, depth=1, f_star=f_star)
    scene = layer.with_schedule([gr.Change(1, frequency=frequency)])
    sim, replica = gr.Simulation(scene), gr.Simulation(scene)
    sim.run(cycles=4)
    assert sim.drive["frequency"] == frequency
    assert sim.cycles == pytest.approx(4.0, abs=1e-9)
    gr.run_replicas([replica], cycles=4)
    assert replica.snapshot() == sim.snapshot()


def test_regression_run_cycles_applies_the_changes_after_the_clock_origin_moved(late_changes_scene):
    # A stretch run to a change's time could stop a rounding error short of it, leaving the
    # change unapplied; the next stretch aimed at the same instant and the run ended there,
    # at 239.5 cycles of the 252.99 asked for, without a word.
    sim, replica = gr.Simulation(late_changes_scene), gr.Simulation(late_changes_scene)
    sim.run(cycles=252.99)
    assert sim.cycles == pytest.approx(252.99, abs=1e-9)
    assert sim.counters["schedule_changes"] == 3
    gr.run_replicas([replica], cycles=252.99)
    assert same_state(replica, sim)


@pytest.mark.parametrize("which", ["gas", "layer"])
def test_split_runs_are_bit_identical(gas_scene, layer_scene, which):
    scene = gas_scene if which == "gas" else layer_scene
    split, whole = gr.Simulation(scene), gr.Simulation(scene)
    split.run(time=2.0)
    split.run(time=3.0)
    whole.run(time=5.0)
    assert same_state(split, whole)
    # a fresh simulation of a freshly built scene with the same seed: the same trajectory
    rebuilt = (gr.Scene.elastic_gas(n=256, packing_fraction=0.3, seed=3) if which == "gas"
               else gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, gamma=3.0, f_star=0.3, seed=2))
    fresh = gr.Simulation(rebuilt)
    fresh.run(time=5.0)
    assert same_state(fresh, whole)
    # event-counted runs split anywhere
    a, b = gr.Simulation(scene), gr.Simulation(scene)
    a.run(events=777)
    a.run(events=2223)
    b.run(events=3000)
    assert same_state(a, b)


def test_cycles_split_runs_are_bit_identical(layer_scene):
    split, whole = gr.Simulation(layer_scene), gr.Simulation(layer_scene)
    split.run(cycles=1)
    split.run(cycles=1)
    whole.run(cycles=2)
    assert same_state(split, whole)


def test_observing_mid_run_changes_nothing(layer_scene):
    observed, plain = gr.Simulation(layer_scene), gr.Simulation(layer_scene)
    for _ in range(4):
        observed.run(time=1.0)
        observed.snapshot()
        observed.kinetic_energy()
        observed.potential_energy()
        observed.momentum()
        observed.largest_overlap()
        observed.largest_plate_overlap()
        observed.diagnostics
    observed.run(time=1.0)
    plain.run(time=5.0)
    assert same_state(observed, plain)


def test_other_seed_other_trajectory():
    a = gr.Simulation(gr.Scene.elastic_gas(n=256, packing_fraction=0.3, seed=3))
    b = gr.Simulation(gr.Scene.elastic_gas(n=256, packing_fraction=0.3, seed=4))
    a.run(time=1.0)
    b.run(time=1.0)
    assert not np.array_equal(a.snapshot().positions, b.snapshot().positions)


def test_progress_bars(layer_scene, capsys):
    sim = gr.Simulation(layer_scene)
    sim.run(time=1.0, progress=True)
    sim.run(cycles=0.5, progress=True)
    sim.run(events=5000, progress=True)
    err = capsys.readouterr().err
    assert "100%" in err and "cycles" in err and "events" in err
    quiet = gr.Simulation(layer_scene)
    quiet.run(time=1.0)
    quiet.run(cycles=0.5)
    quiet.run(events=5000)
    assert capsys.readouterr().err == ""
    assert same_state(sim, quiet)


def test_one_open_bar_follows_several_runs(layer_scene):
    class Bar:
        def __init__(self):
            self.n, self.closed = 0.0, False

        def update(self, amount):
            self.n += amount

        def close(self):
            self.closed = True

    bar = Bar()
    sim = gr.Simulation(layer_scene)
    sim.run(cycles=0.5, progress=bar)
    sim.run(cycles=0.25, progress=bar)
    assert bar.n == pytest.approx(0.75, rel=1e-12) and not bar.closed


def test_ctrl_c_interrupts_and_leaves_the_simulation_usable(ctrl_c):
    scene = gr.Scene.elastic_gas(n=4000, packing_fraction=0.3, seed=1)
    sim = gr.Simulation(scene)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    # Minutes of work at any speed this machine class reaches: only Ctrl-C ends it early.
    budget = 200_000_000
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run(events=budget)
    finally:
        timer.cancel()
        timer.join()
    done = sim.counters["events"]
    assert 0 < done < budget
    assert sim.largest_overlap()[0] < 1e-9
    sim.run(events=1000)
    assert sim.counters["events"] == done + 1000
    # the interrupted run continues the uninterrupted trajectory exactly
    reference = gr.Simulation(scene)
    reference.run(events=done + 1000)
    assert same_state(sim, reference)
    sim.run(time=0.5)
    assert sim.counters["events"] > done + 1000
    assert sim.largest_overlap()[0] < 1e-9


def test_jammed_grains_raise_run_error():
    # four touching grains between two walls exactly four diameters apart: events at one instant
    text = json.loads(gr.Scene.elastic_gas(n=256, packing_fraction=0.1).to_json())
    text["container"]["size"] = [4.0, 3.0, 3.0]
    text["container"]["x"] = "walls"
    text["grains"] = {
        "species": [0] * 4,
        "positions": [[0.5 + k, 1.5, 1.5] for k in range(4)],
        "velocities": [[1.0, 0.0, 0.0]] + [[0.0, 0.0, 0.0]] * 3,
    }
    sim = gr.Simulation(gr.Scene.from_json(json.dumps(text)))
    with pytest.raises(gr.RunError, match="jammed") as error:
        sim.run(time=1.0)
    assert isinstance(error.value, RuntimeError) and not isinstance(error.value, ValueError)
