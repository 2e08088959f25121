//! Bindings of `granular_core::observables`: a native `Frame` (one configuration, copied out of
//! a live simulation or a snapshot's arrays) and the four accumulators that read frames,
//! `SlabFields`, `HorizontalFields`, `VelocityHistogram` and `PairCorrelation`.
//!
//! The accumulators compute in the core, without the GIL; their read-outs come back as dicts
//! of numpy arrays, shaped by bin. A sampled run (`crate::measure`) feeds them through
//! [`Accumulate`], without a Python call per sample. Each goes to and from bytes whole
//! (`to_bytes`, `from_bytes`, pickling; see `crate::state`), so that running averages travel
//! with checkpoints and copies exactly. A core error names the field as the core
//! spells it, and the few core names that the Python arguments spell otherwise are translated
//! before it is raised.
//!
//! Units: σ = 1, m = 1, g = 1; velocities in √(gσ), temperatures in m g σ.

use granular_core::observables::{
    inertia_factors, periodic_axes, Frame, GridCell, GridSpec, Height, HorizontalFields,
    MeanVelocity, Moments, PairBin, PairCorrelation, PairSpec, Reference, SlabBin, SlabFields,
    SlabSpec, VelocityHistogram, VelocityHistogramSpec,
};
use granular_core::{Error, Snapshot};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{Element, IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyType};

use crate::state::{self, Reduced};
use crate::{core_error, invalid, PyScene, PySimulation};

/// A core error with its field renamed where the Python argument is spelled otherwise.
pub(crate) fn renamed(e: Error, names: &[(&str, &str)]) -> PyErr {
    let e = match e {
        Error::InvalidParameter {
            field,
            value,
            expected,
        } => Error::InvalidParameter {
            field: names
                .iter()
                .find(|(core, _)| *core == field)
                .map_or(field, |(_, python)| python.to_string()),
            value,
            expected,
        },
        other => other,
    };
    core_error(e)
}

/// A read-out: its name and the number it takes from one bin.
type Field<T> = (&'static str, fn(&T) -> f64);

/// The height scale from its Python name.
pub(crate) fn height_from(name: &str) -> PyResult<Height> {
    match name {
        "above_plate" => Ok(Height::AbovePlate),
        "absolute" => Ok(Height::Absolute),
        other => Err(invalid(
            "height",
            format!("{other:?}"),
            "must be \"above_plate\" (z minus the plate's height) or \"absolute\" (z as stored)",
        )),
    }
}

/// The Python name of a height scale.
pub(crate) fn height_name(height: Height) -> &'static str {
    match height {
        Height::AbovePlate => "above_plate",
        Height::Absolute => "absolute",
    }
}

/// The bins of slab fields (or of collision rates) as the Python arguments spell them.
pub(crate) fn slab_spec<'py>(py: Python<'py>, spec: &SlabSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dz", spec.dz)?;
    d.set_item("z_min", spec.z_min)?;
    d.set_item("z_max", spec.z_max)?;
    d.set_item("phase_bins", spec.n_phase)?;
    d.set_item("height", height_name(spec.height))?;
    Ok(d)
}

/// The rows of an (n, 3) float64 array, flattened row by row, or an error naming `field`.
fn flat_rows(field: &str, array: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<f64>> {
    let shape = array.shape();
    if shape[1] != 3 {
        return Err(invalid(
            field,
            format!("array of shape ({}, {})", shape[0], shape[1]),
            "must have shape (n, 3)",
        ));
    }
    Ok(array.as_array().iter().copied().collect())
}

fn vector<T: Element + Copy>(array: &PyReadonlyArray1<'_, T>) -> Vec<T> {
    array.as_array().iter().copied().collect()
}

pub(crate) fn array1<'py, T: Element>(py: Python<'py>, values: Vec<T>) -> Bound<'py, PyAny> {
    Array1::from_vec(values).into_pyarray(py).into_any()
}

pub(crate) fn array2<'py, T: Element>(
    py: Python<'py>,
    shape: (usize, usize),
    values: Vec<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let array = Array2::from_shape_vec(shape, values)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py).into_any())
}

fn array3<'py>(
    py: Python<'py>,
    shape: (usize, usize, usize),
    values: Vec<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let array = Array3::from_shape_vec(shape, values)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py).into_any())
}

/// One configuration, owned: a snapshot, which axes wrap, and the grains' inertia factors
/// (None: uniform spheres).
#[pyclass(name = "Frame", module = "granular._granular", frozen)]
pub struct PyFrame {
    snapshot: Snapshot,
    periodic: [bool; 3],
    inertia_factors: Option<Vec<f64>>,
}

impl PyFrame {
    /// The state of a simulation now, with the periodic axes and inertia factors of its scene.
    pub(crate) fn of(sim: &granular_core::Simulation) -> Result<Self, Error> {
        let snapshot = Snapshot::of(sim);
        let k = inertia_factors(sim.scene(), &snapshot)?;
        Ok(PyFrame {
            periodic: periodic_axes(&sim.scene().container),
            inertia_factors: Some(k),
            snapshot,
        })
    }

    pub(crate) fn view(&self) -> Frame<'_> {
        Frame {
            inertia_factors: self.inertia_factors.as_deref(),
            ..Frame::of(&self.snapshot, self.periodic)
        }
    }

    /// The snapshot the frame was copied from.
    pub(crate) fn into_snapshot(self) -> Snapshot {
        self.snapshot
    }
}

/// An accumulator of frames, as `add` and the sampled run feed it (without the GIL).
pub(crate) trait Accumulate: Send {
    fn add_frame(&mut self, frame: &Frame<'_>) -> PyResult<()>;
}

#[pymethods]
impl PyFrame {
    /// The state of a simulation now, with the periodic axes and inertia factors of its scene.
    #[staticmethod]
    fn of_simulation(simulation: PyRef<'_, PySimulation>) -> PyResult<Self> {
        PyFrame::of(&simulation.inner).map_err(core_error)
    }

    /// A snapshot's arrays (positions etc. (n, 3) in σ and √(gσ)). The periodic axes are
    /// `periodic` when given, else those of `scene`; the inertia factors are those of `scene`,
    /// or K = 2/5 (uniform spheres) without one.
    #[staticmethod]
    #[pyo3(signature = (*, time, cycles, phase, plate_height, plate_velocity, box_size, ids,
                        species, diameters, masses, positions, velocities, angular_velocities,
                        scene, periodic))]
    #[allow(clippy::too_many_arguments)]
    fn of_snapshot(
        time: f64,
        cycles: Option<f64>,
        phase: f64,
        plate_height: f64,
        plate_velocity: f64,
        box_size: (f64, f64, f64),
        ids: PyReadonlyArray1<'_, u32>,
        species: PyReadonlyArray1<'_, u32>,
        diameters: PyReadonlyArray1<'_, f64>,
        masses: PyReadonlyArray1<'_, f64>,
        positions: PyReadonlyArray2<'_, f64>,
        velocities: PyReadonlyArray2<'_, f64>,
        angular_velocities: Option<PyReadonlyArray2<'_, f64>>,
        scene: Option<PyRef<'_, PyScene>>,
        periodic: Option<(bool, bool, bool)>,
    ) -> PyResult<Self> {
        let snapshot = Snapshot {
            time,
            cycles,
            phase,
            plate_height,
            plate_velocity,
            box_size: [box_size.0, box_size.1, box_size.2],
            ids: vector(&ids),
            species: vector(&species),
            diameters: vector(&diameters),
            masses: vector(&masses),
            positions: flat_rows("positions", &positions)?,
            velocities: flat_rows("velocities", &velocities)?,
            angular_velocities: angular_velocities
                .map(|w| flat_rows("angular_velocities", &w))
                .transpose()?,
        };
        let periodic = match (periodic, &scene) {
            (Some((x, y, z)), _) => [x, y, z],
            (None, Some(scene)) => periodic_axes(&scene.inner.container),
            (None, None) => {
                return Err(invalid(
                    "periodic",
                    "None",
                    "a snapshot without its scene needs periodic=(x, y, z), whether each axis \
                     wraps",
                ))
            }
        };
        let inertia_factors = scene
            .map(|scene| inertia_factors(&scene.inner, &snapshot))
            .transpose()
            .map_err(core_error)?;
        Ok(PyFrame {
            snapshot,
            periodic,
            inertia_factors,
        })
    }

    /// Whether x, y, z wrap.
    #[getter]
    fn periodic(&self) -> (bool, bool, bool) {
        let [x, y, z] = self.periodic;
        (x, y, z)
    }

    #[getter]
    fn n(&self) -> usize {
        self.snapshot.n()
    }
}

/// Fields by height and drive phase: ν, mean velocity and temperatures in slabs.
#[pyclass(name = "SlabFields", module = "granular._granular")]
pub struct PySlabFields {
    pub(crate) inner: SlabFields,
}

/// Python spells the core's `n_phase` as `phase_bins`.
pub(crate) const SLAB_NAMES: &[(&str, &str)] = &[("n_phase", "phase_bins")];

impl Accumulate for PySlabFields {
    fn add_frame(&mut self, frame: &Frame<'_>) -> PyResult<()> {
        self.inner.add(frame).map_err(|e| renamed(e, SLAB_NAMES))
    }
}

#[pymethods]
impl PySlabFields {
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
        SlabFields::new(spec)
            .map(|inner| PySlabFields { inner })
            .map_err(|e| renamed(e, SLAB_NAMES))
    }

    /// Adds a frame to the phase bin of its drive phase, without the GIL.
    fn add(&mut self, py: Python<'_>, frame: &PyFrame) -> PyResult<()> {
        py.detach(|| self.add_frame(&frame.view()))
    }

    #[getter]
    fn n_z(&self) -> usize {
        self.inner.n_z()
    }

    #[getter]
    fn phase_bins(&self) -> usize {
        self.inner.n_phase()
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

    /// The accumulator whose state `to_bytes` gave; a `SceneError` names what is wrong with
    /// bytes that are not one.
    #[classmethod]
    fn from_bytes(_cls: &Bound<'_, PyType>, data: &[u8]) -> PyResult<Self> {
        state::decode("SlabFields", data, |a: &SlabFields| {
            SlabFields::new(*a.spec())
        })
        .map(|inner| PySlabFields { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        state::reduce(slf.as_any(), &slf.borrow().inner)
    }

    /// Every bin's averages as arrays: z_lo, z_hi (n_z,); phase_lo, phase_hi, frames
    /// (phase_bins,); grain_samples, number, volume_fraction and the temperatures
    /// (phase_bins, n_z); velocity (phase_bins, n_z, 3).
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n_z, n_phase) = (self.inner.n_z(), self.inner.n_phase());
        let bins = self.inner.bins();
        let shape = (n_phase, n_z);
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
        d.set_item(
            "frames",
            array1(py, per_phase.iter().map(|b| b.samples).collect()),
        )?;
        d.set_item(
            "grain_samples",
            array2(py, shape, bins.iter().map(|b| b.grain_samples).collect())?,
        )?;
        let fields: [Field<SlabBin>; 6] = [
            ("number", |b| b.number),
            ("volume_fraction", |b| b.volume_fraction),
            ("temperature", |b| b.temperature),
            ("temperature_horizontal", |b| b.temperature_horizontal),
            ("temperature_vertical", |b| b.temperature_vertical),
            ("temperature_rotational", |b| b.temperature_rotational),
        ];
        for (name, field) in fields {
            d.set_item(name, array2(py, shape, bins.iter().map(field).collect())?)?;
        }
        d.set_item(
            "velocity",
            array3(
                py,
                (n_phase, n_z, 3),
                bins.iter().flat_map(|b| b.velocity).collect(),
            )?,
        )?;
        Ok(d)
    }
}

/// Fields on a horizontal grid: grains per cell, mean height, bottom and top, momentum.
#[pyclass(name = "HorizontalFields", module = "granular._granular")]
pub struct PyHorizontalFields {
    inner: HorizontalFields,
}

impl Accumulate for PyHorizontalFields {
    fn add_frame(&mut self, frame: &Frame<'_>) -> PyResult<()> {
        self.inner.add(frame).map_err(core_error)
    }
}

#[pymethods]
impl PyHorizontalFields {
    #[new]
    #[pyo3(signature = (*, nx, ny, quantile, height))]
    fn new(nx: usize, ny: usize, quantile: f64, height: &str) -> PyResult<Self> {
        let spec = GridSpec {
            height: height_from(height)?,
            nx,
            ny,
            quantile,
        };
        HorizontalFields::new(spec)
            .map(|inner| PyHorizontalFields { inner })
            .map_err(core_error)
    }

    /// Adds a frame, without the GIL.
    fn add(&mut self, py: Python<'_>, frame: &PyFrame) -> PyResult<()> {
        py.detach(|| self.add_frame(&frame.view()))
    }

    #[getter]
    fn frames(&self) -> u64 {
        self.inner.frames()
    }

    /// The grid, as the constructor's arguments: nx, ny, quantile, height.
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let spec = self.inner.spec();
        let d = PyDict::new(py);
        d.set_item("nx", spec.nx)?;
        d.set_item("ny", spec.ny)?;
        d.set_item("quantile", spec.quantile)?;
        d.set_item("height", height_name(spec.height))?;
        Ok(d)
    }

    /// The whole state, every number exact (see `from_bytes`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state::encode(py, &self.inner)
    }

    /// The accumulator whose state `to_bytes` gave; a `SceneError` names what is wrong with
    /// bytes that are not one.
    #[classmethod]
    fn from_bytes(_cls: &Bound<'_, PyType>, data: &[u8]) -> PyResult<Self> {
        state::decode("HorizontalFields", data, |a: &HorizontalFields| {
            HorizontalFields::new(*a.spec())
        })
        .map(|inner| PyHorizontalFields { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        state::reduce(slf.as_any(), &slf.borrow().inner)
    }

    /// Every cell's averages as arrays, y by rows and x by columns: x_lo, x_hi (nx,); y_lo,
    /// y_hi (ny,); occupied, number, mean_height, bottom, top (ny, nx); momentum (ny, nx, 3).
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (nx, ny) = (self.inner.spec().nx, self.inner.spec().ny);
        let cells = self.inner.cells();
        let shape = (ny, nx);
        let d = PyDict::new(py);
        let row = &cells[..nx];
        d.set_item("x_lo", array1(py, row.iter().map(|c| c.x_lo).collect()))?;
        d.set_item("x_hi", array1(py, row.iter().map(|c| c.x_hi).collect()))?;
        let column: Vec<_> = cells.iter().step_by(nx).collect();
        d.set_item("y_lo", array1(py, column.iter().map(|c| c.y_lo).collect()))?;
        d.set_item("y_hi", array1(py, column.iter().map(|c| c.y_hi).collect()))?;
        d.set_item(
            "occupied",
            array2(py, shape, cells.iter().map(|c| c.occupied).collect())?,
        )?;
        let fields: [Field<GridCell>; 4] = [
            ("number", |c| c.number),
            ("mean_height", |c| c.mean_height),
            ("bottom", |c| c.bottom),
            ("top", |c| c.top),
        ];
        for (name, field) in fields {
            d.set_item(name, array2(py, shape, cells.iter().map(field).collect())?)?;
        }
        d.set_item(
            "momentum",
            array3(
                py,
                (ny, nx, 3),
                cells.iter().flat_map(|c| c.momentum).collect(),
            )?,
        )?;
        Ok(d)
    }
}

/// Histogram of one velocity component in a slab, scaled by the temperature, and its moments.
#[pyclass(name = "VelocityHistogram", module = "granular._granular")]
pub struct PyVelocityHistogram {
    inner: VelocityHistogram,
}

impl Accumulate for PyVelocityHistogram {
    fn add_frame(&mut self, frame: &Frame<'_>) -> PyResult<()> {
        self.inner.add(frame).map_err(core_error)
    }
}

#[pymethods]
impl PyVelocityHistogram {
    /// Without `temperature` the reference is the slab's own mean velocity and component
    /// temperature in each frame; with it, the fixed `velocity` (default zero) and T_comp.
    #[new]
    #[pyo3(signature = (*, component, z0, z1, edges, height, velocity, temperature))]
    fn new(
        component: &str,
        z0: f64,
        z1: f64,
        edges: Vec<f64>,
        height: &str,
        velocity: Option<(f64, f64, f64)>,
        temperature: Option<f64>,
    ) -> PyResult<Self> {
        let reference = match (velocity, temperature) {
            (None, None) => Reference::Slab,
            (velocity, Some(temperature)) => {
                let (x, y, z) = velocity.unwrap_or((0.0, 0.0, 0.0));
                Reference::Fixed {
                    velocity: [x, y, z],
                    temperature,
                }
            }
            (Some(_), None) => {
                return Err(invalid(
                    "temperature",
                    "None",
                    "a fixed reference velocity needs its component temperature T_comp (in \
                     m g σ)",
                ))
            }
        };
        let spec = VelocityHistogramSpec {
            component: component.parse().map_err(core_error)?,
            height: height_from(height)?,
            z0,
            z1,
            edges,
            reference,
        };
        VelocityHistogram::new(spec)
            .map(|inner| PyVelocityHistogram { inner })
            .map_err(core_error)
    }

    /// Adds the grains of a frame whose centre lies in the slab, without the GIL.
    fn add(&mut self, py: Python<'_>, frame: &PyFrame) -> PyResult<()> {
        py.detach(|| self.add_frame(&frame.view()))
    }

    /// "x", "y", "z" or "horizontal".
    #[getter]
    fn component(&self) -> &'static str {
        self.inner.spec().component.name()
    }

    /// The slab and reference, as the constructor's arguments: component, z0, z1, height,
    /// velocity and temperature (both None for each frame's own reference; the velocity
    /// [0, 0, 0] when only a temperature was given). The edges are `edges`.
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let spec = self.inner.spec();
        let d = PyDict::new(py);
        d.set_item("component", spec.component.name())?;
        d.set_item("z0", spec.z0)?;
        d.set_item("z1", spec.z1)?;
        d.set_item("height", height_name(spec.height))?;
        match spec.reference {
            Reference::Slab => {
                d.set_item("velocity", py.None())?;
                d.set_item("temperature", py.None())?;
            }
            Reference::Fixed {
                velocity,
                temperature,
            } => {
                d.set_item("velocity", velocity.to_vec())?;
                d.set_item("temperature", temperature)?;
            }
        }
        Ok(d)
    }

    /// The whole state, every number exact (see `from_bytes`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state::encode(py, &self.inner)
    }

    /// The accumulator whose state `to_bytes` gave; a `SceneError` names what is wrong with
    /// bytes that are not one.
    #[classmethod]
    fn from_bytes(_cls: &Bound<'_, PyType>, data: &[u8]) -> PyResult<Self> {
        state::decode("VelocityHistogram", data, |a: &VelocityHistogram| {
            VelocityHistogram::new(a.spec().clone())
        })
        .map(|inner| PyVelocityHistogram { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        state::reduce(slf.as_any(), &slf.borrow().inner)
    }

    /// Bin edges of the scaled velocity w, (n_bins + 1,).
    #[getter]
    fn edges<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.inner.edges().to_vec())
    }

    /// Samples per bin, (n_bins,) uint64.
    #[getter]
    fn counts<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        array1(py, self.inner.counts().to_vec())
    }

    #[getter]
    fn below(&self) -> u64 {
        self.inner.below()
    }

    #[getter]
    fn above(&self) -> u64 {
        self.inner.above()
    }

    #[getter]
    fn total(&self) -> u64 {
        self.inner.total()
    }

    #[getter]
    fn frames(&self) -> u64 {
        self.inner.frames()
    }

    #[getter]
    fn skipped(&self) -> u64 {
        self.inner.skipped()
    }

    /// Probability density per bin, normalised over every sample; an error before any.
    fn density<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(array1(py, self.inner.density().map_err(core_error)?))
    }

    /// Moments of every sample with their standard errors, as a dict; an error before any.
    fn moments<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Moments {
            count,
            mean,
            mean_error,
            variance,
            variance_error,
            skewness,
            skewness_error,
            excess_kurtosis,
            excess_kurtosis_error,
        } = self.inner.moments().map_err(core_error)?;
        let d = PyDict::new(py);
        d.set_item("count", count)?;
        d.set_item("mean", mean)?;
        d.set_item("mean_error", mean_error)?;
        d.set_item("variance", variance)?;
        d.set_item("variance_error", variance_error)?;
        d.set_item("skewness", skewness)?;
        d.set_item("skewness_error", skewness_error)?;
        d.set_item("excess_kurtosis", excess_kurtosis)?;
        d.set_item("excess_kurtosis_error", excess_kurtosis_error)?;
        Ok(d)
    }
}

/// g(r) and the velocity correlations of pairs along and across their line of centres.
#[pyclass(name = "PairCorrelation", module = "granular._granular")]
pub struct PyPairCorrelation {
    inner: PairCorrelation,
}

impl Accumulate for PyPairCorrelation {
    fn add_frame(&mut self, frame: &Frame<'_>) -> PyResult<()> {
        self.inner.add(frame).map_err(core_error)
    }
}

#[pymethods]
impl PyPairCorrelation {
    /// Without `mean`, fluctuations are measured from the sampled grains' mean velocity in
    /// each frame; `slab` (z0, z1) samples only the grains whose centre height is in it.
    #[new]
    #[pyo3(signature = (*, r_max, dr, slab, height, mean))]
    fn new(
        r_max: f64,
        dr: f64,
        slab: Option<(f64, f64)>,
        height: &str,
        mean: Option<(f64, f64, f64)>,
    ) -> PyResult<Self> {
        let spec = PairSpec {
            r_max,
            dr,
            height: height_from(height)?,
            slab: slab.map(|(z0, z1)| [z0, z1]),
            mean: mean.map_or(MeanVelocity::Frame, |(x, y, z)| {
                MeanVelocity::Fixed([x, y, z])
            }),
        };
        PairCorrelation::new(spec)
            .map(|inner| PyPairCorrelation { inner })
            .map_err(core_error)
    }

    /// Adds the pairs of a frame, without the GIL.
    fn add(&mut self, py: Python<'_>, frame: &PyFrame) -> PyResult<()> {
        py.detach(|| self.add_frame(&frame.view()))
    }

    #[getter]
    fn frames(&self) -> u64 {
        self.inner.frames()
    }

    /// The bins and sample, as the constructor's arguments: r_max, dr, slab ([z0, z1] or
    /// None), height, mean ([ux, uy, uz] or None for each frame's own mean).
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let spec = self.inner.spec();
        let d = PyDict::new(py);
        d.set_item("r_max", spec.r_max)?;
        d.set_item("dr", spec.dr)?;
        d.set_item("slab", spec.slab.map(|s| s.to_vec()))?;
        d.set_item("height", height_name(spec.height))?;
        let mean = match spec.mean {
            MeanVelocity::Frame => None,
            MeanVelocity::Fixed(u) => Some(u.to_vec()),
        };
        d.set_item("mean", mean)?;
        Ok(d)
    }

    /// The whole state, every number exact (see `from_bytes`).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        state::encode(py, &self.inner)
    }

    /// The accumulator whose state `to_bytes` gave; a `SceneError` names what is wrong with
    /// bytes that are not one.
    #[classmethod]
    fn from_bytes(_cls: &Bound<'_, PyType>, data: &[u8]) -> PyResult<Self> {
        state::decode("PairCorrelation", data, |a: &PairCorrelation| {
            PairCorrelation::new(*a.spec())
        })
        .map(|inner| PyPairCorrelation { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        state::reduce(slf.as_any(), &slf.borrow().inner)
    }

    /// Every distance bin's statistics as (n_bins,) arrays: r_lo, r_hi, pairs (uint64),
    /// ideal_pairs, radial_distribution, parallel, perpendicular and their errors.
    fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let bins = self.inner.bins();
        let d = PyDict::new(py);
        d.set_item("pairs", array1(py, bins.iter().map(|b| b.pairs).collect()))?;
        let fields: [Field<PairBin>; 9] = [
            ("r_lo", |b| b.r_lo),
            ("r_hi", |b| b.r_hi),
            ("ideal_pairs", |b| b.ideal_pairs),
            ("radial_distribution", |b| b.radial_distribution),
            ("radial_distribution_error", |b| b.radial_distribution_error),
            ("parallel", |b| b.parallel),
            ("parallel_error", |b| b.parallel_error),
            ("perpendicular", |b| b.perpendicular),
            ("perpendicular_error", |b| b.perpendicular_error),
        ];
        for (name, field) in fields {
            d.set_item(name, array1(py, bins.iter().map(field).collect()))?;
        }
        Ok(d)
    }
}
