//! Bindings of the measuring pieces of the core: a sampled run (`granular_core::sampling`) that
//! feeds the observables at every sample without a Python call, the collision record, the
//! momentum delivered to the boundaries, and collision rates by height and drive phase
//! (`granular_core::observables::CollisionRates`).
//!
//! A sampled run goes without the GIL. It takes the GIL back at each sample and at each
//! progress step of the core (about every 2^20 events) to check for signals (Ctrl-C), to report
//! progress and to call the Python observers, if any; an exception there stops the run at that
//! instant, with the simulation consistent, and is raised once the run has stopped.
//!
//! Units: σ = 1, m = 1, g = 1; times in √(σ/g), velocities in √(gσ), momenta in m√(gσ).

use std::time::{Duration, Instant};

use granular_core::engine::CollisionRecord;
use granular_core::observables::{periodic_axes, CollisionRates, SlabFields, SlabSpec};
use granular_core::sampling::{self, Sampling, Step};
use granular_core::{Error, Simulation, Snapshot};
use numpy::{Element, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::pyclass::boolean_struct::False;
use pyo3::types::{PyBytes, PyDict, PyType};
use pyo3::PyClass;

use crate::observables::{
    array1, array2, height_from, renamed, slab_spec, Accumulate, PyFrame, PyHorizontalFields,
    PyPairCorrelation, PySlabFields, PyVelocityHistogram, SLAB_NAMES,
};
use crate::state::{self, Reduced};
use crate::{core_error, invalid, matrix, PySimulation};

/// Least wall-clock time between two progress reports at samples (progress steps always
/// report).
const REPORT_EVERY: Duration = Duration::from_millis(100);

/// An accumulator borrowed from Python for the length of a run.
trait Borrowed<'py> {
    fn accumulator(&mut self) -> &mut dyn Accumulate;
}

impl<'py, T: Accumulate + PyClass<Frozen = False>> Borrowed<'py> for PyRefMut<'py, T> {
    fn accumulator(&mut self) -> &mut dyn Accumulate {
        &mut **self
    }
}

/// An item of `observe` borrowed as a `T`, or None if it is not one.
fn take<'py, T: Accumulate + PyClass<Frozen = False>>(
    item: &Bound<'py, PyAny>,
) -> PyResult<Option<Box<dyn Borrowed<'py> + 'py>>> {
    match item.cast::<T>() {
        Ok(bound) => Ok(Some(Box::new(bound.try_borrow_mut()?))),
        Err(_) => Ok(None),
    }
}

/// A native accumulator of `observe`, borrowed, or None for anything else.
fn borrow_accumulator<'py>(
    item: &Bound<'py, PyAny>,
) -> PyResult<Option<Box<dyn Borrowed<'py> + 'py>>> {
    // An item is at most one of them, so only its own kind borrows it.
    Ok(take::<PySlabFields>(item)?
        .or(take::<PyHorizontalFields>(item)?)
        .or(take::<PyVelocityHistogram>(item)?)
        .or(take::<PyPairCorrelation>(item)?))
}

/// The schedule of samples from the keyword arguments, of which exactly one kind is given:
/// `every` and `phases` (a strobe), `interval` or `events`.
fn sampling_from(
    every: Option<u64>,
    phases: Option<Vec<f64>>,
    interval: Option<f64>,
    events: Option<u64>,
) -> PyResult<Sampling> {
    let mut given = Vec::new();
    if let Some(every) = every {
        given.push(format!("every={every}"));
    }
    if let Some(phases) = &phases {
        given.push(format!("phases={phases:?}"));
    }
    let strobe = !given.is_empty();
    if let Some(interval) = interval {
        given.push(format!("interval={interval}"));
    }
    if let Some(events) = events {
        given.push(format!("events={events}"));
    }
    match (strobe, interval, events) {
        (true, None, None) => Ok(Sampling::Strobe {
            every: every.unwrap_or(1),
            phases: phases.unwrap_or_else(|| vec![0.0]),
        }),
        (false, Some(interval), None) => Ok(Sampling::Interval { interval }),
        (false, None, Some(events)) => Ok(Sampling::Events { events }),
        _ => Err(invalid(
            "sampling",
            if given.is_empty() {
                "none".to_string()
            } else {
                given.join(", ")
            },
            "give one way of sampling: every= and/or phases= (a strobe at drive phases), \
             interval= (time) or events= (event counts)",
        )),
    }
}

/// A snapshot as the dict of numpy arrays and numbers that `Simulation.snapshot` gives.
pub(crate) fn snapshot_dict(py: Python<'_>, s: Snapshot) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", s.time)?;
    d.set_item("cycles", s.cycles)?;
    d.set_item("phase", s.phase)?;
    d.set_item("plate_height", s.plate_height)?;
    d.set_item("plate_velocity", s.plate_velocity)?;
    d.set_item("box_size", (s.box_size[0], s.box_size[1], s.box_size[2]))?;
    d.set_item("ids", array1(py, s.ids))?;
    d.set_item("species", array1(py, s.species))?;
    d.set_item("diameters", array1(py, s.diameters))?;
    d.set_item("masses", array1(py, s.masses))?;
    d.set_item("positions", matrix(py, s.positions)?)?;
    d.set_item("velocities", matrix(py, s.velocities)?)?;
    match s.angular_velocities {
        Some(w) => d.set_item("angular_velocities", matrix(py, w)?)?,
        None => d.set_item("angular_velocities", py.None())?,
    }
    Ok(d)
}

/// Runs `simulation` to absolute time `until` (√(σ/g), finite) or until its drive has turned
/// `cycles` in all (counted through scheduled changes; exactly one of the two), sampling as `every` and
/// `phases` (drive phases in [0, 1) of every `every`-th cycle), `interval` (time) or `events`
/// (event counts) say. At each sample every native accumulator in `observe` adds the state
/// then, without the GIL, and every other item (a Python callable) is called with the state
/// as a snapshot dict. `progress`, if given, is called with (time, cycles) now and then.
/// Returns the number of samples taken.
#[pyfunction]
#[pyo3(signature = (simulation, *, until=None, cycles=None, every, phases, interval, events, observe, progress))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_sampled(
    py: Python<'_>,
    mut simulation: PyRefMut<'_, PySimulation>,
    until: Option<f64>,
    cycles: Option<f64>,
    every: Option<u64>,
    phases: Option<Vec<f64>>,
    interval: Option<f64>,
    events: Option<u64>,
    observe: Vec<Bound<'_, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<u64> {
    let end = match (until, cycles) {
        (Some(t), None) => sampling::End::Time(t),
        (None, Some(c)) => sampling::End::Cycles(c),
        _ => {
            return Err(PyValueError::new_err(
                "run_sampled takes exactly one of until= or cycles=",
            ))
        }
    };
    let sampling = sampling_from(every, phases, interval, events)?;
    let mut borrowed = Vec::new();
    let mut callables = Vec::new();
    for (k, item) in observe.iter().enumerate() {
        match borrow_accumulator(item)? {
            Some(b) => borrowed.push(b),
            None if item.is_callable() => callables.push(item.clone().unbind()),
            None => {
                return Err(invalid(
                    format!("observe[{k}]"),
                    item.repr()?,
                    "must be an observable (SlabFields, HorizontalFields, VelocityHistogram, \
                     PairCorrelation) or a callable",
                ))
            }
        }
    }
    let mut accumulators: Vec<&mut dyn Accumulate> =
        borrowed.iter_mut().map(|b| b.accumulator()).collect();
    let sim: &mut Simulation = &mut simulation.inner;
    let mut failure: Option<PyErr> = None;
    let mut reported = Instant::now();
    let taken = py.detach(|| {
        sampling::run_sampled(sim, end, &sampling, |step| {
            let (s, sample) = match step {
                Step::Sample(s) => (s, true),
                Step::Progress(s) => (s, false),
            };
            let outcome = (|| -> PyResult<()> {
                let frame = if sample && (!accumulators.is_empty() || !callables.is_empty()) {
                    let frame = PyFrame::of(s).map_err(core_error)?;
                    for a in accumulators.iter_mut() {
                        a.add_frame(&frame.view())?;
                    }
                    Some(frame)
                } else {
                    None
                };
                let report = progress.is_some() && (!sample || reported.elapsed() >= REPORT_EVERY);
                Python::attach(|py| {
                    py.check_signals()?;
                    if let (true, Some(progress)) = (report, &progress) {
                        progress.call1(py, (s.time(), s.cycles()))?;
                        reported = Instant::now();
                    }
                    if let (false, Some(frame)) = (callables.is_empty(), frame) {
                        let snapshot = snapshot_dict(py, frame.into_snapshot())?;
                        for c in &callables {
                            c.call1(py, (&snapshot,))?;
                        }
                    }
                    Ok(())
                })
            })();
            outcome.map_err(|e| {
                failure = Some(e);
                Error::Interrupted { time: s.time() }
            })
        })
    });
    match (failure, taken) {
        (Some(e), _) => Err(e),
        (None, taken) => taken.map_err(core_error),
    }
}

/// Starts recording every grain–grain collision between absolute times `start` and `stop`
/// (√(σ/g)), keeping the first `limit`; replaces an earlier recording.
#[pyfunction]
pub(crate) fn record_collisions(
    mut simulation: PyRefMut<'_, PySimulation>,
    start: f64,
    stop: f64,
    limit: usize,
) -> PyResult<()> {
    simulation
        .inner
        .record_collisions(start, stop, limit)
        .map_err(|e| {
            let e = match e {
                Error::InvalidParameter {
                    field,
                    value,
                    expected,
                } => Error::InvalidParameter {
                    field,
                    value,
                    expected: expected.replace("from =", "start ="),
                },
                other => other,
            };
            renamed(e, &[("from", "start"), ("to", "stop")])
        })
}

/// A record's three-vectors and the column names of their components, in table order.
type VectorColumn = ([&'static str; 3], fn(&CollisionRecord) -> [f64; 3]);

const VECTOR_COLUMNS: [VectorColumn; 6] = [
    (["x1", "y1", "z1"], |r| r.first_position.to_array()),
    (["x2", "y2", "z2"], |r| r.second_position.to_array()),
    (["vx1", "vy1", "vz1"], |r| r.first_velocity.to_array()),
    (["vx2", "vy2", "vz2"], |r| r.second_velocity.to_array()),
    (["wx1", "wy1", "wz1"], |r| {
        r.first_angular_velocity.to_array()
    }),
    (["wx2", "wy2", "wz2"], |r| {
        r.second_angular_velocity.to_array()
    }),
];

/// The collisions recorded since the last call, as (columns, dropped, z_period): the columns
/// a dict of (m,) numpy arrays in table order (time, first, second, x1 … wz2, protected,
/// plate_height, phase); dropped the collisions of the window not kept for want of room;
/// z_period the box height when z is periodic (heights wrap), else None.
#[pyfunction]
pub(crate) fn take_collision_records<'py>(
    py: Python<'py>,
    mut simulation: PyRefMut<'py, PySimulation>,
) -> PyResult<(Bound<'py, PyDict>, u64, Option<f64>)> {
    let z_period = z_period(&simulation.inner);
    let (records, dropped) = simulation.inner.take_collision_records();
    let d = PyDict::new(py);
    let column = |f: fn(&CollisionRecord) -> f64| records.iter().map(f).collect::<Vec<_>>();
    d.set_item("time", array1(py, column(|r| r.time)))?;
    d.set_item(
        "first",
        array1(py, records.iter().map(|r| r.first).collect()),
    )?;
    d.set_item(
        "second",
        array1(py, records.iter().map(|r| r.second).collect()),
    )?;
    for (names, field) in VECTOR_COLUMNS {
        for (axis, name) in names.into_iter().enumerate() {
            let values = records.iter().map(|r| field(r)[axis]).collect();
            d.set_item(name, array1(py, values))?;
        }
    }
    d.set_item(
        "protected",
        array1(py, records.iter().map(|r| r.protected).collect()),
    )?;
    d.set_item("plate_height", array1(py, column(|r| r.plate_height)))?;
    d.set_item("phase", array1(py, column(|r| r.phase)))?;
    Ok((d, dropped, z_period))
}

/// The box height when z is periodic.
fn z_period(sim: &Simulation) -> Option<f64> {
    let container = &sim.scene().container;
    periodic_axes(container)[2].then_some(container.size[2])
}

/// A column of a collision table, or an error naming it.
fn column<'py, T: Element + Copy>(
    columns: &Bound<'py, PyDict>,
    name: &str,
    length: &mut Option<usize>,
) -> PyResult<Vec<T>> {
    let field = format!("records[{name:?}]");
    let value = columns
        .get_item(name)?
        .ok_or_else(|| invalid(&field, "missing", "a collision table has this column"))?;
    let array: PyReadonlyArray1<'py, T> = value.extract().map_err(|_| {
        invalid(
            &field,
            format!("a column of {}", value.get_type()),
            format!(
                "must be a 1-d column of {}",
                std::any::type_name::<T>()
                    .rsplit("::")
                    .next()
                    .unwrap_or("numbers")
            ),
        )
    })?;
    let n = array.len();
    match *length {
        Some(m) if m != n => {
            return Err(invalid(
                format!("{field} (length)"),
                n,
                format!("every column must have the length of the first ({m})"),
            ))
        }
        _ => *length = Some(n),
    }
    Ok(array.as_array().iter().copied().collect())
}

/// Collision records from the columns of a collision table (as `take_collision_records`
/// names them).
fn records_from(columns: &Bound<'_, PyDict>) -> PyResult<Vec<CollisionRecord>> {
    let mut n = None;
    let time: Vec<f64> = column(columns, "time", &mut n)?;
    let first: Vec<u32> = column(columns, "first", &mut n)?;
    let second: Vec<u32> = column(columns, "second", &mut n)?;
    let mut vectors = Vec::new();
    for (names, _) in VECTOR_COLUMNS {
        let [x, y, z]: [Vec<f64>; 3] = [
            column(columns, names[0], &mut n)?,
            column(columns, names[1], &mut n)?,
            column(columns, names[2], &mut n)?,
        ];
        vectors.push((x, y, z));
    }
    let protected: Vec<bool> = column(columns, "protected", &mut n)?;
    let plate_height: Vec<f64> = column(columns, "plate_height", &mut n)?;
    let phase: Vec<f64> = column(columns, "phase", &mut n)?;
    let v = |k: usize, i: usize| [vectors[k].0[i], vectors[k].1[i], vectors[k].2[i]].into();
    Ok((0..time.len())
        .map(|i| CollisionRecord {
            time: time[i],
            first: first[i],
            second: second[i],
            first_position: v(0, i),
            second_position: v(1, i),
            first_velocity: v(2, i),
            second_velocity: v(3, i),
            first_angular_velocity: v(4, i),
            second_angular_velocity: v(5, i),
            protected: protected[i],
            plate_height: plate_height[i],
            phase: phase[i],
        })
        .collect())
}

/// Momentum delivered by the grains to each boundary since t = 0, in m√(gσ) (the time
/// integral of the force on it): plate, lid, wall_x_low, wall_x_high, wall_y_low, wall_y_high
/// and cylinder, each a (3,) numpy array.
#[pyfunction]
pub(crate) fn boundary_momentum<'py>(
    py: Python<'py>,
    simulation: PyRef<'py, PySimulation>,
) -> PyResult<Bound<'py, PyDict>> {
    let b = simulation.inner.boundary_momentum();
    let d = PyDict::new(py);
    let vector = |v: [f64; 3]| array1(py, v.to_vec());
    d.set_item("plate", vector(b.plate.to_array()))?;
    d.set_item("lid", vector(b.lid.to_array()))?;
    d.set_item("wall_x_low", vector(b.walls[0][0].to_array()))?;
    d.set_item("wall_x_high", vector(b.walls[0][1].to_array()))?;
    d.set_item("wall_y_low", vector(b.walls[1][0].to_array()))?;
    d.set_item("wall_y_high", vector(b.walls[1][1].to_array()))?;
    d.set_item("cylinder", vector(b.cylinder.to_array()))?;
    Ok(d)
}

/// Grain–grain collisions counted by height and drive phase, each once for each of its two
/// grains, and divided into rates per grain per cycle by the slab fields of the same window.
#[pyclass(name = "CollisionRates", module = "granular._granular")]
pub struct PyCollisionRates {
    inner: CollisionRates,
    /// The bins' edges, as slab fields of the same spec have them.
    bins: SlabFields,
}

#[pymethods]
impl PyCollisionRates {
    #[new]
    #[pyo3(signature = (*, dz, z_min, z_max, phase_bins, height))]
    fn new(dz: f64, z_min: f64, z_max: f64, phase_bins: usize, height: &str) -> PyResult<Self> {
        let spec = SlabSpec {
            height: height_from(height)?,
            z_min,
            z_max,
            dz,
            n_phase: phase_bins,
        };
        let inner = CollisionRates::new(spec).map_err(|e| renamed(e, SLAB_NAMES))?;
        let bins = SlabFields::new(spec).map_err(|e| renamed(e, SLAB_NAMES))?;
        Ok(PyCollisionRates { inner, bins })
    }

    /// Counts the collisions a simulation recorded since they were last taken (and takes
    /// them); returns how many of its window were dropped for want of room.
    fn add_simulation(
        &mut self,
        py: Python<'_>,
        mut simulation: PyRefMut<'_, PySimulation>,
    ) -> PyResult<u64> {
        let z_period = z_period(&simulation.inner);
        let (records, dropped) = simulation.inner.take_collision_records();
        let inner = &mut self.inner;
        py.detach(|| inner.add(&records, z_period))
            .map_err(core_error)?;
        Ok(dropped)
    }

    /// Counts the collisions of a collision table's columns; `z_period` is the box height
    /// when z is periodic.
    fn add_records(
        &mut self,
        py: Python<'_>,
        columns: &Bound<'_, PyDict>,
        z_period: Option<f64>,
    ) -> PyResult<()> {
        let records = records_from(columns)?;
        let inner = &mut self.inner;
        py.detach(|| inner.add(&records, z_period))
            .map_err(core_error)
    }

    #[getter]
    fn n_z(&self) -> usize {
        self.bins.n_z()
    }

    #[getter]
    fn phase_bins(&self) -> usize {
        self.bins.n_phase()
    }

    /// Collisions added so far.
    #[getter]
    fn collisions(&self) -> u64 {
        self.inner.collisions()
    }

    /// The bins, as the constructor's arguments: dz, z_min, z_max, phase_bins, height.
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        slab_spec(py, self.inner.spec())
    }

    /// The whole state, every number exact (see `from_bytes`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state::encode(py, &self.inner)
    }

    /// The rates whose state `to_bytes` gave; a `SceneError` names what is wrong with bytes
    /// that are not one.
    #[classmethod]
    fn from_bytes(_cls: &Bound<'_, PyType>, data: &[u8]) -> PyResult<Self> {
        let inner = state::decode("CollisionRates", data, |a: &CollisionRates| {
            CollisionRates::new(*a.spec())
        })?;
        let bins = SlabFields::new(*inner.spec()).map_err(|e| renamed(e, SLAB_NAMES))?;
        Ok(PyCollisionRates { inner, bins })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        state::reduce(slf.as_any(), &slf.borrow().inner)
    }

    /// Grain participations per bin, (phase_bins, n_z) uint64.
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let shape = (self.bins.n_phase(), self.bins.n_z());
        array2(py, shape, self.inner.counts().concat())
    }

    /// The bins' edges: z_lo, z_hi (n_z,) and phase_lo, phase_hi (phase_bins,).
    fn edges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n_z = self.bins.n_z();
        let bins = self.bins.bins();
        let d = PyDict::new(py);
        let first = &bins[..n_z];
        d.set_item("z_lo", array1(py, first.iter().map(|b| b.z_lo).collect()))?;
        d.set_item("z_hi", array1(py, first.iter().map(|b| b.z_hi).collect()))?;
        let per_phase: Vec<_> = bins.iter().step_by(n_z).collect();
        d.set_item(
            "phase_lo",
            array1(py, per_phase.iter().map(|b| b.phase_lo).collect()),
        )?;
        d.set_item(
            "phase_hi",
            array1(py, per_phase.iter().map(|b| b.phase_hi).collect()),
        )?;
        Ok(d)
    }

    /// Collisions per grain per cycle, (phase_bins, n_z), over a window of `cycles` drive
    /// cycles (units of time without a plate) whose slab fields, binned alike, are `fields`.
    fn per_grain_per_cycle<'py>(
        &self,
        py: Python<'py>,
        fields: PyRef<'py, PySlabFields>,
        cycles: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let rates = self
            .inner
            .per_grain_per_cycle(&fields.inner, cycles)
            .map_err(|e| renamed(e, &[("fields", "slab_fields"), ("n_phase", "phase_bins")]))?;
        let shape = (self.bins.n_phase(), self.bins.n_z());
        array2(py, shape, rates.concat())
    }
}
