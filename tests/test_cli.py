"""The command line and the demo, end to end."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import granular as gr
from granular import cli


def test_demo_writes_both_files(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path / "demo"), "--no-progress"]) == 0
    png = tmp_path / "demo" / "side_view.png"
    parquet = tmp_path / "demo" / "snapshot.parquet"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    snap = gr.Snapshot.read_parquet(parquet)
    assert snap.n == 960 and snap.angular_velocities is not None
    assert snap.cycles == 10.0 or abs(snap.cycles - 10.0) < 1e-9
    assert np.all(snap.positions[:, 2] - snap.radii >= snap.plate_height - 1e-9)
    out = capsys.readouterr().out
    for word in ("events", "pair_collisions", "events per second", "kinetic energy", "largest overlap"):
        assert word in out


def test_python_m_granular_demo(tmp_path):
    result = subprocess.run([sys.executable, "-m", "granular", "demo", "--out", str(tmp_path), "--cycles", "2"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "side_view.png").exists() and (tmp_path / "snapshot.parquet").exists()


def test_help():
    result = subprocess.run([sys.executable, "-m", "granular", "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "demo" in result.stdout
    result = subprocess.run([sys.executable, "-m", "granular", "demo", "--help"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0 and "--out" in result.stdout


def test_no_command_prints_help(capsys):
    assert cli.main([]) == 2
    assert "demo" in capsys.readouterr().err


def test_bad_demo_parameter_is_a_message(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path), "--gamma", "-1", "--no-progress"]) == 2
    assert "gamma = -1" in capsys.readouterr().err


# ------------------------------------------------------------------------------ scene-template


def template(capsys, *args):
    assert cli.main(["scene-template", *args]) == 0
    return capsys.readouterr().out


def test_scene_template_reads_back(capsys, tmp_path):
    text = template(capsys)
    assert text.startswith("# A granular scene: preset vibrated_layer")
    scene = gr.Scene.from_toml(text)
    assert scene.n == 360 and scene.has_plate
    assert scene.gamma == pytest.approx(3.0) and scene.f_star == pytest.approx(0.3)
    gas = gr.Scene.from_toml(template(capsys, "--preset", "elastic_gas", "--n", "300", "--seed", "4"))
    assert gas.n == 300 and not gas.has_plate and gas.seed == 4
    deeper = gr.Scene.from_toml(template(capsys, "--depth", "4", "--gamma", "3.5"))
    assert deeper.n == 480 and deeper.gamma == pytest.approx(3.5)


def test_scene_template_refuses_options_of_the_other_preset(capsys):
    assert cli.main(["scene-template", "--preset", "elastic_gas", "--gamma", "3"]) == 2
    assert "--gamma is an option of --preset vibrated_layer" in capsys.readouterr().err
    assert cli.main(["scene-template", "--depth", "-1"]) == 2
    assert "depth = -1" in capsys.readouterr().err


# ------------------------------------------------------------------------------ run


@pytest.fixture
def scene_file(tmp_path):
    """The small layer template (12σ × 4σ, 3 deep: 144 grains) as a scene file."""
    path = tmp_path / "scene.toml"
    path.write_text(gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, seed=2).to_toml())
    return path


def test_run_writes_a_dataset_and_summary(scene_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", str(scene_file), "--cycles", "2", "--snapshot-every", "0.5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "events" in printed and "grain–grain" in printed and "energy per grain" in printed
    dataset = gr.read_dataset(out)
    snaps = list(dataset.snapshots)
    assert [s.cycles for s in snaps] == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert [s.phase for s in snaps[::2]] == [0.0, 0.0, 0.0]
    observables = dataset.series["observables"]
    assert observables.column("cycles").to_pylist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    events = observables.column("events").to_pylist()
    assert events[0] == 0 and events == sorted(events)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["snapshots"] == 5 and summary["cycles"] == 2.0
    assert summary["events"] == events[-1] == summary["counters"]["events"]
    assert summary["collisions"] == sum(summary["counters"][k] for k in
                                        ("pair_collisions", "plate_collisions", "wall_collisions"))
    assert summary["energy"]["total"] == pytest.approx(
        observables.column("kinetic_translational")[-1].as_py() + observables.column("kinetic_rotational")[-1].as_py()
        + observables.column("potential")[-1].as_py())
    # the same trajectory as one uninterrupted run to the same time
    sim = gr.Simulation(gr.Scene.from_toml(scene_file.read_text()))
    sim.run(time=snaps[-1].time)
    assert sim.snapshot() == snaps[-1]


def test_run_counts_cycles_through_a_scheduled_change_of_frequency(tmp_path):
    # --cycles 4 used to be turned into a time at the first frequency: 7 cycles here.
    layer = gr.Scene.vibrated_layer(lx=10, ly=6, depth=2)
    path = tmp_path / "faster.toml"
    path.write_text(layer.with_schedule([gr.Change(1, frequency=2 * layer.frequency)]).to_toml())
    out = tmp_path / "run"
    assert cli.main(["run", str(path), "--cycles", "4", "--snapshot-every", "1", "--quiet", "--out", str(out)]) == 0
    snaps = list(gr.read_dataset(out).snapshots)
    assert [s.cycles for s in snaps] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0], abs=1e-9)
    assert json.loads((out / "summary.json").read_text())["cycles"] == pytest.approx(4.0, abs=1e-9)


def test_run_writes_strobed_slab_fields(scene_file, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", str(scene_file), "--cycles", "2", "--snapshot-every", "1", "--slabs", "0.5", "--phase-bins", "4"]
    assert cli.main([*args, "--out", str(out)]) == 0
    assert "slab_fields" in capsys.readouterr().out
    dataset = gr.read_dataset(out)
    fields = dataset.series["slab_fields"]
    snap = dataset.snapshots[0]
    n_z = math.ceil(snap.box_size[2] / 0.5 - 1e-9)
    assert fields.num_rows == 2 * 4 * n_z
    assert sorted(set(fields.column("snapshot").to_pylist())) == [1, 2]
    assert set(fields.column("frames").to_pylist()) == {1}, "one sample per phase bin and cycle"
    assert fields.column("cycles_end").to_pylist()[-1] == 2.0
    # every grain is in some slab: ν·dz·A summed over heights is the grains' volume
    nu = np.asarray(fields.column("volume_fraction")).reshape(2, 4, n_z)
    area = snap.box_size[0] * snap.box_size[1]
    volume = float(np.sum(np.pi / 6 * snap.diameters**3))
    assert np.allclose(nu.sum(axis=2) * 0.5 * area, volume, rtol=1e-12)
    assert json.loads((out / "summary.json").read_text())["series"] == ["observables", "slab_fields"]
    assert cli.main(["run", str(scene_file), "--cycles", "1", "--slabs", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--slabs" in capsys.readouterr().err


def test_python_m_granular_run(tmp_path):
    scene = tmp_path / "gas.toml"
    scene.write_text(gr.Scene.elastic_gas(n=256, packing_fraction=0.3, seed=3).to_toml())
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "granular", "run", str(scene), "--time", "1", "--out", str(out)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "events" in result.stdout
    dataset = gr.read_dataset(out)
    assert len(dataset.snapshots) == 11
    assert dataset.snapshots.times.tolist() == pytest.approx([0.1 * k for k in range(11)], abs=1e-12)
    assert dataset.snapshots[-1].time == 1.0


def test_run_seed_and_quiet(scene_file, tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", str(scene_file), "--time", "0.5", "--seed", "7", "--quiet", "--out", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert json.loads((out / "summary.json").read_text())["seed"] == 7
    assert gr.read_dataset(out).snapshots[0].scene.seed == 7


@pytest.mark.parametrize("case", ["missing", "bad toml", "bad scene", "no plate", "existing", "negative"])
def test_run_errors_are_one_line(case, scene_file, tmp_path, capsys):
    scene, args = scene_file, ["--cycles", "1"]
    if case == "missing":
        scene = tmp_path / "nope.toml"
    elif case == "bad toml":
        scene.write_text("gravity = [\n")
    elif case == "bad scene":
        scene.write_text(scene.read_text().replace("restitution = 0.7", "restitution = 1.7", 1))
    elif case == "no plate":
        scene.write_text(gr.Scene.elastic_gas(n=256).to_toml())
    elif case == "existing":
        (tmp_path / "out").mkdir()
        (tmp_path / "out" / "dataset.json").write_text("{}")
    elif case == "negative":
        args = ["--cycles", "-1"]
    assert cli.main(["run", str(scene), *args, "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granular: error: ") and err.count("\n") == 1, err
    expected = {"missing": "nope.toml", "bad toml": "scene.toml", "bad scene": "restitution",
                "no plate": "--time", "existing": "already holds", "negative": "--cycles"}[case]
    assert expected in err


def test_run_error_has_no_traceback(tmp_path):
    result = subprocess.run([sys.executable, "-m", "granular", "run", str(tmp_path / "nope.toml"), "--cycles", "1",
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and "nope.toml" in result.stderr


def test_subcommand_help_has_examples():
    for command, option in (("run", "--snapshot-every"), ("scene-template", "--preset")):
        result = subprocess.run([sys.executable, "-m", "granular", command, "--help"], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 0 and option in result.stdout
        assert "example" in result.stdout and "granular run scene.toml" in result.stdout
