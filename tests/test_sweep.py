"""Replicas and sweeps: parallel runs equal single runs bit for bit; a sweep writes one
partition per point, resumes, and gives the same data here, on thread and process pools
and on a Dask cluster."""

import _thread
import concurrent.futures
import json
import multiprocessing
import shutil
import threading

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

import granular as gr
import sweep_scenes

GRID = {"seed": [1, 2], "restitution": [0.8, 0.9]}
PARAMETERS = ["seed", "restitution"]
SUMMARY = ["time", "cycles", "events", "pair_collisions", "collisions_per_grain", "temperature",
           "kinetic_energy", "rotational_energy", "potential_energy", "n"]


def state(sim: gr.Simulation):
    snap = sim.snapshot()
    w = snap.angular_velocities
    return (snap.time, snap.positions.tobytes(), snap.velocities.tobytes(),
            None if w is None else w.tobytes(), sim.counters, sim.diagnostics)


def gases(count=4):
    return [gr.Simulation(sweep_scenes.gas(seed, 0.8)) for seed in range(1, count + 1)]


def jammed():
    """Four touching grains between walls exactly four diameters apart (as in test_run)."""
    text = json.loads(gr.Scene.elastic_gas(n=256, packing_fraction=0.1).to_json())
    text["container"]["size"] = [4.0, 3.0, 3.0]
    text["container"]["x"] = "walls"
    text["grains"] = {"species": [0] * 4, "positions": [[0.5 + k, 1.5, 1.5] for k in range(4)],
                      "velocities": [[1.0, 0.0, 0.0]] + [[0.0, 0.0, 0.0]] * 3}
    return gr.Simulation(gr.Scene.from_json(json.dumps(text)))


def sorted_table(table):
    return table.sort_by([(p, "ascending") for p in PARAMETERS])


# ----------------------------------------------------------------------------- replicas


@pytest.mark.parametrize("duration", [{"time": 3.0}, {"events": 25_000}])
def test_replicas_equal_single_runs_bit_for_bit(duration):
    together, alone = gases(), gases()
    gr.run_replicas(together, **duration)
    gr.run_replicas(together, **duration)  # and again, from where they stand
    for sim in alone:
        sim.run(**duration)
        sim.run(**duration)
    assert [state(s) for s in together] == [state(s) for s in alone]
    assert len({s.counters["pair_collisions"] for s in together}) > 1


def test_replicas_of_vibrated_layers_by_cycles():
    scenes = [sweep_scenes.layer(gamma) for gamma in (2.5, 3.0, 3.5)]
    together = [gr.Simulation(s) for s in scenes]
    gr.run_replicas(together, cycles=2)
    for scene, sim in zip(scenes, together):
        alone = gr.Simulation(scene)
        alone.run(cycles=2)
        assert state(sim) == state(alone)
        assert sim.cycles == pytest.approx(2.0, rel=1e-12)


def test_a_jammed_replica_fails_alone():
    sims = gases(2)
    sims.insert(1, jammed())
    with pytest.raises(gr.RunError, match=r"simulations\[1\].*jammed"):
        gr.run_replicas(sims, time=1.0)
    assert sims[0].time == sims[2].time == 1.0
    gr.run_replicas([sims[0], sims[2]], time=0.5)


@pytest.mark.parametrize("call, match", [
    (lambda s: gr.run_replicas(s), "exactly one of time=, cycles= or events="),
    (lambda s: gr.run_replicas(s, time=1.0, events=5), "exactly one of"),
    (lambda s: gr.run_replicas(s, time=-1.0), r"invalid time = -1\.0"),
    (lambda s: gr.run_replicas(s, events=2.5), r"invalid events = 2\.5"),
    (lambda s: gr.run_replicas(s, cycles=1.0), r"invalid cycles = 1\.0: simulations\[0\] has no driven plate"),
    (lambda s: gr.run_replicas(s + [s[0]], time=1.0), r"invalid simulations\[2\].*simulations\[0\]"),
    (lambda s: gr.run_replicas(s + ["gas"], time=1.0), r"invalid simulations\[2\] = 'gas'"),
    (lambda s: gr.run_replicas(s[0], time=1.0), "invalid simulations = "),
    (lambda s: gr.run_replicas(s, events=2**64), "invalid events = 18446744073709551616"),
])
def test_run_replicas_rejects_bad_arguments_before_running(call, match):
    sims = gases(2)
    with pytest.raises(ValueError, match=match):
        call(sims)
    assert all(s.counters["events"] == 0 for s in sims)


def test_replicas_progress_bar(capsys):
    sims = gases(2)
    gr.run_replicas(sims, time=1.0, progress=True)
    assert "100%" in capsys.readouterr().err
    gr.run_replicas([], time=1.0)


class Tally:
    """A progress bar that only adds up what it is advanced by."""

    def __init__(self):
        self.n = 0.0

    def update(self, amount):
        self.n += amount


class Steps(Tally):
    """A progress bar that also keeps every amount it is advanced by."""

    def __init__(self):
        super().__init__()
        self.steps = []

    def update(self, amount):
        super().update(amount)
        self.steps.append(amount)


def test_replicas_progress_adds_up_to_the_events_run_and_never_goes_back():
    # Three replicas on however many threads, each running its chunks at its own pace: the bar
    # is advanced (how often depends on the machine) never backwards, to exactly the events run.
    sims = [gr.Simulation(gr.Scene.elastic_gas(n=2000, packing_fraction=0.3, seed=seed)) for seed in (1, 2, 3)]
    bar = Steps()
    gr.run_replicas(sims, events=600_000, progress=bar)
    assert bar.n == 3 * 600_000
    assert all(s.counters["events"] == 600_000 for s in sims)
    assert bar.steps and all(step >= 0 for step in bar.steps)


def test_replicas_progress_in_cycles_follows_a_change_of_frequency():
    # It used to count time over the first period: 7 cycles for 4 after the frequency doubled.
    layer = gr.Scene.vibrated_layer(lx=5, ly=5, depth=1, f_star=0.2)
    scene = layer.with_schedule([gr.Change(1, frequency=2 * layer.frequency)])
    tally, single = Tally(), Tally()
    gr.run_replicas([gr.Simulation(scene), gr.Simulation(scene)], cycles=4, progress=tally)
    assert tally.n == pytest.approx(8.0, abs=1e-9)
    gr.Simulation(scene).run(cycles=4, progress=single)
    assert single.n == pytest.approx(4.0, abs=1e-9)


def test_ctrl_c_interrupts_replicas_and_leaves_them_usable(ctrl_c):
    scenes = [gr.Scene.elastic_gas(n=4000, packing_fraction=0.3, seed=seed) for seed in (1, 2)]
    sims = [gr.Simulation(s) for s in scenes]
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    budget = 200_000_000  # minutes of work: only Ctrl-C ends it early
    try:
        with pytest.raises(KeyboardInterrupt):
            gr.run_replicas(sims, events=budget)
    finally:
        timer.cancel()
        timer.join()
    for scene, sim in zip(scenes, sims):
        done = sim.counters["events"]
        assert 0 < done < budget
        sim.run(events=1000)
        reference = gr.Simulation(scene)
        reference.run(events=done + 1000)
        assert state(sim) == state(reference)


# ----------------------------------------------------------------------------- sweeps


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The default, in-process sweep of GRID, every point run for 1.0."""
    out = tmp_path_factory.mktemp("reference")
    result = gr.sweep(sweep_scenes.gas, GRID, out, time=1.0)
    return out, sorted_table(result.to_table())


def test_sweep_writes_one_partition_per_point(reference):
    out, table = reference
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.parquet"))
    assert files == ["seed=1/restitution=0.8/part-0.parquet", "seed=1/restitution=0.9/part-0.parquet",
                     "seed=2/restitution=0.8/part-0.parquet", "seed=2/restitution=0.9/part-0.parquet"]
    assert table.column_names == PARAMETERS + SUMMARY
    assert table.column("seed").to_pylist() == [1, 1, 2, 2]
    assert table.column("restitution").to_pylist() == [0.8, 0.9, 0.8, 0.9]
    assert table.column("time").to_pylist() == [1.0] * 4
    assert table.column("cycles").null_count == 4
    assert all(e > 0 for e in table.column("events").to_pylist())
    one = pq.read_table(out / "seed=2" / "restitution=0.9" / "part-0.parquet")
    assert one.num_rows == 1 and one.column("seed")[0].as_py() == 2
    # the same numbers as a single run of that point
    sim = gr.Simulation(sweep_scenes.gas(2, 0.9))
    sim.run(time=1.0)
    assert one.column("events")[0].as_py() == sim.counters["events"]
    assert one.column("kinetic_energy")[0].as_py() == sim.kinetic_energy()[0]
    # readers: granular's, and any that ignores the folder names
    assert sorted_table(gr.read_sweep(out).to_table()).equals(table)
    assert sorted_table(pq.read_table(out, partitioning=None)).equals(table)
    assert gr.read_sweep(out).to_table(filter=ds.field("restitution") == 0.8).num_rows == 2


def test_sweep_resumes_skipping_points_that_are_done(tmp_path, reference):
    out = tmp_path / "resumed"
    shutil.copytree(reference[0], out)
    again = gr.sweep(sweep_scenes.gas, GRID, out, time=1.0)
    assert again.ran == [] and len(again.skipped) == 4
    # a removed partition is run again, and a temporary left by a killed run is ignored
    shutil.rmtree(out / "seed=1" / "restitution=0.9")
    (out / "seed=1" / ".restitution=0.9.0123abcd.tmp").mkdir()
    (out / "seed=1" / ".restitution=0.9.0123abcd.tmp" / "part-0.parquet").write_bytes(b"half")
    redone = gr.sweep(sweep_scenes.gas, GRID, out, time=1.0)
    assert redone.ran == [{"seed": 1, "restitution": 0.9}] and len(redone.skipped) == 3
    assert not list(out.rglob("*.tmp"))
    assert sorted_table(redone.to_table()).equals(reference[1])
    # new values of the same parameters extend the sweep
    more = gr.sweep(sweep_scenes.gas, {"restitution": 0.7, "seed": [1]}, out, time=1.0)
    assert more.ran == [{"seed": 1, "restitution": 0.7}] and more.to_table().num_rows == 5
    # another duration or other parameters are another sweep
    with pytest.raises(ValueError, match=r"ran for time=1\.0, this sweep asks time=2\.0"):
        gr.sweep(sweep_scenes.gas, GRID, out, time=2.0)
    with pytest.raises(ValueError, match="holds a sweep over seed"):
        gr.sweep(sweep_scenes.layer, {"gamma": [3.0]}, out, time=1.0)


@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_executors_give_the_data_of_the_default(tmp_path, reference, kind):
    # Spawned workers: forking a process whose engine threads are already running is unsafe.
    pool = (concurrent.futures.ThreadPoolExecutor(2) if kind == "threads" else
            concurrent.futures.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")))
    with pool:
        result = gr.sweep(sweep_scenes.gas, GRID, tmp_path, time=1.0, executor=pool, progress=True)
    assert len(result.ran) == 4
    assert sorted_table(result.to_table()).equals(reference[1])


def test_a_local_dask_cluster_gives_the_data_of_the_default(tmp_path, reference):
    distributed = pytest.importorskip("distributed")
    # Worker processes, as on a cluster: they import granular and sweep_scenes by name (the
    # tests folder is on the path they inherit) and get the tasks pickled.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        result = gr.sweep(sweep_scenes.gas, GRID, tmp_path, time=1.0, executor=client.get_executor())
    assert len(result.ran) == 4
    assert sorted_table(result.to_table()).equals(reference[1])


def test_sweep_of_layers_by_cycles_in_batches(tmp_path):
    result = gr.sweep(sweep_scenes.layer, {"gamma": [2, 2.5, 3.0]}, tmp_path, cycles=1, batch=2)
    table = result.to_table().sort_by("gamma")
    assert table.column("gamma").to_pylist() == [2.0, 2.5, 3.0]  # one type: floats
    assert table.column("cycles").to_pylist() == pytest.approx([1.0] * 3, rel=1e-12)
    assert (tmp_path / "gamma=2.0" / "part-0.parquet").is_file()


def test_measures_of_several_rows_and_list_grids(tmp_path):
    points = [{"seed": 3, "restitution": 0.8}, {"restitution": 0.9, "seed": 4}]
    result = gr.sweep(sweep_scenes.gas, points, tmp_path, events=2000, measure=sweep_scenes.speeds)
    table = result.to_table()
    assert table.column_names == ["seed", "restitution", "grain", "speed", "time"]
    assert table.num_rows == 400
    assert result.points == [{"seed": 3, "restitution": 0.8}, {"seed": 4, "restitution": 0.9}]


def test_a_failing_point_does_not_stop_the_others(tmp_path):
    with pytest.raises(gr.SweepError, match="seed=2.*no scene for seed 2") as error:
        gr.sweep(sweep_scenes.fails_at_seed_2, GRID, tmp_path, time=0.5)
    assert [p for p, _ in error.value.failures] == [{"seed": 2, "restitution": 0.8}, {"seed": 2, "restitution": 0.9}]
    assert len(error.value.result.ran) == 2
    assert error.value.result.to_table().num_rows == 2
    with pytest.raises(gr.SweepError, match="returned a column 'seed'"):
        gr.sweep(sweep_scenes.gas, {"seed": 5, "restitution": 0.8}, tmp_path / "clash", time=0.5,
                 measure=lambda sim: {"seed": 1})


@pytest.mark.parametrize("kwargs, error, match", [
    ({"scene_fn": 3}, TypeError, "invalid scene_fn = 3"),
    ({"grid": {}}, ValueError, "invalid grid = {}"),
    ({"grid": []}, ValueError, r"invalid grid = \[\]"),
    ({"grid": "seed"}, TypeError, "invalid grid = 'seed'"),
    ({"grid": {"seed": []}}, ValueError, r"invalid grid\['seed'\] = \[\]"),
    ({"grid": {"seed": [1, None]}}, ValueError, r"invalid grid\['seed'\]\[1\] = None"),
    ({"grid": {"seed": [1, "2"]}}, ValueError, "'seed' mixes values of types int64, string"),
    ({"grid": {"seed": [1, 1]}}, ValueError, "point 1 .* repeats point 0"),
    ({"grid": {"_seed": [1]}}, ValueError, "grid key '_seed'"),
    ({"grid": [{"seed": 1}, {"restitution": 0.8}]}, ValueError, r"invalid grid\[1\].*same parameters"),
    ({"time": None}, ValueError, "exactly one of time=, cycles= or events="),
    ({"events": 10}, ValueError, "exactly one of"),
    ({"time": -1.0}, ValueError, r"invalid time = -1\.0"),
    ({"time": float("nan")}, ValueError, "invalid time = nan"),
    ({"executor": "dask"}, TypeError, "invalid executor = 'dask'"),
    ({"executor": concurrent.futures.ThreadPoolExecutor, "batch": None}, TypeError, "invalid executor"),
    ({"batch": 0}, gr.SceneError, "invalid batch = 0"),
    ({"measure": "summary"}, TypeError, "invalid measure = 'summary'"),
    ({"out": 3}, TypeError, "invalid out = 3"),
    ({"time": None, "events": 2**64}, ValueError, r"invalid events = 18446744073709551616: .* 2\*\*64 - 1"),
    ({"grid": {"n": [50, 60]}}, ValueError, "parameter 'n' is also a column of the default measure"),
    ({"grid": {"tag": ["x" * 300]}}, ValueError, r"invalid grid\['tag'\] .* at most 200"),
    ({"grid": {"tag": ["a", "__HIVE_DEFAULT_PARTITION__"]}}, ValueError, "take this value for a missing one"),
])
def test_sweep_rejects_bad_arguments_before_running(tmp_path, kwargs, error, match):
    out = tmp_path / "never"
    arguments = {"scene_fn": sweep_scenes.gas, "grid": GRID, "out": out, "time": 1.0, **kwargs}
    with pytest.raises(error, match=match):
        gr.sweep(**arguments)
    assert not out.exists()


def test_the_default_measure_gives_the_columns_a_grid_may_not_name():
    assert list(gr.sweeps.SUMMARY_COLUMNS) == SUMMARY


def test_a_point_whose_partition_cannot_be_written_fails_alone(tmp_path):
    # It used to end the sweep with a bare WriteError, the points after it never written.
    gr.sweep(sweep_scenes.gas, {"seed": 1, "restitution": 0.8}, tmp_path, time=0.5)
    (tmp_path / "seed=2").write_text("in the way")
    grid = {"seed": [2, 3], "restitution": 0.8}
    with pytest.raises(gr.SweepError, match="seed=2, restitution=0.8: WriteError") as error:
        gr.sweep(sweep_scenes.gas, grid, tmp_path, time=0.5)
    assert error.value.result.ran == [{"seed": 3, "restitution": 0.8}]
    # read_sweep reads only the points' files, not what else the folder holds
    assert sorted(gr.read_sweep(tmp_path).to_table().column("seed").to_pylist()) == [1, 3]


def test_a_folder_holding_something_else_is_refused_before_running(tmp_path):
    # A sweep used to run every point into it, then fail reading it back.
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds 'notes.txt' but no sweep"):
        gr.sweep(sweep_scenes.gas, GRID, tmp_path, time=0.5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_process_pool_needs_functions_it_can_send(tmp_path):
    with concurrent.futures.ProcessPoolExecutor(1) as pool:
        with pytest.raises(ValueError, match="invalid scene_fn = .*define it at module level"):
            gr.sweep(lambda seed: sweep_scenes.gas(seed, 0.8), {"seed": [1]}, tmp_path, time=1.0, executor=pool)
