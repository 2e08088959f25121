"""Checkpoints: a run saved, loaded and continued equals the run that never stopped, bit for
bit; saving changes nothing; bad files and paths raise CheckpointError naming them."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import granular as gr


def assert_same(a: gr.Simulation, b: gr.Simulation) -> None:
    sa, sb = a.snapshot(), b.snapshot()
    assert sa.time == sb.time and sa.phase == sb.phase and sa.plate_height == sb.plate_height
    for name in ("positions", "velocities", "angular_velocities", "species", "diameters", "masses"):
        x, y = getattr(sa, name), getattr(sb, name)
        assert (x is None and y is None) or np.array_equal(x, y), name
    assert a.counters == b.counters
    assert a.diagnostics == b.diagnostics
    assert a.pair_virial == b.pair_virial and a.drive == b.drive
    assert sa.scene_json == sb.scene_json
    assert a.scene == b.scene


def resume_matches(scene: gr.Scene, first, second, tmp_path: Path) -> gr.Simulation:
    """Saved after ``first``, loaded and run through ``second``; saved and run on without
    loading; never saved: all three end alike. Returns the loaded run."""
    saved = gr.Simulation(scene)
    first(saved)
    saved.save(tmp_path / "start.ckpt")
    resumed = gr.Simulation.load(str(tmp_path / "start.ckpt"))
    assert_same(saved, resumed)
    second(resumed)
    second(saved)
    plain = gr.Simulation(scene)
    first(plain)
    second(plain)
    assert_same(resumed, plain)
    assert_same(saved, plain)
    return resumed


def test_a_vibrated_layer_resumes_bit_for_bit(tmp_path):
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, gamma=3.0, f_star=0.3, subharmonic=0.05,
                                    seed=2).with_collapse(contact_time=1e-4)
    scene = scene.with_schedule([gr.Change(1, 0.5, gamma=3.5), gr.Change(3, 0.25, friction=0.3)])
    resumed = resume_matches(scene, lambda s: s.run(cycles=1.7), lambda s: s.run(cycles=2.0), tmp_path)
    assert resumed.counters["schedule_changes"] == 2
    # The scene is the one the run started from, not the engine's (whose Γ has changed).
    assert resumed.scene == scene and resumed.scene.gamma == scene.gamma != resumed.drive["gamma"]
    assert resumed.scene.parameters["depth"] == 3 and resumed.scene.depth == scene.depth


def test_a_heated_gas_resumes_bit_for_bit_with_its_random_numbers_mid_stream(tmp_path):
    scene = gr.Scene.heated_gas(n=500, packing_fraction=0.1, restitution=0.8, seed=4)

    def first(sim):
        sim.run(events=12_345)
        assert 0 < sim.counters["kicks"] and sim.counters["kicks"] % 250 != 0

    resumed = resume_matches(scene, first, lambda s: s.run(time=1.5), tmp_path)
    assert resumed.scene.heating == scene.heating


def test_paths_may_be_str_or_path_like(tmp_path, gas_scene):
    sim = gr.Simulation(gas_scene)
    sim.run(time=0.2)

    class Where(os.PathLike):
        def __fspath__(self):
            return str(tmp_path / "like.ckpt")

    for path in (str(tmp_path / "plain.ckpt"), tmp_path / "path.ckpt", Where()):
        sim.save(path)
        assert_same(gr.Simulation.load(path), sim)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["like.ckpt", "path.ckpt", "plain.ckpt"]


@pytest.fixture
def good(tmp_path, layer_scene):
    sim = gr.Simulation(layer_scene)
    sim.run(events=3000)
    path = tmp_path / "good.ckpt"
    sim.save(path)
    return path.read_bytes()


def refused(tmp_path: Path, data: bytes) -> str:
    path = tmp_path / "bad.ckpt"
    path.write_bytes(data)
    with pytest.raises(gr.CheckpointError) as error:
        gr.Simulation.load(path)
    assert isinstance(error.value, OSError)
    message = str(error.value)
    assert str(path) in message
    return message


def test_truncated_and_corrupted_files_are_refused(tmp_path, good):
    assert "empty" in refused(tmp_path, b"")
    for cut in (3, 20, 44, 100, len(good) // 2, len(good) - 1):
        assert "truncated" in refused(tmp_path, good[:cut])
    for at in (20, 40, 60, len(good) // 3, len(good) - 1):
        bad = bytearray(good)
        bad[at] ^= 0x04
        assert "corrupted" in refused(tmp_path, bytes(bad))
    newer = bytearray(good)
    newer[8] += 1
    assert f"format version {newer[8]}" in refused(tmp_path, bytes(newer))
    assert "not a granular checkpoint" in refused(tmp_path, b"[container]\nsize = [1, 2, 3]\n")


def test_bad_paths_are_refused_and_nothing_is_left_half_written(tmp_path, gas_scene):
    sim = gr.Simulation(gas_scene)
    with pytest.raises(gr.CheckpointError, match="cannot read") as error:
        gr.Simulation.load(tmp_path / "missing.ckpt")
    assert "missing.ckpt" in str(error.value)
    with pytest.raises(gr.CheckpointError, match="is a folder"):
        gr.Simulation.load(tmp_path)

    nowhere = tmp_path / "no such folder" / "run.ckpt"
    with pytest.raises(gr.CheckpointError, match="no such folder") as error:
        sim.save(nowhere)
    assert isinstance(error.value, OSError) and not nowhere.exists()

    (tmp_path / "folder").mkdir()
    with pytest.raises(gr.CheckpointError, match="folder"):
        sim.save(tmp_path / "folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]

    path = tmp_path / "run.ckpt"
    path.write_text("an older file")
    sim.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "run.ckpt"]
    assert_same(gr.Simulation.load(path), sim)


def test_a_checkpoint_without_the_packages_note_loads_with_the_engines_scene(tmp_path, layer_scene):
    sim = gr.Simulation(layer_scene)
    sim.run(events=500)
    gr._granular.save_checkpoint(sim._native, tmp_path / "bare.ckpt", "")
    loaded = gr.Simulation.load(tmp_path / "bare.ckpt")
    assert loaded.scene.parameters is None
    assert_same(loaded, sim)


@pytest.mark.parametrize("note, reason", [
    ({"scene": "garbage"}, "cannot be read"),
    ({"scene": 5}, "it is int"),
    ({"scene": "other container"}, "another container"),
    ({"scene": "other grains"}, "another container"),
    ({"parameters": [1, 2]}, "parameters are list"),
])
def test_a_note_that_is_not_this_runs_is_refused(tmp_path, layer_scene, note, reason):
    # Another front end may write the note: a scene that does not hold the saved grains used
    # to load onto them, and one that could not be read raised whatever its parser raised.
    sim = gr.Simulation(layer_scene)
    sim.run(events=500)
    others = {"other container": gr.Scene.elastic_gas(n=sim.n, packing_fraction=0.1).to_json(),
              "other grains": gr.Scene.vibrated_layer(lx=30, ly=4, depth=1).to_json()}
    note = {k: others.get(v, v) if isinstance(v, str) else v for k, v in note.items()}
    path = tmp_path / "foreign.ckpt"
    gr._granular.save_checkpoint(sim._native, path, json.dumps(note))
    with pytest.raises(gr.CheckpointError, match=reason) as raised:
        gr.Simulation.load(path)
    assert str(path) in str(raised.value)
