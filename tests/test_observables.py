"""Observables from Python, against answers known without the engine: ν integrates to the
grain volume, hand-placed grains give their slab means and temperatures exactly, a Maxwellian
sample has the moments of the unit normal (and its horizontal magnitude those of the
Rayleigh density), uniformly spread points have g(r) = 1 with or without walls, and the
read-outs are numpy arrays and Arrow tables of the documented shapes, names and types. Bad
input raises SceneError naming the argument and the value.

Units: σ = m = g = 1.
"""

import math
import re

import numpy as np
import pyarrow as pa
import pytest

import granular as gr
from granular import observables as obs


def assert_names(error: pytest.ExceptionInfo, name: str, value: str) -> None:
    """The error is a SceneError whose message names the field and the value."""
    message = str(error.value)
    assert isinstance(error.value, gr.SceneError) and isinstance(error.value, ValueError), message
    assert re.search(rf"(?<![\w.\[]){re.escape(name)}(?![\w(])", message), message
    assert value.lower() in message.lower(), message


def snapshot(positions, velocities, box, *, diameters=None, masses=None, angular=None, phase=0.0,
             plate_height=0.0) -> gr.Snapshot:
    """A snapshot of grains placed by hand, without a scene (unit grains by default)."""
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    return gr.Snapshot(time=0.0, cycles=None, phase=phase, plate_height=plate_height, plate_velocity=0.0,
                       box_size=box, ids=np.arange(n), species=np.zeros(n),
                       diameters=np.ones(n) if diameters is None else diameters,
                       masses=np.ones(n) if masses is None else masses,
                       positions=positions, velocities=velocities, angular_velocities=angular)


@pytest.fixture(scope="module")
def layer():
    """A rough shaken layer of grains with K = 1/2, 12σ × 4σ, 3 deep, after a few thousand events."""
    scene = gr.Scene.vibrated_layer(lx=12, ly=4, depth=3, species=[gr.Species(1.0, inertia_factor=0.5)], seed=2)
    sim = gr.Simulation(scene)
    sim.run(events=5000)
    return sim


# ------------------------------------------------------------------------------ slab fields


@pytest.mark.parametrize("dz", [0.1, 0.37, 1.0])
def test_volume_fraction_integrates_to_the_grain_volume_over_the_area(layer, dz):
    slabs = obs.SlabFields(dz=dz, z_max=60.0)
    slabs.add(layer)
    snap = layer.snapshot()
    lx, ly, _ = snap.box_size
    grain_volume = float(np.sum(np.pi / 6 * snap.diameters**3))
    assert np.sum(slabs.volume_fraction) * dz == pytest.approx(grain_volume / (lx * ly), rel=1e-12)
    assert np.sum(slabs.number) == layer.n
    assert np.sum(slabs.grain_samples) == layer.n


def test_hand_placed_grains_give_exact_slab_means_and_temperatures():
    # Slab [0, 1): two unit grains moving apart along x, mean 0:
    #   T = (1 + 1)/(3·2) = 1/3, T_h = (1 + 1)/(2·2) = 1/2, T_z = 0.
    # Slab [1, 2): masses 2 and 1 with v_z = 1 and −2, mass-weighted mean 0:
    #   T = (2·1 + 1·4)/(3·2) = 1, T_z = 6/2 = 3, T_h = 0; the heavy one spins at ω_z = 3 with
    #   I = (2/5)·2·1²/4 = 0.2, so T_rot = 0.2·9/(3·2) = 0.3.
    positions = [[1, 1, 0.5], [4, 1, 0.5], [1, 5, 1.5], [6, 5, 1.5]]
    velocities = [[1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -2]]
    angular = [[0, 0, 0], [0, 0, 0], [0, 0, 3], [0, 0, 0]]
    snap = snapshot(positions, velocities, (10, 10, 10), masses=[1, 1, 2, 1], angular=angular, phase=0.3)
    slabs = obs.SlabFields(dz=1.0, z_max=2.0, phase_bins=2)
    slabs.add(snap, periodic=(True, True, False))
    assert slabs.frames.tolist() == [1, 0]
    first = np.s_[0, :]
    assert slabs.number[first].tolist() == [2.0, 2.0]
    assert slabs.temperature[first] == pytest.approx([1 / 3, 1.0], abs=1e-15)
    assert slabs.temperature_horizontal[first] == pytest.approx([1 / 2, 0.0], abs=1e-15)
    assert slabs.temperature_vertical[first] == pytest.approx([0.0, 3.0], abs=1e-15)
    assert slabs.temperature_rotational[first] == pytest.approx([0.0, 0.3], abs=1e-15)
    assert slabs.velocity[first] == pytest.approx(np.zeros((2, 3)), abs=1e-15)
    # Each sphere lies wholly in its slab: ν = 2·(π/6)/(A·dz) with A = 100.
    assert slabs.volume_fraction[first] == pytest.approx([np.pi / 300] * 2, rel=1e-13)
    assert np.isnan(slabs.temperature[1]).all() and np.isnan(slabs.volume_fraction[1]).all()
    assert slabs.phase.tolist() == [0.25, 0.75] and slabs.phase_edges.tolist() == [0.0, 0.5, 1.0]


def test_the_rotational_temperature_averages_over_the_grains_that_spin():
    # A frame of smooth grains (no angular velocities) then one in which the unit grain spins at
    # ω_z = 3 with I = (2/5)·1·1²/4 = 0.1: T_rot = 0.1·9/3 = 0.3 over the one grain that
    # carries ω; the smooth frame's grain has no rotational temperature to average in.
    slabs = obs.SlabFields(dz=2.0, z_max=2.0, height="absolute")
    slabs.add(snapshot([[1, 1, 1]], [[0, 0, 0]], (4.0, 4.0, 4.0)), periodic=(True, True, False))
    slabs.add(snapshot([[1, 1, 1]], [[0, 0, 0]], (4.0, 4.0, 4.0), angular=np.array([[0, 0, 3.0]])),
              periodic=(True, True, False))
    assert slabs.number.ravel().tolist() == [1.0]
    assert slabs.temperature_rotational.ravel() == pytest.approx([0.3], abs=1e-15)


def test_a_simulation_its_snapshot_and_its_dict_give_the_same_fields(layer):
    def fields(source, **kwargs):
        slabs = obs.SlabFields(dz=0.5, z_max=30.0)
        slabs.add(source, **kwargs)
        return slabs

    assert obs.frame(layer).periodic == (True, True, False) and obs.frame(layer).n == layer.n
    from_sim, from_snap = fields(layer), fields(layer.snapshot())
    for name in ("volume_fraction", "velocity", "temperature", "temperature_rotational"):
        np.testing.assert_array_equal(getattr(from_sim, name), getattr(from_snap, name))
    # Without its scene a snapshot is of uniform spheres, K = 2/5 instead of the scene's 1/2.
    bare = fields(layer._native.snapshot(), periodic=(True, True, False))
    np.testing.assert_array_equal(bare.temperature, from_sim.temperature)
    np.testing.assert_allclose(bare.temperature_rotational, 0.8 * from_sim.temperature_rotational, rtol=1e-14)


# ------------------------------------------------------------------------------ horizontal grid


def test_hand_placed_grains_give_the_exact_grid_fields():
    # Three grains above cell (0, 0) at heights 1, 2, 4; one above cell (1, 1) at height 3.
    positions = [[1, 1, 1], [2, 1, 2], [1, 2, 4], [7, 7, 3]]
    velocities = [[1, 0, 0], [0, 2, 0], [0, 0, 3], [-1, -1, -1]]
    snap = snapshot(positions, velocities, (10, 10, 10), plate_height=0.5)
    grid = obs.HorizontalFields(2, 2, quantile=0.0)
    grid.add(snap, periodic=(True, True, False))
    assert grid.number.tolist() == [[3.0, 0.0], [0.0, 1.0]]
    assert grid.mean_height[0, 0] == pytest.approx(7 / 3 - 0.5, abs=1e-15)
    assert grid.bottom[0, 0] == 0.5 and grid.top[0, 0] == 3.5 and grid.top[1, 1] == 2.5
    assert np.isnan(grid.top[0, 1])
    assert grid.momentum[0, 0].tolist() == [1.0, 2.0, 3.0]
    assert grid.momentum[1, 1].tolist() == [-1.0, -1.0, -1.0]
    assert grid.x.tolist() == [2.5, 7.5] and grid.y_edges.tolist() == [0.0, 5.0, 10.0]


def test_grid_cells_cut_each_side_of_an_oblong_box_and_wrap_periodic_positions():
    # A 4σ × 2σ box cut into 1 × 2 cells: y = 0.5 and 1.5 lie in rows 0 and 1 (cut by the y side).
    grid = obs.HorizontalFields(1, 2, quantile=0.0, height="absolute")
    grid.add(snapshot([[1, 0.5, 1], [1, 1.5, 1]], np.zeros((2, 3)), (4.0, 2.0, 5.0)),
             periodic=(True, True, False))
    assert grid.number.ravel().tolist() == [1.0, 1.0]
    # A grain stored one box length out on a periodic axis (x = 4.5 in a box of 4) is the
    # grain at x = 0.5: translating by a period changes nothing.
    grid = obs.HorizontalFields(2, 1, quantile=0.0, height="absolute")
    grid.add(snapshot([[4.5, 0.5, 1]], np.zeros((1, 3)), (4.0, 1.0, 5.0)), periodic=(True, True, False))
    assert grid.number.ravel().tolist() == [1.0, 0.0]


# ------------------------------------------------------------------------------ velocity histograms


def test_a_maxwellian_gas_has_the_moments_of_the_unit_normal():
    rng = np.random.default_rng(11)
    n = 200_000
    masses = rng.choice([1.0, 2.0], size=n)
    velocities = rng.normal(size=(n, 3)) / np.sqrt(masses)[:, None] + [0.3, -0.1, 2.0]
    box = (100.0, 100.0, 10.0)
    snap = snapshot(rng.uniform(0, 1, size=(n, 3)) * box, velocities, box, masses=masses)
    for component in ("x", "z"):
        h = obs.VelocityHistogram(component, z0=0.0, z1=10.0)
        h.add(snap, periodic=(True, True, True))
        m = h.moments()
        assert m["count"] == n == h.total
        assert abs(m["mean"]) < 4 * m["mean_error"], m
        # Scaled by the slab's own T, Σ m c²/N: ⟨w²⟩ = 1 exactly, so the variance is 1 − ⟨w⟩².
        assert m["variance"] == pytest.approx(1.0 - m["mean"] ** 2, abs=1e-12)
        assert abs(m["skewness"]) < 4 * m["skewness_error"], m
        assert abs(m["excess_kurtosis"]) < 4 * m["excess_kurtosis_error"], m
        assert m["excess_kurtosis_error"] == pytest.approx(math.sqrt(24 / n), rel=0.2)
        # The density follows the unit normal's bin averages within 5 Poisson errors of the
        # expected counts (and one count, for the far tails).
        e = h.edges
        cdf = np.array([0.5 * math.erfc(-x / math.sqrt(2)) for x in e])
        expected = np.diff(cdf) / np.diff(e)
        one = 1 / (n * np.diff(e))
        assert np.all(np.abs(h.density - expected) <= 5 * np.sqrt(expected * one) + one)
    # Horizontal magnitude: Rayleigh, mean √(π/2).
    h = obs.VelocityHistogram("horizontal", z0=0.0, z1=10.0)
    h.add(snap, periodic=(True, True, True))
    m = h.moments()
    assert abs(m["mean"] - math.sqrt(math.pi / 2)) < 4 * m["mean_error"], m
    assert h.edges[0] == 0.0


def test_a_fixed_reference_scales_by_the_temperature_given():
    velocities = [[0, 0, 1.0], [0, 0, -1.0], [0, 0, 3.0]]
    snap = snapshot([[1, 1, 1], [3, 3, 1], [5, 5, 1]], velocities, (10, 10, 10))
    h = obs.VelocityHistogram("z", z0=0, z1=2, edges=[-2, 0, 2], velocity=(0, 0, 1), temperature=4.0)
    h.add(snap, periodic=(True, True, True))
    # w = (v_z − 1)/2 = 0, −1, 1: bins [−2, 0) and [0, 2).
    assert h.counts.tolist() == [1, 2] and h.below == 0 and h.above == 0
    assert h.moments()["variance"] == pytest.approx(2 / 3)


def test_the_density_counts_the_samples_outside_the_edges():
    # w = −2, 0.5, 3 against edges [−1, 0, 1, 2]: one sample of three in [0, 1), so the
    # density there is 1/3 per unit w, as a density over every sample must be.
    velocities = [[-2.0, 0, 0], [0.5, 0, 0], [3.0, 0, 0]]
    snap = snapshot([[1, 1, 1], [3, 3, 1], [5, 5, 1]], velocities, (10, 10, 10))
    h = obs.VelocityHistogram("x", z0=0, z1=2, edges=[-1, 0, 1, 2], velocity=(0, 0, 0), temperature=1.0,
                              height="absolute")
    h.add(snap, periodic=(True, True, True))
    assert h.below == 1 and h.above == 1
    assert h.density.tolist() == pytest.approx([0.0, 1 / 3, 0.0], abs=1e-15)


def test_the_skewness_error_of_an_exponential_sample_is_the_delta_methods():
    # The central moments of Exp(1) are the subfactorials 1, 0, 1, 2, 9, 44, 265; the delta
    # method gives n·Var(g₁) = (μ₆ − μ₃² − 6μ₂μ₄ + 9μ₂³)/μ₂³ − 3μ₃(μ₅ − 4μ₂μ₃)/μ₂⁴
    # + 9μ₃²(μ₄ − μ₂²)/(4μ₂⁵) = 216 − 216 + 72, so the error reported must be √(72/n), not the
    # Gaussian's √(6/n) (the other tests have μ₃ ≈ 0, where the μ₃ terms vanish).
    rng = np.random.default_rng(1)
    n = 100_000
    w = rng.exponential(size=n)
    snap = snapshot(rng.uniform(0, 10, size=(n, 3)), np.column_stack([w, np.zeros(n), np.zeros(n)]),
                    (10.0, 10.0, 10.0))
    h = obs.VelocityHistogram("x", z0=0, z1=10, velocity=(0, 0, 0), temperature=1.0, height="absolute")
    h.add(snap, periodic=(True, True, True))
    m = h.moments()
    assert abs(m["skewness"] - 2.0) < 4 * m["skewness_error"], m
    assert m["skewness_error"] == pytest.approx(math.sqrt(72 / n), rel=0.1)


# ------------------------------------------------------------------------------ collision rates


@pytest.fixture(scope="module")
def record_schema():
    """The schema of a real collision record, for tables of collisions written by hand."""
    sim = gr.Simulation(gr.Scene.elastic_gas(n=200, packing_fraction=0.2, seed=1))
    sim.record_collisions(0.0, 1.0)
    sim.run(time=1.0)
    return sim.collision_records()[0].schema


def collisions(schema, rows) -> pa.Table:
    """Collisions of grains 0 and 1, with the columns named in `rows` and zeros elsewhere."""
    columns = {}
    for field in schema:
        values = [dict(first=0, second=1, **row).get(field.name, 0) for row in rows]
        columns[field.name] = pa.array([bool(v) for v in values] if field.name == "protected" else values,
                                       type=field.type)
    return pa.table(columns, schema=schema)


def test_collision_rates_count_each_grain_at_its_own_height(record_schema):
    # One collision of grains at heights 0.5 and 1.4: one participation in each unit slab.
    rates = obs.CollisionRates(dz=1.0, z_max=2.0, height="absolute")
    rates.add(collisions(record_schema, [dict(z1=0.5, z2=1.4)]))
    assert rates.counts.tolist() == [[1, 1]]
    # Slabs counted from z_min = 1: heights 1.5 and 2.5 fall in [1, 2) and [2, 3).
    rates = obs.CollisionRates(dz=1.0, z_min=1.0, z_max=3.0, height="absolute")
    rates.add(collisions(record_schema, [dict(z1=1.5, z2=2.5)]))
    assert rates.counts.tolist() == [[1, 1]]
    # Above a plate at 1.0 when they collided, the same heights are 0.5 and 1.5 above it.
    rates = obs.CollisionRates(dz=1.0, z_max=2.0, height="above_plate")
    rates.add(collisions(record_schema, [dict(z1=1.5, z2=2.5, plate_height=1.0)]))
    assert rates.counts.tolist() == [[1, 1]]


def test_collision_rates_per_grain_divide_by_their_own_phase_bins_occupancy(record_schema):
    # Slab [0, 1) holds one grain at phase 0.25 and two at phase 0.75; one collision at phase
    # 0.75 of two grains in it is two participations by two grains in one cycle: a rate of 1
    # per grain per cycle at phase 0.75, and 0 at 0.25.
    slabs = obs.SlabFields(dz=1.0, z_max=1.0, phase_bins=2, height="absolute")
    box = (4.0, 4.0, 4.0)
    slabs.add(snapshot([[1, 1, 0.5]], np.zeros((1, 3)), box, phase=0.25), periodic=(True, True, False))
    slabs.add(snapshot([[1, 1, 0.5], [3, 3, 0.5]], np.zeros((2, 3)), box, phase=0.75),
              periodic=(True, True, False))
    rates = obs.CollisionRates(dz=1.0, z_max=1.0, phase_bins=2, height="absolute")
    rates.add(collisions(record_schema, [dict(z1=0.4, z2=0.6, phase=0.75)]))
    assert rates.per_grain_per_cycle(slabs, 1.0).ravel().tolist() == pytest.approx([0.0, 1.0], abs=1e-15)


# ------------------------------------------------------------------------------ pair correlation


@pytest.mark.parametrize("periodic", [(True, True, True), (False, False, False)])
def test_uniform_random_points_have_g_one(periodic):
    rng = np.random.default_rng(5)
    n, box = 4000, (16.0, 16.0, 16.0)
    snap = snapshot(rng.uniform(0, 16, size=(n, 3)), rng.normal(size=(n, 3)), box)
    pairs = obs.PairCorrelation(6.0, 0.5)
    pairs.add(snap, periodic=periodic)
    g, error = pairs.radial_distribution, pairs.radial_distribution_error
    assert np.all(np.abs(g - 1) < 4 * error), (g, error)
    # Independent velocities are uncorrelated.
    assert np.all(np.abs(pairs.parallel) < 4 * pairs.parallel_error)
    assert pairs.r_edges[-1] == 6.0 and pairs.frames == 1


def test_grains_moving_together_correlate_at_t_over_m():
    # Two grains at distance 1 along x, both with c = (1, 1, 0) about the frame's mean (a third
    # grain, out of reach, brings it to zero): c∥c∥ = 1 and ½c⊥·c⊥ = ½(2 − 1).
    positions = [[1, 1, 1], [2, 1, 1], [6, 6, 6]]
    velocities = [[1, 1, 0], [1, 1, 0], [-2, -2, 0]]
    pairs = obs.PairCorrelation(2.0, 0.5)
    pairs.add(snapshot(positions, velocities, (10, 10, 10)), periodic=(True, True, True))
    assert pairs.pairs.tolist() == [0, 0, 1, 0]
    assert pairs.parallel[2] == pytest.approx(1.0) and pairs.perpendicular[2] == pytest.approx(0.5)


# ------------------------------------------------------------------------------ shapes and tables


def test_results_are_numpy_arrays_of_the_documented_shapes(layer):
    slabs = obs.SlabFields(dz=0.5, z_max=10.0, phase_bins=4)
    grid = obs.HorizontalFields(6, 2)
    hist = obs.VelocityHistogram("x", z0=0.0, z1=10.0, edges=np.linspace(-4, 4, 17))
    pairs = obs.PairCorrelation(2.0, 0.1, slab=(0.0, 3.0))
    frame = obs.frame(layer)
    for accumulator in (slabs, grid, hist, pairs):
        accumulator.add(frame)
    assert slabs.n_z == 20 and slabs.phase_bins == 4
    for name in ("number", "volume_fraction", "temperature", "temperature_horizontal", "temperature_vertical",
                 "temperature_rotational"):
        value = getattr(slabs, name)
        assert isinstance(value, np.ndarray) and value.shape == (4, 20) and value.dtype == np.float64, name
        assert not value.flags.writeable
    assert slabs.velocity.shape == (4, 20, 3) and slabs.grain_samples.dtype == np.uint64
    assert slabs.z.shape == (20,) and slabs.z_edges.shape == (21,) and slabs.frames.shape == (4,)
    assert slabs.z[0] == 0.25 and slabs.frames.sum() == 1
    for name in ("number", "mean_height", "bottom", "top"):
        assert getattr(grid, name).shape == (2, 6), name
    assert grid.momentum.shape == (2, 6, 3) and grid.occupied.dtype == np.uint64 and grid.x.shape == (6,)
    assert hist.counts.shape == (16,) and hist.counts.dtype == np.uint64 and hist.edges.shape == (17,)
    assert hist.density.shape == (16,) and hist.w.shape == (16,)
    assert set(hist.moments()) == {"count", "mean", "mean_error", "variance", "variance_error", "skewness",
                                   "skewness_error", "excess_kurtosis", "excess_kurtosis_error"}
    for name in ("radial_distribution", "parallel", "perpendicular", "ideal_pairs", "r"):
        assert getattr(pairs, name).shape == (20,), name
    assert pairs.pairs.dtype == np.uint64


def test_tables_have_named_typed_columns(layer):
    slabs = obs.SlabFields(dz=1.0, z_max=6.0, phase_bins=2)
    grid = obs.HorizontalFields(3)
    hist = obs.VelocityHistogram("horizontal", z0=0.0, z1=6.0)
    pairs = obs.PairCorrelation(2.0, 0.25)
    for accumulator in (slabs, grid, hist, pairs):
        accumulator.add(layer)
    u64, f64 = pa.uint64(), pa.float64()
    expected = {
        slabs: (12, {"phase_lo": f64, "phase_hi": f64, "z_lo": f64, "z_hi": f64, "frames": u64,
                     "grain_samples": u64, "number": f64, "volume_fraction": f64, "ux": f64, "uy": f64, "uz": f64,
                     "temperature": f64, "temperature_horizontal": f64, "temperature_vertical": f64,
                     "temperature_rotational": f64}),
        grid: (3, {"x_lo": f64, "x_hi": f64, "y_lo": f64, "y_hi": f64, "occupied": u64, "number": f64,
                   "mean_height": f64, "bottom": f64, "top": f64, "px": f64, "py": f64, "pz": f64}),
        hist: (25, {"w_lo": f64, "w_hi": f64, "count": u64, "density": f64}),
        pairs: (8, {"r_lo": f64, "r_hi": f64, "pairs": u64, "ideal_pairs": f64, "radial_distribution": f64,
                    "radial_distribution_error": f64, "parallel": f64, "parallel_error": f64,
                    "perpendicular": f64, "perpendicular_error": f64}),
    }
    for accumulator, (rows, columns) in expected.items():
        table = accumulator.to_table()
        assert isinstance(table, pa.Table) and table.num_rows == rows, accumulator
        assert dict(zip(table.column_names, table.schema.types)) == columns, accumulator
        assert b"observable" in table.schema.metadata and b"units" in table.schema.metadata
    table = slabs.to_table()
    assert table.column("phase_lo").to_pylist() == [0.0] * 6 + [0.5] * 6
    np.testing.assert_array_equal(table.column("temperature").to_numpy(), slabs.temperature.ravel())


# ------------------------------------------------------------------------------ bad input


def test_bad_bins_and_arguments_raise_naming_the_field():
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz=0.0, z_max=1.0)
    assert_names(e, "dz", "0")
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz=-0.5, z_max=1.0)
    assert_names(e, "dz", "-0.5")
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz=0.1, z_min=2.0, z_max=1.0)
    assert_names(e, "z_max", "1")
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz=0.1, z_max=1.0, phase_bins=0)
    assert_names(e, "phase_bins", "0")
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz=0.1, z_max=1.0, height="below")
    assert_names(e, "height", "below")
    with pytest.raises(gr.SceneError) as e:
        obs.SlabFields(dz="thin", z_max=1.0)
    assert_names(e, "dz", "thin")
    with pytest.raises(gr.SceneError) as e:
        obs.HorizontalFields(0)
    assert_names(e, "nx", "0")
    with pytest.raises(gr.SceneError) as e:
        obs.HorizontalFields(4, quantile=0.7)
    assert_names(e, "quantile", "0.7")
    with pytest.raises(gr.SceneError) as e:
        obs.VelocityHistogram("w", z0=0, z1=1)
    assert_names(e, "component", "w")
    with pytest.raises(gr.SceneError) as e:
        obs.VelocityHistogram("x", z0=0, z1=1, edges=[0, 1, 0.5])
    assert_names(e, "edges[2]", "0.5")
    with pytest.raises(gr.SceneError) as e:
        obs.VelocityHistogram("x", z0=0, z1=1, temperature=-1.0)
    assert_names(e, "temperature", "-1")
    with pytest.raises(gr.SceneError) as e:
        obs.VelocityHistogram("x", z0=0, z1=1, velocity=(0, 0, 0))
    assert_names(e, "temperature", "None")
    with pytest.raises(gr.SceneError) as e:
        obs.PairCorrelation(2.0, 0.0)
    assert_names(e, "dr", "0")
    with pytest.raises(gr.SceneError) as e:
        obs.PairCorrelation(2.0, 0.1, slab=(3.0, 1.0))
    assert_names(e, "slab[1]", "1")
    with pytest.raises(gr.SceneError) as e:
        obs.PairCorrelation(2.0, 0.1, mean=(0, float("nan"), 0))
    assert_names(e, "mean[1]", "nan")


def test_bad_frames_raise_naming_the_field(layer):
    good = dict(positions=[[1, 1, 1], [3, 3, 3]], velocities=np.zeros((2, 3)), box=(10, 10, 10))
    slabs = obs.SlabFields(dz=1.0, z_max=5.0)
    with pytest.raises(gr.SceneError) as e:
        slabs.add(snapshot(**good, phase=1.2), periodic=(True, True, True))
    assert_names(e, "phase", "1.2")
    with pytest.raises(gr.SceneError) as e:
        slabs.add(snapshot(**{**good, "positions": [[1, 1, 1], [3, float("inf"), 3]]}), periodic=(True,) * 3)
    assert_names(e, "positions[1, 1]", "inf")
    with pytest.raises(gr.SceneError) as e:
        slabs.add(snapshot(**good, masses=[1.0, 0.0]), periodic=(True,) * 3)
    assert_names(e, "masses[1]", "0")
    with pytest.raises(gr.SceneError) as e:
        slabs.add(snapshot(**good))
    assert_names(e, "periodic", "None")
    with pytest.raises(gr.SceneError) as e:
        slabs.add(layer, periodic=(True, True, True))
    assert_names(e, "periodic", "True")
    with pytest.raises(gr.SceneError) as e:
        slabs.add({"positions": np.zeros((1, 3))})
    assert "velocities" in str(e.value)
    with pytest.raises(TypeError):
        slabs.add(np.zeros((2, 3)))
    assert slabs.frames.tolist() == [0]
    pairs = obs.PairCorrelation(5.5, 0.5)
    with pytest.raises(gr.SceneError) as e:
        pairs.add(snapshot(**good), periodic=(True, True, True))
    assert_names(e, "r_max", "5.5")
    hist = obs.VelocityHistogram("x", z0=8, z1=9)
    hist.add(snapshot(**good), periodic=(True, True, True))
    with pytest.raises(gr.SceneError) as e:
        hist.moments()
    assert_names(e, "slab", "[8, 9)")
    assert np.isnan(hist.to_table().column("density").to_numpy()).all()
