//! Binding of `granular_core::packing`: dense scenes grown by Lubachevsky–Stillinger, in a
//! periodic cube or as a layer on a plate.
//!
//! Units: σ = 1 (the reference grain's diameter), m = 1, g = 1.

use granular_core::packing::{dense_scene, PackingRequest, Region, SceneOptions};
use granular_core::{Material, RestitutionLaw};
use pyo3::prelude::*;

use crate::observables::renamed;
use crate::{invalid, material_from, MaterialArgs, PyScene};

/// The region from its Python form: "periodic" (a cube, no lengths) or "layer" (lx × ly).
fn region_from(container: &str, lx: Option<f64>, ly: Option<f64>) -> PyResult<Region> {
    match (container, lx, ly) {
        ("periodic", None, None) => Ok(Region::periodic_cube()),
        ("periodic", Some(l), _) | ("periodic", None, Some(l)) => Err(invalid(
            if lx.is_some() { "lx" } else { "ly" },
            l,
            "only a layer takes lx and ly; a periodic cube's side follows from n and \
             packing_fraction",
        )),
        ("layer", Some(lx), Some(ly)) => Ok(Region::layer(lx, ly)),
        ("layer", _, _) => Err(invalid(
            if lx.is_none() { "lx" } else { "ly" },
            "None",
            "a layer needs its horizontal lengths lx and ly (in σ)",
        )),
        (other, _, _) => Err(invalid(
            "container",
            format!("{other:?}"),
            "must be \"periodic\" or \"layer\"",
        )),
    }
}

/// The core's names of a material's fields, and the shorthand arguments that set them.
const GRAIN_GRAIN_SHORTHAND: [(&str, &str); 3] = [
    ("grain_grain.restitution", "restitution"),
    ("grain_grain.friction", "friction"),
    ("grain_grain.beta0", "beta0"),
];
const GRAIN_WALL_SHORTHAND: [(&str, &str); 3] = [
    ("grain_wall.restitution", "restitution"),
    ("grain_wall.friction", "friction"),
    ("grain_wall.beta0", "beta0"),
];

/// `n` grains of `species` (diameter, mass, inertia_factor) in the number fractions
/// `composition`, grown to `packing_fraction` in a periodic cube or a layer on a still plate,
/// at `temperature`, without the GIL. A contact without its own material (`grain_grain`,
/// `grain_wall`) gets the constant-restitution one of `restitution`, `friction` and `beta0`,
/// and errors in it name those.
#[pyfunction]
#[pyo3(signature = (*, n, packing_fraction, species, composition, container, lx, ly,
                    temperature, restitution, friction, beta0, grain_grain, grain_wall, seed))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn dense_packing(
    py: Python<'_>,
    n: usize,
    packing_fraction: f64,
    species: Vec<(f64, f64, f64)>,
    composition: Vec<f64>,
    container: &str,
    lx: Option<f64>,
    ly: Option<f64>,
    temperature: f64,
    restitution: f64,
    friction: f64,
    beta0: f64,
    grain_grain: Option<MaterialArgs>,
    grain_wall: Option<MaterialArgs>,
    seed: u64,
) -> PyResult<PyScene> {
    let region = region_from(container, lx, ly)?;
    let shorthand = Material {
        restitution,
        law: RestitutionLaw::Constant,
        friction,
        beta0,
    };
    let mut names = vec![("region.size[0]", "lx"), ("region.size[1]", "ly")];
    let mut material =
        |contact: &str, given: Option<MaterialArgs>, spelled: [(&'static str, &'static str); 3]| {
            match given {
                Some(m) => material_from(contact, m),
                None => {
                    names.extend(spelled);
                    Ok(shorthand)
                }
            }
        };
    let options = SceneOptions {
        grain_grain: material("grain_grain", grain_grain, GRAIN_GRAIN_SHORTHAND)?,
        grain_wall: material("grain_wall", grain_wall, GRAIN_WALL_SHORTHAND)?,
        temperature,
    };
    let request = PackingRequest {
        n,
        species: crate::species_of(species),
        composition,
        packing_fraction,
        region,
        seed,
    };
    let scene = py.detach(|| dense_scene(&request, &options));
    py.check_signals()?;
    scene
        .map(|inner| PyScene { inner })
        .map_err(|e| renamed(e, &names))
}
