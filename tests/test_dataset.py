"""The Parquet dataset of a run: snapshots and series, written atomically, read back exactly."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import granular as gr
from granular.dataset import DatasetWriter, read_dataset


@pytest.fixture
def snapshots(layer_scene):
    """Three snapshots of a short rough-layer run."""
    sim = gr.Simulation(layer_scene)
    result = [sim.snapshot()]
    for _ in range(2):
        sim.run(time=0.5)
        result.append(sim.snapshot())
    return result


def test_snapshots_round_trip_bit_for_bit(snapshots, tmp_path):
    with DatasetWriter(tmp_path / "run") as writer:
        paths = [writer.add_snapshot(s) for s in snapshots]
    assert [p.name for p in paths] == [f"snapshot-0000{k}.parquet" for k in range(3)]
    dataset = read_dataset(tmp_path / "run")
    assert len(dataset.snapshots) == 3
    for snap, read in zip(snapshots, dataset.snapshots):
        assert read == snap
        for name in ("positions", "velocities", "angular_velocities", "diameters", "masses", "ids"):
            assert getattr(read, name).tobytes() == getattr(snap, name).tobytes()
        assert read.scene_json == snap.scene_json
    assert dataset.snapshots[-1] == snapshots[-1]
    assert list(dataset.snapshots[1:]) == snapshots[1:]
    assert dataset.snapshots.times.tolist() == [s.time for s in snapshots]


def test_snapshot_files_carry_the_scene(snapshots, tmp_path):
    with DatasetWriter(tmp_path) as writer:
        path = writer.add_snapshot(snapshots[0])
    meta = pq.read_schema(path).metadata
    assert gr.Scene.from_json(meta[b"scene"].decode()) == snapshots[0].scene


def test_series_rows_in_order_across_parts(tmp_path):
    with DatasetWriter(tmp_path, rows_per_part=3) as writer:
        for k in range(7):
            writer.add_series("energy", {"time": 0.5 * k, "kinetic": float(k * k), "events": k})
        writer.add_series("profile", pa.table({"z": [0.5, 1.5], "density": [0.6, 0.1]}))
    parts = sorted(p.name for p in (tmp_path / "series" / "energy").iterdir())
    assert parts == ["part-00000.parquet", "part-00001.parquet", "part-00002.parquet"]
    dataset = read_dataset(tmp_path)
    assert sorted(dataset.series) == ["energy", "profile"]
    energy = dataset.series["energy"]
    assert isinstance(energy, pa.Table)
    assert energy.column("time").to_pylist() == [0.5 * k for k in range(7)]
    assert energy.column("events").to_pylist() == list(range(7))
    assert dataset.series["profile"].column("density").to_pylist() == [0.6, 0.1]
    with pytest.raises(KeyError, match="pressure"):
        dataset.series["pressure"]


def test_series_arrays_give_one_row_each(tmp_path):
    with DatasetWriter(tmp_path) as writer:
        writer.add_series("msd", {"t": np.arange(4.0), "msd": np.arange(4.0) ** 2})
    assert read_dataset(tmp_path).series["msd"].column("msd").to_pylist() == [0.0, 1.0, 4.0, 9.0]


def test_series_must_keep_their_columns(tmp_path):
    with DatasetWriter(tmp_path) as writer:
        writer.add_series("energy", {"time": 0.0, "kinetic": 1.0})
        with pytest.raises(ValueError, match="'energy'.*differ"):
            writer.add_series("energy", {"time": 0.0, "potential": 1.0})
        with pytest.raises(ValueError, match="different lengths"):
            writer.add_series("other", {"a": [1.0, 2.0], "b": [1.0]})
        with pytest.raises(ValueError, match="series name"):
            writer.add_series("../escape", {"a": 1.0})
        with pytest.raises(TypeError, match="dict of column arrays"):
            writer.add_series("other", [1.0, 2.0])


def test_existing_dataset_is_refused_unless_appending(snapshots, tmp_path):
    with DatasetWriter(tmp_path) as writer:
        writer.add_snapshot(snapshots[0])
        writer.add_series("energy", {"time": 0.0})
    with pytest.raises(FileExistsError, match="already holds"):
        DatasetWriter(tmp_path)
    with DatasetWriter(tmp_path, append=True) as writer:
        assert writer.add_snapshot(snapshots[1]).name == "snapshot-00001.parquet"
        writer.add_series("energy", {"time": 1.0})
        with pytest.raises(ValueError, match="differ"):
            writer.add_series("energy", {"time": 1})
    dataset = read_dataset(tmp_path)
    assert list(dataset.snapshots) == snapshots[:2]
    assert dataset.series["energy"].column("time").to_pylist() == [0.0, 1.0]


def test_writes_are_atomic(snapshots, tmp_path, monkeypatch):
    writer = DatasetWriter(tmp_path)
    writer.add_snapshot(snapshots[0])

    def fail(table, where, **kwargs):
        where.write(b"PAR1 half a file")
        raise OSError("disk full")

    monkeypatch.setattr(pq, "write_table", fail)
    with pytest.raises(OSError, match="disk full"):
        writer.add_snapshot(snapshots[1])
    monkeypatch.undo()
    names = sorted(p.name for p in (tmp_path / "snapshots").iterdir())
    assert names == ["snapshot-00000.parquet"]
    assert list(read_dataset(tmp_path).snapshots) == snapshots[:1]


def test_closed_writer_refuses_more(snapshots, tmp_path):
    writer = DatasetWriter(tmp_path)
    writer.close()
    writer.close()
    with pytest.raises(ValueError, match="closed"):
        writer.add_snapshot(snapshots[0])


def test_read_dataset_needs_a_dataset(tmp_path):
    with pytest.raises(FileNotFoundError, match="no granular dataset"):
        read_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="format"):
        read_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text("[1]")
    with pytest.raises(ValueError, match=r"format \[1\], expected"):
        read_dataset(tmp_path)
