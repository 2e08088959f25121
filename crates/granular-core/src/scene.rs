//! A scene: everything needed to start a run, validated before anything runs.
//!
//! Scenes round-trip through TOML and JSON. Units: σ (reference diameter) = 1, m = 1, g = 1.

use serde::{Deserialize, Serialize};

use crate::collision::Material;
use crate::error::{check_non_negative, check_positive, check_range, Error, Result};
use crate::plate::Drive;

/// One kind of grain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Species {
    pub diameter: f64,
    pub mass: f64,
    /// K = 4I/(mσ²); 2/5 for a uniform sphere.
    #[serde(default = "Species::uniform_sphere")]
    pub inertia_factor: f64,
}

impl Species {
    fn uniform_sphere() -> f64 {
        0.4
    }

    /// A uniform sphere of the reference size and mass.
    pub fn unit() -> Species {
        Species {
            diameter: 1.0,
            mass: 1.0,
            inertia_factor: 0.4,
        }
    }

    pub fn radius(&self) -> f64 {
        0.5 * self.diameter
    }

    /// Moment of inertia I = K m σ² / 4.
    pub fn inertia(&self) -> f64 {
        0.25 * self.inertia_factor * self.mass * self.diameter * self.diameter
    }
}

/// What bounds a horizontal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Periodic,
    /// Flat fixed walls at 0 and L.
    Walls,
}

/// What bounds the vertical axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Vertical {
    /// Periodic with period `height` (a gas without gravity).
    Periodic,
    /// A bottom plate whose mean position is z = 0, driven by `Scene::drive`, and optionally a
    /// fixed lid at height `lid` above the plate's mean position.
    Plate { lid: Option<f64> },
}

/// An axis-aligned box `[0, size[0]) × [0, size[1]) × [0, size[2])`.
///
/// With a plate, `size[2]` is the height the neighbour grid covers; grains above it are still
/// tracked (the top row of cells is open), so it is a hint, not a wall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Container {
    pub size: [f64; 3],
    pub x: Side,
    pub y: Side,
    pub z: Vertical,
}

/// Collapse protection (DESIGN.md §4): the TC model of Luding and McNamara. A collision that
/// comes within `contact_time` of either grain's previous collision is elastic and smooth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Collapse {
    pub contact_time: f64,
}

impl Default for Collapse {
    fn default() -> Self {
        Collapse {
            contact_time: DEFAULT_CONTACT_TIME,
        }
    }
}

/// Default t_c in units of √(σ/g) (about 40 ns for the seed's 165 µm grains): small enough
/// that about 0.6% of the collisions of the seed's quasi-2d layer at Γ = 3 are made elastic
/// (0.06% at 1e-6, 4% at 1e-4); a layer at rest then costs about 1/t_c events per grain and
/// unit time.
pub const DEFAULT_CONTACT_TIME: f64 = 1e-5;

/// Most grains a scene may hold.
pub const MAX_GRAINS: usize = 100_000_000;

/// The grains: species index, position, velocity and (for rough scenes) angular velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Grains {
    pub species: Vec<u32>,
    pub positions: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocities: Option<Vec<[f64; 3]>>,
}

impl Grains {
    /// Grains all of species 0, without angular velocities.
    pub fn of_one_species(positions: Vec<[f64; 3]>, velocities: Vec<[f64; 3]>) -> Grains {
        Grains {
            species: vec![0; positions.len()],
            positions,
            velocities,
            angular_velocities: None,
        }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Everything a run starts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub container: Container,
    /// Gravitational acceleration along −z (1 in these units, 0 for a gas).
    pub gravity: f64,
    /// The plate's motion; required when the container has a plate (amplitude 0 is a still plate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive: Option<Drive>,
    pub species: Vec<Species>,
    pub grain_grain: Material,
    pub grain_wall: Material,
    #[serde(default)]
    pub collapse: Collapse,
    /// Seed of the scene's random numbers (initial state and any stochastic forcing).
    pub seed: u64,
    pub grains: Grains,
}

impl Scene {
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Format(e.to_string()))
    }

    pub fn from_toml(text: &str) -> Result<Scene> {
        let scene: Scene = toml::from_str(text).map_err(|e| Error::Format(e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| Error::Format(e.to_string()))
    }

    pub fn from_json(text: &str) -> Result<Scene> {
        let scene: Scene = serde_json::from_str(text).map_err(|e| Error::Format(e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn n(&self) -> usize {
        self.grains.len()
    }

    pub fn has_plate(&self) -> bool {
        matches!(self.container.z, Vertical::Plate { .. })
    }

    /// Rough scenes carry angular velocities; smooth ones do no rotational work at all.
    pub fn is_rough(&self) -> bool {
        !(self.grain_grain.is_smooth() && self.grain_wall.is_smooth())
    }

    pub fn max_diameter(&self) -> f64 {
        self.species.iter().map(|s| s.diameter).fold(0.0, f64::max)
    }

    /// Checks every field, then the initial configuration: grains inside the container and
    /// not overlapping. Nothing is built until this passes.
    pub fn validate(&self) -> Result<()> {
        check_non_negative("gravity", self.gravity)?;
        if self.species.is_empty() {
            return Err(Error::invalid("species", "[]", "at least one species"));
        }
        for (k, s) in self.species.iter().enumerate() {
            check_positive(&format!("species[{k}].diameter"), s.diameter)?;
            check_positive(&format!("species[{k}].mass"), s.mass)?;
            check_range(
                &format!("species[{k}].inertia_factor"),
                s.inertia_factor,
                0.0,
                1.0,
            )?;
            if s.inertia_factor == 0.0 && self.is_rough() {
                return Err(Error::invalid(
                    format!("species[{k}].inertia_factor"),
                    0,
                    "must be > 0 when grains have friction",
                ));
            }
        }
        self.grain_grain.validate("grain_grain")?;
        self.grain_wall.validate("grain_wall")?;
        if self.gravity > 0.0 {
            // Under gravity a grain can rest; t_c > 0 is what bounds the events it costs.
            check_positive("collapse.contact_time", self.collapse.contact_time)?;
        } else {
            check_non_negative("collapse.contact_time", self.collapse.contact_time)?;
        }
        let sigma_max = self.max_diameter();
        let names = [
            "container.size[0]",
            "container.size[1]",
            "container.size[2]",
        ];
        for (axis, name) in names.iter().enumerate() {
            check_positive(name, self.container.size[axis])?;
        }
        for (axis, side) in [self.container.x, self.container.y].iter().enumerate() {
            let l = self.container.size[axis];
            if *side == Side::Periodic && l < 3.0 * sigma_max {
                return Err(Error::invalid(
                    names[axis],
                    l,
                    format!("a periodic length must be at least 3 of the largest diameter ({sigma_max})"),
                ));
            }
            if *side == Side::Walls && l < sigma_max {
                return Err(Error::invalid(
                    names[axis],
                    l,
                    format!("must hold the largest grain ({sigma_max})"),
                ));
            }
        }
        match self.container.z {
            Vertical::Periodic => {
                if self.container.size[2] < 3.0 * sigma_max {
                    return Err(Error::invalid(
                        names[2],
                        self.container.size[2],
                        format!("a periodic length must be at least 3 of the largest diameter ({sigma_max})"),
                    ));
                }
                if self.gravity != 0.0 {
                    return Err(Error::invalid(
                        "gravity",
                        self.gravity,
                        "must be 0 in a vertically periodic container",
                    ));
                }
                if self.drive.is_some() {
                    return Err(Error::invalid(
                        "drive",
                        "set",
                        "a drive needs a plate (container.z)",
                    ));
                }
            }
            Vertical::Plate { lid } => {
                let drive = self.drive.as_ref().ok_or_else(|| {
                    Error::invalid(
                        "drive",
                        "none",
                        "a plate needs a drive (amplitude 0 for a still plate)",
                    )
                })?;
                drive.validate()?;
                if let Some(lid) = lid {
                    let lowest = drive.max_height() + sigma_max;
                    if !lid.is_finite() || lid < lowest {
                        return Err(Error::invalid(
                            "lid",
                            lid,
                            format!("must be above the plate's highest reach plus a diameter ({lowest})"),
                        ));
                    }
                }
            }
        }
        self.validate_grains()
    }

    fn validate_grains(&self) -> Result<()> {
        let g = &self.grains;
        let n = g.positions.len();
        if n == 0 {
            return Err(Error::invalid("positions", "0 rows", "at least one grain"));
        }
        if n > MAX_GRAINS {
            return Err(Error::invalid(
                "positions",
                format!("{n} rows"),
                format!("at most {MAX_GRAINS} grains (about 200 bytes each)"),
            ));
        }
        if g.species.len() != n || g.velocities.len() != n {
            return Err(Error::invalid(
                "grains",
                format!(
                    "{} positions, {} velocities, {} species",
                    n,
                    g.velocities.len(),
                    g.species.len()
                ),
                "one position, velocity and species per grain",
            ));
        }
        if let Some(w) = &g.angular_velocities {
            if w.len() != n {
                return Err(Error::invalid(
                    "angular_velocities",
                    format!("{} rows", w.len()),
                    format!("one row per grain ({n})"),
                ));
            }
        }
        for i in 0..n {
            let s = g.species[i] as usize;
            if s >= self.species.len() {
                return Err(Error::invalid(
                    format!("species of grain {i}"),
                    s,
                    format!("must index the {} species", self.species.len()),
                ));
            }
            let finite = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
            if !finite(&g.positions[i]) {
                return Err(Error::invalid(
                    format!("positions[{i}]"),
                    format!("{:?}", g.positions[i]),
                    "must be finite",
                ));
            }
            if !finite(&g.velocities[i]) {
                return Err(Error::invalid(
                    format!("velocities[{i}]"),
                    format!("{:?}", g.velocities[i]),
                    "must be finite",
                ));
            }
            if let Some(w) = &g.angular_velocities {
                if !finite(&w[i]) {
                    return Err(Error::invalid(
                        format!("angular_velocities[{i}]"),
                        format!("{:?}", w[i]),
                        "must be finite",
                    ));
                }
            }
            self.check_inside(i)?;
        }
        crate::cells::check_overlaps(self)
    }

    fn check_inside(&self, i: usize) -> Result<()> {
        let p = self.grains.positions[i];
        let r = self.species[self.grains.species[i] as usize].radius();
        let c = &self.container;
        let outside = |reason: String| Error::OutsideContainer {
            grain: i,
            position: p,
            reason,
        };
        for (axis, side) in [c.x, c.y].iter().enumerate() {
            let l = c.size[axis];
            let ok = match side {
                Side::Periodic => p[axis] >= 0.0 && p[axis] < l,
                Side::Walls => p[axis] >= r && p[axis] <= l - r,
            };
            if !ok {
                return Err(outside(format!("axis {axis} spans [0, {l}]")));
            }
        }
        match c.z {
            Vertical::Periodic => {
                if !(p[2] >= 0.0 && p[2] < c.size[2]) {
                    return Err(outside(format!("z spans [0, {}]", c.size[2])));
                }
            }
            Vertical::Plate { lid } => {
                let plate = self.drive.as_ref().map_or(0.0, |d| d.height(0.0));
                if p[2] - r < plate {
                    return Err(outside(format!("below the plate at z = {plate}")));
                }
                if let Some(lid) = lid {
                    if p[2] + r > lid {
                        return Err(outside(format!("above the lid at z = {lid}")));
                    }
                }
            }
        }
        Ok(())
    }
}
