"""Measuring a run from Python: sampled runs (strobed at drive phases, at intervals, every so
many events) that feed the observables in the engine, the collision record, the momentum
delivered to the boundaries and collision rates by height, against answers known without the
engine: strobes land on their phases, an elastic gas at T = 1 collides with ⟨g_n²⟩ = 4 and at
Enskog's rate, and the grains' momentum balances gravity and the boundaries. Bad input raises
SceneError naming the argument and the value; an interrupted run can go on.

Units: σ = m = g = 1.
"""

import _thread
import math
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

import granular as gr
from granular import observables as obs


def same_state(a: gr.Simulation, b: gr.Simulation) -> bool:
    sa, sb = a.snapshot(), b.snapshot()
    same = (sa.time == sb.time and np.array_equal(sa.positions, sb.positions)
            and np.array_equal(sa.velocities, sb.velocities) and a.counters == b.counters)
    if sa.angular_velocities is not None:
        same = same and np.array_equal(sa.angular_velocities, sb.angular_velocities)
    return same


def assert_names(error: pytest.ExceptionInfo, name: str, value: str) -> None:
    """The error is a SceneError whose message names the argument and the value."""
    message = str(error.value)
    assert isinstance(error.value, gr.SceneError) and isinstance(error.value, ValueError), message
    assert re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w(])", message), message
    assert value.lower() in message.lower(), message


def phase_distance(a: float, b: float) -> float:
    """Distance of two drive phases on the circle."""
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


@pytest.fixture(scope="module")
def gas_record():
    """An elastic gas of 2000 grains at φ = 0.1, T = 1, with its collisions of 5 ≤ t ≤ 25
    recorded and slab fields sampled every 0.25 over the same window."""
    n, phi, duration = 2000, 0.1, 20.0
    sim = gr.Simulation(gr.Scene.elastic_gas(n=n, packing_fraction=phi, seed=2))
    sim.run(time=5.0)
    side = sim.snapshot().box_size[2]
    slabs = obs.SlabFields(dz=side / 5, z_max=side)
    before = sim.counters["pair_collisions"]
    sim.record_collisions(5.0, 5.0 + duration)
    samples = sim.sample(slabs, time=duration, interval=0.25)
    table, dropped = sim.collision_records()
    return {"sim": sim, "n": n, "phi": phi, "duration": duration, "side": side, "slabs": slabs,
            "samples": samples, "table": table, "dropped": dropped,
            "collisions": sim.counters["pair_collisions"] - before}


# ------------------------------------------------------------------------------ sampled runs


@pytest.mark.parametrize("every, phases, cycles, due", [
    (2, [0.0], 9.1, [0.0, 2.0, 4.0, 6.0, 8.0]),                       # the seed's f/2 strobe
    (1, [0.25, 0.75], 2.5, [0.25, 0.75, 1.25, 1.75, 2.25]),
    (3, [0.0, 0.1, 0.5], 7.2, [0.0, 0.1, 0.5, 3.0, 3.1, 3.5, 6.0, 6.1, 6.5]),
])
def test_strobed_samples_land_on_their_phases_of_every_kth_cycle(layer_scene, every, phases, cycles, due):
    sim = gr.Simulation(layer_scene)
    seen = []
    taken = sim.sample(lambda snap: seen.append((snap.cycles, snap.phase)), cycles=cycles, every=every,
                       phases=phases)
    assert taken == len(seen) == len(due), seen
    for (at, phase), target in zip(seen, due):
        assert abs(at - target) < 1e-9, (at, target)
        assert phase_distance(phase, target % 1.0) < 1e-9, (phase, target)
    assert sim.time == pytest.approx(cycles / layer_scene.frequency, rel=1e-14)


def test_a_strobe_started_mid_cycle_takes_the_next_instant(layer_scene):
    sim = gr.Simulation(layer_scene)
    sim.run(cycles=0.3)
    seen = []
    assert sim.sample(lambda snap: seen.append(snap.cycles), cycles=2.0, phases=0.0) == 2
    assert np.allclose(seen, [1.0, 2.0], atol=1e-9)


def test_interval_and_event_sampling_come_on_time_and_on_count(gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.run(time=0.5)
    times = []
    assert sim.sample(lambda snap: times.append(snap.time), time=5.0, interval=0.5) == 10
    assert times == [0.5 + 0.5 * k for k in range(1, 11)]
    assert sim.time == 5.5
    start = sim.counters["events"]
    taken = sim.sample([], time=1.0, events=100)
    assert taken == (sim.counters["events"] - start) // 100 > 10
    # sampling does not perturb the trajectory
    plain = gr.Simulation(gas_scene)
    plain.run(time=0.5)
    plain.run(time=5.0)
    plain.run(time=1.0)
    assert same_state(sim, plain)


@pytest.mark.parametrize("f_star, frequency", [(0.2, 1.0), (0.4, 0.2)])
def test_sample_cycles_counts_through_a_scheduled_change_of_frequency(f_star, frequency):
    # A change at cycle 1 makes the cycles left faster or slower than when the call started;
    # the sampled run ends where run(cycles=4) does, on the same trajectory.
    layer = gr.Scene.vibrated_layer(lx=5, ly=5, depth=1, f_star=f_star)
    scene = layer.with_schedule([gr.Change(1, frequency=frequency)])
    sampled, plain = gr.Simulation(scene), gr.Simulation(scene)
    strobes = []
    assert sampled.sample(lambda snap: strobes.append(snap.cycles), cycles=4, phases=[0.5]) == 4
    assert strobes == pytest.approx([0.5, 1.5, 2.5, 3.5], abs=1e-9)
    plain.run(cycles=4)
    assert sampled.cycles == pytest.approx(4.0, abs=1e-9)
    assert same_state(sampled, plain)


def test_regression_a_strobe_across_a_change_after_the_clock_origin_moved_ends(late_changes_scene, tmp_path):
    # A strobe aimed past a change that the clock stopped a rounding error short of spun there
    # for ever, deaf to Ctrl-C. Run apart, so that a hang fails this test instead of the suite.
    path = tmp_path / "scene.toml"
    path.write_text(late_changes_scene.to_toml())
    script = (
        "import sys\n"
        "import granular as gr\n"
        "sim = gr.Simulation(gr.Scene.from_toml(open(sys.argv[1]).read()))\n"
        "sim.run(time=1126.0)\n"
        "print(sim.counters['schedule_changes'], sim.sample(lambda snap: None, time=3.0, phases=[0.0]),"
        " sim.counters['schedule_changes'], sim.time)\n"
    )
    result = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    before, samples, after, time = result.stdout.split()
    assert (int(before), int(samples), int(after), float(time)) == (1, 1, 2, 1129.0)


def test_slab_fields_fed_by_the_sampled_run_are_those_fed_by_hand(layer_scene):
    sim = gr.Simulation(layer_scene)
    phases = [(k + 0.5) / 4 for k in range(4)]
    engine = obs.SlabFields(dz=0.5, z_max=12.0, phase_bins=4)
    grid = obs.HorizontalFields(nx=6)
    by_hand = obs.SlabFields(dz=0.5, z_max=12.0, phase_bins=4)
    grid_by_hand = obs.HorizontalFields(nx=6)

    def add(snap):
        by_hand.add(snap)
        grid_by_hand.add(snap)

    taken = sim.sample([engine, grid, add], cycles=6, phases=phases)
    assert taken == 24 and list(engine.frames) == [6, 6, 6, 6]
    for name in ("number", "volume_fraction", "velocity", "temperature", "temperature_rotational"):
        a, b = getattr(engine, name), getattr(by_hand, name)
        assert a.tobytes() == b.tobytes(), name
    for name in ("number", "top", "momentum"):
        assert getattr(grid, name).tobytes() == getattr(grid_by_hand, name).tobytes(), name
    plain = gr.Simulation(layer_scene)
    plain.run(cycles=6)
    assert same_state(sim, plain)


def test_progress_bars_follow_a_sampled_run(layer_scene, capsys):
    sim = gr.Simulation(layer_scene)
    sim.sample([], cycles=2.0, every=1, progress=True)
    assert "100%" in capsys.readouterr().err

    class Bar:
        n = 0.0

        def update(self, amount):
            self.n += amount

    bar = Bar()
    sim.sample([], time=1.5, interval=0.1, progress=bar)
    assert bar.n == pytest.approx(1.5, rel=1e-12)


def test_a_callable_that_uses_the_simulation_during_its_sample_is_told_to_read_its_snapshot(layer_scene):
    sim = gr.Simulation(layer_scene)
    with pytest.raises(RuntimeError, match="during its own sample.*reads the Snapshot it is given"):
        sim.sample(lambda snap: sim.time, cycles=1, phases=[0.5])
    sim.run(cycles=1)
    assert sim.cycles == pytest.approx(1.5, abs=1e-9)


def test_an_observer_that_raises_stops_the_run_at_its_sample_and_it_goes_on(layer_scene):
    sim = gr.Simulation(layer_scene)
    slabs = obs.SlabFields(dz=0.5, z_max=12.0)
    seen = []

    def observer(snap):
        seen.append(snap)
        if len(seen) == 3:
            raise RuntimeError("enough")

    with pytest.raises(RuntimeError, match="enough"):
        sim.sample([slabs, observer], cycles=10, phases=[0.5])
    stopped = seen[-1]
    assert sim.time == stopped.time and abs(sim.cycles - 2.5) < 1e-9
    assert np.array_equal(sim.snapshot().positions, stopped.positions)
    assert int(slabs.frames.sum()) == 3
    # the same trajectory as a run that was never stopped, before and after going on
    reference = gr.Simulation(layer_scene)
    reference.run(time=stopped.time)
    assert same_state(sim, reference)
    assert sim.sample(slabs, cycles=2, phases=[0.0]) == 2
    reference.run(cycles=2)
    assert same_state(sim, reference)


def test_ctrl_c_interrupts_a_sampled_run_and_leaves_the_simulation_usable(ctrl_c):
    scene = gr.Scene.elastic_gas(n=4000, packing_fraction=0.3, seed=1)
    sim = gr.Simulation(scene)
    slabs = obs.SlabFields(dz=1.0, z_max=30.0)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    # Hours of work at any speed: only Ctrl-C ends it early.
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.sample(slabs, time=1e7, interval=1e6)
    finally:
        timer.cancel()
        timer.join()
    done = sim.counters["events"]
    assert done > 0 and sim.largest_overlap()[0] < 1e-9
    reference = gr.Simulation(scene)
    reference.run(events=done)
    assert same_state(sim, reference)
    sim.sample(slabs, time=1.0, interval=0.5)
    reference.run(time=1.0)
    assert same_state(sim, reference) and int(slabs.frames.sum()) == 2


def test_the_engine_runs_between_samples_without_the_gil():
    # Between two samples only the engine runs: a Python thread, which needs the GIL, can run in
    # the middle half of that stretch only if the engine let the GIL go. (Around each sample
    # the callable's own bytecode lets the thread in whatever the engine does, so the ends of
    # each stretch prove nothing.) Each stretch is about 10⁵ collisions.
    sim = gr.Simulation(gr.Scene.elastic_gas(n=4000, packing_fraction=0.3, seed=1))
    stamps, sampled, running = [], [], True

    def spin():
        k = 0
        while running:
            k += 1
            if k % 1000 == 0:
                stamps.append(time.perf_counter())

    thread = threading.Thread(target=spin)
    thread.start()
    try:
        sim.sample([obs.SlabFields(dz=1.0, z_max=30.0), lambda snap: sampled.append(time.perf_counter())],
                   time=20.0, interval=5.0)
    finally:
        running = False
        thread.join()
    stamps = np.array(stamps)
    inside = [int(np.sum((stamps > a + (b - a) / 4) & (stamps < b - (b - a) / 4)))
              for a, b in zip(sampled, sampled[1:])]
    assert len(inside) == 3 and sum(n > 0 for n in inside) >= 2, inside


# ------------------------------------------------------------------------ collision record


def test_the_collision_record_of_an_elastic_gas_holds_touching_pairs_with_mean_gn2_of_4(gas_record):
    table, dropped = gas_record["table"], gas_record["dropped"]
    assert dropped == 0 and table.num_rows == gas_record["collisions"] > 20_000
    assert table.column_names == [
        "time", "first", "second", "x1", "y1", "z1", "x2", "y2", "z2", "vx1", "vy1", "vz1", "vx2", "vy2",
        "vz2", "wx1", "wy1", "wz1", "wx2", "wy2", "wz2", "protected", "plate_height", "phase"]
    c = {name: table.column(name).to_numpy() for name in table.column_names}
    assert c["first"].dtype == np.uint32 and c["protected"].dtype == bool
    assert np.all((c["time"] >= 5.0) & (c["time"] <= 25.0)) and np.all(np.diff(c["time"]) >= 0)
    assert np.all(c["first"] != c["second"]) and not c["protected"].any()
    dr = np.stack([c["x1"] - c["x2"], c["y1"] - c["y2"], c["z1"] - c["z2"]], axis=1)
    distance = np.linalg.norm(dr, axis=1)
    assert np.max(np.abs(distance - 1.0)) < 1e-9
    dv = np.stack([c["vx1"] - c["vx2"], c["vy1"] - c["vy2"], c["vz1"] - c["vz2"]], axis=1)
    gn = np.sum(dv * dr, axis=1) / distance
    assert np.all(gn < 0), "approaching"
    # Under collision weighting g_n² is exponential with mean 4T/m: standard error 4/√m.
    m = len(gn)
    assert abs(np.mean(gn**2) - 4.0) < 4 * 4.0 / math.sqrt(m), np.mean(gn**2)
    assert table.schema.metadata[b"dropped"] == b"0"
    # taken: the next call has only what came since, here nothing
    again, _ = gas_record["sim"].collision_records()
    assert again.num_rows == 0 and again.column_names == table.column_names


def test_a_full_record_keeps_its_first_limit_and_counts_the_rest(gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.record_collisions(0.0, math.inf, limit=10)
    sim.run(time=1.0)
    table, dropped = sim.collision_records()
    assert table.num_rows == 10 and dropped == sim.counters["pair_collisions"] - 10 > 0


# ----------------------------------------------------------------------- boundary momentum


@pytest.mark.parametrize("container", ["box", "cylinder"])
def test_boundary_momentum_balances_the_grains_and_gravity(container):
    shape = {"lx": 12, "ly": 6, "periodic": (False, False)} if container == "box" else \
        {"container": "cylinder", "diameter": 12}
    scene = gr.Scene.vibrated_layer(**shape, depth=2, gamma=4.0, f_star=0.3, walls_shake=True, seed=3)
    sim = gr.Simulation(scene)
    mass = float(sim.snapshot().masses.sum())
    p0 = np.array(sim.momentum())
    sim.run(cycles=6)
    b = sim.boundary_momentum
    assert list(b) == ["plate", "lid", "wall_x_low", "wall_x_high", "wall_y_low", "wall_y_high", "cylinder"]
    delivered = sum(b.values())
    residual = np.array(sim.momentum()) - p0 + np.array([0.0, 0.0, mass * sim.time]) + delivered
    assert np.linalg.norm(residual) <= 1e-10 * mass * sim.time, residual
    assert b["plate"][2] < 0, "the plate is pressed down"
    assert not b["lid"].any()
    if container == "box":
        assert b["wall_x_low"][0] < 0 < b["wall_x_high"][0] and b["wall_y_low"][1] < 0 < b["wall_y_high"][1]
        assert not b["cylinder"].any()
    else:
        assert b["cylinder"].any() and not any(b[k].any() for k in b if k.startswith("wall"))


def test_a_periodic_gas_delivers_nothing(gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.run(time=1.0)
    assert all(v.shape == (3,) and not v.any() for v in sim.boundary_momentum.values())


# ------------------------------------------------------------------------- collision rates


def test_collision_rates_of_a_uniform_elastic_gas_are_enskogs(gas_record):
    n, duration, side = gas_record["n"], gas_record["duration"], gas_record["side"]
    slabs, collisions = gas_record["slabs"], gas_record["collisions"]
    assert gas_record["samples"] == 80
    rates = obs.CollisionRates(dz=side / 5, z_max=side)
    rates.add(gas_record["table"])
    assert rates.collisions == collisions and int(rates.counts.sum()) == 2 * collisions
    assert rates.counts.shape == (1, 5) and rates.counts.dtype == np.uint64
    whole = 2 * collisions / n / duration
    enskog = gr.theory.enskog_collision_frequency(gas_record["phi"], temperature=1.0)
    assert abs(whole / enskog - 1) < 0.02, (whole, enskog)
    per_grain = rates.per_grain_per_cycle(slabs, duration)
    assert per_grain.shape == (1, 5)
    for k, rate in enumerate(per_grain[0]):
        # Poisson errors of the slab's count and of its mean occupancy
        error = whole * math.sqrt(1 / rates.counts[0, k] + 1 / (n / 5 * 80))
        assert abs(rate - whole) < 4 * error, (k, rate, whole)
    assert np.allclose(rates.z_edges, np.linspace(0, side, 6))
    table = rates.to_table()
    assert table.num_rows == 5 and table.column("count").to_pylist() == rates.counts[0].tolist()


def test_collision_rates_read_a_simulation_and_its_table_alike(layer_scene, tmp_path):
    phases = [(k + 0.5) / 4 for k in range(4)]
    counts = []
    for source in ("simulation", "table", "parquet"):
        sim = gr.Simulation(layer_scene)
        sim.record_collisions(0.0, sim.time_after_cycles(3))
        slabs = obs.SlabFields(dz=1.0, z_max=10.0, phase_bins=4)
        sim.sample(slabs, cycles=3, phases=phases)
        rates = obs.CollisionRates(dz=1.0, z_max=10.0, phase_bins=4)
        if source == "simulation":
            rates.add(sim)
            assert sim.collision_records()[0].num_rows == 0, "taken"
        else:
            table, _ = sim.collision_records()
            if source == "parquet":
                pq.write_table(table, tmp_path / "collisions.parquet")
                table = pq.read_table(tmp_path / "collisions.parquet")
            rates.add(table)
        assert rates.collisions == sim.counters["pair_collisions"] > 0
        per_grain = rates.per_grain_per_cycle(slabs, 3)
        assert per_grain.shape == (4, 10) and np.nanmax(per_grain) > 0
        counts.append(rates.counts)
    assert np.array_equal(counts[0], counts[1]) and np.array_equal(counts[0], counts[2])


def test_collision_rates_warn_when_the_record_dropped_some(gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.record_collisions(0.0, 1.0, limit=5)
    sim.run(time=1.0)
    rates = obs.CollisionRates(dz=1.0, z_max=8.0)
    with pytest.warns(RuntimeWarning, match="undercount"):
        rates.add(sim)
    assert rates.collisions == 5 and rates.dropped > 0


# ------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kwargs, name, value", [
    ({"cycles": 1, "phases": [1.0]}, "phases[0]", "1"),
    ({"cycles": 1, "phases": [-0.25]}, "phases[0]", "-0.25"),
    ({"cycles": 1, "phases": [0.5, 0.25]}, "phases[1]", "0.25"),
    ({"cycles": 1, "every": 0}, "every", "0"),
    ({"cycles": 1, "every": -2}, "every", "-2"),
    ({"cycles": 1, "interval": 0.0}, "interval", "0"),
    ({"cycles": 1, "interval": -0.5}, "interval", "-0.5"),
    ({"cycles": 1, "events": 0}, "events", "0"),
    ({"cycles": 1, "interval": 0.5, "events": 100}, "sampling", "interval=0.5, events=100"),
    ({"cycles": 1, "every": 2, "interval": 0.5}, "sampling", "every=2, interval=0.5"),
    ({"cycles": 1}, "sampling", "none"),
])
def test_bad_sampling_is_named(layer_scene, kwargs, name, value):
    sim = gr.Simulation(layer_scene)
    slabs = obs.SlabFields(dz=1.0, z_max=10.0)
    with pytest.raises(gr.SceneError) as error:
        sim.sample(slabs, **kwargs)
    assert_names(error, name, value)
    assert sim.counters["events"] == 0 and int(slabs.frames.sum()) == 0


def test_bad_runs_and_observers_are_named(layer_scene, gas_scene):
    sim = gr.Simulation(layer_scene)
    slabs = obs.SlabFields(dz=1.0, z_max=10.0)
    with pytest.raises(ValueError, match="exactly one of time= or cycles="):
        sim.sample(slabs, time=1.0, cycles=1.0, interval=0.1)
    with pytest.raises(ValueError, match="exactly one of time= or cycles="):
        sim.sample(slabs, interval=0.1)
    with pytest.raises(ValueError) as error:
        sim.sample(slabs, time=-1.0, interval=0.1)
    assert "time" in str(error.value) and "-1" in str(error.value)
    with pytest.raises(gr.SceneError) as error:
        sim.sample([slabs, 3], time=1.0, interval=0.1)
    assert_names(error, "observe[1]", "3")
    with pytest.raises(gr.SceneError) as error:
        sim.sample([slabs, slabs], time=1.0, interval=0.1)
    assert_names(error, "observe[1]", "SlabFields")
    with pytest.raises(gr.SceneError) as error:
        sim.sample(obs.CollisionRates(dz=1.0, z_max=10.0), time=1.0, interval=0.1)
    assert_names(error, "observe[0]", "CollisionRates")
    with pytest.raises(gr.SceneError, match="plate"):
        gr.Simulation(gas_scene).sample(slabs, time=1.0, every=1)
    assert sim.counters["events"] == 0


@pytest.mark.parametrize("args, kwargs, name, value", [
    ((0.0, 1.0), {"limit": 0}, "limit", "0"),
    ((0.0, 1.0), {"limit": -1}, "limit", "-1"),
    ((2.0, 1.0), {}, "stop", "1"),
    ((math.nan, 1.0), {}, "start", "nan"),
    ((0.0, math.nan), {}, "stop", "nan"),
    (("0", 1.0), {}, "start", "'0'"),
])
def test_bad_recordings_are_named(gas_scene, args, kwargs, name, value):
    sim = gr.Simulation(gas_scene)
    with pytest.raises(gr.SceneError) as error:
        sim.record_collisions(*args, **kwargs)
    assert_names(error, name, value)
    if name == "stop" and value == "1":
        assert "start = 2" in str(error.value)


def test_bad_collision_rates_are_named(gas_record):
    for kwargs, name, value in [({"dz": 0.0, "z_max": 1.0}, "dz", "0"),
                                ({"dz": 0.5, "z_max": 1.0, "phase_bins": 0}, "phase_bins", "0"),
                                ({"dz": 0.5, "z_max": 1.0, "height": "top"}, "height", "top")]:
        with pytest.raises(gr.SceneError) as error:
            obs.CollisionRates(**kwargs)
        assert_names(error, name, value)
    rates = obs.CollisionRates(dz=1.0, z_max=10.0)
    with pytest.raises(gr.SceneError) as error:
        rates.per_grain_per_cycle(gas_record["slabs"], 1.0)
    assert_names(error, "slab_fields", "SlabSpec")
    with pytest.raises(gr.SceneError) as error:
        rates.per_grain_per_cycle(obs.SlabFields(dz=1.0, z_max=10.0), 0.0)
    assert_names(error, "cycles", "0")
    with pytest.raises(TypeError, match="the first item"):
        rates.add(gas_record["sim"].collision_records())
    broken = gas_record["table"].drop_columns(["phase"])
    with pytest.raises(gr.SceneError) as error:
        rates.add(broken)
    assert_names(error, 'records["phase"]', "missing")
    assert rates.collisions == 0
