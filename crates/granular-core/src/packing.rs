//! Dense initial states by Lubachevsky–Stillinger growth: grains placed at random at a low
//! packing fraction swell in an event-driven run of elastic hard spheres until they reach
//! their final diameters. The grains stay a thermal gas throughout, so they find room for one
//! another and reach packing fractions above 0.6 without any overlap, which random placement
//! (stuck near 0.38) or pushing overlaps apart cannot do reliably.
//!
//! Every diameter at time t ≤ 0 is s(t)·σ_k, s growing at a constant rate ṡ in each of two
//! stages: fast through the dilute fluid, slowly from φ = 0.5 on, with s = 1 + ṡ·t in the
//! last one, so the growth ends at t = 0 with every grain at exactly its species' diameter.
//! It is the region, not the grains, that is sized to the target: the number of grains is
//! given and the region's free lengths are fitted around them, so the packing fraction is the
//! one asked for up to round-off and is never overshot. Masses in the growth are σ_k³ and the
//! temperature is held at 1 by rescaling the velocities now and then, which removes the heat
//! the growth puts in. A target beyond the jamming point is refused once the pressure shows
//! that the grains will jam short of it. Units: σ (reference diameter) = 1.
//!
//! [`grow`] makes a [`Packing`]; [`Packing::into_scene`] (or [`dense_scene`] for both steps)
//! turns it into a [`Scene`]: a dense gas in a periodic box, or a layer resting on a plate.

use glam::DVec3;

use crate::collision::Material;
use crate::error::{check_non_negative, check_positive, Error, Result};
use crate::plate::Drive;
use crate::presets::split;
use crate::rng::Rng;
use crate::scene::{
    check_composition, check_species, Collapse, Container, Grains, Scene, Side, Species, Vertical,
    MAX_GRAINS,
};

/// A box [0, L_x) × [0, L_y) × [0, L_z) to fill, lengths in σ. Axes that are not periodic have
/// hard flat walls at 0 and L.
///
/// The lengths along the `fitted` axes are scaled by one common factor so that the grains fill
/// the box at exactly the packing fraction asked; along those axes only the ratios of `size`
/// count. The other lengths are kept as given.
///
/// Walls order the grains next to them into layers with gaps, so a walled region jams below
/// the bulk's random close packing: a layer 9σ thick between floor and ceiling near 0.62, a
/// cube walled all round near 0.59 with 1000 grains and 0.61 with 3000.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    pub size: [f64; 3],
    pub periodic: [bool; 3],
    pub fitted: [bool; 3],
}

impl Region {
    /// A periodic cube whose side follows from the grains and the packing fraction: a dense
    /// gas, or the bulk of a packing.
    pub fn periodic_cube() -> Region {
        Region {
            size: [1.0; 3],
            periodic: [true; 3],
            fitted: [true; 3],
        }
    }

    /// A layer on a floor: periodic across `lx` × `ly` (in σ), with walls at z = 0 and at the
    /// height that the grains and the packing fraction fix. As a scene, the floor becomes the
    /// plate and the ceiling is taken away.
    pub fn layer(lx: f64, ly: f64) -> Region {
        Region {
            size: [lx, ly, 1.0],
            periodic: [true, true, false],
            fitted: [false, false, true],
        }
    }
}

/// What to pack: `n` grains of the given species in the number fractions `composition`, at
/// the packing fraction φ (the volume of the grains over that of the region).
#[derive(Debug, Clone, PartialEq)]
pub struct PackingRequest {
    pub n: usize,
    /// The grains' diameters, and the masses and inertia factors a scene made from the
    /// packing gives them.
    pub species: Vec<Species>,
    /// Number fraction of each species; they sum to 1. The counts are n times these, rounded
    /// by largest remainder ([`split`]).
    pub composition: Vec<f64>,
    /// φ at the final size, at most [`MAX_PACKING_FRACTION`]. Grains of one size jam near 0.64
    /// and are refused beyond; mixtures reach higher (0.645 for ratio 1.4 half and half, 0.70
    /// for ratio 4 with one percent large grains).
    pub packing_fraction: f64,
    pub region: Region,
    /// Seed of the random start (and of the velocities of a scene made from the packing).
    pub seed: u64,
}

/// A packing without overlaps, every grain at its species' diameter and inside the region.
#[derive(Debug, Clone, PartialEq)]
pub struct Packing {
    /// The region's lengths after fitting, in σ.
    pub size: [f64; 3],
    pub periodic: [bool; 3],
    pub species: Vec<Species>,
    /// Species of each grain, an index into `species`.
    pub grain_species: Vec<u32>,
    /// Centres, in σ: inside [0, L) along periodic axes and at least a radius from every wall.
    pub positions: Vec<[f64; 3]>,
    /// φ of these grains in this region: the target up to round-off.
    pub packing_fraction: f64,
    pub seed: u64,
    /// Events of the growth run (collisions, cell crossings and stale predictions): its cost.
    pub events: u64,
}

/// Largest packing fraction accepted at all; anything denser is out of reach of a random
/// packing of spheres of a few sizes.
pub const MAX_PACKING_FRACTION: f64 = 0.70;

/// Packing fraction of the random placement the growth starts from (or half the target).
const START_PACKING_FRACTION: f64 = 0.2;
/// ṡ, the relative growth rate of the final stage, against a thermal speed of 1 for unit
/// grains. Slower growth jams closer to random close packing, at proportionally more cost:
/// grains of one size in a periodic box jam at 0.641 when grown at 0.02 throughout, 0.634 at
/// 0.05 and 0.622 at 0.1.
const GROWTH_RATE: f64 = 0.02;
/// ṡ of the first stage, up to a fluid of [`SLOW_FROM`]: that fluid relaxes about as fast as
/// it is compressed. The stage saves a third of the events, and lowers the jamming point by
/// about 0.002 (to 0.640 for one size in a periodic box).
const FAST_GROWTH_RATE: f64 = 0.1;
/// Packing fraction where the final stage begins, or the target less [`SLOW_SPAN`] if lower.
const SLOW_FROM: f64 = 0.5;
const SLOW_SPAN: f64 = 0.1;
/// Largest overlap accepted in the result, relative to the contact distance.
const OVERLAP_TOLERANCE: f64 = 1e-12;
/// Random places tried for one grain at the start before giving up.
const PLACEMENT_TRIES: u32 = 100_000;
/// Collisions per grain between two velocity rescalings.
const COLLISIONS_PER_RESCALE: u64 = 2;
/// Compressibility factor Z = PV/(NT) above which the jamming point φ_J is estimated from
/// the free-volume law of a nearly jammed packing, Z ≈ 3/(1 − φ/φ_J) (Salsburg and Wood):
/// from here on it gives φ_J to about 1e-3, and a target beyond φ_J is refused at once.
const ESTIMATE_JAMMING_ABOVE: f64 = 50.0;
/// Collisions per grain per unit time above which the packing counts as jammed: the gaps
/// have shrunk to about 1e-5 of a diameter, far below those of a packing that still grows.
const JAMMED_COLLISION_RATE: f64 = 1e5;
/// Events per grain above which the packing counts as jammed: the bound on the work.
const MAX_EVENTS_PER_GRAIN: u64 = 5_000;
/// Species whose diameters are within this factor share one cell grid.
const CLASS_SPREAD: f64 = 2.0;
/// Shortest periodic length, in largest diameters (what a scene requires).
const PERIODIC_MIN: f64 = 3.0;
/// Mixes the seed into a stream of its own for a scene's velocities.
const VELOCITY_STREAM: u64 = 0x7E10_C17E_5EED_0001;

const NONE: u32 = u32::MAX;

/// Fills the request's region with its grains at the requested packing fraction.
///
/// The input is checked by name before anything runs. A target that the growth cannot reach
/// (the grains jam first) is refused naming `packing_fraction`, after a bounded amount of
/// work (at most a few thousand events per grain).
pub fn grow(request: &PackingRequest) -> Result<Packing> {
    let plan = plan(request)?;
    let mut packer = Packer::new(request, &plan)?;
    packer.run(request.packing_fraction)?;
    packer.finish(request, &plan)
}

/// What a packing becomes as a scene, besides its grains and container.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    pub grain_grain: Material,
    pub grain_wall: Material,
    /// Granular temperature T = m⟨v_x²⟩ of the initial velocities (Maxwellian, total momentum
    /// zero), in units of m g σ; 0 starts every grain at rest.
    pub temperature: f64,
}

impl Default for SceneOptions {
    /// Smooth elastic grains at T = 1: a dense hard-sphere gas.
    fn default() -> Self {
        SceneOptions {
            grain_grain: Material::smooth_elastic(),
            grain_wall: Material::smooth_elastic(),
            temperature: 1.0,
        }
    }
}

impl SceneOptions {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<()> {
        self.grain_grain.validate("grain_grain")?;
        self.grain_wall.validate("grain_wall")?;
        check_non_negative("temperature", self.temperature)
    }
}

impl Packing {
    /// A scene of these grains in this region, validated.
    ///
    /// The horizontal axes keep their periodicity or walls. A periodic z makes a gas without
    /// gravity; walls along z make a layer under gravity g = 1 on a still plate at z = 0 (the
    /// lower wall) with no lid (the upper wall is dropped; `container.size[2]` keeps its height
    /// as the neighbour grid's hint). Collapse protection is the default one.
    pub fn into_scene(self, options: &SceneOptions) -> Result<Scene> {
        options.validate()?;
        let side = |a: usize| {
            if self.periodic[a] {
                Side::Periodic
            } else {
                Side::Walls
            }
        };
        let (z, gravity, drive) = if self.periodic[2] {
            (Vertical::Periodic, 0.0, None)
        } else {
            (Vertical::Plate { lid: None }, 1.0, Some(Drive::still()))
        };
        let masses: Vec<f64> = self
            .grain_species
            .iter()
            .map(|&k| self.species[k as usize].mass)
            .collect();
        let velocities = thermal_velocities(&masses, options.temperature, self.seed);
        let scene = Scene {
            container: Container::new(self.size, side(0), side(1), z),
            gravity,
            drive,
            species: self.species,
            grain_grain: options.grain_grain,
            grain_wall: options.grain_wall,
            pair_materials: Vec::new(),
            wall_materials: Vec::new(),
            collapse: Collapse::default(),
            schedule: Vec::new(),
            heating: None,
            numerics: Default::default(),
            seed: self.seed,
            grains: Grains {
                species: self.grain_species,
                positions: self.positions,
                velocities,
                angular_velocities: None,
            },
        };
        scene.validate()?;
        Ok(scene)
    }
}

/// [`grow`] then [`Packing::into_scene`], checking the options before the growth runs.
pub fn dense_scene(request: &PackingRequest, options: &SceneOptions) -> Result<Scene> {
    options.validate()?;
    grow(request)?.into_scene(options)
}

/// Maxwellian velocities at temperature T for grains of these masses, total momentum zero and
/// Σ m v² = 3NT exactly.
fn thermal_velocities(masses: &[f64], temperature: f64, seed: u64) -> Vec<[f64; 3]> {
    if temperature == 0.0 {
        return vec![[0.0; 3]; masses.len()];
    }
    let mut rng = Rng::new(seed ^ VELOCITY_STREAM);
    let mut v: Vec<DVec3> = masses
        .iter()
        .map(|&m| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * (temperature / m).sqrt())
        .collect();
    let total_mass: f64 = masses.iter().sum();
    let drift = v.iter().zip(masses).map(|(v, &m)| m * *v).sum::<DVec3>() / total_mass;
    let mut twice_kinetic = 0.0;
    for (v, &m) in v.iter_mut().zip(masses) {
        *v -= drift;
        twice_kinetic += m * v.length_squared();
    }
    if twice_kinetic > 0.0 {
        let factor = (3.0 * masses.len() as f64 * temperature / twice_kinetic).sqrt();
        v.iter_mut().for_each(|v| *v *= factor);
    }
    v.iter().map(|v| v.to_array()).collect()
}

/// The checked request: grains per species and the fitted region.
struct Plan {
    counts: Vec<usize>,
    size: [f64; 3],
}

/// Checks the request field by field and fits the region.
fn plan(request: &PackingRequest) -> Result<Plan> {
    let PackingRequest {
        n,
        ref species,
        ref composition,
        packing_fraction,
        region,
        ..
    } = *request;
    if n == 0 || n > MAX_GRAINS {
        return Err(Error::invalid(
            "n",
            n,
            format!("must be between 1 and {MAX_GRAINS} grains"),
        ));
    }
    check_species(species)?;
    check_composition(composition, species.len())?;
    if !packing_fraction.is_finite()
        || packing_fraction <= 0.0
        || packing_fraction > MAX_PACKING_FRACTION
    {
        return Err(Error::invalid(
            "packing_fraction",
            packing_fraction,
            format!(
                "must be a finite number in (0, {MAX_PACKING_FRACTION}]: random packings jam before anything denser"
            ),
        ));
    }
    for (a, &length) in region.size.iter().enumerate() {
        check_positive(&format!("region.size[{a}]"), length)?;
    }
    if region.fitted == [false; 3] {
        return Err(Error::invalid(
            "region.fitted",
            format!("{:?}", region.fitted),
            "must fit at least one axis: with n and packing_fraction given, the region's volume follows",
        ));
    }

    let counts = split(n, composition);
    let grain_volume = grain_volume(&counts, species);
    // The region's volume is the grains' over φ; the fitted lengths share what the fixed ones
    // leave.
    let fitted = region.fitted.iter().filter(|&&f| f).count();
    let volume: f64 = region.size.iter().product();
    let factor = (grain_volume / (packing_fraction * volume)).powf(1.0 / fitted as f64);
    let mut size = region.size;
    for (length, &fit) in size.iter_mut().zip(&region.fitted) {
        if fit {
            *length *= factor;
        }
    }

    let largest = species.iter().map(|s| s.diameter).fold(0.0, f64::max);
    for (a, &length) in size.iter().enumerate() {
        let (short, rule) = if region.periodic[a] {
            (
                length < PERIODIC_MIN * largest,
                format!("at least {PERIODIC_MIN} of the largest diameter ({largest}) along a periodic axis"),
            )
        } else {
            (
                length <= largest,
                format!("more than the largest diameter ({largest}) between walls"),
            )
        };
        if !short {
            continue;
        }
        return Err(if region.fitted[a] {
            Error::invalid(
                "n",
                n,
                format!(
                    "is too few grains: region.size[{a}] would be fitted to {length}, and must be {rule}"
                ),
            )
        } else {
            Error::invalid(
                format!("region.size[{a}]"),
                length,
                format!("must be {rule}"),
            )
        });
    }
    Ok(Plan { counts, size })
}

fn sphere_volume(diameter: f64) -> f64 {
    std::f64::consts::PI / 6.0 * diameter * diameter * diameter
}

/// Volume of `counts[k]` grains of each species k.
fn grain_volume(counts: &[usize], species: &[Species]) -> f64 {
    counts
        .iter()
        .zip(species)
        .map(|(&c, s)| c as f64 * sphere_volume(s.diameter))
        .sum()
}

/// Time to contact of a pair whose squared gap function is c + 2bτ + aτ² (c: gap now, b: half
/// its rate, a: relative speed squared minus the contact's growth speed squared), if it comes
/// before about `horizon`; a pair touching by round-off meets now if it closes.
fn contact_delay(a: f64, b: f64, c: f64, horizon: f64) -> Option<f64> {
    if c <= 0.0 {
        return if b < 0.0 {
            Some(0.0)
        } else if a < 0.0 {
            // Separating slower than the contact grows: the growth catches up.
            Some(-2.0 * b / a)
        } else {
            None
        };
    }
    if a >= 0.0 && (b >= 0.0 || c > -2.0 * b * horizon * (1.0 + 1e-12)) {
        // No root ahead, or one no earlier than c/(−2b), which is past the horizon.
        return None;
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    Some(if b < 0.0 {
        c / (-b + disc.sqrt())
    } else {
        (b + disc.sqrt()) / -a
    })
}

/// Separation speed after a collision whose normal separation speed was `normal` and whose
/// contact distance grows at `spread`: elastic in the frame of the growing contact, and at
/// least twice the growth, so that the pair always leaves its contact behind.
fn outgoing_speed(normal: f64, spread: f64) -> f64 {
    (2.0 * spread - normal).max(2.0 * spread)
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    End,
    Pair { partner: u32, counter: u32 },
    Wall { axis: u8, upper: bool },
    Cross { axis: u8, upper: bool },
}

#[derive(Debug, Clone, Copy)]
struct Event {
    time: f64,
    kind: Kind,
}

/// An indexed binary heap of one event time per grain; ties go to the lower grain index so
/// that runs are deterministic.
struct Heap {
    entries: Vec<(f64, u32)>,
    slot: Vec<u32>,
}

impl Heap {
    fn new(n: usize) -> Heap {
        Heap {
            entries: (0..n as u32).map(|i| (f64::INFINITY, i)).collect(),
            slot: (0..n as u32).collect(),
        }
    }

    fn top(&self) -> (usize, f64) {
        let (t, i) = self.entries[0];
        (i as usize, t)
    }

    fn set(&mut self, i: usize, t: f64) {
        let k = self.slot[i] as usize;
        let old = self.entries[k].0;
        self.entries[k].0 = t;
        if t < old {
            self.sift_up(k);
        } else {
            self.sift_down(k);
        }
    }

    fn before(a: (f64, u32), b: (f64, u32)) -> bool {
        a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
    }

    fn put(&mut self, k: usize, item: (f64, u32)) {
        self.entries[k] = item;
        self.slot[item.1 as usize] = k as u32;
    }

    fn sift_up(&mut self, mut k: usize) {
        let item = self.entries[k];
        while k > 0 {
            let parent = (k - 1) / 2;
            if !Heap::before(item, self.entries[parent]) {
                break;
            }
            self.put(k, self.entries[parent]);
            k = parent;
        }
        self.put(k, item);
    }

    fn sift_down(&mut self, mut k: usize) {
        let item = self.entries[k];
        let n = self.entries.len();
        loop {
            let left = 2 * k + 1;
            if left >= n {
                break;
            }
            let right = left + 1;
            let child = if right < n && Heap::before(self.entries[right], self.entries[left]) {
                right
            } else {
                left
            };
            if !Heap::before(self.entries[child], item) {
                break;
            }
            self.put(k, self.entries[child]);
            k = child;
        }
        self.put(k, item);
    }
}

/// A regular grid of cells at least one class diameter wide.
struct Grid {
    width: DVec3,
    count: [usize; 3],
    head: Vec<u32>,
}

impl Grid {
    fn new(size: DVec3, diameter: f64, n: usize) -> Grid {
        // A dilute packing in a huge region needs no more than a few cells per grain.
        let limit = (16 * n).max(1 << 16) as f64;
        let mut width = diameter;
        let count = loop {
            let count = size
                .to_array()
                .map(|l| ((l / width).floor() as usize).max(1));
            if count.iter().map(|&c| c as f64).product::<f64>() <= limit {
                break count;
            }
            width *= 1.25;
        };
        Grid {
            width: size / DVec3::from_array(count.map(|c| c as f64)),
            count,
            head: vec![NONE; count.iter().product()],
        }
    }

    fn index(&self, k: [u32; 3]) -> usize {
        k[0] as usize + self.count[0] * (k[1] as usize + self.count[1] * k[2] as usize)
    }

    fn locate(&self, p: DVec3) -> [u32; 3] {
        let mut k = [0u32; 3];
        for a in 0..3 {
            let x = (p[a] / self.width[a]).floor();
            k[a] = x.clamp(0.0, (self.count[a] - 1) as f64) as u32;
        }
        k
    }
}

/// Consecutive cells of one grid axis, wrapped around a periodic axis: the first cell, the
/// periodic image offset there, and how many.
#[derive(Debug, Clone, Copy)]
struct Span {
    first: usize,
    shift: f64,
    len: usize,
    count: usize,
    length: f64,
}

impl Span {
    fn cells(self) -> impl Iterator<Item = (usize, f64)> {
        let (mut k, mut shift) = (self.first, self.shift);
        (0..self.len).map(move |_| {
            let cell = (k, shift);
            k += 1;
            if k == self.count {
                k = 0;
                shift += self.length;
            }
            cell
        })
    }
}

#[derive(Debug, Clone, Copy)]
struct Grain {
    /// Position and velocity at `time`.
    position: DVec3,
    velocity: DVec3,
    time: f64,
    /// Final diameter.
    diameter: f64,
    mass: f64,
    class: u32,
    cell: [u32; 3],
    /// Bumped at every change of velocity, which makes the partners' predictions stale.
    counter: u32,
}

/// The growth run: grains with lazily advanced states, one predicted event each, and a linked
/// cell list per class of similar sizes.
struct Packer {
    size: DVec3,
    periodic: [bool; 3],
    species: Vec<u32>,
    grains: Vec<Grain>,
    events: Vec<Event>,
    heap: Heap,
    grids: Vec<Grid>,
    /// Largest contact distance between classes a and b, at [a · classes + b].
    reach: Vec<f64>,
    next: Vec<u32>,
    prev: Vec<u32>,
    now: f64,
    /// ṡ of the present stage, the time it ends and s there: s(t) = s_end + ṡ (t − t_end).
    rate: f64,
    stage_end: f64,
    scale_at_end: f64,
    /// Σ σ_ij J_ij over the pair collisions since the last rescaling (J the impulse): the
    /// collisional virial, which gives the pressure.
    virial: f64,
    processed: u64,
    packing_fraction: f64,
}

impl Packer {
    /// Places the grains at random, without overlap, at the starting size and temperature.
    fn new(request: &PackingRequest, plan: &Plan) -> Result<Packer> {
        let diameters: Vec<f64> = request.species.iter().map(|s| s.diameter).collect();
        let size = DVec3::from_array(plan.size);
        let periodic = request.region.periodic;
        let n = request.n;
        let packing_fraction = request.packing_fraction;

        // Species sorted by diameter fall into classes of similar size, one grid each.
        let mut by_size: Vec<usize> = (0..diameters.len()).collect();
        by_size.sort_by(|&a, &b| diameters[a].total_cmp(&diameters[b]).then(a.cmp(&b)));
        let mut class_of = vec![0u32; diameters.len()];
        let mut class_diameters: Vec<f64> = Vec::new();
        let mut smallest = f64::INFINITY;
        for &k in &by_size {
            if class_diameters.is_empty() || diameters[k] > CLASS_SPREAD * smallest {
                smallest = diameters[k];
                class_diameters.push(diameters[k]);
            }
            *class_diameters.last_mut().expect("a class was just opened") = diameters[k];
            class_of[k] = (class_diameters.len() - 1) as u32;
        }
        let classes = class_diameters.len();
        let grids = class_diameters
            .iter()
            .map(|&d| Grid::new(size, d, n))
            .collect();
        let reach = (0..classes * classes)
            .map(|ab| 0.5 * (class_diameters[ab / classes] + class_diameters[ab % classes]))
            .collect();

        // s at the start and where the final stage begins; the growth ends with s = 1 at t = 0.
        let start_fraction = START_PACKING_FRACTION.min(0.5 * packing_fraction);
        let slow_fraction = SLOW_FROM
            .min(packing_fraction - SLOW_SPAN)
            .max(start_fraction);
        let start = (start_fraction / packing_fraction).cbrt();
        let slow = (slow_fraction / packing_fraction).cbrt();
        let stage_end = (slow - 1.0) / GROWTH_RATE;
        let now = stage_end - (slow - start) / FAST_GROWTH_RATE;
        let mut species = Vec::with_capacity(n);
        for (k, &c) in plan.counts.iter().enumerate() {
            species.extend(std::iter::repeat_n(k as u32, c));
        }
        let mut rng = Rng::new(request.seed);
        let grains = species
            .iter()
            .map(|&k| {
                let d = diameters[k as usize];
                let mass = d * d * d;
                let velocity = DVec3::new(rng.normal(), rng.normal(), rng.normal()) / mass.sqrt();
                Grain {
                    position: DVec3::ZERO,
                    velocity,
                    time: now,
                    diameter: d,
                    mass,
                    class: class_of[k as usize],
                    cell: [0; 3],
                    counter: 0,
                }
            })
            .collect();
        let mut packer = Packer {
            size,
            periodic,
            species,
            grains,
            events: vec![
                Event {
                    time: 0.0,
                    kind: Kind::End
                };
                n
            ],
            heap: Heap::new(n),
            grids,
            reach,
            next: vec![NONE; n],
            prev: vec![NONE; n],
            now,
            rate: FAST_GROWTH_RATE,
            stage_end,
            scale_at_end: slow,
            virial: 0.0,
            processed: 0,
            packing_fraction,
        };
        packer.thermalize();

        // Largest grains first, while there is still room for them.
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| {
            let (da, db) = (packer.grains[a].diameter, packer.grains[b].diameter);
            db.total_cmp(&da).then(a.cmp(&b))
        });
        for i in order {
            packer.place(i, start, &mut rng)?;
        }
        Ok(packer)
    }

    /// Puts grain i at a random free place for scale `scale`.
    fn place(&mut self, i: usize, scale: f64, rng: &mut Rng) -> Result<()> {
        let g = self.grains[i];
        let radius = 0.5 * scale * g.diameter;
        let grid = &self.grids[g.class as usize];
        for _ in 0..PLACEMENT_TRIES {
            let mut p = DVec3::ZERO;
            for a in 0..3 {
                p[a] = if self.periodic[a] {
                    rng.uniform() * self.size[a]
                } else {
                    radius + rng.uniform() * (self.size[a] - 2.0 * radius)
                };
            }
            let cell = grid.locate(p);
            let mut free = true;
            self.for_each_near(g.class as usize, cell, |j, shift| {
                let h = &self.grains[j];
                let contact = 0.5 * scale * (g.diameter + h.diameter);
                free &= (p - h.position - shift).length_squared() >= contact * contact;
            });
            if free {
                self.grains[i].position = p;
                self.link(i, cell);
                return Ok(());
            }
        }
        Err(Error::invalid(
            "packing_fraction",
            self.packing_fraction,
            format!(
                "found no free place for a grain at the starting packing fraction {:.3}; is the region too thin for the largest grain?",
                self.packing_fraction * scale.powi(3)
            ),
        ))
    }

    fn scale(&self, t: f64) -> f64 {
        self.scale_at_end + self.rate * (t - self.stage_end)
    }

    fn link(&mut self, i: usize, cell: [u32; 3]) {
        let grid = &mut self.grids[self.grains[i].class as usize];
        let c = grid.index(cell);
        let h = grid.head[c];
        self.next[i] = h;
        self.prev[i] = NONE;
        if h != NONE {
            self.prev[h as usize] = i as u32;
        }
        grid.head[c] = i as u32;
        self.grains[i].cell = cell;
    }

    fn unlink(&mut self, i: usize) {
        let (p, n) = (self.prev[i], self.next[i]);
        if p != NONE {
            self.next[p as usize] = n;
        } else {
            let grid = &mut self.grids[self.grains[i].class as usize];
            let c = grid.index(self.grains[i].cell);
            grid.head[c] = n;
        }
        if n != NONE {
            self.prev[n as usize] = p;
        }
    }

    /// Calls `f(j, shift)` for every grain j that a grain of class `class` in cell `cell` can
    /// touch before leaving it; `shift` is the periodic image offset to add to j's position.
    #[inline]
    fn for_each_near(&self, class: usize, cell: [u32; 3], mut f: impl FnMut(usize, DVec3)) {
        let own = &self.grids[class];
        let classes = self.grids.len();
        for (b, grid) in self.grids.iter().enumerate() {
            let reach = self.reach[class * classes + b];
            let span = |a: usize| {
                let start = cell[a] as f64 * own.width[a] - reach;
                let end = (cell[a] + 1) as f64 * own.width[a] + reach;
                let mut lo = (start / grid.width[a]).floor() as i64;
                let mut hi = (end / grid.width[a]).ceil() as i64 - 1;
                let count = grid.count[a] as i64;
                if !self.periodic[a] {
                    lo = lo.max(0);
                    hi = hi.min(count - 1);
                }
                let q = lo.div_euclid(count);
                Span {
                    first: (lo - q * count) as usize,
                    shift: q as f64 * self.size[a],
                    len: (hi - lo + 1).max(0) as usize,
                    count: grid.count[a],
                    length: self.size[a],
                }
            };
            let (nx, ny) = (grid.count[0], grid.count[1]);
            let (x, y) = (span(0), span(1));
            for (kz, sz) in span(2).cells() {
                for (ky, sy) in y.cells() {
                    let row = nx * (ky + ny * kz);
                    for (kx, sx) in x.cells() {
                        let shift = DVec3::new(sx, sy, sz);
                        let mut j = grid.head[row + kx];
                        while j != NONE {
                            f(j as usize, shift);
                            j = self.next[j as usize];
                        }
                    }
                }
            }
        }
    }

    fn advance(&mut self, i: usize) {
        let g = &mut self.grains[i];
        g.position += g.velocity * (self.now - g.time);
        g.time = self.now;
    }

    /// Sets the temperature to 1 (Σ m v² = 3N) and returns the one before.
    fn thermalize(&mut self) -> f64 {
        let twice_kinetic: f64 = self
            .grains
            .iter()
            .map(|g| g.mass * g.velocity.length_squared())
            .sum();
        let temperature = twice_kinetic / (3.0 * self.grains.len() as f64);
        let factor = temperature.sqrt().recip();
        for g in &mut self.grains {
            g.velocity *= factor;
        }
        temperature
    }

    /// Brings every grain to now, sets the temperature to 1, predicts again and returns the
    /// temperature before.
    fn rescale(&mut self) -> f64 {
        for i in 0..self.grains.len() {
            self.advance(i);
        }
        let temperature = self.thermalize();
        for i in 0..self.grains.len() {
            self.predict(i);
        }
        temperature
    }

    /// Predicts grain i's earliest event from now, up to the end of the growth stage, and
    /// schedules it.
    fn predict(&mut self, i: usize) {
        self.advance(i);
        let now = self.now;
        let g = self.grains[i];
        let mut best = Event {
            time: self.stage_end,
            kind: Kind::End,
        };
        let mut consider = |time: f64, kind: Kind| {
            if time < best.time {
                best = Event { time, kind };
            }
        };

        let grid = &self.grids[g.class as usize];
        for a in 0..3 {
            let (v, k) = (g.velocity[a], g.cell[a] as usize);
            let upper = v > 0.0;
            // The outer cells of a walled axis reach to infinity.
            let boundary = if upper {
                if k + 1 == grid.count[a] && !self.periodic[a] {
                    continue;
                }
                (k + 1) as f64 * grid.width[a]
            } else if v < 0.0 {
                if k == 0 && !self.periodic[a] {
                    continue;
                }
                k as f64 * grid.width[a]
            } else {
                continue;
            };
            let dt = ((boundary - g.position[a]) / v).max(0.0);
            consider(
                now + dt,
                Kind::Cross {
                    axis: a as u8,
                    upper,
                },
            );
        }

        let s = self.scale(now);
        let radius = 0.5 * s * g.diameter;
        let swell = 0.5 * self.rate * g.diameter;
        for a in 0..3 {
            if self.periodic[a] {
                continue;
            }
            let (x, v) = (g.position[a], g.velocity[a]);
            for (gap, closing, upper) in [
                (x - radius, swell - v, false),
                (self.size[a] - x - radius, swell + v, true),
            ] {
                if closing > 0.0 {
                    consider(
                        now + gap.max(0.0) / closing,
                        Kind::Wall {
                            axis: a as u8,
                            upper,
                        },
                    );
                }
            }
        }

        self.for_each_near(g.class as usize, g.cell, |j, shift| {
            if j == i {
                return;
            }
            let h = &self.grains[j];
            let dr = g.position - h.position - h.velocity * (now - h.time) - shift;
            let dv = g.velocity - h.velocity;
            let sigma = 0.5 * (g.diameter + h.diameter);
            let (contact, spread) = (s * sigma, self.rate * sigma);
            let Some(dt) = contact_delay(
                dv.length_squared() - spread * spread,
                dr.dot(dv) - contact * spread,
                dr.length_squared() - contact * contact,
                best.time - now,
            ) else {
                return;
            };
            let t = now + dt;
            // A partner whose own event comes first will predict again and find i then.
            if t < best.time && t < self.events[j].time {
                best = Event {
                    time: t,
                    kind: Kind::Pair {
                        partner: j as u32,
                        counter: h.counter,
                    },
                };
            }
        });

        self.events[i] = best;
        self.heap.set(i, best.time);
    }

    /// The separation of grain i from grain j, through the nearest periodic image.
    fn separation(&self, i: usize, j: usize) -> DVec3 {
        let mut dr = self.grains[i].position - self.grains[j].position;
        for a in 0..3 {
            if self.periodic[a] {
                dr[a] -= (dr[a] / self.size[a]).round() * self.size[a];
            }
        }
        dr
    }

    fn collide_pair(&mut self, i: usize, j: usize) {
        self.advance(i);
        self.advance(j);
        let normal = self.separation(i, j).normalize();
        let (gi, gj) = (self.grains[i], self.grains[j]);
        let sigma = 0.5 * (gi.diameter + gj.diameter);
        let separating = (gi.velocity - gj.velocity).dot(normal);
        let change = outgoing_speed(separating, self.rate * sigma) - separating;
        if change > 0.0 {
            let total = gi.mass + gj.mass;
            self.grains[i].velocity += normal * (change * gj.mass / total);
            self.grains[j].velocity -= normal * (change * gi.mass / total);
            let impulse = change * gi.mass * gj.mass / total;
            self.virial += self.scale(self.now) * sigma * impulse;
        }
        self.grains[i].counter = gi.counter.wrapping_add(1);
        self.grains[j].counter = gj.counter.wrapping_add(1);
        self.predict(i);
        self.predict(j);
    }

    fn collide_wall(&mut self, i: usize, axis: usize, upper: bool) {
        self.advance(i);
        let g = &mut self.grains[i];
        let inward = if upper { -1.0 } else { 1.0 };
        let separating = inward * g.velocity[axis];
        let change = outgoing_speed(separating, 0.5 * self.rate * g.diameter) - separating;
        if change > 0.0 {
            g.velocity[axis] += inward * change;
        }
        g.counter = g.counter.wrapping_add(1);
        self.predict(i);
    }

    fn cross(&mut self, i: usize, axis: usize, upper: bool) {
        self.advance(i);
        let count = self.grids[self.grains[i].class as usize].count[axis] as u32;
        let mut cell = self.grains[i].cell;
        let k = &mut cell[axis];
        let position = &mut self.grains[i].position[axis];
        if upper {
            if *k + 1 == count {
                *k = 0;
                *position -= self.size[axis];
            } else {
                *k += 1;
            }
        } else if *k == 0 {
            *k = count - 1;
            *position += self.size[axis];
        } else {
            *k -= 1;
        }
        self.unlink(i);
        self.link(i, cell);
        self.predict(i);
    }

    /// Runs the growth to its end, refusing the target (`packing_fraction`, as asked) when
    /// the grains would jam or have jammed on the way.
    fn run(&mut self, asked: f64) -> Result<()> {
        let n = self.grains.len();
        for i in 0..n {
            self.predict(i);
        }
        let window = COLLISIONS_PER_RESCALE * n as u64;
        let mut collisions = 0u64;
        let mut window_start = self.now;
        loop {
            let (i, t) = self.heap.top();
            if t >= self.stage_end {
                if self.stage_end == 0.0 {
                    break;
                }
                // The final, slow stage.
                self.now = self.stage_end;
                self.rate = GROWTH_RATE;
                self.stage_end = 0.0;
                self.scale_at_end = 1.0;
                self.rescale();
                (collisions, window_start, self.virial) = (0, self.now, 0.0);
                continue;
            }
            self.now = t;
            self.processed += 1;
            match self.events[i].kind {
                Kind::Pair { partner, counter } => {
                    let j = partner as usize;
                    if self.grains[j].counter == counter {
                        self.collide_pair(i, j);
                        collisions += 1;
                    } else {
                        self.predict(i);
                    }
                }
                Kind::Wall { axis, upper } => {
                    self.collide_wall(i, axis as usize, upper);
                    collisions += 1;
                }
                Kind::Cross { axis, upper } => self.cross(i, axis as usize, upper),
                Kind::End => unreachable!("the end of a growth stage stops the loop first"),
            }
            if collisions >= window {
                let elapsed = t - window_start;
                if 2.0 * collisions as f64 / (n as f64 * elapsed) > JAMMED_COLLISION_RATE {
                    return Err(self.jammed(asked, None));
                }
                // The temperature went from 1 to this over the window.
                let temperature = 0.5 * (1.0 + self.rescale());
                let z = 1.0 + self.virial / (3.0 * n as f64 * temperature * elapsed);
                if z > ESTIMATE_JAMMING_ABOVE {
                    let jamming = self.packing_fraction() / (1.0 - 3.0 / z);
                    if jamming < asked {
                        return Err(self.jammed(asked, Some((jamming, z))));
                    }
                }
                (collisions, window_start, self.virial) = (0, t, 0.0);
            }
            if self.processed > MAX_EVENTS_PER_GRAIN * n as u64 {
                return Err(self.jammed(asked, None));
            }
        }
        self.now = 0.0;
        for i in 0..n {
            self.advance(i);
        }
        Ok(())
    }

    /// The packing fraction now.
    fn packing_fraction(&self) -> f64 {
        self.packing_fraction * self.scale(self.now).powi(3)
    }

    /// The refusal of the target: jammed already, or bound to jam at an estimated packing
    /// fraction, found where the compressibility factor was Z.
    fn jammed(&self, asked: f64, estimate: Option<(f64, f64)>) -> Error {
        let now = self.packing_fraction();
        let what = match estimate {
            Some((jamming, z)) => format!(
                "the grains will have jammed near {jamming:.3} (at {now:.4} their pressure is already Z = PV/NT = {z:.0})"
            ),
            None => format!("the grains jammed at {now:.4}"),
        };
        Error::invalid(
            "packing_fraction",
            asked,
            format!("{what}, before reaching it; ask for less (random close packing is about 0.64 for one size)"),
        )
    }

    /// Wraps the final positions into the region, moves any grain that touches a wall by
    /// round-off back inside, and checks the result on grids filled afresh.
    fn finish(mut self, request: &PackingRequest, plan: &Plan) -> Result<Packing> {
        let n = self.grains.len();
        for g in &mut self.grains {
            let radius = 0.5 * g.diameter;
            for a in 0..3 {
                let x = &mut g.position[a];
                if self.periodic[a] {
                    let wrapped = x.rem_euclid(self.size[a]);
                    // rem_euclid can round up to the size itself.
                    *x = if wrapped >= self.size[a] {
                        0.0
                    } else {
                        wrapped
                    };
                } else {
                    *x = x.clamp(radius, self.size[a] - radius);
                }
            }
        }
        for grid in &mut self.grids {
            grid.head.fill(NONE);
        }
        for i in 0..n {
            let g = self.grains[i];
            let cell = self.grids[g.class as usize].locate(g.position);
            self.link(i, cell);
        }
        for i in 0..n {
            let g = self.grains[i];
            let mut worst = (0.0, i);
            self.for_each_near(g.class as usize, g.cell, |j, _| {
                if j > i {
                    let contact = 0.5 * (g.diameter + self.grains[j].diameter);
                    let overlap = 1.0 - self.separation(i, j).length() / contact;
                    if overlap > worst.0 {
                        worst = (overlap, j);
                    }
                }
            });
            if worst.0 > OVERLAP_TOLERANCE {
                return Err(Error::Overlap {
                    first: i,
                    second: worst.1,
                    overlap: worst.0,
                });
            }
        }
        let size = plan.size;
        Ok(Packing {
            size,
            periodic: self.periodic,
            species: request.species.clone(),
            grain_species: self.species,
            positions: self.grains.iter().map(|g| g.position.to_array()).collect(),
            packing_fraction: grain_volume(&plan.counts, &request.species)
                / (size[0] * size[1] * size[2]),
            seed: request.seed,
            events: self.processed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growing_contacts_are_found_at_the_right_time() {
        // Head-on at speed 2 from gap 1 while the contact distance 1 grows at 0.5: the
        // distance 2 − 2τ meets 1 + 0.5τ at τ = 0.4.
        let dt = contact_delay(4.0 - 0.25, -4.0 - 0.5, 4.0 - 1.0, 10.0).unwrap();
        assert!((dt - 0.4).abs() < 1e-15);
        // At rest at distance 2, the contact 1 growing at 0.5 reaches it at τ = 2.
        let dt = contact_delay(-0.25, -0.5, 3.0, 10.0).unwrap();
        assert!((dt - 2.0).abs() < 1e-15);
        // Touching and separating at 0.2, slower than the contact grows: they meet now.
        assert_eq!(contact_delay(0.04 - 0.25, 0.2 - 0.5, 0.0, 10.0), Some(0.0));
        // Overlapping by round-off and separating slowly: the growth catches up later.
        assert_eq!(contact_delay(-0.5, 0.1, -1e-16, 10.0), Some(0.4));
        // Separating faster than the growth never meets, and neither does a far pair.
        assert_eq!(contact_delay(1.0 - 0.25, 1.0 - 0.5, 0.0, 10.0), None);
        assert_eq!(contact_delay(3.75, -4.5, 3.0, 0.1), None);
    }

    fn packer(n: usize, species: Vec<Species>, packing_fraction: f64, region: Region) -> Packer {
        let composition = vec![1.0 / species.len() as f64; species.len()];
        let request = PackingRequest {
            n,
            species,
            composition,
            packing_fraction,
            region,
            seed: 7,
        };
        Packer::new(&request, &plan(&request).unwrap()).unwrap()
    }

    fn grain(diameter: f64) -> Species {
        Species {
            diameter,
            ..Species::unit()
        }
    }

    #[test]
    fn growth_starts_at_its_start_fraction_and_ends_at_the_target() {
        // The start is 0.2, or half a target below 0.4.
        for (target, start) in [(0.5, 0.2), (0.3, 0.15)] {
            let mut p = packer(400, vec![grain(1.0)], target, Region::periodic_cube());
            assert!((p.packing_fraction() - start).abs() < 1e-12, "{target}");
            p.run(target).unwrap();
            assert!((p.packing_fraction() - target).abs() < 1e-12, "{target}");
        }
    }

    /// Puts grain i at `position` with `velocity` now, in the cell there.
    fn put(p: &mut Packer, i: usize, position: DVec3, velocity: DVec3) {
        p.unlink(i);
        let g = &mut p.grains[i];
        (g.position, g.velocity, g.time) = (position, velocity, p.now);
        let cell = p.grids[g.class as usize].locate(position);
        p.link(i, cell);
    }

    #[test]
    fn a_growing_grain_meets_the_floor_at_its_swelling_radius() {
        // Radius 0.5 now, swelling at ṡσ/2 = 0.05, at height 0.9 falling at 1: the gap of 0.4
        // closes at 1.05. The other grains rest on a lattice near the ceiling.
        let mut p = packer(16, vec![grain(1.0)], 0.05, Region::layer(8.0, 8.0));
        (p.rate, p.stage_end) = (0.1, p.now + 10.0);
        p.scale_at_end = 1.0 + p.rate * 10.0;
        let top = p.size.z - 0.6;
        for k in 1..16 {
            let at = DVec3::new(1.0 + 2.0 * (k % 4) as f64, 1.0 + 2.0 * (k / 4) as f64, top);
            put(&mut p, k, at, DVec3::ZERO);
        }
        put(
            &mut p,
            0,
            DVec3::new(1.0, 1.0, 0.9),
            DVec3::new(0.0, 0.0, -1.0),
        );
        p.predict(0);
        let Event { time, kind } = p.events[0];
        assert!(
            matches!(
                kind,
                Kind::Wall {
                    axis: 2,
                    upper: false
                }
            ),
            "{kind:?}"
        );
        assert!(
            (time - p.now - 0.4 / 1.05).abs() < 1e-14,
            "{}",
            time - p.now
        );
    }

    #[test]
    fn a_head_on_collision_of_masses_one_and_eight_conserves_momentum_and_adds_its_virial() {
        // Diameters 1 and 2 make masses 1 and 8. With the growth stopped, the collision is
        // elastic: 1 → −7/9 and 0 → 2/9. The virial gains the contact distance s·σ times the
        // impulse 2·(1·8)/9.
        let mut p = packer(
            2,
            vec![grain(1.0), grain(2.0)],
            0.01,
            Region::periodic_cube(),
        );
        (p.rate, p.scale_at_end) = (0.0, 0.8);
        let contact = 0.8 * 1.5;
        let centre = 0.5 * p.size;
        for (i, x, v) in [(0, -contact, 1.0), (1, 0.0, 0.0)] {
            put(
                &mut p,
                i,
                centre + DVec3::new(x, 0.0, 0.0),
                DVec3::new(v, 0.0, 0.0),
            );
        }
        p.virial = 0.0;
        p.collide_pair(0, 1);
        let (v0, v1) = (p.grains[0].velocity, p.grains[1].velocity);
        assert!(
            (v0 - DVec3::new(-7.0 / 9.0, 0.0, 0.0)).length() < 1e-15,
            "{v0}"
        );
        assert!(
            (v1 - DVec3::new(2.0 / 9.0, 0.0, 0.0)).length() < 1e-15,
            "{v1}"
        );
        assert!(
            (p.virial - contact * 16.0 / 9.0).abs() < 1e-14,
            "{}",
            p.virial
        );
    }

    #[test]
    fn a_collision_leaves_faster_than_the_contact_grows() {
        assert_eq!(outgoing_speed(-1.0, 0.1), 1.2);
        assert_eq!(outgoing_speed(0.05, 0.1), 0.2);
    }

    #[test]
    fn the_heap_pops_in_time_order_with_ties_by_index() {
        let mut heap = Heap::new(5);
        for (i, t) in [3.0, 1.0, 2.0, 1.0, 0.5].into_iter().enumerate() {
            heap.set(i, t);
        }
        let mut order = Vec::new();
        while heap.top().1.is_finite() {
            order.push(heap.top().0);
            heap.set(heap.top().0, f64::INFINITY);
        }
        assert_eq!(order, vec![4, 1, 3, 2, 0]);
    }

    #[test]
    fn thermal_velocities_have_the_temperature_and_no_momentum() {
        let masses = [1.0, 2.744, 1.0, 2.744, 1.0];
        let v = thermal_velocities(&masses, 0.5, 3);
        let mut momentum = DVec3::ZERO;
        let mut twice_kinetic = 0.0;
        for (v, m) in v.iter().zip(masses) {
            let v = DVec3::from_array(*v);
            momentum += m * v;
            twice_kinetic += m * v.length_squared();
        }
        assert!(momentum.length() < 1e-14);
        assert!((twice_kinetic - 3.0 * 5.0 * 0.5).abs() < 1e-13);
        assert_eq!(thermal_velocities(&masses, 0.0, 3), vec![[0.0; 3]; 5]);
    }
}
