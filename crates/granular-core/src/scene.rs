//! A scene: everything needed to start a run, validated before anything runs.
//!
//! Scenes round-trip through TOML and JSON. Units: σ (reference diameter) = 1, m = 1, g = 1.

use serde::{Deserialize, Serialize};

use crate::collision::Material;
use crate::error::{check_non_negative, check_positive, check_range, Error, Result};
use crate::plate::Drive;

/// One kind of grain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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

/// Most species a scene may hold: the engine stores a grain's species index in 16 bits.
pub const MAX_SPECIES: usize = 1 << 16;

/// Checks the number of species and every species' diameter, mass and inertia factor, naming
/// each as `species[k].…`.
pub(crate) fn check_species(species: &[Species]) -> Result<()> {
    if species.is_empty() {
        return Err(Error::invalid("species", "[]", "at least one species"));
    }
    if species.len() > MAX_SPECIES {
        return Err(Error::invalid(
            "species",
            format!("{} species", species.len()),
            format!("at most {MAX_SPECIES} species"),
        ));
    }
    for (k, s) in species.iter().enumerate() {
        check_positive(&format!("species[{k}].diameter"), s.diameter)?;
        check_positive(&format!("species[{k}].mass"), s.mass)?;
        check_range(
            &format!("species[{k}].inertia_factor"),
            s.inertia_factor,
            0.0,
            1.0,
        )?;
    }
    Ok(())
}

/// Checks number fractions: one per species, each in [0, 1], summing to 1.
pub(crate) fn check_composition(composition: &[f64], species: usize) -> Result<()> {
    if composition.len() != species {
        return Err(Error::invalid(
            "composition",
            format!("{composition:?}"),
            format!("one number fraction per species ({species})"),
        ));
    }
    for (k, &c) in composition.iter().enumerate() {
        check_range(&format!("composition[{k}]"), c, 0.0, 1.0)?;
    }
    let total: f64 = composition.iter().sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(Error::invalid(
            "composition",
            format!("{composition:?}"),
            format!("number fractions must sum to 1 (they sum to {total})"),
        ));
    }
    Ok(())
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
#[serde(deny_unknown_fields)]
pub enum Vertical {
    /// Periodic with period `height` (a gas without gravity).
    Periodic,
    /// A bottom plate whose mean position is z = 0, driven by `Scene::drive`, and optionally a
    /// fixed lid at height `lid` above the plate's mean position.
    Plate { lid: Option<f64> },
}

/// The horizontal outline of the container.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// Each horizontal axis periodic or walled, as `x` and `y` say.
    #[default]
    Box,
    /// A vertical cylinder of diameter `size[0]` (= `size[1]`), its axis at the centre of the
    /// square; `x` and `y` must be `walls`.
    Cylinder,
}

/// An axis-aligned box `[0, size[0]) × [0, size[1]) × [0, size[2])`, or a cylinder inscribed in
/// its horizontal square.
///
/// With a plate, `size[2]` is the height the neighbour grid covers; grains above it are still
/// tracked (the top row of cells is open), so it is a hint, not a wall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Container {
    pub size: [f64; 3],
    pub x: Side,
    pub y: Side,
    pub z: Vertical,
    #[serde(default, skip_serializing_if = "is_box")]
    pub shape: Shape,
    /// Side walls move up and down with the plate: their velocity enters the friction of a
    /// grain–wall collision (what makes kinks in the seed's experiments).
    #[serde(default, skip_serializing_if = "is_false")]
    pub walls_shake: bool,
    /// The lid moves with the plate, keeping its height above it.
    #[serde(default, skip_serializing_if = "is_false")]
    pub lid_shakes: bool,
}

impl Container {
    /// A box with the given sides and no shaking walls.
    pub fn new(size: [f64; 3], x: Side, y: Side, z: Vertical) -> Container {
        Container {
            size,
            x,
            y,
            z,
            shape: Shape::Box,
            walls_shake: false,
            lid_shakes: false,
        }
    }

    pub fn is_cylinder(&self) -> bool {
        self.shape == Shape::Cylinder
    }
}

fn is_box(s: &Shape) -> bool {
    *s == Shape::Box
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn yes() -> bool {
    true
}

/// Collapse protection (DESIGN.md §4), two rules sharing one time t_c, each switchable:
/// - the TC model of Luding and McNamara: a collision that comes within `contact_time` of
///   either grain's previous collision is elastic and smooth;
/// - the resting-contact rule: a grain that would stay on the plate leaves it at
///   ½(g + max|z̈_p|)·t_c, and one sliding along a cylinder's wall leaves it at ½(v_t²/R)·t_c
///   (v_t its speed along the wall, R the radius its centre touches at), so that its next
///   contact comes no sooner than t_c.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Collapse {
    pub contact_time: f64,
    #[serde(default = "yes")]
    pub tc_model: bool,
    #[serde(default = "yes")]
    pub resting_lift: bool,
}

impl Collapse {
    /// Both rules with time t_c.
    pub fn with_contact_time(contact_time: f64) -> Collapse {
        Collapse {
            contact_time,
            tc_model: true,
            resting_lift: true,
        }
    }
}

impl Default for Collapse {
    fn default() -> Self {
        Collapse::with_contact_time(DEFAULT_CONTACT_TIME)
    }
}

/// Numerical settings that trade speed against error (DESIGN.md §7). The defaults are what the
/// tests prove; the benchmark report shows what each costs and saves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    /// Cells are at least this many of their size class's largest diameter wide (≥ 1; wider
    /// cells mean fewer crossings and more pairs to test).
    #[serde(default = "unit_width")]
    pub cell_width: f64,
    /// Gap below which a grain touches the plate or a shaking lid, in σ: where the plate
    /// solver stops, and so (with what the clock resolves, 4·|speed|·ε·t) the largest gap
    /// it leaves at a contact.
    #[serde(default = "default_root_tolerance")]
    pub root_tolerance: f64,
    /// Grains are sorted in memory by cell every this many events per grain (0: never). It
    /// changes the speed of large runs, never the trajectory.
    #[serde(default = "default_sort_interval")]
    pub sort_interval: f64,
    /// Neighbour lists instead of testing the 27 cells around a grain, when above 0: how far a
    /// grain may move from where its list was built before it is built again, in largest
    /// diameters (wider skins mean longer lists built less often); 0 for cells. Only for a
    /// periodic box whose grains are within a factor 2 in size; the physics is the same, the
    /// trajectory differs by round-off. None (the default) chooses, see
    /// [`Scene::neighbour_skin`].
    #[serde(default)]
    pub neighbour_skin: Option<f64>,
}

fn unit_width() -> f64 {
    1.0
}

fn default_root_tolerance() -> f64 {
    DEFAULT_ROOT_TOLERANCE
}

fn default_sort_interval() -> f64 {
    20.0
}

/// The plate solver's default tolerance, in σ.
pub const DEFAULT_ROOT_TOLERANCE: f64 = 1e-12;

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            cell_width: 1.0,
            root_tolerance: DEFAULT_ROOT_TOLERANCE,
            sort_interval: default_sort_interval(),
            neighbour_skin: None,
        }
    }
}

fn is_default_numerics(n: &Numerics) -> bool {
    *n == Numerics::default()
}

/// A material for the collisions of grains of two species, overriding `grain_grain`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairMaterial {
    pub species: [u32; 2],
    pub material: Material,
}

/// A material for the collisions of one species with the container, overriding `grain_wall`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallMaterial {
    pub species: u32,
    pub material: Material,
}

/// White-noise heating (seed 5.2): every δt a few randomly chosen pairs of grains get opposite
/// velocity kicks, so momentum is conserved. Each grain is kicked on average every
/// `kick_interval` δ̄t with Δv = √(F·δ̄t)·G(0,1) per component, so that every velocity component
/// diffuses at d⟨v²⟩/dt = F whatever the interval (with every grain kicked at every δt this is
/// the seed's eq. 5.4). In a mixture a pair gets the impulses ±ξ·√(mᵢmⱼ), ξ of variance F·δ̄t
/// per component, so that the gas gains (3/2)·F·M of kinetic energy per unit time (M its total
/// mass).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heating {
    /// F, in g^{3/2}σ^{1/2} (velocity² per time).
    pub strength: f64,
    /// δ̄t per grain, in √(σ/g); by default a tenth of the Enskog mean free time at the initial
    /// temperature, as in the seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kick_interval: Option<f64>,
    /// Pairs kicked together at each kick time.
    #[serde(default = "one")]
    pub pairs: u32,
}

fn one() -> u32 {
    1
}

/// What a schedule entry changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Setting {
    /// Γ at the present frequency (the amplitude follows).
    Gamma(f64),
    /// f, keeping the amplitude (so Γ follows) and the phase.
    Frequency(f64),
    /// A₂, in σ.
    SubharmonicAmplitude(f64),
    /// Δφ₀, radians: a step in the subharmonic's phase.
    PhaseShift(f64),
    /// Δφ's modulation (depth 0 switches it off); it starts from zero at the change.
    Modulation(crate::plate::Modulation),
    /// μ of every grain–grain and grain–wall material.
    Friction(f64),
    /// e₀ of every grain–grain and grain–wall material.
    Restitution(f64),
    /// Every grain–grain material (pair overrides included).
    GrainGrain(Material),
    /// Every grain–wall material (species overrides included).
    GrainWall(Material),
}

/// One scheduled change, at phase `phase` of drive cycle `cycle` (cycles counted from t = 0).
/// A change of the plate's motion takes effect at the first instant from then at which the
/// plate's position is the same under the old and the new motion, so the plate never jumps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    pub cycle: u64,
    #[serde(default)]
    pub phase: f64,
    pub set: Setting,
}

/// Default t_c in units of √(σ/g) (about 40 ns for the seed's 165 µm grains): small enough
/// that about 0.6% of the collisions of the seed's quasi-2d layer at Γ = 3 are made elastic
/// (0.06% at 1e-6, 4% at 1e-4); a layer at rest then costs about 1/t_c events per grain and
/// unit time.
pub const DEFAULT_CONTACT_TIME: f64 = 1e-5;

/// Most grains a scene may hold.
pub const MAX_GRAINS: usize = 100_000_000;

/// Largest length of a container side, and height of a lid, in σ; and largest gravity, in g.
/// Far beyond any experiment, and small enough that cells and times stay finite.
pub const MAX_LENGTH: f64 = 1e9;
pub const MAX_GRAVITY: f64 = 1e6;

/// Largest collapse-protection time t_c, in √(σ/g): a grain's whole flight time between
/// collisions in a layer, where the TC model would make every collision elastic.
pub const MAX_CONTACT_TIME: f64 = 1.0;

/// The grains: species index, position, velocity and (for rough scenes) angular velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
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
    /// Per species-pair overrides of `grain_grain`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pair_materials: Vec<PairMaterial>,
    /// Per species overrides of `grain_wall`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub wall_materials: Vec<WallMaterial>,
    #[serde(default)]
    pub collapse: Collapse,
    /// Changes applied during the run, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<Change>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heating: Option<Heating>,
    #[serde(default, skip_serializing_if = "is_default_numerics")]
    pub numerics: Numerics,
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
        let smooth = self.grain_grain.is_smooth()
            && self.grain_wall.is_smooth()
            && self.pair_materials.iter().all(|p| p.material.is_smooth())
            && self.wall_materials.iter().all(|w| w.material.is_smooth());
        let gains_friction = self.schedule.iter().any(|c| match c.set {
            Setting::Friction(mu) => mu > 0.0,
            Setting::GrainGrain(m) | Setting::GrainWall(m) => !m.is_smooth(),
            _ => false,
        });
        !smooth || gains_friction
    }

    /// The grain–grain material of species a with b.
    pub fn material(&self, a: u32, b: u32) -> Material {
        self.pair_materials
            .iter()
            .rev()
            .find(|p| p.species == [a, b] || p.species == [b, a])
            .map_or(self.grain_grain, |p| p.material)
    }

    /// The grain–wall material of species a.
    pub fn wall_material(&self, a: u32) -> Material {
        self.wall_materials
            .iter()
            .rev()
            .find(|w| w.species == a)
            .map_or(self.grain_wall, |w| w.material)
    }

    /// The plate's highest reach over the whole schedule.
    pub fn highest_plate_reach(&self) -> f64 {
        let Some(mut d) = self.drive else {
            return 0.0;
        };
        let mut reach = d.max_height();
        for c in &self.schedule {
            match c.set {
                Setting::Gamma(gamma) => d = d.with_gamma(gamma, self.gravity),
                Setting::Frequency(f) => d.frequency = f,
                Setting::SubharmonicAmplitude(a2) => d.subharmonic_amplitude = a2,
                _ => {}
            }
            reach = reach.max(d.max_height());
        }
        reach
    }

    pub fn max_diameter(&self) -> f64 {
        self.species.iter().map(|s| s.diameter).fold(0.0, f64::max)
    }

    /// Checks every field, then the initial configuration: grains inside the container and
    /// not overlapping. Nothing is built until this passes.
    pub fn validate(&self) -> Result<()> {
        check_range("gravity", self.gravity, 0.0, MAX_GRAVITY)?;
        check_species(&self.species)?;
        for (k, s) in self.species.iter().enumerate() {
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
        let species_count = self.species.len() as u32;
        let check_species = |field: String, s: u32| {
            if s < species_count {
                Ok(())
            } else {
                Err(Error::invalid(
                    field,
                    s,
                    format!("must index the {species_count} species"),
                ))
            }
        };
        for (k, p) in self.pair_materials.iter().enumerate() {
            check_species(format!("pair_materials[{k}].species[0]"), p.species[0])?;
            check_species(format!("pair_materials[{k}].species[1]"), p.species[1])?;
            p.material
                .validate(&format!("pair_materials[{k}].material"))?;
        }
        for (k, w) in self.wall_materials.iter().enumerate() {
            check_species(format!("wall_materials[{k}].species"), w.species)?;
            w.material
                .validate(&format!("wall_materials[{k}].material"))?;
        }
        self.validate_schedule()?;
        self.validate_heating()?;
        if self.gravity > 0.0 {
            // Under gravity a grain can rest; t_c > 0 is what bounds the events it costs.
            check_positive("collapse.contact_time", self.collapse.contact_time)?;
        }
        check_range(
            "collapse.contact_time",
            self.collapse.contact_time,
            0.0,
            MAX_CONTACT_TIME,
        )?;
        check_range("numerics.cell_width", self.numerics.cell_width, 1.0, 100.0)?;
        check_range(
            "numerics.root_tolerance",
            self.numerics.root_tolerance,
            1e-15,
            1e-3,
        )?;
        check_range(
            "numerics.sort_interval",
            self.numerics.sort_interval,
            0.0,
            1e9,
        )?;
        if let Some(skin) = self.numerics.neighbour_skin {
            check_range("numerics.neighbour_skin", skin, 0.0, 1.0)?;
        }
        let sigma_max = self.max_diameter();
        let names = [
            "container.size[0]",
            "container.size[1]",
            "container.size[2]",
        ];
        for (axis, name) in names.iter().enumerate() {
            check_positive(name, self.container.size[axis])?;
            check_range(name, self.container.size[axis], 0.0, MAX_LENGTH)?;
        }
        let c = &self.container;
        if c.is_cylinder() && (c.x != Side::Walls || c.y != Side::Walls || c.size[0] != c.size[1]) {
            return Err(Error::invalid(
                "container.shape",
                "cylinder",
                format!(
                    "a cylinder needs x and y walls and a square (size[0] = size[1]; got {} × {})",
                    c.size[0], c.size[1]
                ),
            ));
        }
        if (c.walls_shake || c.lid_shakes) && !self.has_plate() {
            return Err(Error::invalid(
                if c.walls_shake {
                    "container.walls_shake"
                } else {
                    "container.lid_shakes"
                },
                true,
                "walls can shake only with a plate (container.z)",
            ));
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
                if self.container.size[2] < sigma_max {
                    return Err(Error::invalid(
                        names[2],
                        self.container.size[2],
                        format!("must hold the largest grain ({sigma_max})"),
                    ));
                }
                let drive = self.drive.as_ref().ok_or_else(|| {
                    Error::invalid(
                        "drive",
                        "none",
                        "a plate needs a drive (amplitude 0 for a still plate)",
                    )
                })?;
                drive.validate(self.gravity)?;
                if let Some(lid) = lid {
                    check_range("lid", lid, -MAX_LENGTH, MAX_LENGTH)?;
                    if self.container.lid_shakes {
                        if !lid.is_finite() || lid < sigma_max {
                            return Err(Error::invalid(
                                "lid",
                                lid,
                                format!("a lid shaking with the plate must stand at least a diameter ({sigma_max}) above it"),
                            ));
                        }
                    } else {
                        let lowest = self.highest_plate_reach() + sigma_max;
                        if !lid.is_finite() || lid < lowest {
                            return Err(Error::invalid(
                                "lid",
                                lid,
                                format!("must be above the plate's highest reach plus a diameter ({lowest})"),
                            ));
                        }
                    }
                } else if self.container.lid_shakes {
                    return Err(Error::invalid(
                        "container.lid_shakes",
                        true,
                        "needs a lid (container.z.lid)",
                    ));
                }
            }
        }
        self.validate_neighbour_lists()?;
        self.validate_grains()
    }

    /// Neighbour lists take a periodic box, grains of one size class (within a factor 2, as
    /// the cells of one grid) and every side long enough for three cells a list reach
    /// σ_max(1 + 2·skin) wide, so that each cell around a grain is a different image.
    fn validate_neighbour_lists(&self) -> Result<()> {
        match self.numerics.neighbour_skin {
            Some(skin) if skin > 0.0 => match self.neighbour_lists_refused(skin) {
                Some(why) => Err(Error::invalid("numerics.neighbour_skin", skin, why)),
                None => Ok(()),
            },
            _ => Ok(()),
        }
    }

    /// The skin of the neighbour lists the engine uses, in largest diameters, 0 for cells:
    /// the one asked for, or else 0.3 where lists fit and the packing fraction is 1/3 or
    /// more, cells otherwise. Measured on elastic gases of 10 976 grains, lists beat cells
    /// from φ ≈ 0.33 on (by half at φ = 0.45) and lose a little below, where grains leave
    /// their skins after a collision or two. Of the skins, 0.3 ran 3–5% faster than 0.25 at
    /// φ = 0.35, 0.40 and 0.50 and as fast at 0.45, and 12% faster at 10⁶ grains and
    /// φ = 0.45, where a rebuild's reads come from memory; 0.35 lost 5% at 10 976 grains.
    pub fn neighbour_skin(&self) -> f64 {
        const AUTO_SKIN: f64 = 0.3;
        self.numerics.neighbour_skin.unwrap_or_else(|| {
            let dense = self.packing_fraction() >= 1.0 / 3.0;
            if dense && self.neighbour_lists_refused(AUTO_SKIN).is_none() {
                AUTO_SKIN
            } else {
                0.0
            }
        })
    }

    /// Volume of the grains over the container's.
    pub fn packing_fraction(&self) -> f64 {
        let grains: f64 = self
            .grains
            .species
            .iter()
            .map(|&s| self.species[s as usize].diameter.powi(3))
            .sum::<f64>()
            * std::f64::consts::PI
            / 6.0;
        let c = &self.container;
        let area = if c.is_cylinder() {
            std::f64::consts::PI / 4.0 * c.size[0] * c.size[0]
        } else {
            c.size[0] * c.size[1]
        };
        grains / (area * c.size[2])
    }

    /// Why neighbour lists with this skin do not fit the scene, if they do not.
    fn neighbour_lists_refused(&self, skin: f64) -> Option<String> {
        let c = &self.container;
        if c.x != Side::Periodic || c.y != Side::Periodic || c.z != Vertical::Periodic {
            Some("neighbour lists need a box periodic along x, y and z".to_string())
        } else if c.is_cylinder() {
            Some("neighbour lists need a box, not a cylinder".to_string())
        } else {
            let smallest = self
                .species
                .iter()
                .map(|s| s.diameter)
                .fold(f64::INFINITY, f64::min);
            let largest = self.max_diameter();
            let shortest = c.size.iter().copied().fold(f64::INFINITY, f64::min);
            let needed = 3.0 * largest * (1.0 + 2.0 * skin);
            if largest > 2.0 * smallest {
                Some(format!(
                    "neighbour lists need diameters within a factor 2 (here {smallest} to {largest}); use cells (0)"
                ))
            } else if shortest < needed {
                Some(format!(
                    "neighbour lists with this skin need every side at least {needed} long (the shortest is {shortest}); use a smaller skin or cells (0)"
                ))
            } else {
                None
            }
        }
    }

    fn validate_schedule(&self) -> Result<()> {
        if self.schedule.is_empty() {
            return Ok(());
        }
        if self.drive.is_none() {
            return Err(Error::invalid(
                "schedule",
                format!("{} changes", self.schedule.len()),
                "changes are timed by drive cycles and need a driven plate",
            ));
        }
        let mut previous = (0u64, 0.0f64);
        // The drive as each change leaves it, which must be one a scene could start with.
        let mut drive = self.drive.expect("checked above");
        for (k, c) in self.schedule.iter().enumerate() {
            let field = |name: &str| format!("schedule[{k}].{name}");
            if !(0.0..1.0).contains(&c.phase) {
                return Err(Error::invalid(field("phase"), c.phase, "in [0, 1)"));
            }
            if (c.cycle, c.phase) < previous {
                return Err(Error::invalid(
                    field("cycle"),
                    c.cycle as f64 + c.phase,
                    format!(
                        "changes must come in time order (the one before is at cycle {} + {})",
                        previous.0, previous.1
                    ),
                ));
            }
            previous = (c.cycle, c.phase);
            let set = |name: &str| format!("schedule[{k}].set.{name}");
            match c.set {
                Setting::Gamma(x) => check_non_negative(&set("gamma"), x)?,
                Setting::Frequency(x) => check_positive(&set("frequency"), x)?,
                Setting::SubharmonicAmplitude(x) => {
                    check_non_negative(&set("subharmonic_amplitude"), x)?
                }
                Setting::PhaseShift(x) => {
                    if !x.is_finite() {
                        return Err(Error::invalid(set("phase_shift"), x, "must be finite"));
                    }
                }
                Setting::Modulation(m) => {
                    check_non_negative(&set("modulation.depth"), m.depth)?;
                    check_positive(&set("modulation.frequency"), m.frequency)?;
                }
                Setting::Friction(x) => check_non_negative(&set("friction"), x)?,
                Setting::Restitution(x) => check_range(&set("restitution"), x, 0.0, 1.0)?,
                Setting::GrainGrain(m) => m.validate(&set("grain_grain"))?,
                Setting::GrainWall(m) => m.validate(&set("grain_wall"))?,
            }
            if let Some(changed) = drive.with_setting(&c.set, self.gravity) {
                if let Err(refused) = changed.validate(self.gravity) {
                    return Err(Error::invalid(
                        format!("schedule[{k}].set"),
                        format!("{:?}", c.set),
                        format!("it would leave a drive that is refused: {refused}"),
                    ));
                }
                drive = changed;
            }
        }
        Ok(())
    }

    fn validate_heating(&self) -> Result<()> {
        let Some(h) = self.heating else {
            return Ok(());
        };
        if self.gravity != 0.0 {
            return Err(Error::invalid(
                "gravity",
                self.gravity,
                "must be 0 in a heated gas (heating)",
            ));
        }
        check_positive("heating.strength", h.strength)?;
        check_range("heating.strength", h.strength, 0.0, 1e12)?;
        if let Some(dt) = h.kick_interval {
            // Kicks far closer than any collision would only stall the clock.
            check_range("heating.kick_interval", dt, 1e-9, 1e9)?;
        }
        if h.pairs == 0 || 2 * h.pairs as usize > self.n() {
            return Err(Error::invalid(
                "heating.pairs",
                h.pairs,
                format!("at least 1 and at most half the grains ({})", self.n() / 2),
            ));
        }
        Ok(())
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
        if c.is_cylinder() {
            let radius = 0.5 * c.size[0];
            let (dx, dy) = (p[0] - radius, p[1] - radius);
            if (dx * dx + dy * dy).sqrt() > radius - r {
                return Err(outside(format!(
                    "the cylinder of diameter {} has its axis at ({radius}, {radius})",
                    c.size[0]
                )));
            }
        }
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
                    let lid = if c.lid_shakes { lid + plate } else { lid };
                    if p[2] + r > lid {
                        return Err(outside(format!("above the lid at z = {lid}")));
                    }
                }
            }
        }
        Ok(())
    }
}
