//! Python bindings of granular-core: the native module `granular._granular`.
//!
//! These bindings translate between Python and the engine; they compute nothing. Every
//! rejection of user input comes from the core as a `granular_core::Error` and reaches Python
//! as `SceneError` (a `ValueError`) carrying the core's message, which names the field and the
//! value; a run that cannot go on (`Error::Stalled`) raises `RunError` (a `RuntimeError`).
//! Nothing here panics on user input.
//!
//! Units: grain diameter σ = 1, mass m = 1, gravity g = 1; time in √(σ/g).

use granular_core::presets::{self, VibratedLayer};
use granular_core::{Counters, Diagnostics, Material, Progress, RestitutionLaw, Vertical};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    granular._granular,
    SceneError,
    PyValueError,
    "A scene or run parameter outside its domain, or an initial configuration that cannot be \
     simulated (overlapping grains, a grain outside the container). The message names the \
     parameter and the value."
);

create_exception!(
    granular._granular,
    RunError,
    PyRuntimeError,
    "A run that cannot go on (grains jammed so that events repeat without time advancing). \
     The simulation is left consistent at the instant it stopped."
);

/// The Python exception for a core error, with the core's message.
fn core_error(e: granular_core::Error) -> PyErr {
    match e {
        granular_core::Error::Stalled { .. } => RunError::new_err(e.to_string()),
        _ => SceneError::new_err(e.to_string()),
    }
}

/// Rows of an (n, 3) float64 array, or a `SceneError` naming `field`.
fn rows(field: &str, array: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    let shape = array.shape();
    let (rows, columns) = (shape[0], shape[1]);
    if columns != 3 {
        return Err(SceneError::new_err(format!(
            "invalid {field} = array of shape ({rows}, {columns}): must have shape (n, 3)"
        )));
    }
    if field == "positions" && rows == 0 {
        return Err(SceneError::new_err(format!(
            "invalid {field} = array of shape ({rows}, {columns}): must hold at least one grain"
        )));
    }
    let a = array.as_array();
    Ok(a.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

/// (n, 3) float64 numpy array from a row-major flat vector.
fn matrix<'py>(py: Python<'py>, flat: Vec<f64>) -> PyResult<Bound<'py, PyAny>> {
    let n = flat.len() / 3;
    let array = Array2::from_shape_vec((n, 3), flat)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py).into_any())
}

fn material_dict<'py>(py: Python<'py>, m: &Material) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("restitution", m.restitution)?;
    match m.law {
        RestitutionLaw::Constant => {
            d.set_item("law", "constant")?;
            d.set_item("crossover_velocity", py.None())?;
        }
        RestitutionLaw::VelocityDependent { crossover_velocity } => {
            d.set_item("law", "velocity_dependent")?;
            d.set_item("crossover_velocity", crossover_velocity)?;
        }
    }
    d.set_item("friction", m.friction)?;
    d.set_item("beta0", m.beta0)?;
    d.set_item("smooth", m.is_smooth())?;
    Ok(d)
}

/// A validated scene: container, gravity, drive, species, materials, collapse protection,
/// seed and initial grains. Immutable; builders return new scenes.
#[pyclass(
    name = "Scene",
    module = "granular._granular",
    frozen,
    eq,
    skip_from_py_object
)]
#[derive(Clone, PartialEq)]
pub struct PyScene {
    inner: granular_core::Scene,
}

#[pymethods]
impl PyScene {
    /// Elastic smooth hard spheres in a periodic cube, no gravity, temperature 1, zero
    /// momentum, started on an fcc lattice.
    #[staticmethod]
    fn elastic_gas(n: usize, packing_fraction: f64, seed: u64) -> PyResult<Self> {
        presets::elastic_gas(n, packing_fraction, seed)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    /// A layer of `depth`·lx·ly grains on a plate shaken at Γ and f* = f·√(depth), both
    /// horizontal axes periodic.
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    fn vibrated_layer(
        lx: f64,
        ly: f64,
        depth: f64,
        gamma: f64,
        f_star: f64,
        restitution: f64,
        friction: f64,
        beta0: f64,
        seed: u64,
    ) -> PyResult<Self> {
        let p = VibratedLayer {
            lx,
            ly,
            depth,
            gamma,
            f_star,
            restitution,
            friction,
            beta0,
            seed,
        };
        presets::vibrated_layer(&p)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    /// The same scene with grains placed by hand: positions and (optionally) velocities as
    /// (n, 3) float64 arrays, in σ and √(gσ).
    #[pyo3(signature = (positions, velocities=None))]
    fn with_grains(
        &self,
        positions: PyReadonlyArray2<'_, f64>,
        velocities: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<Self> {
        let p = rows("positions", &positions)?;
        let v = velocities.map(|v| rows("velocities", &v)).transpose()?;
        self.inner
            .clone()
            .with_grains(p, v)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    fn to_toml(&self) -> PyResult<String> {
        self.inner.to_toml().map_err(core_error)
    }

    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        granular_core::Scene::from_toml(text)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    fn to_json(&self) -> PyResult<String> {
        self.inner.to_json().map_err(core_error)
    }

    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        granular_core::Scene::from_json(text)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    /// Container lengths (Lx, Ly, Lz) in σ; with a plate Lz is the neighbour grid's height.
    #[getter]
    fn box_size(&self) -> (f64, f64, f64) {
        let s = self.inner.container.size;
        (s[0], s[1], s[2])
    }

    /// Whether x, y, z are periodic.
    #[getter]
    fn periodic(&self) -> (bool, bool, bool) {
        let c = &self.inner.container;
        use granular_core::Side;
        (
            c.x == Side::Periodic,
            c.y == Side::Periodic,
            c.z == Vertical::Periodic,
        )
    }

    #[getter]
    fn has_plate(&self) -> bool {
        self.inner.has_plate()
    }

    /// Height of the lid above the plate's mean position, in σ (None without a lid).
    #[getter]
    fn lid(&self) -> Option<f64> {
        match self.inner.container.z {
            Vertical::Plate { lid } => lid,
            Vertical::Periodic => None,
        }
    }

    #[getter]
    fn is_rough(&self) -> bool {
        self.inner.is_rough()
    }

    /// Gravitational acceleration along −z, in g.
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.gravity
    }

    /// Plate amplitude A in σ (None without a drive).
    #[getter]
    fn amplitude(&self) -> Option<f64> {
        self.inner.drive.map(|d| d.amplitude)
    }

    /// Plate frequency f in 1/√(σ/g) (None without a drive).
    #[getter]
    fn frequency(&self) -> Option<f64> {
        self.inner.drive.map(|d| d.frequency)
    }

    /// Γ = A(2πf)²/g (None without a drive).
    #[getter]
    fn gamma(&self) -> Option<f64> {
        let g = self.inner.gravity;
        self.inner.drive.map(|d| d.gamma(g))
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Collapse protection t_c in √(σ/g).
    #[getter]
    fn contact_time(&self) -> f64 {
        self.inner.collapse.contact_time
    }

    #[getter]
    fn max_diameter(&self) -> f64 {
        self.inner.max_diameter()
    }

    /// Species as dicts of diameter (σ), mass (m) and inertia_factor K = 4I/(mσ²).
    #[getter]
    fn species<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .species
            .iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("diameter", s.diameter)?;
                d.set_item("mass", s.mass)?;
                d.set_item("inertia_factor", s.inertia_factor)?;
                Ok(d)
            })
            .collect()
    }

    #[getter]
    fn grain_grain<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        material_dict(py, &self.inner.grain_grain)
    }

    #[getter]
    fn grain_wall<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        material_dict(py, &self.inner.grain_wall)
    }

    /// Initial positions, (n, 3) float64, in σ.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(
            py,
            self.inner
                .grains
                .positions
                .iter()
                .flatten()
                .copied()
                .collect(),
        )
    }

    /// Initial velocities, (n, 3) float64, in √(gσ).
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(
            py,
            self.inner
                .grains
                .velocities
                .iter()
                .flatten()
                .copied()
                .collect(),
        )
    }

    /// Species index of each grain, (n,) uint32.
    fn grain_species<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        Array1::from_vec(self.inner.grains.species.clone())
            .into_pyarray(py)
            .into_any()
    }

    fn __repr__(&self) -> String {
        let s = self.inner.container.size;
        format!(
            "<granular._granular.Scene n={} box=({}, {}, {})>",
            self.inner.n(),
            s[0],
            s[1],
            s[2]
        )
    }
}

/// A running simulation. `advance` releases the GIL while the engine runs.
#[pyclass(name = "Simulation", module = "granular._granular")]
pub struct PySimulation {
    inner: granular_core::Simulation,
}

#[pymethods]
impl PySimulation {
    #[new]
    fn new(scene: &PyScene) -> PyResult<Self> {
        // An empty scene passes the core's checks but has nothing to simulate.
        if scene.inner.n() == 0 {
            return Err(SceneError::new_err(
                "invalid grains = 0 grains: a simulation needs at least one grain",
            ));
        }
        granular_core::Simulation::new(scene.inner.clone())
            .map(|inner| PySimulation { inner })
            .map_err(core_error)
    }

    /// Processes events up to absolute time `until` (√(σ/g), may be inf), at most
    /// `max_events` of them, without the GIL. Returns True when `until` was reached, False
    /// when the event budget ran out first. Pending signals (Ctrl-C) are raised afterwards,
    /// with the simulation consistent.
    fn advance(&mut self, py: Python<'_>, until: f64, max_events: u64) -> PyResult<bool> {
        if until.is_nan() || until < self.inner.time() {
            return Err(SceneError::new_err(format!(
                "invalid until = {until}: must not be NaN nor before the current time ({})",
                self.inner.time()
            )));
        }
        let sim = &mut self.inner;
        let progress = py.detach(move || sim.advance(until, max_events));
        py.check_signals()?;
        Ok(progress.map_err(core_error)? == Progress::ReachedTime)
    }

    /// Absolute simulated time, in √(σ/g).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// Drive cycles elapsed (None without a plate).
    #[getter]
    fn cycles(&self) -> Option<f64> {
        self.inner.cycles()
    }

    /// Σ (r_i − r_j)·J_i over every pair collision since t = 0 (length times impulse, in
    /// m σ √(gσ)); the collisional pressure over a window Δt is ΔΣ / (3 V Δt).
    #[getter]
    fn pair_virial(&self) -> f64 {
        self.inner.pair_virial()
    }

    /// Drive phase in [0, 1) (0 without a plate).
    #[getter]
    fn phase(&self) -> f64 {
        self.inner.phase()
    }

    /// Plate height (σ) and velocity (√(gσ)) now; None without a plate.
    #[getter]
    fn plate(&self) -> Option<(f64, f64)> {
        self.inner.drive().map(|_| self.inner.plate())
    }

    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    #[getter]
    fn is_rough(&self) -> bool {
        self.inner.is_rough()
    }

    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        // Destructured in full so that a new counter cannot be forgotten here.
        let Counters {
            events,
            pair_collisions,
            plate_collisions,
            wall_collisions,
            cell_crossings,
            stale_events,
            protected_collisions,
            resting_lifts,
        } = self.inner.counters();
        let d = PyDict::new(py);
        d.set_item("events", events)?;
        d.set_item("pair_collisions", pair_collisions)?;
        d.set_item("plate_collisions", plate_collisions)?;
        d.set_item("wall_collisions", wall_collisions)?;
        d.set_item("cell_crossings", cell_crossings)?;
        d.set_item("stale_events", stale_events)?;
        d.set_item("protected_collisions", protected_collisions)?;
        d.set_item("resting_lifts", resting_lifts)?;
        Ok(d)
    }

    #[getter]
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Diagnostics {
            largest_pair_overlap,
            largest_wall_overlap,
        } = self.inner.diagnostics();
        let d = PyDict::new(py);
        d.set_item("largest_pair_overlap", largest_pair_overlap)?;
        d.set_item("largest_wall_overlap", largest_wall_overlap)?;
        Ok(d)
    }

    /// (translational, rotational) kinetic energy now, in m g σ.
    fn kinetic_energy(&self) -> (f64, f64) {
        self.inner.kinetic_energy()
    }

    /// Σ m g z now, in m g σ.
    fn potential_energy(&self) -> f64 {
        self.inner.potential_energy()
    }

    /// Total linear momentum now, in m √(gσ).
    fn momentum(&self) -> (f64, f64, f64) {
        let p = self.inner.momentum();
        (p.x, p.y, p.z)
    }

    /// Largest overlap of two grains now (σ) and the pair.
    fn largest_overlap(&self) -> (f64, usize, usize) {
        self.inner.largest_overlap()
    }

    /// Largest depth of a grain below the plate now, in σ (≤ 0 when all are above it; None
    /// without a plate).
    fn largest_plate_overlap(&self) -> Option<f64> {
        self.inner
            .drive()
            .map(|_| self.inner.largest_plate_overlap())
    }

    /// Absolute time at which `cycles` more drive cycles will have elapsed.
    fn time_after_cycles(&self, cycles: f64) -> PyResult<f64> {
        self.inner.time_after_cycles(cycles).map_err(core_error)
    }

    /// The scene this simulation started from (materials as they are now).
    fn scene(&self) -> PyScene {
        PyScene {
            inner: self.inner.scene().clone(),
        }
    }

    /// A self-contained copy of the state now, as a dict of numpy arrays and numbers.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = granular_core::Snapshot::of(&self.inner);
        let d = PyDict::new(py);
        d.set_item("time", s.time)?;
        d.set_item("cycles", s.cycles)?;
        d.set_item("phase", s.phase)?;
        d.set_item("plate_height", s.plate_height)?;
        d.set_item("plate_velocity", s.plate_velocity)?;
        d.set_item("box_size", (s.box_size[0], s.box_size[1], s.box_size[2]))?;
        d.set_item("ids", Array1::from_vec(s.ids).into_pyarray(py))?;
        d.set_item("species", Array1::from_vec(s.species).into_pyarray(py))?;
        d.set_item("diameters", Array1::from_vec(s.diameters).into_pyarray(py))?;
        d.set_item("masses", Array1::from_vec(s.masses).into_pyarray(py))?;
        d.set_item("positions", matrix(py, s.positions)?)?;
        d.set_item("velocities", matrix(py, s.velocities)?)?;
        match s.angular_velocities {
            Some(w) => d.set_item("angular_velocities", matrix(py, w)?)?,
            None => d.set_item("angular_velocities", py.None())?,
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "<granular._granular.Simulation n={} time={} events={}>",
            self.inner.n(),
            self.inner.time(),
            self.inner.counters().events
        )
    }
}

#[pymodule]
fn _granular(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScene>()?;
    m.add_class::<PySimulation>()?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add("RunError", m.py().get_type::<RunError>())?;
    Ok(())
}
