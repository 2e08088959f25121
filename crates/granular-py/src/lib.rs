//! Python bindings of granular-core: the native module `granular._granular`.
//!
//! These bindings translate between Python and the engine; they compute nothing. Every
//! rejection of user input comes from the core as a `granular_core::Error` and reaches Python
//! as `SceneError` (a `ValueError`) carrying the core's message, which names the field and the
//! value; a run that cannot go on (`Error::Stalled`) raises `RunError` (a `RuntimeError`), and
//! a checkpoint that cannot be written or read (`Error::Checkpoint`) raises `CheckpointError` (an
//! `OSError`).
//! What only the Python forms can get wrong (a container or a restitution law named by a
//! string, a species index out of range) is rejected here, worded the same way. Nothing here
//! panics on user input.
//!
//! Units: grain diameter σ = 1, mass m = 1, gravity g = 1; time in √(σ/g).

use std::fmt::Display;

use granular_core::plate::Modulation;
use granular_core::presets::{self, LayerContainer, VibratedLayer};
use granular_core::scene::{Change, Heating, PairMaterial, Setting, Shape, WallMaterial};
use granular_core::{
    Counters, Diagnostics, Drive, End, Material, Progress, RestitutionLaw, Side, Species, Vertical,
};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat};

/// Large arrays of large scenes on huge pages (see `granular_core::memory`).
#[global_allocator]
static ALLOCATOR: granular_core::memory::HugePages = granular_core::memory::HugePages;

mod checkpoint;
mod measure;
mod observables;
mod packing;
mod replicas;
mod state;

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

/// Species from the (diameter, mass, inertia_factor) triples the Python layer passes.
pub(crate) fn species_of(triples: Vec<(f64, f64, f64)>) -> Vec<Species> {
    triples
        .into_iter()
        .map(|(diameter, mass, inertia_factor)| Species {
            diameter,
            mass,
            inertia_factor,
        })
        .collect()
}

/// The Python exception for a core error, with the core's message.
fn core_error(e: granular_core::Error) -> PyErr {
    match e {
        granular_core::Error::Stalled { .. } => RunError::new_err(e.to_string()),
        granular_core::Error::Checkpoint { .. } => {
            checkpoint::CheckpointError::new_err(e.to_string())
        }
        _ => SceneError::new_err(e.to_string()),
    }
}

/// `neighbour_skin` as Python passes it: a number, or the word "auto".
#[derive(FromPyObject)]
enum SkinArg {
    Skin(f64),
    Word(String),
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

/// A `SceneError` worded as the core words its own: the field, the value, what was expected.
fn invalid(field: impl Display, value: impl Display, expected: impl Display) -> PyErr {
    SceneError::new_err(format!("invalid {field} = {value}: {expected}"))
}

/// A material as Python hands it over: (restitution, law, crossover_velocity, friction,
/// beta0), with law "constant" (no crossover velocity) or "velocity_dependent". The numbers
/// are checked by the core with the rest of the scene.
type MaterialArgs = (f64, String, Option<f64>, f64, f64);

fn material_from(
    field: &str,
    (restitution, law, crossover, friction, beta0): MaterialArgs,
) -> PyResult<Material> {
    let law = match (law.as_str(), crossover) {
        ("constant", None) => RestitutionLaw::Constant,
        ("velocity_dependent", Some(crossover_velocity)) => {
            RestitutionLaw::VelocityDependent { crossover_velocity }
        }
        ("constant", Some(v)) => {
            return Err(invalid(
                format!("{field}.crossover_velocity"),
                v,
                "only a velocity_dependent law has a crossover velocity",
            ))
        }
        ("velocity_dependent", None) => {
            return Err(invalid(
                format!("{field}.crossover_velocity"),
                "None",
                "a velocity_dependent law needs its crossover velocity (in √(gσ))",
            ))
        }
        (other, _) => {
            return Err(invalid(
                format!("{field}.law"),
                format!("{other:?}"),
                "must be \"constant\" or \"velocity_dependent\"",
            ))
        }
    };
    Ok(Material {
        restitution,
        law,
        friction,
        beta0,
    })
}

fn modulation_dict<'py>(py: Python<'py>, m: &Modulation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("depth", m.depth)?;
    d.set_item("frequency", m.frequency)?;
    Ok(d)
}

/// The drive as a dict: amplitude A (σ), frequency f (1/√(σ/g)), gamma Γ = max|z̈_p|/g,
/// subharmonic_amplitude A₂ (σ), phase_shift Δφ₀ (rad), modulation {depth (rad), frequency
/// (1/√(σ/g))} or None.
fn drive_dict<'py>(py: Python<'py>, d: &Drive, gravity: f64) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("amplitude", d.amplitude)?;
    dict.set_item("frequency", d.frequency)?;
    dict.set_item("gamma", d.gamma(gravity))?;
    dict.set_item("subharmonic_amplitude", d.subharmonic_amplitude)?;
    dict.set_item("phase_shift", d.phase_shift)?;
    match d.modulation {
        Some(m) => dict.set_item("modulation", modulation_dict(py, &m)?)?,
        None => dict.set_item("modulation", py.None())?,
    }
    Ok(dict)
}

/// A schedule entry as Python hands it over: (cycle, phase, setting, value).
type ChangeArgs<'py> = (u64, f64, String, Bound<'py, PyAny>);

/// A schedule entry as Python gets it back, in the same form.
type ChangeTuple<'py> = (u64, f64, &'static str, Bound<'py, PyAny>);

/// A per-species-pair material as Python gets it back: ((a, b), material).
type PairTuple<'py> = ((u32, u32), Bound<'py, PyDict>);

/// The core's change from its Python form: the value a number, (depth, frequency) for
/// `modulation`, or a material (as [`MaterialArgs`]) for `grain_grain` and `grain_wall`.
fn change_from(k: usize, (cycle, phase, setting, value): ChangeArgs<'_>) -> PyResult<Change> {
    let field = format!("schedule[{k}].{setting}");
    let wrong = |expected: &str| invalid(&field, value.to_string(), expected);
    let number = || {
        value
            .extract::<f64>()
            .map_err(|_| wrong("must be a number"))
    };
    let material = || {
        let m = value
            .extract::<MaterialArgs>()
            .map_err(|_| wrong("must be a material"))?;
        material_from(&field, m)
    };
    let set = match setting.as_str() {
        "gamma" => Setting::Gamma(number()?),
        "frequency" => Setting::Frequency(number()?),
        "subharmonic_amplitude" => Setting::SubharmonicAmplitude(number()?),
        "phase_shift" => Setting::PhaseShift(number()?),
        "modulation" => {
            let (depth, frequency) = value
                .extract::<(f64, f64)>()
                .map_err(|_| wrong("must be (depth, frequency)"))?;
            Setting::Modulation(Modulation { depth, frequency })
        }
        "friction" => Setting::Friction(number()?),
        "restitution" => Setting::Restitution(number()?),
        "grain_grain" => Setting::GrainGrain(material()?),
        "grain_wall" => Setting::GrainWall(material()?),
        other => {
            return Err(invalid(
                format!("schedule[{k}]"),
                format!("{other:?}"),
                "must set one of gamma, frequency, subharmonic_amplitude, phase_shift, \
                 modulation, friction, restitution, grain_grain, grain_wall",
            ))
        }
    };
    Ok(Change { cycle, phase, set })
}

/// A change in its Python form: numbers as floats, a modulation and materials as dicts.
fn change_tuple<'py>(py: Python<'py>, c: &Change) -> PyResult<ChangeTuple<'py>> {
    let number = |x: f64| PyFloat::new(py, x).into_any();
    let (setting, value) = match &c.set {
        Setting::Gamma(x) => ("gamma", number(*x)),
        Setting::Frequency(x) => ("frequency", number(*x)),
        Setting::SubharmonicAmplitude(x) => ("subharmonic_amplitude", number(*x)),
        Setting::PhaseShift(x) => ("phase_shift", number(*x)),
        Setting::Modulation(m) => ("modulation", modulation_dict(py, m)?.into_any()),
        Setting::Friction(x) => ("friction", number(*x)),
        Setting::Restitution(x) => ("restitution", number(*x)),
        Setting::GrainGrain(m) => ("grain_grain", material_dict(py, m)?.into_any()),
        Setting::GrainWall(m) => ("grain_wall", material_dict(py, m)?.into_any()),
    };
    Ok((c.cycle, c.phase, setting, value))
}

/// `a` if it indexes one of `count` species.
fn species_index(name: &str, a: u32, count: usize) -> PyResult<u32> {
    if (a as usize) < count {
        Ok(a)
    } else {
        Err(invalid(name, a, format!("must index the {count} species")))
    }
}

/// The scene if the core accepts it.
fn validated(inner: granular_core::Scene) -> PyResult<PyScene> {
    inner.validate().map_err(core_error)?;
    Ok(PyScene { inner })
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

    /// Smooth grains with constant restitution e in a periodic cube without gravity, started
    /// at temperature 1 on an fcc lattice: the homogeneous cooling state.
    #[staticmethod]
    fn free_cooling(
        n: usize,
        packing_fraction: f64,
        restitution: f64,
        seed: u64,
    ) -> PyResult<Self> {
        presets::free_cooling(n, packing_fraction, restitution, seed)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    /// `free_cooling`'s grains under white-noise heating that balances their collisional loss
    /// at temperature 1.
    #[staticmethod]
    fn heated_gas(n: usize, packing_fraction: f64, restitution: f64, seed: u64) -> PyResult<Self> {
        presets::heated_gas(n, packing_fraction, restitution, seed)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    /// A layer of grains on a plate shaken at Γ and f* = f·√(depth), in a box (`periodic`
    /// says which horizontal axes wrap; default both) or a cylinder of `diameter`. Species are
    /// (diameter, mass, inertia_factor); an empty list is one species of reference grains.
    #[staticmethod]
    #[pyo3(signature = (*, lx, ly, container, diameter, periodic, walls_shake, depth, gamma,
                        f_star, subharmonic, phase, species, composition, restitution,
                        friction, beta0, seed))]
    #[allow(clippy::too_many_arguments)]
    fn vibrated_layer(
        lx: f64,
        ly: f64,
        container: &str,
        diameter: Option<f64>,
        periodic: Option<(bool, bool)>,
        walls_shake: bool,
        depth: f64,
        gamma: f64,
        f_star: f64,
        subharmonic: f64,
        phase: f64,
        species: Vec<(f64, f64, f64)>,
        composition: Vec<f64>,
        restitution: f64,
        friction: f64,
        beta0: f64,
        seed: u64,
    ) -> PyResult<Self> {
        let side = |periodic: bool| {
            if periodic {
                Side::Periodic
            } else {
                Side::Walls
            }
        };
        let container = match container {
            "box" => {
                if let Some(d) = diameter {
                    return Err(invalid(
                        "diameter",
                        d,
                        "only a cylinder has a diameter; a box takes lx and ly",
                    ));
                }
                let (x, y) = periodic.unwrap_or((true, true));
                LayerContainer::Box {
                    x: side(x),
                    y: side(y),
                }
            }
            "cylinder" => {
                if let Some((x, y)) = periodic {
                    if x || y {
                        let python = |b: bool| if b { "True" } else { "False" };
                        return Err(invalid(
                            "periodic",
                            format!("({}, {})", python(x), python(y)),
                            "a cylinder is walled all round",
                        ));
                    }
                }
                let diameter = diameter.ok_or_else(|| {
                    invalid("diameter", "None", "a cylinder needs its diameter (in σ)")
                })?;
                LayerContainer::Cylinder { diameter }
            }
            other => {
                return Err(invalid(
                    "container",
                    format!("{other:?}"),
                    "must be \"box\" or \"cylinder\"",
                ))
            }
        };
        let p = VibratedLayer {
            lx,
            ly,
            container,
            walls_shake,
            depth,
            gamma,
            f_star,
            subharmonic,
            phase,
            species: species_of(species),
            composition,
            restitution,
            friction,
            beta0,
            seed,
        };
        presets::vibrated_layer(&p)
            .map(|inner| PyScene { inner })
            .map_err(core_error)
    }

    /// The same scene with this schedule (replacing any it had): changes as
    /// (cycle, phase, setting, value), in time order.
    fn with_schedule(&self, changes: Vec<ChangeArgs<'_>>) -> PyResult<Self> {
        let mut scene = self.inner.clone();
        scene.schedule = changes
            .into_iter()
            .enumerate()
            .map(|(k, c)| change_from(k, c))
            .collect::<PyResult<_>>()?;
        validated(scene)
    }

    /// The same scene with other materials: `grain_grain` and `grain_wall` replace the
    /// defaults when given; `pairs` ((a, b), material) and `walls` (a, material) replace the
    /// per-species overrides when given.
    #[pyo3(signature = (grain_grain=None, grain_wall=None, pairs=None, walls=None))]
    fn with_materials(
        &self,
        grain_grain: Option<MaterialArgs>,
        grain_wall: Option<MaterialArgs>,
        pairs: Option<Vec<((u32, u32), MaterialArgs)>>,
        walls: Option<Vec<(u32, MaterialArgs)>>,
    ) -> PyResult<Self> {
        let mut scene = self.inner.clone();
        if let Some(m) = grain_grain {
            scene.grain_grain = material_from("grain_grain", m)?;
        }
        if let Some(m) = grain_wall {
            scene.grain_wall = material_from("grain_wall", m)?;
        }
        if let Some(pairs) = pairs {
            scene.pair_materials = pairs
                .into_iter()
                .enumerate()
                .map(|(k, ((a, b), m))| {
                    Ok(PairMaterial {
                        species: [a, b],
                        material: material_from(&format!("pair_materials[{k}].material"), m)?,
                    })
                })
                .collect::<PyResult<_>>()?;
        }
        if let Some(walls) = walls {
            scene.wall_materials = walls
                .into_iter()
                .enumerate()
                .map(|(k, (a, m))| {
                    Ok(WallMaterial {
                        species: a,
                        material: material_from(&format!("wall_materials[{k}].material"), m)?,
                    })
                })
                .collect::<PyResult<_>>()?;
        }
        validated(scene)
    }

    /// The same scene with white-noise heating of `strength` F (None: without heating).
    #[pyo3(signature = (strength, kick_interval=None, pairs=1))]
    fn with_heating(
        &self,
        strength: Option<f64>,
        kick_interval: Option<f64>,
        pairs: u32,
    ) -> PyResult<Self> {
        let mut scene = self.inner.clone();
        scene.heating = strength.map(|strength| Heating {
            strength,
            kick_interval,
            pairs,
        });
        validated(scene)
    }

    /// The same scene with collapse protection changed where given.
    #[pyo3(signature = (contact_time=None, tc_model=None, resting_lift=None))]
    fn with_collapse(
        &self,
        contact_time: Option<f64>,
        tc_model: Option<bool>,
        resting_lift: Option<bool>,
    ) -> PyResult<Self> {
        let mut scene = self.inner.clone();
        let c = &mut scene.collapse;
        c.contact_time = contact_time.unwrap_or(c.contact_time);
        c.tc_model = tc_model.unwrap_or(c.tc_model);
        c.resting_lift = resting_lift.unwrap_or(c.resting_lift);
        validated(scene)
    }

    /// The same scene with the numerical settings changed where given.
    #[pyo3(signature = (cell_width=None, root_tolerance=None, sort_interval=None, neighbour_skin=None))]
    fn with_numerics(
        &self,
        cell_width: Option<f64>,
        root_tolerance: Option<f64>,
        sort_interval: Option<f64>,
        neighbour_skin: Option<SkinArg>,
    ) -> PyResult<Self> {
        let mut scene = self.inner.clone();
        let n = &mut scene.numerics;
        n.cell_width = cell_width.unwrap_or(n.cell_width);
        n.root_tolerance = root_tolerance.unwrap_or(n.root_tolerance);
        n.sort_interval = sort_interval.unwrap_or(n.sort_interval);
        match neighbour_skin {
            None => {}
            Some(SkinArg::Skin(skin)) => n.neighbour_skin = Some(skin),
            Some(SkinArg::Word(word)) if word == "auto" => n.neighbour_skin = None,
            Some(SkinArg::Word(word)) => {
                return Err(SceneError::new_err(format!(
                    "invalid neighbour_skin = {word:?}: must be 'auto' or a number from 0 to 1"
                )))
            }
        }
        validated(scene)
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

    /// Γ = max|z̈_p|/g (None without a drive).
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

    /// "box" or "cylinder".
    #[getter]
    fn container(&self) -> &'static str {
        match self.inner.container.shape {
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        }
    }

    #[getter]
    fn walls_shake(&self) -> bool {
        self.inner.container.walls_shake
    }

    /// The drive at t = 0 (see `drive_dict`), None without a plate.
    #[getter]
    fn drive<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .drive
            .map(|d| drive_dict(py, &d, self.inner.gravity))
            .transpose()
    }

    /// The schedule as (cycle, phase, setting, value) tuples.
    #[getter]
    fn schedule<'py>(&self, py: Python<'py>) -> PyResult<Vec<ChangeTuple<'py>>> {
        self.inner
            .schedule
            .iter()
            .map(|c| change_tuple(py, c))
            .collect()
    }

    /// White-noise heating as a dict of strength F, kick_interval (None: the default) and
    /// pairs; None without heating.
    #[getter]
    fn heating<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .heating
            .map(|h| {
                let d = PyDict::new(py);
                d.set_item("strength", h.strength)?;
                d.set_item("kick_interval", h.kick_interval)?;
                d.set_item("pairs", h.pairs)?;
                Ok(d)
            })
            .transpose()
    }

    /// Collapse protection as a dict of contact_time t_c, tc_model and resting_lift.
    #[getter]
    fn collapse<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner.collapse;
        let d = PyDict::new(py);
        d.set_item("contact_time", c.contact_time)?;
        d.set_item("tc_model", c.tc_model)?;
        d.set_item("resting_lift", c.resting_lift)?;
        Ok(d)
    }

    /// Numerical settings as a dict of cell_width, root_tolerance, sort_interval and
    /// neighbour_skin ("auto": chosen by the engine).
    #[getter]
    fn numerics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = &self.inner.numerics;
        let d = PyDict::new(py);
        d.set_item("cell_width", n.cell_width)?;
        d.set_item("root_tolerance", n.root_tolerance)?;
        d.set_item("sort_interval", n.sort_interval)?;
        match n.neighbour_skin {
            Some(skin) => d.set_item("neighbour_skin", skin)?,
            None => d.set_item("neighbour_skin", "auto")?,
        }
        Ok(d)
    }

    /// Per species-pair material overrides as ((a, b), material) in the scene's order.
    #[getter]
    fn pair_materials<'py>(&self, py: Python<'py>) -> PyResult<Vec<PairTuple<'py>>> {
        self.inner
            .pair_materials
            .iter()
            .map(|p| {
                Ok((
                    (p.species[0], p.species[1]),
                    material_dict(py, &p.material)?,
                ))
            })
            .collect()
    }

    /// Per species grain–wall material overrides as (a, material) in the scene's order.
    #[getter]
    fn wall_materials<'py>(&self, py: Python<'py>) -> PyResult<Vec<(u32, Bound<'py, PyDict>)>> {
        self.inner
            .wall_materials
            .iter()
            .map(|w| Ok((w.species, material_dict(py, &w.material)?)))
            .collect()
    }

    /// The grain–grain material of species a with b (overrides included).
    fn material<'py>(&self, py: Python<'py>, a: u32, b: u32) -> PyResult<Bound<'py, PyDict>> {
        let count = self.inner.species.len();
        species_index("a", a, count)?;
        species_index("b", b, count)?;
        material_dict(py, &self.inner.material(a, b))
    }

    /// The grain–wall material of species a (overrides included).
    fn wall_material<'py>(&self, py: Python<'py>, a: u32) -> PyResult<Bound<'py, PyDict>> {
        species_index("a", a, self.inner.species.len())?;
        material_dict(py, &self.inner.wall_material(a))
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

    /// As `advance`, until the drive has turned `target` cycles in all (counted through
    /// scheduled changes of frequency). Returns True when they were reached.
    fn advance_cycles(&mut self, py: Python<'_>, target: f64, max_events: u64) -> PyResult<bool> {
        let sim = &mut self.inner;
        let progress = py.detach(move || sim.advance_towards(End::Cycles(target), max_events));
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

    /// The drive now (it follows the schedule), as `Scene.drive`; None without a plate.
    #[getter]
    fn drive<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let gravity = self.inner.scene().gravity;
        self.inner
            .drive()
            .map(|d| drive_dict(py, &d, gravity))
            .transpose()
    }

    /// The grain–grain material of species a with b now.
    fn material<'py>(&self, py: Python<'py>, a: u32, b: u32) -> PyResult<Bound<'py, PyDict>> {
        let count = self.inner.scene().species.len();
        species_index("a", a, count)?;
        species_index("b", b, count)?;
        material_dict(py, &self.inner.material(a, b))
    }

    /// The grain–wall material of species a now.
    fn wall_material<'py>(&self, py: Python<'py>, a: u32) -> PyResult<Bound<'py, PyDict>> {
        species_index("a", a, self.inner.scene().species.len())?;
        material_dict(py, &self.inner.wall_material(a))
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
            list_rebuilds,
            stale_events,
            protected_collisions,
            resting_lifts,
            kicks,
            schedule_changes,
        } = self.inner.counters();
        let d = PyDict::new(py);
        d.set_item("events", events)?;
        d.set_item("pair_collisions", pair_collisions)?;
        d.set_item("plate_collisions", plate_collisions)?;
        d.set_item("wall_collisions", wall_collisions)?;
        d.set_item("cell_crossings", cell_crossings)?;
        d.set_item("list_rebuilds", list_rebuilds)?;
        d.set_item("stale_events", stale_events)?;
        d.set_item("protected_collisions", protected_collisions)?;
        d.set_item("resting_lifts", resting_lifts)?;
        d.set_item("kicks", kicks)?;
        d.set_item("schedule_changes", schedule_changes)?;
        Ok(d)
    }

    #[getter]
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Diagnostics {
            largest_pair_overlap,
            largest_wall_overlap,
            largest_plate_jump,
            largest_plate_gap,
        } = self.inner.diagnostics();
        let d = PyDict::new(py);
        d.set_item("largest_pair_overlap", largest_pair_overlap)?;
        d.set_item("largest_wall_overlap", largest_wall_overlap)?;
        d.set_item("largest_plate_jump", largest_plate_jump)?;
        d.set_item("largest_plate_gap", largest_plate_gap)?;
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

    /// Bytes of evolving state per grain.
    #[getter]
    fn bytes_per_grain(&self) -> f64 {
        self.inner.bytes_per_grain()
    }

    /// Skin of the neighbour lists in use (σ), 0 when the run uses cells.
    #[getter]
    fn neighbour_skin(&self) -> f64 {
        self.inner.neighbour_skin()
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
        measure::snapshot_dict(py, granular_core::Snapshot::of(&self.inner))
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

/// The seed's quasi-static ramp of Γ as schedule entries (cycle, phase, "gamma", Γ).
#[pyfunction]
fn gamma_ramp<'py>(
    py: Python<'py>,
    from_: f64,
    to: f64,
    step: f64,
    every_cycles: u64,
    back: bool,
) -> PyResult<Vec<ChangeTuple<'py>>> {
    presets::gamma_ramp(from_, to, step, every_cycles, back)
        .map_err(core_error)?
        .iter()
        .map(|c| change_tuple(py, c))
        .collect()
}

/// van Noije–Ernst Sonine coefficient a₂ of white-noise-heated inelastic hard spheres (d = 3).
#[pyfunction]
fn sonine_a2_heated(restitution: f64) -> f64 {
    presets::sonine_a2_heated(restitution)
}

/// van Noije–Ernst Sonine coefficient a₂ of the homogeneous cooling state (d = 3).
#[pyfunction]
fn sonine_a2_cooling(restitution: f64) -> f64 {
    presets::sonine_a2_cooling(restitution)
}

/// Carnahan–Starling contact value g(σ) at packing fraction φ.
#[pyfunction]
fn contact_value(packing_fraction: f64) -> f64 {
    presets::contact_value(packing_fraction)
}

/// Enskog collision frequency per grain of reference grains at φ and temperature T.
#[pyfunction]
fn enskog_collision_frequency(packing_fraction: f64, temperature: f64) -> f64 {
    presets::enskog_collision_frequency(packing_fraction, temperature)
}

#[pymodule]
fn _granular(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScene>()?;
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(gamma_ramp, m)?)?;
    m.add_function(wrap_pyfunction!(sonine_a2_heated, m)?)?;
    m.add_function(wrap_pyfunction!(sonine_a2_cooling, m)?)?;
    m.add_function(wrap_pyfunction!(contact_value, m)?)?;
    m.add_function(wrap_pyfunction!(enskog_collision_frequency, m)?)?;
    m.add_class::<observables::PyFrame>()?;
    m.add_class::<observables::PySlabFields>()?;
    m.add_class::<observables::PyHorizontalFields>()?;
    m.add_class::<observables::PyVelocityHistogram>()?;
    m.add_class::<observables::PyPairCorrelation>()?;
    m.add_function(wrap_pyfunction!(packing::dense_packing, m)?)?;
    m.add_function(wrap_pyfunction!(measure::run_sampled, m)?)?;
    m.add_function(wrap_pyfunction!(measure::record_collisions, m)?)?;
    m.add_function(wrap_pyfunction!(measure::take_collision_records, m)?)?;
    m.add_function(wrap_pyfunction!(measure::boundary_momentum, m)?)?;
    m.add_class::<measure::PyCollisionRates>()?;
    m.add_function(wrap_pyfunction!(replicas::advance_replicas, m)?)?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add("RunError", m.py().get_type::<RunError>())?;
    checkpoint::register(m)?;
    Ok(())
}
