"""Snapshots to Arrow and Parquet and back."""

import json

import numpy as np
import pyarrow as pa
import pytest

import granular as gr

BASE = ["id", "species", "diameter", "mass", "x", "y", "z", "vx", "vy", "vz"]


@pytest.fixture(params=["gas", "layer"])
def run_snapshot(request, gas_scene, layer_scene):
    scene = gas_scene if request.param == "gas" else layer_scene
    sim = gr.Simulation(scene)
    sim.run(time=1.25)
    return sim, sim.snapshot()


def test_to_arrow_columns_and_metadata(run_snapshot):
    sim, snap = run_snapshot
    table = snap.to_arrow()
    assert isinstance(table, pa.Table)
    expected = BASE + (["wx", "wy", "wz"] if sim.is_rough else [])
    assert table.column_names == expected
    assert table.num_rows == sim.n
    assert table.schema.field("id").type == pa.uint32()
    assert table.schema.field("x").type == pa.float64()
    assert np.array_equal(table.column("z").to_numpy(), snap.positions[:, 2])
    assert np.array_equal(table.column("vx").to_numpy(), snap.velocities[:, 0])
    meta = table.schema.metadata
    for key in (b"time", b"phase", b"plate_height", b"plate_velocity", b"scene"):
        assert key in meta
    assert float(meta[b"time"]) == snap.time == 1.25
    assert float(meta[b"plate_height"]) == snap.plate_height
    assert float(meta[b"plate_velocity"]) == snap.plate_velocity
    assert float(meta[b"phase"]) == snap.phase
    scene_text = meta[b"scene"].decode()
    json.loads(scene_text)
    assert gr.Scene.from_json(scene_text) == sim.scene
    assert snap.scene == sim.scene


def test_from_arrow_round_trip(run_snapshot):
    _, snap = run_snapshot
    back = gr.Snapshot.from_arrow(snap.to_arrow())
    assert back == snap
    assert back.positions.dtype == np.float64 and back.positions.shape == snap.positions.shape
    assert back.ids.dtype == np.uint32
    assert (back.angular_velocities is None) == (snap.angular_velocities is None)
    assert np.array_equal(back.box, snap.box)


def test_parquet_round_trip(run_snapshot, tmp_path):
    _, snap = run_snapshot
    path = tmp_path / "snap.parquet"
    snap.to_parquet(path)
    back = gr.Snapshot.read_parquet(path)
    assert back == snap
    assert back.scene_json == snap.scene_json
    import pyarrow.parquet as pq

    assert pq.read_table(path).column_names == snap.to_arrow().column_names


def test_parquet_writes_are_whole_or_nothing(run_snapshot, tmp_path):
    _, snap = run_snapshot
    missing = tmp_path / "no" / "such" / "snap.parquet"
    with pytest.raises(gr.WriteError, match="no/such/snap.parquet") as error:
        snap.to_parquet(missing)
    assert isinstance(error.value, OSError)
    path = tmp_path / "snap.parquet"
    snap.to_parquet(path)
    before = path.read_bytes()
    with pytest.raises(Exception, match="compression"):
        snap.to_parquet(path, compression="no such codec")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["snap.parquet"]


def test_snapshot_equality_sees_differences(run_snapshot):
    _, snap = run_snapshot
    other = gr.Snapshot.from_arrow(snap.to_arrow())
    other.positions[0, 0] += 1e-12
    assert other != snap


def test_from_arrow_rejects_other_tables(run_snapshot):
    with pytest.raises(ValueError, match="missing"):
        gr.Snapshot.from_arrow(pa.table({"x": [1.0]}))
    # a box of two sides, and ids that a cast to unsigned would wrap to 4294967295
    _, snap = run_snapshot
    table = snap.to_arrow()
    flat = table.replace_schema_metadata({**table.schema.metadata, b"box": b"[10.0, 10.0]"})
    with pytest.raises(ValueError, match="invalid box_size"):
        gr.Snapshot.from_arrow(flat)
    ids = pa.array([-1] + list(range(1, table.num_rows)), type=pa.int64())
    negative = table.set_column(table.column_names.index("id"), "id", ids)
    with pytest.raises(ValueError, match="invalid ids: must be whole numbers from 0"):
        gr.Snapshot.from_arrow(negative)


def test_snapshot_kinetic_energy_matches_simulation(run_snapshot):
    sim, snap = run_snapshot
    assert snap.kinetic_energy() == pytest.approx(sim.kinetic_energy(), rel=1e-12)
