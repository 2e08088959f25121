"""Running averages travel with checkpoints: accumulators saved with a run, loaded and fed
further, equal those of the run that never stopped, bit for bit; every accumulator pickles
and copies exactly; a damaged entry is refused naming what is wrong, and a save that fails
writes nothing."""

import base64
import copy
import json
import math
import pickle

import numpy as np
import pytest

import granular as gr
from granular import observables as obs

from test_checkpoint import assert_same

#: The public read-outs compared bit for bit, by kind.
READOUTS = {
    obs.SlabFields: ("z_edges", "phase_edges", "frames", "grain_samples", "number", "volume_fraction",
                     "velocity", "temperature", "temperature_horizontal", "temperature_vertical",
                     "temperature_rotational"),
    obs.HorizontalFields: ("x_edges", "y_edges", "occupied", "number", "mean_height", "bottom", "top",
                           "momentum"),
    obs.VelocityHistogram: ("edges", "counts", "density"),
    obs.PairCorrelation: ("r_edges", "pairs", "ideal_pairs", "radial_distribution", "parallel",
                          "parallel_error", "perpendicular", "perpendicular_error"),
    obs.CollisionRates: ("z_edges", "phase_edges", "counts"),
}


def assert_same_averages(a, b) -> None:
    """Every read-out of ``a`` and ``b`` bit for bit, and the whole state byte for byte."""
    assert type(a) is type(b) and a is not b
    for name in READOUTS[type(a)]:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f") and x.tobytes() == y.tobytes(), name
    if isinstance(a, obs.VelocityHistogram):
        assert a.moments() == b.moments()
    if isinstance(a, obs.CollisionRates):
        assert a.collisions == b.collisions and a.dropped == b.dropped
    assert a._spec == b._spec and repr(a) == repr(b)
    assert a.__getstate__() == b.__getstate__()


def assert_same_observers(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        assert_same_averages(a[name], b[name])


def resumes_with_averages(scene, make, first, second, tmp_path):
    """A run fed through ``first`` and saved with its accumulators (``make()``, a dict by
    name), then fed through ``second``: loaded and continued, continued without loading, and
    never saved, the three end alike, state and averages. Returns the loaded run."""
    saved, at_save = gr.Simulation(scene), make()
    first(saved, at_save)
    saved.save(tmp_path / "run.ckpt", observe=at_save)
    resumed = gr.Simulation.load(tmp_path / "run.ckpt")
    assert_same(resumed, saved)
    assert_same_observers(resumed.observers, at_save)
    second(resumed, resumed.observers)
    second(saved, at_save)
    plain, averages = gr.Simulation(scene), make()
    first(plain, averages)
    second(plain, averages)
    for run, observers in ((resumed, resumed.observers), (saved, at_save)):
        assert_same(run, plain)
        assert_same_observers(observers, averages)
    return resumed


def test_a_vibrated_layer_resumes_with_its_strobed_averages_bit_for_bit(tmp_path):
    scene = gr.Scene.vibrated_layer(lx=20, ly=5, depth=3, gamma=3.0, f_star=0.3, friction=0.5, seed=3)
    phases = [(k + 0.5) / 4 for k in range(4)]

    def make():
        return {"slabs": obs.SlabFields(dz=0.5, z_max=10.0, phase_bins=4),
                "hist": obs.VelocityHistogram("x", z0=0.5, z1=3.0),
                "pairs": obs.PairCorrelation(2.5, 0.1, slab=(0.5, 3.0)),
                "grid": obs.HorizontalFields(10, 1, quantile=0.05)}

    def stretch(sim, observers):
        sim.sample(list(observers.values()), cycles=2, every=1, phases=phases)

    resumed = resumes_with_averages(scene, make, stretch, stretch, tmp_path)
    slabs = resumed.observers["slabs"]
    assert slabs.frames.tolist() == [4, 4, 4, 4] and np.nanmax(slabs.temperature_rotational) > 0
    assert resumed.observers["pairs"].frames == 16 and resumed.observers["hist"].total > 0


def test_a_heated_gas_resumes_with_its_interval_averages_and_collision_rates(tmp_path):
    scene = gr.Scene.heated_gas(n=400, packing_fraction=0.1, restitution=0.8, seed=4)
    side = scene.box_size[2]

    def make():
        bins = {"dz": side / 4, "z_max": side, "height": "absolute"}
        return {"slabs": obs.SlabFields(**bins), "rates": obs.CollisionRates(**bins),
                "hist": obs.VelocityHistogram("z", z0=0.0, z1=side, height="absolute", temperature=1.0),
                "pairs": obs.PairCorrelation(3.0, 0.1)}

    def sampled(sim, observers, time):
        frames = [observers[k] for k in ("slabs", "hist", "pairs")]
        assert sim.sample(frames, time=time, interval=0.1) > 0

    def first(sim, observers):
        sim.record_collisions(0.0, math.inf)
        sampled(sim, observers, 0.6)
        observers["rates"].add(sim)
        # The checkpoint falls with collisions recorded but not yet counted.
        sampled(sim, observers, 0.6)

    def second(sim, observers):
        sampled(sim, observers, 1.0)
        observers["rates"].add(sim)

    resumed = resumes_with_averages(scene, make, first, second, tmp_path)
    rates, slabs = resumed.observers["rates"], resumed.observers["slabs"]
    assert rates.collisions == resumed.counters["pair_collisions"] > 0
    per_time = rates.per_grain_per_cycle(slabs, resumed.time)
    assert per_time.shape == (1, 4) and np.all(per_time > 0)


def feed(kind, sim):
    """An accumulator of ``kind`` fed from ``sim``: a frame of its state now, or its collision
    record."""
    if kind is obs.CollisionRates:
        rates = obs.CollisionRates(dz=1.0, z_max=8.0, phase_bins=2)
        sim.record_collisions(sim.time, math.inf)
        sim.run(cycles=0.5)
        rates.add(sim)
        return rates
    made = {obs.SlabFields: lambda: obs.SlabFields(dz=0.5, z_max=8.0, phase_bins=2),
            obs.HorizontalFields: lambda: obs.HorizontalFields(6, 2),
            obs.VelocityHistogram: lambda: obs.VelocityHistogram("horizontal", z0=0.0, z1=3.0),
            obs.PairCorrelation: lambda: obs.PairCorrelation(1.5, 0.25, mean=(0.0, 0.0, 0.0))}[kind]()
    made.add(sim)
    return made


@pytest.mark.parametrize("kind", list(READOUTS), ids=lambda kind: kind.__name__)
def test_every_accumulator_pickles_and_copies_exactly_and_goes_on_alike(kind, layer_scene):
    sim = gr.Simulation(layer_scene)
    sim.run(cycles=1.25)
    original = feed(kind, sim)
    copies = [pickle.loads(pickle.dumps(original, protocol)) for protocol in range(pickle.HIGHEST_PROTOCOL + 1)]
    copies += [copy.copy(original), copy.deepcopy(original), pickle.loads(pickle.dumps(original._native))]
    for twin in copies[:-1]:
        assert_same_averages(twin, original)
    assert copies[-1].to_bytes() == original._native.to_bytes() and copies[-1].spec == original._spec

    # Each copy is independent, and fed alike it stays equal to the original.
    sim.record_collisions(sim.time, math.inf)
    sim.run(cycles=0.4)
    frame = obs.frame(sim) if kind is not obs.CollisionRates else None
    before = original.__getstate__()
    twin = copies[0]
    if frame is None:
        table, _ = sim.collision_records()
        twin.add(table)
        assert original.__getstate__() == before
        original.add(table)
    else:
        twin.add(frame)
        assert original.__getstate__() == before
        original.add(frame)
    assert_same_averages(twin, original)
    assert twin.__getstate__() != before


def bytes_of(path):
    return path.read_bytes() if path.exists() else None


@pytest.fixture
def saved_run(tmp_path, layer_scene):
    """A layer saved with slab fields and collision rates: (path, simulation)."""
    sim = gr.Simulation(layer_scene)
    slabs = obs.SlabFields(dz=0.5, z_max=10.0, phase_bins=4)
    rates = obs.CollisionRates(dz=0.5, z_max=10.0, phase_bins=4)
    sim.record_collisions(0.0, math.inf)
    sim.sample(slabs, cycles=1, phases=[0.125, 0.625])
    rates.add(sim)
    path = tmp_path / "good.ckpt"
    sim.save(path, observe={"slabs": slabs, "rates": rates})
    return path, sim


def rewritten(path, sim, change) -> str:
    """The checkpoint at ``path`` rewritten with its note passed through ``change`` (a function
    of the parsed note), and the message of the CheckpointError its load raises."""
    _, note = gr._granular.load_checkpoint(path)
    note = json.loads(note)
    change(note)
    bad = path.with_name("bad.ckpt")
    gr._granular.save_checkpoint(sim._native, bad, json.dumps(note))
    with pytest.raises(gr.CheckpointError) as error:
        gr.Simulation.load(bad)
    assert isinstance(error.value, OSError)
    message = str(error.value)
    assert str(bad) in message
    return message


def state_bytes(note, name):
    return base64.b64decode(note["observers"][name]["state"])


def put_state(note, name, data):
    note["observers"][name]["state"] = base64.b64encode(data).decode()


def test_a_damaged_running_average_is_refused_naming_what_is_wrong(saved_run):
    path, sim = saved_run
    _, note = gr._granular.load_checkpoint(path)
    assert json.loads(note)["format"] == 2 and list(json.loads(note)["observers"]) == ["slabs", "rates"]

    def set_(name, key, value):
        return lambda note: note["observers"][name].__setitem__(key, value)

    message = rewritten(path, sim, lambda n: put_state(n, "slabs", state_bytes(n, "slabs")[:-7]))
    assert "running average 'slabs'" in message and "SlabFields state" in message
    message = rewritten(path, sim, lambda n: put_state(n, "slabs", state_bytes(n, "slabs") + b"\0"))
    assert "1 bytes follow the end of the state" in message
    message = rewritten(path, sim, set_("slabs", "kind", "PairCorrelation"))
    assert "PairCorrelation state" in message and "not a saved accumulator of this kind" in message
    message = rewritten(path, sim, set_("slabs", "kind", "Thermometer"))
    assert "'Thermometer' is none of SlabFields, HorizontalFields" in message
    assert "not base64" in rewritten(path, sim, set_("rates", "state", "@@@@"))
    assert "holds no state" in rewritten(path, sim, lambda n: n["observers"]["rates"].pop("state"))
    assert "invalid dropped = -1" in rewritten(path, sim, set_("rates", "dropped", -1))
    assert "not a dict with a kind" in rewritten(path, sim, lambda n: n["observers"].__setitem__("slabs", 3))
    assert "not a dict of accumulators" in rewritten(path, sim, lambda n: n.__setitem__("observers", [1]))
    assert "format 3" in rewritten(path, sim, lambda n: n.__setitem__("format", 3))

    # Well-formed bytes whose dimensions disagree with their own bins: 19 height bins where
    # dz = 0.5 over [0, 10) gives 20 (CBOR: the text "n_z", then the integer 20 = 0x14).
    def fewer_bins(note):
        data = state_bytes(note, "slabs")
        assert data.count(b"\x63n_z\x14") == 1
        put_state(note, "slabs", data.replace(b"\x63n_z\x14", b"\x63n_z\x13"))

    assert "SlabFields.n_z is 19 where its bins give 20" in rewritten(path, sim, fewer_bins)
    # The undamaged file still loads.
    assert set(gr.Simulation.load(path).observers) == {"slabs", "rates"}


def test_a_failed_save_writes_nothing(saved_run, tmp_path):
    path, sim = saved_run
    before = sorted(p.name for p in tmp_path.iterdir())
    good = bytes_of(path)
    slabs = obs.SlabFields(dz=1.0, z_max=5.0)
    for observe, wrong in (({"f": lambda snap: None}, "must be an accumulator"),
                           ([slabs], "must be a dict of accumulators by name"),
                           ({1: slabs}, "must be a string"),
                           ({"a": slabs, "b": slabs}, "the same accumulator is observe['a']")):
        with pytest.raises(gr.SceneError, match=wrong.replace("[", r"\[").replace("]", r"\]")):
            sim.save(path, observe=observe)
        assert bytes_of(path) == good
    nowhere = tmp_path / "no such folder" / "run.ckpt"
    with pytest.raises(gr.CheckpointError, match="no such folder"):
        sim.save(nowhere, observe={"slabs": slabs})
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_observers_default_to_the_loaded_ones_and_old_notes_load_without_any(saved_run, tmp_path, layer_scene):
    path, sim = saved_run
    assert sim.observers == {}
    loaded = gr.Simulation.load(path)
    # Saved again without observe=, a loaded run keeps its averages; observe={} drops them.
    loaded.save(tmp_path / "again.ckpt")
    assert_same_observers(gr.Simulation.load(tmp_path / "again.ckpt").observers, loaded.observers)
    loaded.save(tmp_path / "bare.ckpt", observe={})
    assert gr.Simulation.load(tmp_path / "bare.ckpt").observers == {}

    # A note of format 1 (no format, no observers), as earlier versions wrote it.
    old = gr.Simulation(layer_scene)
    old.run(events=400)
    note = json.dumps({"scene": None, "parameters": layer_scene.parameters})
    gr._granular.save_checkpoint(old._native, tmp_path / "old.ckpt", note)
    again = gr.Simulation.load(tmp_path / "old.ckpt")
    assert again.observers == {} and again.scene.parameters == layer_scene.parameters
    assert_same(again, old)
