//! The event-driven engine: one step function (`Simulation::advance`) over explicit state.
//!
//! Every grain keeps a single event in the queue — its earliest predicted collision, wall,
//! plate or lid contact, or cell crossing — and states are lazy: a grain's position and
//! velocity are stored at its own last event time and advanced only when touched. A pair
//! event is recognised as stale when the partner's collision counter has moved on since it
//! was predicted; it is then predicted again instead of executed.
//!
//! The hot loop is monomorphised over gravity (parabolic or straight flight) and roughness
//! (with or without angular velocities), chosen once per call to `advance`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use std::f64::consts::TAU;

use crate::cells::Grid;
use crate::collision::{collide, ContactBody, Material};
use crate::error::{Error, Result};
use crate::memory::{prefetch, prefetch_element};
use crate::neighbours::{
    entry, leave_skin, shift_code, split, within_reach, NeighbourLists, OWN_IMAGE,
};
use crate::plate::{contact_tolerance, Drive, PlateMotion};
use crate::queue::EventQueue;
use crate::rng::Rng;
use crate::scene::{Change, Scene, Setting, Side, Vertical};

mod checkpoint;
#[cfg(target_arch = "x86_64")]
mod pairs_avx2;
#[cfg(target_arch = "x86_64")]
mod pairs_avx512;

/// Local time after which every stored time is shifted back, by whole drive periods, so that
/// time keeps its precision over arbitrarily long runs.
const REORIGIN_AFTER: f64 = 1024.0;

/// What a grain's next event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kind {
    Nothing,
    Pair {
        partner: u32,
        partner_counter: u32,
    },
    Plate,
    Lid,
    /// A side wall: axis 0 or 1, at the low (`upper == false`) or high end.
    Wall {
        axis: u8,
        upper: bool,
    },
    /// The wall of a cylindrical container.
    Cylinder,
    /// Leaving the current cell along `axis`, upwards or downwards.
    Cross {
        axis: u8,
        upper: bool,
    },
}

/// A grain's next event as the engine reads it; it is stored as a `PackedKind` in the
/// grain's queue `Tag` and the flight record's `event_time`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub time: f64,
    pub kind: Kind,
}

const NO_EVENT: Event = Event {
    time: f64::INFINITY,
    kind: Kind::Nothing,
};

/// The partner's counter in the pair events that the pair tests find. The counter is read
/// once a prediction is over, for the partner that won ([`Simulation::store_event`]), and not
/// for every partner that led on the way: in a large scene each read waits on memory, and no
/// counter changes during a prediction. A prefetching run reads it later still, when the next
/// event begins ([`Simulation::read_partner_counters`]).
const COUNTER_UNREAD: u32 = 0;

impl Kind {
    /// A pair event with `partner` as the pair tests find it, its partner's counter not yet
    /// read ([`COUNTER_UNREAD`]).
    #[inline]
    const fn pair_found(partner: u32) -> Kind {
        Kind::Pair {
            partner,
            partner_counter: COUNTER_UNREAD,
        }
    }
}

/// Values of `PackedKind::partner` that name a kind other than a pair, above every place.
const CROSS: u32 = u32::MAX - 5;
const WALL: u32 = u32::MAX - 4;
const PLATE: u32 = u32::MAX - 3;
const LID: u32 = u32::MAX - 2;
const CYLINDER: u32 = u32::MAX - 1;
const NOTHING: u32 = u32::MAX;

/// Places are below every kind's tag.
const _: () = assert!(crate::scene::MAX_GRAINS <= CROSS as usize);

/// A [`Kind`] in 8 bytes instead of 12, as one is stored for every grain: `partner` holds the
/// partner's place in a pair event and a value above every place otherwise; `word` holds the
/// partner's collision counter, or twice the axis plus 1 at the high end for a side wall or a
/// cell crossing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct PackedKind {
    partner: u32,
    word: u32,
}

impl From<Kind> for PackedKind {
    #[inline]
    fn from(kind: Kind) -> PackedKind {
        let end = |axis: u8, upper: bool| 2 * axis as u32 + upper as u32;
        let (partner, word) = match kind {
            Kind::Pair {
                partner,
                partner_counter,
            } => (partner, partner_counter),
            Kind::Cross { axis, upper } => (CROSS, end(axis, upper)),
            Kind::Wall { axis, upper } => (WALL, end(axis, upper)),
            Kind::Plate => (PLATE, 0),
            Kind::Lid => (LID, 0),
            Kind::Cylinder => (CYLINDER, 0),
            Kind::Nothing => (NOTHING, 0),
        };
        PackedKind { partner, word }
    }
}

/// What the queue carries for each grain beside its event time: the kind of its stored event
/// and its collision counter. An event's bookkeeping (its kind, the partner's counter, the
/// re-scheduling of both grains and of a partner a prediction finds) then reads one cache line
/// a grain, the queue's, instead of three.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Tag {
    kind: PackedKind,
    /// Bumped whenever the grain's velocity changes; invalidates partners' predictions.
    counter: u32,
}

impl Default for Tag {
    fn default() -> Tag {
        Tag {
            kind: NO_EVENT.kind.into(),
            counter: 0,
        }
    }
}

impl PackedKind {
    #[inline]
    fn kind(&self) -> Kind {
        let (axis, upper) = ((self.word >> 1) as u8, self.word & 1 == 1);
        match self.partner {
            partner if partner < CROSS => Kind::Pair {
                partner,
                partner_counter: self.word,
            },
            CROSS => Kind::Cross { axis, upper },
            WALL => Kind::Wall { axis, upper },
            PLATE => Kind::Plate,
            LID => Kind::Lid,
            CYLINDER => Kind::Cylinder,
            _ => Kind::Nothing,
        }
    }
}

/// What the run has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Every event taken from the queue, of any kind.
    pub events: u64,
    pub pair_collisions: u64,
    pub plate_collisions: u64,
    /// Side-wall and lid collisions.
    pub wall_collisions: u64,
    pub cell_crossings: u64,
    /// Neighbour lists built again (a grain left its skin).
    pub list_rebuilds: u64,
    /// Pair events found stale (the partner changed since) and predicted again.
    pub stale_events: u64,
    /// Collisions made elastic by collapse protection (within t_c of a previous one).
    pub protected_collisions: u64,
    /// Plate contacts that ended with the resting-contact lift.
    pub resting_lifts: u64,
    /// Kick times of white-noise heating (each kicks `heating.pairs` pairs).
    pub kicks: u64,
    /// Schedule entries applied.
    pub schedule_changes: u64,
}

/// Error figures of the run, gathered as it goes (DESIGN.md §7).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Largest overlap of two grains at the moment they collided, in σ.
    pub largest_pair_overlap: f64,
    /// Largest depth of a grain below the plate, side wall or lid at contact, in σ.
    pub largest_wall_overlap: f64,
    /// Largest jump of the plate's position at a scheduled change, in σ (0 when every change
    /// found an instant of equal position).
    pub largest_plate_jump: f64,
    /// Largest gap left between a grain and the plate or a shaking lid when it collided with
    /// it, in σ: the plate solver's residual, at most `numerics.root_tolerance` plus what the
    /// clock resolves at that time (4·|approach speed|·ε·t).
    pub largest_plate_gap: f64,
}

/// Momentum the grains have delivered to each boundary since the start, in grain mass ×
/// σ/√(σ/g): the time integral of the force on it. Differences between two samples over the
/// time between them give the mean force, over the wall's area the pressure.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundaryMomentum {
    pub plate: DVec3,
    pub lid: DVec3,
    /// Side walls by axis (x, y), low and high end.
    pub walls: [[DVec3; 2]; 2],
    pub cylinder: DVec3,
}

/// Which boundary a grain met.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Boundary {
    Plate,
    Lid,
    Wall { axis: usize, upper: bool },
    Cylinder,
}

impl BoundaryMomentum {
    fn of(&mut self, boundary: Boundary) -> &mut DVec3 {
        match boundary {
            Boundary::Plate => &mut self.plate,
            Boundary::Lid => &mut self.lid,
            Boundary::Wall { axis, upper } => &mut self.walls[axis][upper as usize],
            Boundary::Cylinder => &mut self.cylinder,
        }
    }
}

/// One grain–grain collision as it was just before it happened.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionRecord {
    /// Absolute time, in √(σ/g).
    pub time: f64,
    pub first: u32,
    pub second: u32,
    pub first_position: DVec3,
    /// The second grain's position as the first sees it (the nearest periodic image).
    pub second_position: DVec3,
    pub first_velocity: DVec3,
    pub second_velocity: DVec3,
    /// Zero in a smooth scene.
    pub first_angular_velocity: DVec3,
    pub second_angular_velocity: DVec3,
    /// Whether collapse protection made it elastic.
    pub protected: bool,
    /// Plate height and drive phase at that moment (0 without a plate).
    pub plate_height: f64,
    pub phase: f64,
}

/// The window over which collisions are recorded, and what has been recorded so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Recorder {
    from: f64,
    to: f64,
    limit: usize,
    records: Vec<CollisionRecord>,
    /// Collisions in the window beyond `limit`, counted but not kept.
    dropped: u64,
}

/// Why `advance` returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// The requested time was reached.
    ReachedTime,
    /// The event budget of this call was used up before the requested time.
    EventBudgetUsed,
}

/// Where a run ends: at an absolute time, or at a count of drive cycles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// At this absolute time (√(σ/g)).
    Time(f64),
    /// When the drive has turned this many cycles in all, counted through scheduled changes
    /// of frequency as [`Simulation::cycles`] counts them.
    Cycles(f64),
}

impl From<f64> for End {
    fn from(time: f64) -> End {
        End::Time(time)
    }
}

impl End {
    /// The end as far as it is known now, as an absolute time, and whether that is final
    /// (false: a scheduled change comes first, and the end is found again past it).
    pub fn stop(self, sim: &Simulation) -> Result<(f64, bool)> {
        match self {
            End::Time(t) => Ok((t, true)),
            End::Cycles(c) => sim.stop_towards_cycles(c),
        }
    }
}

/// What a pair prediction reads of a neighbour, in one 64-byte cache line: its position and
/// velocity at its own time `t`, and the time of its stored event, which a contact with it
/// must come before. The radius is its species' (`Simulation::radii`): kept here, it would
/// leave the event time to a line of its own, fetched for every pair that wins a test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C, align(64))]
pub struct Flight {
    pub position: DVec3,
    pub t: f64,
    pub velocity: DVec3,
    pub event_time: f64,
}

/// Per-grain state, in arrays.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Grains {
    pub flight: Vec<Flight>,
    /// Angular velocity (empty in a smooth scene).
    pub angular_velocity: Vec<DVec3>,
    /// Time of the grain's previous collision, for collapse protection (empty in a run
    /// without it: t_c and the model stay as the scene set them).
    pub last_collision: Vec<f64>,
    /// Species index: 16 bits, as a scene holds at most
    /// [`MAX_SPECIES`](crate::scene::MAX_SPECIES) species (empty in a scene of one species,
    /// where every grain's is 0).
    pub species: Vec<u16>,
    /// Which neighbour grid (size class) the grain lives in (empty where there is one grid).
    pub level: Vec<u8>,
}

/// Neighbour grids by size class: grains of very different sizes live in grids of their own
/// cell size, so a few large grains do not force large cells on many small ones. A grain
/// searches its own grid's 27 cells and, in every other grid, the cells within its radius
/// plus that grid's largest radius of its own cell.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Levels {
    grids: Vec<Grid>,
    /// Largest radius in each grid.
    radius: Vec<f64>,
    /// Whether every grain of the grid has that radius (its class holds one diameter).
    one_size: Vec<bool>,
}

impl Levels {
    /// Size classes: sorted diameters, a new class whenever a diameter exceeds twice the
    /// smallest of the current class. With neighbour lists of skin `skin` (in largest
    /// diameters, 0 for none) grains are filed by the centres of their lists, up to a skin
    /// away, so cells are a list reach wide at least.
    fn new(scene: &Scene, positions: &[DVec3], skin: f64) -> (Levels, Vec<u8>) {
        let mut order: Vec<usize> = (0..scene.species.len()).collect();
        order.sort_by(|&a, &b| {
            scene.species[a]
                .diameter
                .total_cmp(&scene.species[b].diameter)
        });
        let mut class_of_species = vec![0u8; scene.species.len()];
        let mut largest: Vec<f64> = Vec::new();
        let mut smallest = Vec::new();
        for &k in &order {
            let d = scene.species[k].diameter;
            if smallest.last().is_none_or(|&s| d > 2.0 * s) {
                largest.push(d);
                smallest.push(d);
            } else {
                *largest.last_mut().expect("a class exists") = d;
            }
            class_of_species[k] = (largest.len() - 1) as u8;
        }
        let level: Vec<u8> = scene
            .grains
            .species
            .iter()
            .map(|&s| class_of_species[s as usize])
            .collect();
        let width = scene.numerics.cell_width.max(1.0 + 2.0 * skin);
        let grids = if largest.len() == 1 {
            let mut grid = Grid::new(scene, largest[0] * width);
            grid.fill(positions);
            vec![grid]
        } else {
            largest
                .iter()
                .enumerate()
                .map(|(l, &d)| {
                    let mut grid = Grid::new(scene, d * width);
                    grid.fill_members(positions, |i| level[i] as usize == l);
                    grid
                })
                .collect()
        };
        let radius = largest.iter().map(|d| 0.5 * d).collect();
        let one_size = largest.iter().zip(&smallest).map(|(a, b)| a == b).collect();
        (
            Levels {
                grids,
                radius,
                one_size,
            },
            level,
        )
    }
}

/// White-noise heating, as the engine runs it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Kicks {
    /// Time between kick times (all grains together), δt.
    interval: f64,
    pairs: u32,
    /// Standard deviation of a kick per component, √(F δ̄t).
    spread: f64,
    /// Local time of the next kick.
    next: f64,
}

/// State size from which the engine prefetches (see `Simulation::prefetches`).
const PREFETCH_FROM_BYTES: f64 = (4 << 20) as f64;

/// The coordinates of the cell whose 27 cells grain k is next predicted over: its own cell,
/// or, where it is about to cross a face (`crossing`, from `Engine::own_crossing`), the cell
/// it crosses into, which brings nine cells its own cell does not have around it.
#[inline(always)]
fn walked_from(grid: &Grid, k: usize, crossing: Option<(usize, bool)>) -> [usize; 3] {
    let here = grid.coords(grid.cell_of(k));
    match crossing {
        Some((axis, upper)) => grid.across(here, axis, upper).0,
        None => here,
    }
}

/// State size (with linked cells) below which cells are slotted (see
/// `Simulation::file_small_crowded_cells_in_slots`).
const SLOTTED_BELOW_BYTES: f64 = (6 << 20) as f64;

/// The order in which grains are kicked: a fresh random permutation each round, so every grain
/// is kicked exactly once per round and the kicks a grain receives over a round sum to an
/// exact Gaussian (random picks would give each grain a Poisson number of kicks, whose excess
/// kurtosis 3/k would leak into the velocity distribution). Empty in a scene without heating,
/// which the schedule cannot switch on.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct KickOrder {
    order: Vec<u32>,
    cursor: usize,
}

impl KickOrder {
    fn new(n: usize) -> KickOrder {
        KickOrder {
            order: (0..n as u32).collect(),
            cursor: n,
        }
    }

    /// The ids of the `count` grains to be kicked after the next `skip`, as far as this round
    /// has drawn them.
    fn upcoming(&self, skip: usize, count: usize) -> &[u32] {
        let from = (self.cursor + skip).min(self.order.len());
        &self.order[from..(from + count).min(self.order.len())]
    }

    /// The next grain to kick, other than `not` (a pair's first grain).
    fn next(&mut self, rng: &mut Rng, not: Option<usize>) -> usize {
        if self.cursor == self.order.len() {
            for k in (1..self.order.len()).rev() {
                let m = (rng.uniform() * (k + 1) as f64) as usize % (k + 1);
                self.order.swap(k, m);
            }
            self.cursor = 0;
            if let Some(first) = not {
                // A round ends inside a pair: its first grain must not be its second.
                if self.order[0] as usize == first {
                    let last = self.order.len() - 1;
                    self.order.swap(0, last);
                }
            }
        }
        let i = self.order[self.cursor] as usize;
        self.cursor += 1;
        i
    }
}

/// A running simulation: the scene it started from and everything that has evolved since.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Simulation {
    scene: Scene,
    /// Per-grain state by storage place, which follows position (see `sort_in_memory`); a
    /// grain's id is its index in the scene.
    grains: Grains,
    /// Place of each grain id (the queue holds the id of the grain at each place).
    place_of: Vec<u32>,
    /// Event count at which grains are next sorted in memory, and the events between sorts.
    next_sort: u64,
    sort_every: u64,
    /// Grain events processed at the present instant without time moving on, over calls, so
    /// that a run in chunks still recognises a jam.
    same_instant: u64,
    /// Each grain's next event time, with its event's kind and collision counter.
    queue: EventQueue<Tag>,
    levels: Levels,
    /// Neighbour lists, where the scene asks for them instead of the cells' 27-cell walk.
    lists: Option<NeighbourLists>,
    /// Current time, counted from `epoch`.
    now: f64,
    /// Absolute time of the local origin (whole drive periods).
    epoch: f64,
    /// Drive cycles before the local origin.
    epoch_cycles: f64,
    counters: Counters,
    diagnostics: Diagnostics,
    boundary_momentum: BoundaryMomentum,
    recorder: Option<Recorder>,
    /// Σ (r_i − r_j)·J_i over every pair collision: the collisional part of the pressure.
    pair_virial: f64,
    rng: Rng,
    kicks: Option<Kicks>,
    kick_order: KickOrder,
    /// The next schedule entry to apply, and the local time it applies at.
    next_change: usize,
    change_time: f64,
    // Unpacked from the scene (the plate and the materials may change on the schedule):
    gravity: f64,
    plate: Option<PlateMotion>,
    lid: Option<f64>,
    lid_shakes: bool,
    walls: [bool; 2],
    walls_shake: bool,
    /// Axis (x, y) and radius of a cylindrical container.
    cylinder: Option<(f64, f64, f64)>,
    size: DVec3,
    periodic: [bool; 3],
    species_count: usize,
    /// Radius, inverse mass and inverse moment of inertia by species (0 for a species without
    /// inertia): a few numbers that stay in cache, where per-grain copies would cost 24 bytes
    /// a grain.
    radii: Vec<f64>,
    inv_mass: Vec<f64>,
    inv_inertia: Vec<f64>,
    /// Grain–grain materials by species pair (row-major), grain–wall by species.
    materials: Vec<Material>,
    wall_materials: Vec<Material>,
    contact_time: f64,
    tc_model: bool,
    resting_lift: bool,
    rest_speed: f64,
    rough: bool,
    /// The plate solver's touching gap (`numerics.root_tolerance`).
    root_tolerance: f64,
    /// Whether a pair event stored during a run leaves its partner's collision counter to be
    /// read when the next event begins ([`Simulation::read_partner_counters`]): in a large
    /// scene that read, of a line no step could ask for ahead, waits on memory, and the rest
    /// of the event gives the line, asked for when the event is stored, time to arrive.
    #[serde(skip)]
    defer_counters: bool,
    /// The places of grains stored with such an event, and of their partners; empty outside
    /// a run.
    #[serde(skip)]
    unread_counters: Vec<(u32, u32)>,
}

impl Simulation {
    /// Validates the scene and builds the simulation at t = 0.
    pub fn new(scene: Scene) -> Result<Simulation> {
        scene.validate()?;
        let n = scene.n();
        let rough = scene.is_rough();
        let g = &scene.grains;
        let species: Vec<u16> = g.species.iter().map(|&s| s as u16).collect();
        let grains = Grains {
            flight: (0..n)
                .map(|i| Flight {
                    position: DVec3::from_array(g.positions[i]),
                    t: 0.0,
                    velocity: DVec3::from_array(g.velocities[i]),
                    event_time: f64::INFINITY,
                })
                .collect(),
            angular_velocity: if rough {
                match &g.angular_velocities {
                    Some(w) => w.iter().map(|w| DVec3::from_array(*w)).collect(),
                    None => vec![DVec3::ZERO; n],
                }
            } else {
                Vec::new()
            },
            last_collision: Vec::new(),
            level: Vec::new(),
            species: if scene.species.len() == 1 {
                Vec::new()
            } else {
                species
            },
        };
        let positions: Vec<DVec3> = grains.flight.iter().map(|f| f.position).collect();
        let skin = scene.neighbour_skin();
        let (levels, level) = Levels::new(&scene, &positions, skin);
        let mut grains = grains;
        if levels.grids.len() > 1 {
            grains.level = level;
        }
        let c = scene.container;
        let (drive, lid) = match c.z {
            Vertical::Plate { lid } => (scene.drive, lid),
            Vertical::Periodic => (None, None),
        };
        let species_count = scene.species.len();
        let radii = scene.species.iter().map(|s| s.radius()).collect();
        let inv_mass = scene.species.iter().map(|s| 1.0 / s.mass).collect();
        let inv_inertia = scene
            .species
            .iter()
            .map(|s| {
                let inertia = s.inertia();
                if inertia > 0.0 {
                    1.0 / inertia
                } else {
                    0.0
                }
            })
            .collect();
        let materials = (0..species_count * species_count)
            .map(|k| scene.material((k / species_count) as u32, (k % species_count) as u32))
            .collect();
        let wall_materials = (0..species_count)
            .map(|k| scene.wall_material(k as u32))
            .collect();
        let kicks = scene.heating.map(|h| {
            let mean_interval = h
                .kick_interval
                .unwrap_or_else(|| default_kick_interval(&scene));
            Kicks {
                interval: mean_interval * 2.0 * h.pairs as f64 / n as f64,
                pairs: h.pairs,
                spread: (h.strength * mean_interval).sqrt(),
                next: mean_interval * 2.0 * h.pairs as f64 / n as f64,
            }
        });
        let sort_every = match scene.numerics.sort_interval {
            0.0 => u64::MAX,
            events_per_grain => ((events_per_grain * n as f64) as u64).max(1),
        };
        let mut sim = Simulation {
            grains,
            place_of: (0..n as u32).collect(),
            next_sort: sort_every,
            sort_every,
            same_instant: 0,
            queue: EventQueue::new(n, Tag::default()),
            levels,
            lists: None,
            now: 0.0,
            epoch: 0.0,
            epoch_cycles: 0.0,
            counters: Counters::default(),
            diagnostics: Diagnostics::default(),
            boundary_momentum: BoundaryMomentum::default(),
            recorder: None,
            pair_virial: 0.0,
            rng: Rng::new(scene.seed ^ 0x6b69_636b_7365_6564),
            kicks,
            kick_order: KickOrder::new(if kicks.is_some() { n } else { 0 }),
            next_change: 0,
            change_time: f64::INFINITY,
            gravity: scene.gravity,
            plate: drive.map(|d| d.motion()),
            lid,
            lid_shakes: c.lid_shakes,
            walls: [c.x == Side::Walls, c.y == Side::Walls],
            walls_shake: c.walls_shake,
            cylinder: c
                .is_cylinder()
                .then(|| (0.5 * c.size[0], 0.5 * c.size[1], 0.5 * c.size[0])),
            size: DVec3::from_array(c.size),
            periodic: [
                c.x == Side::Periodic,
                c.y == Side::Periodic,
                c.z == Vertical::Periodic,
            ],
            species_count,
            radii,
            inv_mass,
            inv_inertia,
            materials,
            wall_materials,
            contact_time: scene.collapse.contact_time,
            tc_model: scene.collapse.tc_model,
            resting_lift: scene.collapse.resting_lift,
            rest_speed: 0.0,
            rough,
            root_tolerance: scene.numerics.root_tolerance,
            defer_counters: false,
            unread_counters: Vec::new(),
            scene,
        };
        if sim.protects() {
            sim.grains.last_collision = vec![f64::NEG_INFINITY; n];
        }
        if skin > 0.0 {
            sim.build_lists(skin);
        } else {
            sim.file_small_crowded_cells_in_slots();
        }
        sim.update_rest_speed();
        sim.plan_next_change();
        sim.dispatch(|s| s.predict_all());
        Ok(sim)
    }

    /// Whether the engine prefetches what coming events will read: where the evolving state is
    /// larger than a core's own cache on current servers (the 2–4 MiB of L2), so that looking
    /// a grain up is a wait on memory and prefetching pays (at 10⁶ grains it gains about a
    /// fifth, while in a state that fits it only adds work, about a tenth at 10⁴ grains), and
    /// not over slotted cells, whose walk waits on no chain of loads: at 3·10⁴ grains
    /// prefetching made it a third slower.
    fn prefetches(&self) -> bool {
        let slotted_cells = self.lists.is_none() && self.levels.grids[0].slotted();
        !slotted_cells && self.bytes_per_grain() * self.n() as f64 >= PREFETCH_FROM_BYTES
    }

    /// Files the cells' grains in rows of slots instead of linked lists where the 27 cells
    /// around a grain hold enough grains for the branch-free gathering and the state is under
    /// 6 MiB ([`SLOTTED_BELOW_BYTES`]). There each row of three cells is
    /// read by a few loads, where the linked cells gather each cell's grains one link at a
    /// time, and gathers are slow on some processors. On an AMD EPYC of the Zen 2 generation
    /// (16 MiB of L3, shared with other work), B1 at φ = 0.30 ran 32% faster at N = 10 976 and
    /// 20–30% at 4·10⁴–5·10⁴, B3 25% faster; at 7·10⁴ and 10⁵ grains the two ran alike, and at
    /// 3·10⁵ the slots were slower, their state being larger: the rows' room costs 15–25
    /// bytes a grain more at φ = 0.30, more in a layer's tall box of empty cells. Unprefetched,
    /// the slots run only as fast as the last-level cache lets them, which a host's other
    /// guests share: on a Zen 5 (32 MiB of L3) they ran 40% faster than linked cells at 10⁵
    /// grains on a quiet host, but with the prefetch chain as it now is and the cache
    /// contended, linked cells ran 30–57% slower at 3·10⁴ grains (4.2 MB of state), either
    /// way at 4·10⁴, and 1.2–2.5 times as fast from 5·10⁴ (7 MB) up, where the slots' rate fell
    /// to a third from run to run and the linked cells' held. The trajectory is the same
    /// either way. A mixture's grids are slotted together, each with room for cells of its own
    /// width.
    fn file_small_crowded_cells_in_slots(&mut self) {
        let state = self.bytes_per_grain() * self.n() as f64;
        if state >= SLOTTED_BELOW_BYTES || !crowded_neighbourhoods(self) {
            return;
        }
        let packing_fraction = self.scene.packing_fraction();
        let levels = &mut self.levels;
        for (grid, &radius) in levels.grids.iter_mut().zip(&levels.radius) {
            let room = grid.slot_room_for(packing_fraction, 2.0 * radius, 0.0);
            grid.file_in_slots(room);
        }
    }

    /// Every grain's neighbour list of skin `skin` (in largest diameters), centred where it
    /// stands (validation has made sure the box is periodic, with one grid of at least three
    /// cells along each axis, each a list reach wide).
    fn build_lists(&mut self, skin: f64) {
        let n = self.n();
        let sigma = self.scene.max_diameter();
        let reach = sigma * (1.0 + 2.0 * skin);
        let capacity = NeighbourLists::capacity_for(self.scene.packing_fraction(), reach / sigma);
        let centres = self.grains.flight.iter().map(|f| f.position).collect();
        let mut lists = NeighbourLists::new(skin * sigma, reach, centres, capacity);
        let grid = &self.levels.grids[0];
        let mut near = Vec::new();
        for i in 0..n {
            let c = lists.centre[i];
            grid.for_each_neighbour(grid.cell_of(i), |j, shift| {
                if j > i {
                    entry_if_near(
                        &mut near,
                        &lists.centre,
                        lists.reach,
                        c,
                        j,
                        Image::Shifted(shift),
                    );
                }
            });
            lists.join(i, &near);
            near.clear();
        }
        self.lists = Some(lists);
        let grid = &mut self.levels.grids[0];
        let room = grid.slot_room_for(self.scene.packing_fraction(), sigma, 2.0);
        grid.file_in_slots(room);
    }

    /// The skin of the neighbour lists this run uses, in σ (0: it uses cells).
    pub fn neighbour_skin(&self) -> f64 {
        self.lists.as_ref().map_or(0.0, |l| l.skin)
    }

    /// Whether collapse protection acts in this run: the t_c model with t_c > 0.
    #[inline]
    fn protects(&self) -> bool {
        self.tc_model && self.contact_time > 0.0
    }

    /// Whether the clock's origin moves on by whole drive periods before an event at local
    /// time t: past [`REORIGIN_AFTER`], and past one period, so that a move is never of none
    /// (a drive slower than 1/1024 would otherwise be moved by nothing, again and again).
    #[inline]
    fn reorigin_due(&self, t: f64) -> bool {
        t > REORIGIN_AFTER && self.plate.is_none_or(|m| t >= m.drive.period())
    }

    /// A grain resting on the plate leaves it at this speed, so its next contact comes no
    /// sooner than t_c even when the plate accelerates upwards at its fastest.
    fn update_rest_speed(&mut self) {
        self.rest_speed = match self.plate {
            Some(m) if self.resting_lift => {
                0.5 * (self.gravity + m.drive.acceleration_bound()) * self.contact_time
            }
            _ => 0.0,
        };
    }

    /// Stores the grains by size class and cell, so that neighbours in space are neighbours in
    /// memory: without it, a gas of 10⁵ grains that has mixed runs several times slower than
    /// one of 10⁴, waiting on memory. Ids, cell lists' order and ties in the queue are kept,
    /// so the trajectory does not change. Grains in one cell keep their order, as a stable sort
    /// by (level, cell) would give; counting the grains of each cell does it in O(N + cells).
    fn sort_in_memory(&mut self) {
        // The counters still to read are named by place.
        self.read_partner_counters();
        self.next_sort = self.counters.events.saturating_add(self.sort_every);
        let n = self.n();
        let grids = &self.levels.grids;
        let mut first_of_level = Vec::with_capacity(grids.len());
        let mut cells = 0;
        for grid in grids {
            first_of_level.push(cells);
            cells += grid.cell_count();
        }
        let bin = |k: usize| {
            let level = self.level_at(k);
            first_of_level[level] + grids[level].cell_of(k) as usize
        };
        let mut start = vec![0u32; cells + 1];
        for k in 0..n {
            start[bin(k) + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut old_of_new = vec![0u32; n];
        for k in 0..n {
            let b = bin(k);
            old_of_new[start[b] as usize] = k as u32;
            start[b] += 1;
        }
        let mut new_of_old = vec![0u32; n];
        for (new, &old) in old_of_new.iter().enumerate() {
            new_of_old[old as usize] = new as u32;
        }
        fn gather<T: Copy>(v: &mut Vec<T>, old_of_new: &[u32]) {
            if !v.is_empty() {
                *v = old_of_new.iter().map(|&old| v[old as usize]).collect();
            }
        }
        let g = &mut self.grains;
        gather(&mut g.flight, &old_of_new);
        gather(&mut g.angular_velocity, &old_of_new);
        gather(&mut g.last_collision, &old_of_new);
        gather(&mut g.species, &old_of_new);
        gather(&mut g.level, &old_of_new);
        for grid in &mut self.levels.grids {
            grid.relabel(&new_of_old);
        }
        if let Some(lists) = &mut self.lists {
            lists.relabel(&old_of_new, &new_of_old);
        }
        self.queue.relabel(&new_of_old);
        for tag in self.queue.tags_mut() {
            if tag.kind.partner < CROSS {
                tag.kind.partner = new_of_old[tag.kind.partner as usize];
            }
        }
        for (place, id) in self.queue.ids().enumerate() {
            self.place_of[id as usize] = place as u32;
        }
    }

    /// Local time of the next schedule entry: the requested cycle and phase, moved on for a
    /// change of the plate's motion to the first instant at which the position is continuous.
    fn plan_next_change(&mut self) {
        let (Some(change), Some(motion)) = (self.scene.schedule.get(self.next_change), self.plate)
        else {
            self.change_time = f64::INFINITY;
            return;
        };
        let target = change.cycle as f64 + change.phase - self.epoch_cycles;
        let requested = ((target * TAU - motion.main_phase) / motion.drive.omega()).max(self.now);
        self.change_time = match self.changed_drive(change) {
            Some(drive) => {
                let (t, jump) = continuous_instant(&motion, drive, requested);
                self.diagnostics.largest_plate_jump = self.diagnostics.largest_plate_jump.max(jump);
                t
            }
            None => requested,
        };
    }

    /// The drive after a change, or None if the change leaves the drive alone.
    fn changed_drive(&self, change: &Change) -> Option<Drive> {
        self.plate?.drive.with_setting(&change.set, self.gravity)
    }

    /// Local time of the next kick or schedule change (+∞ if none).
    #[inline]
    fn next_global_time(&self) -> f64 {
        let kick = self.kicks.map_or(f64::INFINITY, |k| k.next);
        kick.min(self.change_time)
    }

    fn changed_drive_kind(&self, change: &Change) -> bool {
        matches!(
            change.set,
            Setting::Gamma(_)
                | Setting::Frequency(_)
                | Setting::SubharmonicAmplitude(_)
                | Setting::PhaseShift(_)
                | Setting::Modulation(_)
        )
    }

    fn apply_change(&mut self, change: Change) {
        if let Some(drive) = self.changed_drive(&change) {
            let motion = self.plate.expect("a drive change needs a plate");
            let changed = motion.with_drive(self.now, drive);
            // The new clock keeps the angle modulo 2π; whole cycles move to the epoch count.
            self.epoch_cycles += (motion.cycles(self.now) - changed.cycles(self.now)).round();
            self.plate = Some(changed);
            self.scene.drive = Some(drive);
            self.update_rest_speed();
        }
        let edit = |m: &mut Material| match change.set {
            Setting::Friction(mu) => m.friction = mu,
            Setting::Restitution(e) => m.restitution = e,
            _ => {}
        };
        match change.set {
            Setting::Friction(_) | Setting::Restitution(_) => {
                self.materials.iter_mut().for_each(edit);
                self.wall_materials.iter_mut().for_each(edit);
            }
            Setting::GrainGrain(m) => self.materials.fill(m),
            Setting::GrainWall(m) => self.wall_materials.fill(m),
            _ => {}
        }
        self.counters.schedule_changes += 1;
    }

    /// Runs the hot loop monomorphised for this scene.
    fn dispatch<T>(&mut self, f: impl FnOnce(&mut Dyn<'_>) -> T) -> T {
        match (self.gravity > 0.0, self.rough) {
            (false, false) => f(&mut Dyn::A(Engine::<false, false>::new(self))),
            (false, true) => f(&mut Dyn::B(Engine::<false, true>::new(self))),
            (true, false) => f(&mut Dyn::C(Engine::<true, false>::new(self))),
            (true, true) => f(&mut Dyn::D(Engine::<true, true>::new(self))),
        }
    }

    /// Processes events up to absolute time `until` (which may be +∞), at most `max_events`
    /// of them. On reaching `until` the clock is set to it; states stay lazy, so stopping
    /// changes nothing in the trajectory.
    ///
    /// Fails with [`Error::Stalled`] instead of hanging when grains are jammed so that events
    /// repeat without time advancing (a row of touching grains pressed between walls); the
    /// simulation is left at that instant.
    pub fn advance(&mut self, until: f64, max_events: u64) -> Result<Progress> {
        self.dispatch(|s| s.run(until, max_events))
    }

    /// [`advance`](Self::advance) to `end`, at most `max_events` events: to a count of drive
    /// cycles in stretches that end at each scheduled change on the way, after which the
    /// cycles left may take another time.
    pub fn advance_towards(&mut self, end: impl Into<End>, max_events: u64) -> Result<Progress> {
        let end = end.into();
        let mut left = max_events;
        let mut previous = f64::NAN;
        loop {
            let (stop, last) = end.stop(self)?;
            let before = self.counters.events;
            if self.advance(stop, left)? == Progress::EventBudgetUsed {
                return Ok(Progress::EventBudgetUsed);
            }
            left -= self.counters.events - before;
            // The same stop again: the change there is applied and the end is within rounding.
            if last || stop == previous {
                return Ok(Progress::ReachedTime);
            }
            previous = stop;
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn n(&self) -> usize {
        self.grains.flight.len()
    }

    /// Absolute simulated time.
    pub fn time(&self) -> f64 {
        self.epoch + self.now
    }

    /// Absolute time at which `cycles` more drive cycles will have elapsed.
    pub fn time_after_cycles(&self, cycles: f64) -> Result<f64> {
        crate::error::check_non_negative("cycles", cycles)?;
        let motion = self.plate.ok_or_else(|| {
            Error::invalid("cycles", cycles, "needs a driven plate; give time= instead")
        })?;
        Ok(self.time() + cycles * motion.drive.period())
    }

    /// Where a run towards `target` cycles in all stops next: the absolute time at which the
    /// drive reaches them at its present frequency, and true; or the next scheduled change,
    /// if it comes first, and false (the frequency may change there). The time is the first
    /// one at which [`cycles`](Self::cycles) reads `target` or more, so that a run stopped
    /// there shows whole cycles at phase 0, not 1 − 10⁻¹⁶.
    pub fn stop_towards_cycles(&self, target: f64) -> Result<(f64, bool)> {
        crate::error::check_finite("cycles", target)?;
        let (Some(done), Some(motion)) = (self.cycles(), self.plate) else {
            return Err(Error::invalid(
                "cycles",
                target,
                "needs a driven plate; give time= instead",
            ));
        };
        let mut until = self.time_after_cycles((target - done).max(0.0))?;
        let cycles_at = |t: f64| self.epoch_cycles + motion.cycles(t - self.epoch);
        for _ in 0..16 {
            if cycles_at(until) >= target {
                break;
            }
            until = until.next_up();
        }
        for _ in 0..16 {
            if until <= self.time() || cycles_at(until.next_down()) < target {
                break;
            }
            until = until.next_down();
        }
        Ok(match self.next_change_time() {
            Some(change) if change < until => (change, false),
            _ => (until, true),
        })
    }

    /// Drive cycles elapsed (None without a plate); they follow the frequency through
    /// scheduled changes.
    pub fn cycles(&self) -> Option<f64> {
        self.plate.map(|m| self.epoch_cycles + m.cycles(self.now))
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    pub fn diagnostics(&self) -> Diagnostics {
        self.diagnostics
    }

    /// Absolute time `until` on the clock of the current origin. A stop at or past the next
    /// scheduled change (`next_change_time`, as `stop_towards_cycles` gives it) reaches the
    /// change, whatever rounding the change of origin leaves: a run stopped a hair before it
    /// would stop there again and again.
    fn local_until(&self, until: f64) -> f64 {
        let local = until - self.epoch;
        match self.next_change_time() {
            Some(change) if change <= until => local.max(self.change_time),
            _ => local,
        }
    }

    /// Absolute time at which the next scheduled change will be applied, if any.
    pub fn next_change_time(&self) -> Option<f64> {
        self.change_time
            .is_finite()
            .then_some(self.epoch + self.change_time)
    }

    /// Momentum delivered to the plate, lid and walls since the start.
    pub fn boundary_momentum(&self) -> BoundaryMomentum {
        self.boundary_momentum
    }

    /// Starts recording every grain–grain collision between absolute times `from` and `to`,
    /// keeping at most `limit` (the rest are counted); replaces any earlier recording.
    pub fn record_collisions(&mut self, from: f64, to: f64, limit: usize) -> Result<()> {
        if !from.is_finite() {
            return Err(Error::invalid("from", from, "must be a finite time"));
        }
        if to.is_nan() || to < from {
            return Err(Error::invalid(
                "to",
                to,
                format!("must be a time at or after from = {from}"),
            ));
        }
        if limit == 0 || limit > 1 << 30 {
            return Err(Error::invalid(
                "limit",
                limit,
                format!(
                    "between 1 and 2^30 records ({} bytes each)",
                    std::mem::size_of::<CollisionRecord>()
                ),
            ));
        }
        self.recorder = Some(Recorder {
            from,
            to,
            limit,
            records: Vec::new(),
            dropped: 0,
        });
        Ok(())
    }

    /// The collisions recorded since the last call, and how many in the window were not
    /// kept for want of room; recording goes on until its window ends.
    pub fn take_collision_records(&mut self) -> (Vec<CollisionRecord>, u64) {
        match &mut self.recorder {
            Some(r) => (
                std::mem::take(&mut r.records),
                std::mem::take(&mut r.dropped),
            ),
            None => (Vec::new(), 0),
        }
    }

    pub fn is_rough(&self) -> bool {
        self.rough
    }

    /// Σ (r_i − r_j)·J_i over every pair collision since t = 0 (J_i the impulse on i). The
    /// collisional pressure over a window of length Δt is ΔΣ / (3 V Δt).
    pub fn pair_virial(&self) -> f64 {
        self.pair_virial
    }

    /// The drive now (it may have changed on the schedule).
    pub fn drive(&self) -> Option<Drive> {
        self.plate.map(|m| m.drive)
    }

    /// Plate height and velocity now (0, 0 without a plate).
    pub fn plate(&self) -> (f64, f64) {
        self.plate
            .map_or((0.0, 0.0), |m| (m.height(self.now), m.velocity(self.now)))
    }

    /// Drive phase in [0, 1) now (0 without a plate).
    pub fn phase(&self) -> f64 {
        self.plate.map_or(0.0, |m| m.phase(self.now))
    }

    /// Grain–grain material of species a with b, as it stands now.
    pub fn material(&self, a: u32, b: u32) -> Material {
        self.materials[a as usize * self.species_count + b as usize]
    }

    /// Grain–wall material of species a, as it stands now.
    pub fn wall_material(&self, a: u32) -> Material {
        self.wall_materials[a as usize]
    }

    /// Position of grain i now, wrapped into the box along periodic axes.
    pub fn position(&self, i: usize) -> DVec3 {
        let f = &self.grains.flight[self.place_of[i] as usize];
        let dt = self.now - f.t;
        let mut p = f.position + f.velocity * dt;
        p.z -= 0.5 * self.gravity * dt * dt;
        for a in 0..3 {
            if self.periodic[a] {
                p[a] = p[a].rem_euclid(self.size[a]);
            }
        }
        p
    }

    pub fn velocity(&self, i: usize) -> DVec3 {
        let f = &self.grains.flight[self.place_of[i] as usize];
        let dt = self.now - f.t;
        let mut v = f.velocity;
        v.z -= self.gravity * dt;
        v
    }

    /// Angular velocity of grain i (zero in a smooth scene).
    pub fn angular_velocity(&self, i: usize) -> DVec3 {
        self.grains
            .angular_velocity
            .get(self.place_of[i] as usize)
            .copied()
            .unwrap_or(DVec3::ZERO)
    }

    pub fn species_of(&self, i: usize) -> u32 {
        self.species_at(self.place_of[i] as usize) as u32
    }

    pub fn radius(&self, i: usize) -> f64 {
        self.radius_at(self.place_of[i] as usize)
    }

    pub fn mass(&self, i: usize) -> f64 {
        1.0 / self.inv_mass_at(self.place_of[i] as usize)
    }

    /// Radius of the grain stored at place k.
    #[inline]
    fn radius_at(&self, k: usize) -> f64 {
        self.radii[self.species_at(k)]
    }

    /// The stored event of the grain at place k.
    #[inline]
    fn event(&self, k: usize) -> Event {
        Event {
            time: self.grains.flight[k].event_time,
            kind: self.queue.tag(k).kind.kind(),
        }
    }

    /// The collision counter of the grain at place k.
    #[inline(always)]
    fn counter(&self, k: usize) -> u32 {
        self.queue.tag(k).counter
    }

    /// The grain at place k has changed velocity (a kick or a collision): predictions of
    /// partners with it are stale.
    #[inline]
    fn changed_velocity(&mut self, k: usize) {
        self.read_partner_counters();
        let counter = &mut self.queue.tag_mut(k).counter;
        *counter = counter.wrapping_add(1);
    }

    /// The grain at place k has changed velocity in a collision now: predictions of partners
    /// with it are stale, and collapse protection dates its last collision.
    #[inline]
    fn collided(&mut self, k: usize) {
        self.changed_velocity(k);
        if let Some(t) = self.grains.last_collision.get_mut(k) {
            *t = self.now;
        }
    }

    /// Stores `event` as the grain at place k's: its kind among the events, its time in the
    /// grain's flight record, where the pair tests of its neighbours find it. A pair event is
    /// stored with its partner's collision counter as it is now, the one its prediction saw.
    #[inline]
    fn store_event(&mut self, k: usize, event: Event) {
        let kind = match event.kind {
            Kind::Pair { partner, .. } if self.defer_counters => {
                self.queue.prefetch(partner as usize);
                self.unread_counters.push((k as u32, partner));
                Kind::pair_found(partner)
            }
            Kind::Pair { partner, .. } => Kind::Pair {
                partner,
                partner_counter: self.counter(partner as usize),
            },
            kind => kind,
        };
        self.queue.tag_mut(k).kind = kind.into();
        self.grains.flight[k].event_time = event.time;
    }

    /// Gives each pair event stored since the last call its partner's collision counter, as
    /// it is now and was when the event was stored: no counter changes before this is called
    /// ([`Simulation::changed_velocity`] calls it first), nor is any stored counter read.
    #[inline]
    fn read_partner_counters(&mut self) {
        for n in 0..self.unread_counters.len() {
            let (k, j) = self.unread_counters[n];
            let counter = self.counter(j as usize);
            let tag = self.queue.tag_mut(k as usize);
            // A grain predicted again since keeps only its latest event.
            if let Kind::Pair { partner, .. } = tag.kind.kind() {
                if partner == j {
                    tag.kind = Kind::Pair {
                        partner,
                        partner_counter: counter,
                    }
                    .into();
                }
            }
        }
        self.unread_counters.clear();
    }

    /// Species of the grain stored at place k; in a scene of one species the array is not
    /// read, which in a large scene saves a wait on memory at each collision.
    #[inline]
    fn species_at(&self, k: usize) -> usize {
        if self.species_count == 1 {
            0
        } else {
            self.grains.species[k] as usize
        }
    }

    /// Neighbour grid of the grain stored at place k; with one grid the array is not read.
    #[inline]
    fn level_at(&self, k: usize) -> usize {
        if self.levels.grids.len() == 1 {
            0
        } else {
            self.grains.level[k] as usize
        }
    }

    /// Inverse mass of the grain stored at place k.
    #[inline]
    fn inv_mass_at(&self, k: usize) -> f64 {
        self.inv_mass[self.species_at(k)]
    }

    /// Inverse moment of inertia of the grain stored at place k.
    #[inline]
    fn inv_inertia_at(&self, k: usize) -> f64 {
        self.inv_inertia[self.species_at(k)]
    }

    /// Translational and rotational kinetic energy now.
    pub fn kinetic_energy(&self) -> (f64, f64) {
        let translational = (0..self.n())
            .map(|i| 0.5 * self.mass(i) * self.velocity(i).length_squared())
            .sum();
        let rotational = if self.rough {
            let g = &self.grains;
            (0..self.n())
                .map(|i| {
                    let k = self.place_of[i] as usize;
                    0.5 * g.angular_velocity[k].length_squared() / self.inv_inertia_at(k)
                })
                .sum()
        } else {
            0.0
        };
        (translational, rotational)
    }

    /// Gravitational potential energy Σ m g z now.
    pub fn potential_energy(&self) -> f64 {
        (0..self.n())
            .map(|i| self.mass(i) * self.gravity * self.position(i).z)
            .sum()
    }

    /// Total linear momentum now.
    pub fn momentum(&self) -> DVec3 {
        (0..self.n()).map(|i| self.mass(i) * self.velocity(i)).sum()
    }

    /// Largest overlap of any two grains now, and the pair (a check, O(N)).
    pub fn largest_overlap(&self) -> (f64, usize, usize) {
        let positions: Vec<DVec3> = (0..self.n()).map(|i| self.position(i)).collect();
        let radii: Vec<f64> = (0..self.n()).map(|i| self.radius(i)).collect();
        crate::cells::largest_overlap(&self.scene, &positions, &radii)
    }

    /// Memory the evolving state holds per grain, in bytes: grain arrays (angular velocities
    /// only in a rough scene, previous collision times only with collapse protection), events,
    /// queue, cell lists, id maps and a heated gas's kick order. Tables by species, which do
    /// not grow with N, and the scene's copy of the initial state are not counted.
    pub fn bytes_per_grain(&self) -> f64 {
        fn size<T>(v: &[T]) -> usize {
            std::mem::size_of_val(v)
        }
        let g = &self.grains;
        let grains = size(&g.flight)
            + size(&g.angular_velocity)
            + size(&g.last_collision)
            + size(&g.species)
            + size(&g.level);
        let cells: usize = self.levels.grids.iter().map(Grid::bytes).sum();
        let total = grains
            + size(&self.place_of)
            + self.queue.bytes()
            + cells
            + self.lists.as_ref().map_or(0, NeighbourLists::bytes)
            + size(&self.kick_order.order);
        total as f64 / self.n() as f64
    }

    /// Largest depth of any grain below the plate now (≤ 0 when every grain is above it).
    pub fn largest_plate_overlap(&self) -> f64 {
        let (zp, _) = self.plate();
        (0..self.n())
            .map(|i| zp - (self.position(i).z - self.radius(i)))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Replaces every grain–grain and grain–wall material mid-run (species overrides included;
    /// the seed removes friction at t = 0 of a measurement). Predictions do not depend on
    /// materials, so nothing is redone.
    pub fn set_materials(&mut self, grain_grain: Material, grain_wall: Material) -> Result<()> {
        grain_grain.validate("grain_grain")?;
        grain_wall.validate("grain_wall")?;
        let rough = !(grain_grain.is_smooth() && grain_wall.is_smooth());
        if rough && !self.rough {
            return Err(Error::invalid(
                "friction",
                grain_grain.friction.max(grain_wall.friction),
                "a scene built smooth carries no angular velocities; build it rough to add friction later",
            ));
        }
        self.materials.fill(grain_grain);
        self.wall_materials.fill(grain_wall);
        self.scene.grain_grain = grain_grain;
        self.scene.grain_wall = grain_wall;
        self.scene.pair_materials.clear();
        self.scene.wall_materials.clear();
        Ok(())
    }
}

/// The engine for one combination of flight and roughness.
struct Engine<'a, const GRAVITY: bool, const ROUGH: bool> {
    sim: &'a mut Simulation,
    /// Whether the pair tests run four at a time ([`pairs_avx2`]) or more.
    four_wide: bool,
    /// Whether, where they do, they run eight at a time instead ([`pairs_avx512`]).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    eight_wide: bool,
    /// The periodic image shift of each image code, as neighbour lists and gathered cell
    /// walks code them.
    image_shift: [DVec3; 32],
    /// Entries gathered by a cell walk: for the four-wide pair tests, or for a list rebuild.
    candidates: Vec<u32>,
    /// A list's row before a rebuild changes it.
    old_row: Vec<u32>,
    /// Whether a grain's 27 cells hold enough grains for the branch-free gathering
    /// ([`Grid::gather_around`](crate::cells::Grid::gather_around)) to pay: it reads three
    /// grains a cell whether they are there or not, and in a dilute gas, whose cells are
    /// nearly all empty, a walk that branches on each is predicted well and cheaper.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    crowded: bool,
}

/// How many pair tests run at once: the most this processor runs (eight with AVX-512F, four
/// with AVX2, else one), or fewer where the environment variable `GRANULAR_PAIR_TEST_WIDTH`
/// asks for 4 or 1: to compare the widths in one build, or on a processor that lowers its
/// clock for 512-bit arithmetic. Every width gives the same trajectory bit for bit. Read once.
pub fn pair_test_width() -> usize {
    static WIDTH: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *WIDTH.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let widest = if !pairs_avx2::available() {
            1
        } else if pairs_avx512::available() {
            8
        } else {
            4
        };
        #[cfg(not(target_arch = "x86_64"))]
        let widest = 1;
        match std::env::var("GRANULAR_PAIR_TEST_WIDTH") {
            Err(_) => widest,
            Ok(asked) => match asked.trim().parse::<usize>() {
                Ok(w @ (1 | 4 | 8)) => w.min(widest),
                _ => {
                    eprintln!(
                        "granular: GRANULAR_PAIR_TEST_WIDTH = {asked:?} is not 1, 4 or 8; \
                         the pair tests run {widest} at a time"
                    );
                    widest
                }
            },
        }
    })
}

/// The wide pair tests' signature: [`pairs_avx2::pair_tests`] and [`pairs_avx512::pair_tests`].
#[cfg(target_arch = "x86_64")]
type WideTests<const GRAVITY: bool> =
    unsafe fn(&Partners<'_, GRAVITY>, &[DVec3; 32], &[u32], DVec3, DVec3, f64, &mut Event);

impl<'a, const GRAVITY: bool, const ROUGH: bool> Engine<'a, GRAVITY, ROUGH> {
    /// The pair tests eight at a time where the processor runs them, else four; `SHIFTED`
    /// where some entry is seen at a periodic image. Only for an engine that is
    /// [`four_wide`](Self::four_wide).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn wide_tests<const SHIFTED: bool>(&self) -> WideTests<GRAVITY> {
        if self.eight_wide {
            pairs_avx512::pair_tests::<GRAVITY, SHIFTED>
        } else {
            pairs_avx2::pair_tests::<GRAVITY, SHIFTED>
        }
    }

    fn new(sim: &'a mut Simulation) -> Self {
        let width = pair_test_width();
        let (four_wide, eight_wide) = (width >= 4, width >= 8);
        let image_shift = crate::neighbours::image_shifts(sim.size);
        // Read only by the four-wide tests on cells.
        let crowded = four_wide && sim.lists.is_none() && crowded_neighbourhoods(sim);
        Engine {
            sim,
            four_wide,
            eight_wide,
            image_shift,
            candidates: Vec::new(),
            old_row: Vec::new(),
            crowded,
        }
    }
}

/// Whether the 27 cells around a grain hold six grains or more on average (the grain
/// included), over 64 grains spread through the storage order (which is spatial once the
/// grains have been sorted). The branch-free gathering gains 15% in a heated gas at
/// φ = 0.214 (about 11 grains) and loses 17% at φ = 0.0429 (about 2).
fn crowded_neighbourhoods(sim: &Simulation) -> bool {
    let n = sim.grains.flight.len();
    let sample = n.min(64);
    let mut grains = 0;
    for s in 0..sample {
        let i = s * n / sample;
        let grid = &sim.levels.grids[sim.level_at(i)];
        grid.for_each_neighbour(grid.cell_of(i), |_, _| grains += 1);
    }
    grains >= 6 * sample.max(1)
}

enum Dyn<'a> {
    A(Engine<'a, false, false>),
    B(Engine<'a, false, true>),
    C(Engine<'a, true, false>),
    D(Engine<'a, true, true>),
}

impl Dyn<'_> {
    fn predict_all(&mut self) {
        match self {
            Dyn::A(e) => e.predict_all(),
            Dyn::B(e) => e.predict_all(),
            Dyn::C(e) => e.predict_all(),
            Dyn::D(e) => e.predict_all(),
        }
    }

    fn run(&mut self, until: f64, max_events: u64) -> Result<Progress> {
        match self {
            Dyn::A(e) => e.run(until, max_events),
            Dyn::B(e) => e.run(until, max_events),
            Dyn::C(e) => e.run(until, max_events),
            Dyn::D(e) => e.run(until, max_events),
        }
    }
}

impl<const GRAVITY: bool, const ROUGH: bool> Engine<'_, GRAVITY, ROUGH> {
    fn predict_all(&mut self) {
        // Every grain at once reads most lines anyway: nothing to gain by deferring.
        let defer = std::mem::replace(&mut self.sim.defer_counters, false);
        self.sim.read_partner_counters();
        for id in 0..self.sim.n() {
            self.predict(self.sim.place_of[id] as usize);
        }
        self.sim.defer_counters = defer;
    }

    fn run(&mut self, until: f64, max_events: u64) -> Result<Progress> {
        self.sim.defer_counters = self.sim.prefetches();
        let progress = self.run_events(until, max_events);
        self.sim.read_partner_counters();
        self.sim.defer_counters = false;
        progress
    }

    fn run_events(&mut self, until: f64, max_events: u64) -> Result<Progress> {
        let mut until_local = self.sim.local_until(until);
        let mut done = 0u64;
        let stall_limit = 1000 * self.sim.n() as u64 + 100_000;
        let prefetching = self.sim.prefetches();
        let listed = self.sim.lists.is_some();
        loop {
            if self.sim.counters.events >= self.sim.next_sort {
                self.sim.sort_in_memory();
            }
            let Some((i, t)) = self.sim.queue.peek() else {
                unreachable!("a validated scene has grains, and each keeps one queue entry");
            };
            let global = self.sim.next_global_time();
            // No kick and no schedule entry is at +∞: with no grain event either, the run ends.
            if global <= t && global <= until_local && global < f64::INFINITY {
                if done >= max_events {
                    return Ok(Progress::EventBudgetUsed);
                }
                if self.sim.reorigin_due(global) {
                    self.reorigin(global);
                    until_local = self.sim.local_until(until);
                    continue;
                }
                done += 1;
                self.sim.now = global;
                self.sim.counters.events += 1;
                if prefetching {
                    self.prefetch_kicks_ahead();
                }
                self.global_event();
                continue;
            }
            if t > until_local || t == f64::INFINITY {
                // The clock only moves forward: an `until` in the past does nothing.
                if until_local.is_finite() && until_local > self.sim.now {
                    self.sim.now = until_local;
                }
                return Ok(Progress::ReachedTime);
            }
            if done >= max_events {
                return Ok(Progress::EventBudgetUsed);
            }
            if t == self.sim.now {
                self.sim.same_instant += 1;
                if self.sim.same_instant > stall_limit {
                    return Err(Error::Stalled {
                        time: self.sim.epoch + t,
                        events: self.sim.same_instant,
                    });
                }
            } else {
                self.sim.same_instant = 0;
            }
            if self.sim.reorigin_due(t) {
                self.reorigin(t);
                until_local = self.sim.local_until(until);
                continue;
            }
            done += 1;
            self.sim.now = t;
            self.sim.counters.events += 1;
            if prefetching {
                self.prefetch_upcoming();
            }
            // After the prefetches, which give the lines more time to arrive; before the event
            // reads a stored counter.
            self.sim.read_partner_counters();
            // On lists the grain's row (and a partner's, below) is read by whatever the event
            // turns out to be, a prediction or a rebuild, after the event's own loads: starting
            // it now overlaps the waits (+4% at N = 10 976, where nothing else is prefetched).
            if let Some(lists) = &self.sim.lists {
                lists.prefetch_row(i);
            }
            // On lists a grain's stored event is its next change of velocity, and its queue
            // entry comes earlier where it leaves its skin first.
            if listed && t < self.sim.grains.flight[i].event_time {
                self.rebuild(i);
                continue;
            }
            match self.sim.queue.tag(i).kind.kind() {
                Kind::Pair {
                    partner,
                    partner_counter,
                } => {
                    let j = partner as usize;
                    if let Some(lists) = &self.sim.lists {
                        lists.prefetch_row(j);
                    }
                    if self.sim.counter(j) == partner_counter {
                        self.collide_pair(i, j);
                        self.predict(i);
                        self.predict(j);
                    } else {
                        self.sim.counters.stale_events += 1;
                        self.predict(i);
                    }
                }
                Kind::Cross { axis, upper } => self.cross(i, axis as usize, upper),
                Kind::Plate => self.hit_plate(i),
                Kind::Lid if self.sim.lid_shakes => self.hit_shaking_lid(i),
                Kind::Lid => self.hit_flat_wall(i, 2, true),
                Kind::Cylinder => self.hit_cylinder(i),
                Kind::Wall { axis, upper } => self.hit_flat_wall(i, axis as usize, upper),
                Kind::Nothing => {
                    unreachable!("only events at +∞ are empty, and those end the loop")
                }
            }
        }
    }

    /// Starts loading what the coming events will read, one step of the way for each of the
    /// next four: in a large scene a grain's neighbours, and its partner's, are a chain of
    /// waits on memory (its records and cell, the cells' heads or its list, their grains), and
    /// a step taken an event ahead has that event's time to arrive. The queue's guess of the
    /// coming grains ([`EventQueue::upcoming`], which opens buckets early for it) misses only
    /// events predicted in between.
    #[inline]
    fn prefetch_upcoming(&mut self) {
        let [next, second, third, fourth] = self.sim.queue.upcoming::<4>();
        let sim = &*self.sim;
        let partner = |k: usize| match sim.queue.tag(k).kind.kind() {
            Kind::Pair { partner, .. } => Some(partner as usize),
            _ => None,
        };
        if let Some(k) = fourth {
            self.prefetch_records(k);
        }
        if let Some(k) = third {
            self.prefetch_heads(k, true);
            if let Some(j) = partner(k) {
                self.prefetch_records(j);
            }
        }
        if let Some(k) = second {
            self.prefetch_firsts(k, true);
            if let Some(j) = partner(k) {
                self.prefetch_heads(j, false);
            }
        }
        if let Some(j) = next.and_then(partner) {
            self.prefetch_firsts(j, false);
        }
    }

    /// Starts loading what the coming heating kicks will read, one step of the way for each of
    /// the next four kicks. Kicks pick grains all over the box; the kick order is drawn a round
    /// ahead, so the kicks to come are known.
    #[inline]
    fn prefetch_kicks_ahead(&self) {
        let sim = &*self.sim;
        let Some(kicks) = sim.kicks else {
            return;
        };
        let per_kick = 2 * kicks.pairs as usize;
        let ahead = |kick: usize| sim.kick_order.upcoming(kick * per_kick, per_kick);
        let place = |id: u32| sim.place_of[id as usize] as usize;
        for &id in ahead(4) {
            prefetch(&sim.place_of[id as usize]);
        }
        for &id in ahead(3) {
            self.prefetch_records(place(id));
        }
        for &id in ahead(2) {
            self.prefetch_heads(place(id), false);
        }
        for &id in ahead(1) {
            self.prefetch_firsts(place(id), false);
        }
    }

    /// The first step towards grain k's neighbours: its flight record, its queue entry (which
    /// holds its event and counter), and its list's row and centre (every prediction on lists
    /// reads the centre: whether the list can hold an image, and when the grain leaves its
    /// skin) or else its cell (asked of every grid while its level is on its way).
    #[inline]
    fn prefetch_records(&self, k: usize) {
        let sim = &*self.sim;
        let g = &sim.grains;
        prefetch(&g.flight[k]);
        sim.queue.prefetch(k);
        let grids = &sim.levels.grids;
        if grids.len() > 1 {
            prefetch(&g.level[k]);
        }
        match &sim.lists {
            Some(lists) => {
                lists.prefetch_row(k);
                prefetch_element(&lists.centre, k);
            }
            None => grids.iter().for_each(|grid| grid.prefetch_cell_of(k)),
        }
    }

    /// The second step, once grain k's records are in: the heads of the 27 cells it will be
    /// predicted over ([`walked_from`]) and, where its own event is a cell crossing,
    /// its links in its cell's list; or the flight records of the grains on its list.
    #[inline]
    fn prefetch_heads(&self, k: usize, own_event: bool) {
        let sim = &*self.sim;
        match &sim.lists {
            Some(lists) => {
                for &e in lists.of(k) {
                    prefetch(&sim.grains.flight[split(e).0]);
                }
            }
            None => {
                let grid = &sim.levels.grids[sim.level_at(k)];
                let crossing = self.own_crossing(k, own_event);
                // A grain about to cross unlinks itself from its cell's list.
                if crossing.is_some() {
                    grid.prefetch_links_of(k);
                }
                grid.prefetch_heads_around(walked_from(grid, k, crossing));
            }
        }
    }

    /// The third step on cells, once the heads are in: the first grain of each of the 27 cells.
    #[inline]
    fn prefetch_firsts(&self, k: usize, own_event: bool) {
        let sim = &*self.sim;
        if sim.lists.is_none() {
            let grid = &sim.levels.grids[sim.level_at(k)];
            let walked = walked_from(grid, k, self.own_crossing(k, own_event));
            grid.for_each_first_around(walked, k, |j| prefetch_element(&sim.grains.flight, j));
        }
    }

    /// The axis and side of the face grain k crosses next, where the event coming is its own
    /// (`own_event`) and its stored event is a cell crossing: a partner is predicted in its
    /// own cell, whatever its stored event.
    #[inline(always)]
    fn own_crossing(&self, k: usize, own_event: bool) -> Option<(usize, bool)> {
        if !own_event {
            return None;
        }
        match self.sim.queue.tag(k).kind.kind() {
            Kind::Cross { axis, upper } => Some((axis as usize, upper)),
            _ => None,
        }
    }

    /// Kick or schedule change, whichever is due now.
    fn global_event(&mut self) {
        let now = self.sim.now;
        if self.sim.change_time == now {
            let change = self.sim.scene.schedule[self.sim.next_change];
            self.sim.apply_change(change);
            self.sim.next_change += 1;
            self.sim.plan_next_change();
            if self.sim.changed_drive_kind(&change) {
                // Every plate contact, and every window bounded by one, is predicted again.
                self.predict_all();
            }
        } else {
            self.kick();
        }
    }

    /// White-noise heating: random pairs get opposite kicks, momentum conserved.
    fn kick(&mut self) {
        let kicks = self.sim.kicks.expect("kick events need heating");
        let mut kicked = Vec::with_capacity(2 * kicks.pairs as usize);
        for _ in 0..kicks.pairs {
            let sim = &mut *self.sim;
            let a = sim.kick_order.next(&mut sim.rng, None);
            let b = sim.kick_order.next(&mut sim.rng, Some(a));
            let (i, j) = (sim.place_of[a] as usize, sim.place_of[b] as usize);
            let rng = &mut sim.rng;
            let xi = DVec3::new(rng.normal(), rng.normal(), rng.normal()) * kicks.spread;
            self.advance_grain(i);
            self.advance_grain(j);
            let (inv_mi, inv_mj) = (self.sim.inv_mass_at(i), self.sim.inv_mass_at(j));
            let g = &mut self.sim.grains;
            // Impulse ±ξ√(mᵢmⱼ): for equal masses the seed's opposite kicks of equal speed.
            let impulse = xi / (inv_mi * inv_mj).sqrt();
            g.flight[i].velocity += impulse * inv_mi;
            g.flight[j].velocity -= impulse * inv_mj;
            self.sim.changed_velocity(i);
            self.sim.changed_velocity(j);
            kicked.push(i);
            kicked.push(j);
        }
        for k in kicked {
            self.predict(k);
        }
        let sim = &mut *self.sim;
        sim.counters.kicks += 1;
        if let Some(k) = sim.kicks.as_mut() {
            k.next += k.interval;
        }
    }

    /// Shifts every stored time back by whole drive periods (or whole time units).
    fn reorigin(&mut self, t: f64) {
        let sim = &mut *self.sim;
        let period = sim.plate.map_or(1.0, |m| m.drive.period());
        let periods = (t / period).floor();
        let shift = periods * period;
        if let Some(m) = sim.plate.as_mut() {
            m.shift_origin(shift, periods);
            sim.epoch_cycles += periods;
        }
        if let Some(k) = sim.kicks.as_mut() {
            k.next -= shift;
        }
        sim.change_time -= shift;
        for f in sim.grains.flight.iter_mut() {
            f.t -= shift;
            f.event_time -= shift;
        }
        for x in sim.grains.last_collision.iter_mut() {
            *x -= shift;
        }
        sim.queue.shift_times(shift);
        sim.now -= shift;
        sim.epoch += shift;
    }

    /// Brings grain i's stored state to the current time.
    #[inline]
    fn advance_grain(&mut self, i: usize) {
        let now = self.sim.now;
        let gravity = self.sim.gravity;
        let f = &mut self.sim.grains.flight[i];
        let dt = now - f.t;
        if dt != 0.0 {
            f.position += f.velocity * dt;
            if GRAVITY {
                f.position.z -= 0.5 * gravity * dt * dt;
                f.velocity.z -= gravity * dt;
            }
            f.t = now;
        }
    }

    /// Predicts grain i's earliest event from now and schedules it.
    fn predict(&mut self, i: usize) {
        if self.sim.lists.is_some() {
            self.predict_listed(i);
            return;
        }
        self.advance_grain(i);
        let sim = &*self.sim;
        let now = sim.now;
        let g = &sim.grains;
        let Flight {
            position: p,
            velocity: v,
            ..
        } = g.flight[i];
        let r = sim.radius_at(i);
        let level = sim.level_at(i);
        let grid = &sim.levels.grids[level];
        let cell = grid.cell_of(i);
        let k = grid.coords(cell);
        let mut best = NO_EVENT;

        // Leaving the cell: the earliest face (the lowest axis on a tie). Under gravity only z
        // sees a parabola. Which face and which way are as good as random, so both are chosen
        // without branches.
        let mut cross = (f64::INFINITY, 0u8, false);
        for a in 0..3 {
            let axis = &grid.axes[a];
            let (lo, hi) = (axis.lower(k[a]), axis.upper(k[a]));
            let (dt, upper) = if GRAVITY && a == 2 {
                leave_slab(p[a], v[a], sim.gravity, lo, hi).unwrap_or((f64::INFINITY, false))
            } else {
                leave_face(p[a], v[a], lo, hi)
            };
            let t = now + dt;
            cross = if t < cross.0 {
                (t, a as u8, upper)
            } else {
                cross
            };
        }
        if cross.0 < best.time {
            best = Event {
                time: cross.0,
                kind: Kind::Cross {
                    axis: cross.1,
                    upper: cross.2,
                },
            };
        }

        // Side walls, only from the cells next to them.
        for a in 0..2 {
            if !sim.walls[a] {
                continue;
            }
            let count = grid.axes[a].count;
            if k[a] == 0 && v[a] < 0.0 {
                let dt = ((p[a] - r).max(0.0)) / -v[a];
                if now + dt < best.time {
                    best = Event {
                        time: now + dt,
                        kind: Kind::Wall {
                            axis: a as u8,
                            upper: false,
                        },
                    };
                }
            }
            if k[a] + 1 == count && v[a] > 0.0 {
                let dt = ((sim.size[a] - r - p[a]).max(0.0)) / v[a];
                if now + dt < best.time {
                    best = Event {
                        time: now + dt,
                        kind: Kind::Wall {
                            axis: a as u8,
                            upper: true,
                        },
                    };
                }
            }
        }

        // A cylinder's wall: horizontal flight is straight even under gravity.
        if let Some((cx, cy, radius)) = sim.cylinder {
            let slack = sim.root_tolerance;
            if let Some(dt) = leave_circle(p.x - cx, p.y - cy, v.x, v.y, radius - r, slack) {
                if now + dt < best.time {
                    best = Event {
                        time: now + dt,
                        kind: Kind::Cylinder,
                    };
                }
            }
        }

        // A shaking lid, for grains whose cell reaches above the lid's lowest reach (it sweeps
        // through several rows); a fixed lid, from the top row of cells.
        if let (Some(lid), true, Some(motion)) = (sim.lid, sim.lid_shakes, sim.plate) {
            if grid.axes[2].upper(k[2]) + r >= lid - motion.drive.max_height() {
                if let Some(t) = motion.first_lid_contact(
                    sim.gravity,
                    now,
                    p.z + r,
                    v.z,
                    lid,
                    best.time,
                    sim.root_tolerance,
                ) {
                    if t < best.time {
                        best = Event {
                            time: t,
                            kind: Kind::Lid,
                        };
                    }
                }
            }
        } else if let Some(lid) = sim.lid {
            if k[2] + 1 == grid.axes[2].count && v.z > 0.0 {
                let gap = (lid - r - p.z).max(0.0);
                let accel = if GRAVITY { sim.gravity } else { 0.0 };
                if let Some(dt) = rise_to(gap, v.z, accel) {
                    if now + dt < best.time {
                        best = Event {
                            time: now + dt,
                            kind: Kind::Lid,
                        };
                    }
                }
            }
        }

        // Pairs. A partner whose own event comes first will predict again and find i then.
        let partners = Partners::<GRAVITY>::in_level(sim, level);
        if self.four_wide {
            // The walk gathers the grains, then the tests take them four or eight at a time.
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the processor has AVX2 (and AVX-512F where `wide_tests` picks the
            // eight-wide tests), i is a grain, and every gathered entry names a grain of this
            // simulation with an image code below 27.
            unsafe {
                let (len, inside) = if self.crowded && grid.slotted() {
                    let len = grid.gather_slots_around(k, &mut self.candidates);
                    (len, grid.sees_no_image_around(k))
                } else if self.crowded {
                    grid.gather_around(k, &mut self.candidates)
                } else {
                    let near = &mut self.candidates;
                    near.clear();
                    let inside = grid.for_each_neighbour_inside(k, |j| {
                        if j != i {
                            near.push(entry(j, OWN_IMAGE));
                        }
                    });
                    if !inside {
                        grid.for_each_neighbour_at(k, |j, shift| {
                            if j != i {
                                near.push(entry(j, shift_code(shift)));
                            }
                        });
                    }
                    (near.len(), inside)
                };
                let tests = if inside {
                    self.wide_tests::<false>()
                } else {
                    self.wide_tests::<true>()
                };
                let near = &self.candidates[..len];
                tests(&partners, &self.image_shift, near, p, v, r, &mut best);
            }
        } else {
            let inside = grid.for_each_neighbour_inside(k, |j| {
                if j != i {
                    partners.pair_test(p, v, r, j, Image::Own, &mut best);
                }
            });
            if !inside {
                grid.for_each_neighbour_at(k, |j, shift| {
                    if j != i {
                        partners.pair_test(p, v, r, j, Image::Shifted(shift), &mut best);
                    }
                });
            }
        }
        if sim.levels.grids.len() > 1 {
            let (lo, hi) = grid.bounds(cell);
            for (l, other) in sim.levels.grids.iter().enumerate() {
                if l == level {
                    continue;
                }
                // A partner of another grid can only be met before the best event so far in
                // a cell that the grain's flight until then comes within reach of (the
                // partner is in its own cell until its own next event): for a large grain
                // among small ones a few hundred cells fewer than around its whole cell.
                let (lo, hi) = swept_box(p, v, sim.gravity, best.time - now, lo, hi);
                let reach = r + sim.levels.radius[l];
                let (lo, hi) = (lo.map(|x| x - reach), hi.map(|x| x + reach));
                if self.four_wide {
                    // A large grain meets hundreds of small ones in its region: gathered, and
                    // tested four or eight at a time.
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: the processor has what `wide_tests` asks for, and every entry
                    // names a grain of this simulation seen at one period or none along each
                    // axis, so with an image code below 27: a region reaches at most a largest
                    // diameter beyond the box, and a period is at least three.
                    unsafe {
                        let tests = self.wide_tests::<true>();
                        let near = &mut self.candidates;
                        near.clear();
                        other.for_each_in_region(lo, hi, |j, shift| {
                            near.push(entry(j, shift_code(shift)));
                        });
                        let partners = Partners::<GRAVITY>::in_level(sim, l);
                        tests(&partners, &self.image_shift, near, p, v, r, &mut best);
                    }
                    #[cfg(not(target_arch = "x86_64"))]
                    unreachable!("four-wide tests run only on x86-64");
                } else {
                    let partners = Partners::<GRAVITY>::in_level(sim, l);
                    other.for_each_in_region(lo, hi, |j, shift| {
                        partners.pair_test(p, v, r, j, Image::Shifted(shift), &mut best);
                    });
                }
            }
        }

        // The plate, only for grains whose cell reaches below the plate's highest reach, and
        // only within the window before the best event so far.
        if let Some(motion) = sim.plate {
            if grid.axes[2].lower(k[2]) - r <= motion.drive.max_height() {
                if let Some(t) = motion.first_contact(
                    sim.gravity,
                    now,
                    p.z - r,
                    v.z,
                    sim.rest_speed,
                    best.time,
                    sim.root_tolerance,
                ) {
                    if t < best.time {
                        best = Event {
                            time: t,
                            kind: Kind::Plate,
                        };
                    }
                }
            }
        }

        self.sim.store_event(i, best);
        self.sim.queue.schedule(i, best.time);
    }

    /// [`predict`](Self::predict) with neighbour lists: the listed grains, and the skin.
    ///
    /// The grain's stored event is its earliest contact on the list however far ahead, not
    /// only one before it leaves its skin; its queue entry is the earlier of the two. Leaving
    /// the skin changes no velocity, so a rebuild keeps that contact and tests only the
    /// neighbours it brings in ([`rebuild`](Self::rebuild)).
    fn predict_listed(&mut self, i: usize) {
        self.advance_grain(i);
        let lists = self.sim.lists.as_ref().expect("predicting from lists");
        let f = self.sim.grains.flight[i];
        let mut best = NO_EVENT;
        self.earliest_contact(i, lists.of(i), &f, &mut best);
        self.schedule_listed(i, best);
    }

    /// Grain i's earliest contact with the listed `entries` (some of its list), kept in `best`
    /// where it comes before `best` (f: the grain's flight record, brought to now).
    #[inline(always)]
    fn earliest_contact(&self, i: usize, entries: &[u32], f: &Flight, best: &mut Event) {
        let partners = Partners::<GRAVITY>::of(self.sim);
        let (p, v, r) = (f.position, f.velocity, partners.radii.of(i));
        if self.four_wide {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the processor has what `wide_tests` asks for, and every listed entry
            // names a grain of this simulation with an image code below 27. A row that sees
            // every neighbour at its own position (three tested rows in four at N = 10 976,
            // nineteen in twenty at 10⁶: grains away from the faces) is tested without image
            // shifts. A grain whose centre lies more than a list reach inside every face is
            // such (two in three at N = 10 976, eleven in twelve at 10⁶), and is known without
            // reading its row.
            unsafe {
                let lists = self.sim.lists.as_ref().expect("predicting from lists");
                let tests = if lists.sees_no_image(i, self.sim.size)
                    || pairs_avx2::all_own_images(entries)
                {
                    self.wide_tests::<false>()
                } else {
                    self.wide_tests::<true>()
                };
                tests(&partners, &self.image_shift, entries, p, v, r, best);
            }
        } else {
            for &entry in entries {
                let (j, code) = split(entry);
                // Adding the zero shift of the own image costs less than choosing not to.
                let image = Image::Shifted(self.image_shift[code & 31]);
                partners.pair_test(p, v, r, j, image, best);
            }
        }
    }

    /// Stores `contact` as grain i's event and queues i at it, or where it leaves its skin
    /// first, then.
    #[inline(always)]
    fn schedule_listed(&mut self, i: usize, contact: Event) {
        let sim = &mut *self.sim;
        let lists = sim.lists.as_ref().expect("predicting from lists");
        let f = &sim.grains.flight[i];
        let leave = sim.now + leave_skin(f.position - lists.centre[i], f.velocity, lists.skin);
        sim.store_event(i, contact);
        sim.queue.schedule(i, leave.min(contact.time));
    }

    /// Grain i has left its skin: its list is built again around where it is now (wrapped into
    /// the box), from the cells around its new centre, and each grain it joins or leaves has
    /// it added to or taken off its own list.
    ///
    /// Its stored contact stands against every neighbour that stays listed: nothing has
    /// changed for those that kept their velocities, and one that has changed velocity since
    /// tested this grain itself, keeping their contact if it came before this grain's event.
    /// So only the neighbours brought in are tested, unless the stored contact has gone stale:
    /// then the grain is predicted again in full now, which its stale event would do later.
    fn rebuild(&mut self, i: usize) {
        self.advance_grain(i);
        let sim = &mut *self.sim;
        sim.counters.list_rebuilds += 1;
        let size = sim.size;
        let f = &mut sim.grains.flight[i];
        for a in 0..3 {
            if f.position[a] < 0.0 {
                f.position[a] += size[a];
            } else if f.position[a] >= size[a] {
                f.position[a] -= size[a];
            }
        }
        let p = f.position;
        let lists = sim.lists.as_mut().expect("rebuilding a list");
        lists.centre[i] = p;
        let grid = &mut sim.levels.grids[0];
        let cell = grid.locate(p);
        if cell != grid.cell_of(i) {
            grid.move_to(i, cell);
        }
        // The walk only reads centres, gathering the grains to list; the rows change after it.
        let (centre, reach) = (lists.centre.as_slice(), lists.reach);
        let k = grid.coords(cell);
        let near = &mut self.candidates;
        let joined;
        if self.four_wide {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the processor has AVX2, and every gathered entry names a grain of this
            // simulation with an image code below 27, its own image where no cell of the 27
            // lies across a face.
            unsafe {
                let len = grid.gather_slots_around(k, near);
                let (near, shift) = (&mut near[..len], &self.image_shift);
                let kept = if grid.sees_no_image_around(k) {
                    crate::neighbours::keep_within_reach::<false>(near, centre, shift, p, reach, i)
                } else {
                    crate::neighbours::keep_within_reach::<true>(near, centre, shift, p, reach, i)
                };
                joined = lists.replace_avx2(i, &mut near[..kept], &mut self.old_row);
            }
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!("four-wide tests run only on x86-64");
        } else {
            near.clear();
            grid.for_each_neighbour_at(k, |j, shift| {
                if j != i {
                    entry_if_near(near, centre, reach, p, j, Image::Shifted(shift));
                }
            });
            joined = lists.replace(i, near, &mut self.old_row);
        }
        let sim = &*self.sim;
        let f = sim.grains.flight[i];
        let mut best = sim.event(i);
        let stale = match best.kind {
            Kind::Pair {
                partner,
                partner_counter,
            } => sim.counter(partner as usize) != partner_counter,
            _ => false,
        };
        if stale {
            best = NO_EVENT;
            let lists = sim.lists.as_ref().expect("rebuilding a list");
            self.earliest_contact(i, lists.of(i), &f, &mut best);
        } else {
            self.earliest_contact(i, &self.candidates[..joined], &f, &mut best);
        }
        self.schedule_listed(i, best);
    }

    fn cross(&mut self, i: usize, a: usize, upper: bool) {
        self.advance_grain(i);
        let sim = &mut *self.sim;
        sim.counters.cell_crossings += 1;
        let level = sim.level_at(i);
        let grid = &mut sim.levels.grids[level];
        let (k, wraps) = grid.across(grid.coords(grid.cell_of(i)), a, upper);
        if wraps {
            let shift = if upper { -sim.size[a] } else { sim.size[a] };
            sim.grains.flight[i].position[a] += shift;
        }
        let c = grid.cell_at(k);
        grid.move_to(i, c);
        self.predict(i);
    }

    fn protected(&self, i: usize, j: Option<usize>) -> bool {
        let sim = &*self.sim;
        let tc = sim.contact_time;
        let recent = |k: usize| sim.now - sim.grains.last_collision[k] < tc;
        sim.protects() && (recent(i) || j.is_some_and(recent))
    }

    fn body(&self, i: usize) -> ContactBody {
        let sim = &*self.sim;
        let g = &sim.grains;
        ContactBody {
            velocity: g.flight[i].velocity,
            angular_velocity: if ROUGH {
                g.angular_velocity[i]
            } else {
                DVec3::ZERO
            },
            inv_mass: sim.inv_mass_at(i),
            radius: sim.radius_at(i),
            inv_inertia: sim.inv_inertia_at(i),
        }
    }

    fn collide_pair(&mut self, i: usize, j: usize) {
        self.advance_grain(i);
        self.advance_grain(j);
        let elastic = self.protected(i, Some(j));
        let sim = &mut *self.sim;
        let g = &sim.grains;
        let mut dr = g.flight[i].position - g.flight[j].position;
        for a in 0..3 {
            if sim.periodic[a] {
                dr[a] = nearest_image(dr[a], sim.size[a]);
            }
        }
        let d = dr.length();
        let overlap = sim.radius_at(i) + sim.radius_at(j) - d;
        if overlap > sim.diagnostics.largest_pair_overlap {
            sim.diagnostics.largest_pair_overlap = overlap;
        }
        let normal = dr / d;
        if let Some(recorder) = &mut sim.recorder {
            let time = sim.epoch + sim.now;
            if time >= recorder.from && time <= recorder.to {
                if recorder.records.len() < recorder.limit {
                    let spin = |k: usize| g.angular_velocity.get(k).copied().unwrap_or(DVec3::ZERO);
                    let (plate_height, phase) = sim
                        .plate
                        .map_or((0.0, 0.0), |m| (m.height(sim.now), m.phase(sim.now)));
                    recorder.records.push(CollisionRecord {
                        time,
                        first: sim.queue.id(i),
                        second: sim.queue.id(j),
                        first_position: g.flight[i].position,
                        second_position: g.flight[i].position - dr,
                        first_velocity: g.flight[i].velocity,
                        second_velocity: g.flight[j].velocity,
                        first_angular_velocity: spin(i),
                        second_angular_velocity: spin(j),
                        protected: elastic,
                        plate_height,
                        phase,
                    });
                } else {
                    recorder.dropped += 1;
                }
            }
        }
        let (si, sj) = (self.sim.species_at(i) as u32, self.sim.species_at(j) as u32);
        let material = self.sim.material(si, sj);
        let out = collide::<ROUGH>(normal, &self.body(i), &self.body(j), &material, elastic);
        let sim = &mut *self.sim;
        sim.pair_virial += dr.dot(out.impulse);
        let g = &mut sim.grains;
        g.flight[i].velocity += out.dv1;
        g.flight[j].velocity += out.dv2;
        if ROUGH {
            g.angular_velocity[i] += out.dw1;
            g.angular_velocity[j] += out.dw2;
        }
        sim.collided(i);
        sim.collided(j);
        sim.counters.pair_collisions += 1;
        sim.counters.protected_collisions += elastic as u64;
    }

    /// Collision with the infinite-mass wall moving at `wall_velocity`, normal pointing into
    /// the container.
    fn collide_wall(&mut self, i: usize, normal: DVec3, wall_velocity: DVec3, boundary: Boundary) {
        let elastic = self.protected(i, None);
        let wall = ContactBody::wall(wall_velocity);
        let material = self.sim.wall_materials[self.sim.species_at(i)];
        let out = collide::<ROUGH>(normal, &self.body(i), &wall, &material, elastic);
        let sim = &mut *self.sim;
        let inv_mass = sim.inv_mass_at(i);
        *sim.boundary_momentum.of(boundary) -= out.dv1 / inv_mass;
        let g = &mut sim.grains;
        g.flight[i].velocity += out.dv1;
        if ROUGH {
            g.angular_velocity[i] += out.dw1;
        }
        sim.collided(i);
        sim.counters.protected_collisions += elastic as u64;
    }

    fn hit_plate(&mut self, i: usize) {
        self.advance_grain(i);
        let motion = self.sim.plate.expect("plate events need a drive");
        let now = self.sim.now;
        let (zp, up) = (motion.height(now), motion.velocity(now));
        let g = &self.sim.grains;
        let gap = g.flight[i].position.z - self.sim.radius_at(i) - zp;
        let approach = g.flight[i].velocity.z - up;
        let rest = self.sim.rest_speed;
        if gap > contact_tolerance(now, approach, self.sim.root_tolerance) || approach >= 0.5 * rest
        {
            // A re-check time from the solver: nothing touches yet.
            self.predict(i);
            return;
        }
        let d = &mut self.sim.diagnostics;
        d.largest_wall_overlap = d.largest_wall_overlap.max(-gap);
        d.largest_plate_gap = d.largest_plate_gap.max(gap);
        if approach < 0.0 {
            self.collide_wall(i, DVec3::Z, DVec3::new(0.0, 0.0, up), Boundary::Plate);
        }
        // Resting contact: a grain that would stay on the plate leaves it at the rest speed,
        // which bounds the number of contacts per unit time (the Zeno sequence of e(vn) does not).
        let sim = &mut *self.sim;
        let separation = sim.grains.flight[i].velocity.z - up;
        if sim.resting_lift && separation < rest {
            sim.boundary_momentum.plate.z -=
                (up + rest - sim.grains.flight[i].velocity.z) / sim.inv_mass_at(i);
            sim.grains.flight[i].velocity.z = up + rest;
            sim.counters.resting_lifts += 1;
            if approach >= 0.0 {
                sim.collided(i);
            }
        }
        sim.counters.plate_collisions += 1;
        self.predict(i);
    }

    /// Side wall (axis 0, 1) or lid (axis 2, upper).
    fn hit_flat_wall(&mut self, i: usize, a: usize, upper: bool) {
        self.advance_grain(i);
        let sim = &*self.sim;
        let g = &sim.grains;
        let Flight {
            position: p,
            velocity: v,
            ..
        } = g.flight[i];
        let r = sim.radius_at(i);
        let far = if a == 2 {
            sim.lid.unwrap_or(f64::INFINITY)
        } else {
            sim.size[a]
        };
        let (gap, approaching) = if upper {
            (far - r - p[a], v[a] > 0.0)
        } else {
            (p[a] - r, v[a] < 0.0)
        };
        // Flat walls are met on straight lines or parabolas solved in closed form: the
        // prediction is trusted up to round-off, and only the direction is checked.
        if !approaching {
            self.predict(i);
            return;
        }
        if -gap > self.sim.diagnostics.largest_wall_overlap {
            self.sim.diagnostics.largest_wall_overlap = -gap;
        }
        let mut normal = DVec3::ZERO;
        normal[a] = if upper { -1.0 } else { 1.0 };
        let wall_velocity = self.side_wall_velocity(a);
        let boundary = if a == 2 {
            Boundary::Lid
        } else {
            Boundary::Wall { axis: a, upper }
        };
        self.collide_wall(i, normal, wall_velocity, boundary);
        self.sim.counters.wall_collisions += 1;
        self.predict(i);
    }

    /// Velocity of a side wall (a < 2) or the fixed lid: the plate's if the walls shake with it.
    fn side_wall_velocity(&self, a: usize) -> DVec3 {
        match self.sim.plate {
            Some(m) if a < 2 && self.sim.walls_shake => {
                DVec3::new(0.0, 0.0, m.velocity(self.sim.now))
            }
            _ => DVec3::ZERO,
        }
    }

    fn hit_cylinder(&mut self, i: usize) {
        self.advance_grain(i);
        let sim = &*self.sim;
        let (cx, cy, radius) = sim.cylinder.expect("cylinder events need a cylinder");
        let f = sim.grains.flight[i];
        let (dx, dy) = (f.position.x - cx, f.position.y - cy);
        let d = (dx * dx + dy * dy).sqrt();
        let outward = DVec3::new(dx / d, dy / d, 0.0);
        // Moving out by the prediction's own test (`leave_circle`), so that a grain it takes
        // at the wall is not sent back to it at the same instant.
        if d == 0.0 || dx * f.velocity.x + dy * f.velocity.y <= 0.0 {
            self.predict(i);
            return;
        }
        let depth = d + sim.radius_at(i) - radius;
        if depth > self.sim.diagnostics.largest_wall_overlap {
            self.sim.diagnostics.largest_wall_overlap = depth;
        }
        let wall_velocity = self.side_wall_velocity(0);
        self.collide_wall(i, -outward, wall_velocity, Boundary::Cylinder);
        // Resting contact on the curved wall: a grain sliding along it meets it again ever
        // sooner (the wall curves into its straight flight, a Zeno sequence as on the plate),
        // so it leaves at the speed that brings it back no sooner than t_c: ½(v_t²/R)·t_c for
        // tangential speed v_t on the circle of radius R its centre touches at.
        let sim = &mut *self.sim;
        if sim.resting_lift {
            let v = sim.grains.flight[i].velocity;
            let radial = v.dot(outward);
            let tangential_squared = v.x * v.x + v.y * v.y - radial * radial;
            let leave = 0.5 * tangential_squared / (radius - sim.radius_at(i)) * sim.contact_time;
            if -radial < leave {
                let change = outward * (-leave - radial);
                sim.grains.flight[i].velocity += change;
                sim.boundary_momentum.cylinder -= change / sim.inv_mass_at(i);
                sim.counters.resting_lifts += 1;
            }
        }
        sim.counters.wall_collisions += 1;
        self.predict(i);
    }

    /// A lid at fixed height above the moving plate: the contact solves the same transcendental
    /// equation as the plate's, so the gap is checked before acting.
    fn hit_shaking_lid(&mut self, i: usize) {
        self.advance_grain(i);
        let sim = &*self.sim;
        let motion = sim.plate.expect("a shaking lid needs a plate");
        let lid = sim.lid.expect("lid events need a lid");
        let now = sim.now;
        let f = sim.grains.flight[i];
        let (zl, ul) = (lid + motion.height(now), motion.velocity(now));
        let gap = zl - (f.position.z + sim.radius_at(i));
        let approach = f.velocity.z - ul;
        if gap > contact_tolerance(now, approach, self.sim.root_tolerance) || approach <= 0.0 {
            self.predict(i);
            return;
        }
        let d = &mut self.sim.diagnostics;
        d.largest_wall_overlap = d.largest_wall_overlap.max(-gap);
        d.largest_plate_gap = d.largest_plate_gap.max(gap);
        self.collide_wall(i, -DVec3::Z, DVec3::new(0.0, 0.0, ul), Boundary::Lid);
        self.sim.counters.wall_collisions += 1;
        self.predict(i);
    }
}

/// Where a grain's neighbour is to be found, as the pair test adds it.
#[derive(Clone, Copy)]
enum Image {
    /// At its own position (a cell inside the grid).
    Own,
    /// At its position plus a periodic shift (across a periodic boundary).
    Shifted(DVec3),
}

/// Adds to `near` the entry of grain j, seen at `image` of its centre, if that is within
/// `reach` of c.
#[inline(always)]
fn entry_if_near(
    near: &mut Vec<u32>,
    centre: &[DVec3],
    reach: f64,
    c: DVec3,
    j: usize,
    image: Image,
) {
    // Adding −0 changes no number, and the compiler leaves it out.
    let (shift, code) = match image {
        Image::Own => (DVec3::splat(-0.0), OWN_IMAGE),
        Image::Shifted(shift) => (shift, shift_code(shift)),
    };
    if within_reach(centre, j, shift, c, reach) {
        near.push(entry(j, code));
    }
}

/// What a pair test reads of the other grains: the simulation's arrays taken out once per
/// prediction, so that the neighbour loop holds them in registers instead of reloading them
/// through the simulation at every neighbour.
#[derive(Clone, Copy)]
struct Partners<'a, const GRAVITY: bool> {
    flight: &'a [Flight],
    radii: Radii<'a>,
    now: f64,
    gravity: f64,
}

/// The other grains' radii: one for all in a scene of one species, else by species.
#[derive(Clone, Copy)]
enum Radii<'a> {
    One(f64),
    BySpecies {
        species: &'a [u16],
        radius: &'a [f64],
    },
}

impl Radii<'_> {
    #[inline(always)]
    fn of(&self, j: usize) -> f64 {
        match *self {
            Radii::One(r) => r,
            Radii::BySpecies { species, radius } => radius[species[j] as usize],
        }
    }
}

impl<'a, const GRAVITY: bool> Partners<'a, GRAVITY> {
    /// The other grains, of any grid.
    #[inline(always)]
    fn of(sim: &'a Simulation) -> Self {
        Partners::with_radii(sim, sim.species_count == 1, sim.radii[0])
    }

    /// The other grains where all are of grid `l`: of one radius where its class holds one
    /// diameter (a mixture of two sizes has a grid for each).
    #[inline(always)]
    fn in_level(sim: &'a Simulation, l: usize) -> Self {
        let levels = &sim.levels;
        if sim.species_count == 1 {
            Partners::of(sim)
        } else {
            Partners::with_radii(sim, levels.one_size[l], levels.radius[l])
        }
    }

    #[inline(always)]
    fn with_radii(sim: &'a Simulation, one_size: bool, radius: f64) -> Self {
        Partners {
            flight: &sim.grains.flight,
            radii: if one_size {
                Radii::One(radius)
            } else {
                Radii::BySpecies {
                    species: &sim.grains.species,
                    radius: &sim.radii,
                }
            },
            now: sim.now,
            gravity: sim.gravity,
        }
    }

    /// Position and velocity of grain j now, without touching its state.
    #[inline(always)]
    fn state_now(&self, j: usize) -> (DVec3, DVec3) {
        let f = &self.flight[j];
        let dt = self.now - f.t;
        let mut p = f.position + f.velocity * dt;
        let mut v = f.velocity;
        if GRAVITY {
            p.z -= 0.5 * self.gravity * dt * dt;
            v.z -= self.gravity * dt;
        }
        (p, v)
    }

    /// A grain (at p with velocity v and radius r, now) against another, j, seen at the
    /// periodic image `image`: keeps their contact in `best` if it comes before `best` and
    /// before j's own next event. Inlined into the neighbour loops, which call it ~20 times a
    /// prediction; a walk that may meet the grain itself skips it before calling.
    #[inline(always)]
    fn pair_test(&self, p: DVec3, v: DVec3, r: f64, j: usize, image: Image, best: &mut Event) {
        let now = self.now;
        let (pj, vj) = self.state_now(j);
        let dr = match image {
            Image::Own => p - pj,
            Image::Shifted(shift) => p - (pj + shift),
        };
        let dv = v - vj;
        let b = dr.dot(dv);
        if b >= 0.0 {
            return;
        }
        let contact = r + self.radii.of(j);
        let c = dr.length_squared() - contact * contact;
        // dt ≥ c/(−2b): a pair that cannot beat the best event so far needs no square root.
        if c > -2.0 * b * (best.time - now) * (1.0 + 1e-12) {
            return;
        }
        let dt = if c <= 0.0 {
            0.0
        } else {
            let a = dv.length_squared();
            let disc = b * b - a * c;
            if disc < 0.0 {
                return;
            }
            c / (-b + disc.sqrt())
        };
        let t = now + dt;
        if t < best.time && t < self.flight[j].event_time {
            *best = Event {
                time: t,
                kind: Kind::pair_found(j as u32),
            };
        }
    }
}

/// d − L·round(d/L): a separation along a periodic axis of length L taken to the nearest
/// image. Bit for bit what `round` gives, without calling it (a library call on baseline
/// x86-64) for the separations a pair in contact can have, |d| < 1.5·L.
#[inline]
fn nearest_image(d: f64, length: f64) -> f64 {
    let x = d / length;
    let images = if x.abs() < 0.5 {
        0.0f64.copysign(x)
    } else if x.abs() < 1.5 {
        1.0f64.copysign(x)
    } else {
        x.round()
    };
    d - length * images
}

/// The box that a point at p flying at v (falling at `gravity` along z) sweeps in the next
/// `dt`, within its cell's box [lo, hi], both widened by 10⁻⁹ σ for round-off: the point is in
/// its cell up to round-off, so the box holds it. The cell's box where `dt` is not finite.
#[inline]
fn swept_box(
    p: DVec3,
    v: DVec3,
    gravity: f64,
    dt: f64,
    lo: [f64; 3],
    hi: [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    const ROUND_OFF: f64 = 1e-9;
    if !dt.is_finite() {
        return (lo, hi);
    }
    let end = p + v * dt;
    let (mut from, mut to) = (p.min(end), p.max(end));
    if gravity != 0.0 {
        let z = p.z + v.z * dt - 0.5 * gravity * dt * dt;
        from.z = p.z.min(z);
        // The top of the arc, if it comes within dt.
        to.z = if v.z > 0.0 && v.z < gravity * dt {
            p.z + 0.5 * v.z * v.z / gravity
        } else {
            p.z.max(z)
        };
    }
    let lower = [0, 1, 2].map(|a| (from[a] - ROUND_OFF).max(lo[a] - ROUND_OFF));
    let upper = [0, 1, 2].map(|a| (to[a] + ROUND_OFF).min(hi[a] + ROUND_OFF));
    (lower, upper)
}

/// Time to leave the slab [lo, hi] for a point at x moving at v, +∞ for never, and whether it
/// leaves through the top. A point on the wrong side by round-off leaves at once only if it is
/// moving out; one that has just come in stays. The face ahead is chosen, and the time to it
/// computed, with no branch on the direction.
#[inline(always)]
fn leave_face(x: f64, v: f64, lo: f64, hi: f64) -> (f64, bool) {
    let upper = v > 0.0;
    let face = if upper { hi } else { lo };
    let dt = ((face - x) / v).max(0.0);
    let leaves = (upper || v < 0.0) && face.is_finite();
    (if leaves { dt } else { f64::INFINITY }, upper)
}

/// [`leave_face`] under gravity, with acceleration −accel (accel > 0): None for never.
#[inline]
fn leave_slab(x: f64, v: f64, accel: f64, lo: f64, hi: f64) -> Option<(f64, bool)> {
    // Upwards through hi happens only while still rising.
    if v > 0.0 && hi.is_finite() {
        if let Some(dt) = rise_to(hi - x, v, accel) {
            return Some((dt, true));
        }
    }
    if lo.is_finite() {
        // Downwards through lo: the later root of x + v t − accel t²/2 = lo.
        let disc = v * v + 2.0 * accel * (x - lo);
        let dt = if disc <= 0.0 {
            0.0
        } else {
            ((v + disc.sqrt()) / accel).max(0.0)
        };
        return Some((dt, false));
    }
    None
}

/// Time for a point at (x, y) from the axis, moving at (vx, vy), to reach distance `reach` from
/// the axis moving outwards. One outside by round-off leaves at once if it is moving out, and
/// on the far side if it is moving in across the inside. One that grazes the circle (moving
/// along it, or inwards but missing the inside) is taken once it is `slack` beyond `reach`:
/// at its closest approach it has no outward speed for a collision to reverse, and taken
/// there it would be taken again at the same instant, for ever.
#[inline]
fn leave_circle(x: f64, y: f64, vx: f64, vy: f64, reach: f64, slack: f64) -> Option<f64> {
    let a = vx * vx + vy * vy;
    if a == 0.0 {
        return None;
    }
    let b = x * vx + y * vy;
    let c = x * x + y * y - reach * reach;
    let disc = b * b - a * c;
    if c >= 0.0 {
        if b > 0.0 {
            return Some(0.0);
        }
        if b < 0.0 && disc > 0.0 {
            return Some((-b + disc.sqrt()) / a);
        }
        let beyond = reach + slack;
        let disc = b * b - a * (x * x + y * y - beyond * beyond);
        return Some((-b + disc.max(0.0).sqrt()) / a);
    }
    // Inside: the positive root, in the form without cancellation.
    Some(if b > 0.0 {
        c / (-b - disc.sqrt())
    } else {
        (-b + disc.sqrt()) / a
    })
}

/// Time for a point rising at v > 0 with deceleration `accel` to climb `gap` (≥ 0), if it does.
#[inline]
fn rise_to(gap: f64, v: f64, accel: f64) -> Option<f64> {
    if gap <= 0.0 {
        return Some(0.0);
    }
    if accel == 0.0 {
        return Some(gap / v);
    }
    let disc = v * v - 2.0 * accel * gap;
    if disc < 0.0 {
        None
    } else {
        Some(2.0 * gap / (v + disc.sqrt()))
    }
}

/// The first instant from `from` at which the plate's position is the same under `motion` and
/// under `drive` taking over there, and the jump left if none is found within four periods.
fn continuous_instant(motion: &PlateMotion, drive: Drive, from: f64) -> (f64, f64) {
    let jump = |t: f64| motion.with_drive(t, drive).height(t) - motion.height(t);
    let scale = 1e-12 * (1.0 + motion.drive.max_height().max(drive.max_height()));
    let first = jump(from);
    if first.abs() <= scale {
        return (from, 0.0);
    }
    let step = motion.drive.period().min(drive.period()) / 256.0;
    let (mut a, mut ja) = (from, first);
    for k in 1..=1024 {
        let b = from + k as f64 * step;
        let jb = jump(b);
        if jb.abs() <= scale {
            return (b, 0.0);
        }
        if (ja < 0.0) != (jb < 0.0) {
            let mut hi = b;
            for _ in 0..200 {
                let mid = 0.5 * (a + hi);
                if mid <= a || mid >= hi {
                    break;
                }
                let jm = jump(mid);
                if (ja < 0.0) == (jm < 0.0) {
                    a = mid;
                    ja = jm;
                } else {
                    hi = mid;
                }
            }
            return if ja.abs() <= jump(hi).abs() {
                (a, 0.0)
            } else {
                (hi, 0.0)
            };
        }
        a = b;
        ja = jb;
    }
    (from, first.abs())
}

/// A tenth of the Enskog mean free time at the scene's initial temperature, with the
/// Carnahan–Starling contact value (the seed's δ̄t ≈ 1/(10 ν_coll)).
fn default_kick_interval(scene: &Scene) -> f64 {
    let n = scene.n() as f64;
    let volume: f64 = scene.container.size.iter().product();
    let mut momentum = DVec3::ZERO;
    let mut mass = 0.0;
    let mut diameter = 0.0;
    let mut grain_volume = 0.0;
    for (k, v) in scene.grains.velocities.iter().enumerate() {
        let sp = scene.species[scene.grains.species[k] as usize];
        momentum += DVec3::from_array(*v) * sp.mass;
        mass += sp.mass;
        diameter += sp.diameter;
        grain_volume += std::f64::consts::PI / 6.0 * sp.diameter.powi(3);
    }
    let mean_velocity = momentum / mass;
    let kinetic: f64 = scene
        .grains
        .velocities
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let sp = scene.species[scene.grains.species[k] as usize];
            sp.mass * (DVec3::from_array(*v) - mean_velocity).length_squared()
        })
        .sum();
    let temperature = if kinetic > 0.0 {
        kinetic / (3.0 * n)
    } else {
        1.0
    };
    let (m, sigma) = (mass / n, diameter / n);
    let phi = grain_volume / volume;
    let contact = (1.0 - 0.5 * phi) / (1.0 - phi).powi(3);
    let rate = 4.0
        * (n / volume)
        * sigma
        * sigma
        * contact
        * (std::f64::consts::PI * temperature / m).sqrt();
    0.1 / rate
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The box a flight sweeps holds every point of it until dt, with and without gravity,
    /// and lies within its cell's box (up to the round-off margin); it is the cell's box
    /// where dt is infinite.
    #[test]
    fn a_swept_box_holds_the_flight_and_stays_in_the_cell() {
        let mut rng = crate::rng::Rng::new(17);
        let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform();
        let (lo, hi) = ([2.0, -4.0, 0.0], [6.0, 0.0, f64::INFINITY]);
        for _ in 0..20_000 {
            let p = DVec3::new(u(2.0, 6.0), u(-4.0, 0.0), u(0.0, 9.0));
            let v = DVec3::new(u(-3.0, 3.0), u(-3.0, 3.0), u(-3.0, 3.0));
            let gravity = if u(0.0, 1.0) < 0.5 { 0.0 } else { u(0.5, 2.0) };
            // The flight leaves the cell's box at dt_out, as the engine finds it; dt never
            // exceeds it.
            let out_along = |a: usize| match (a, gravity > 0.0) {
                (2, true) => {
                    leave_slab(p[a], v[a], gravity, lo[a], hi[a]).map_or(f64::INFINITY, |(t, _)| t)
                }
                _ => leave_face(p[a], v[a], lo[a], hi[a]).0,
            };
            let dt_out = (0..3).map(out_along).fold(f64::INFINITY, f64::min);
            let dt = dt_out.min(u(0.0, 3.0));
            let (from, to) = swept_box(p, v, gravity, dt, lo, hi);
            for step in 0..=50 {
                let t = dt * step as f64 / 50.0;
                let at = p + v * t - DVec3::new(0.0, 0.0, 0.5 * gravity * t * t);
                for a in 0..3 {
                    assert!(
                        from[a] <= at[a] && at[a] <= to[a],
                        "{a}: {at} in {from:?}..{to:?}"
                    );
                }
            }
            for a in 0..3 {
                assert!(from[a] >= lo[a] - 1e-9 && to[a] <= hi[a] + 1e-9);
            }
        }
        let still = swept_box(DVec3::ONE, DVec3::ZERO, 0.0, f64::INFINITY, lo, hi);
        assert_eq!(still, (lo, hi));
    }

    #[test]
    fn every_kind_of_event_packs_into_8_bytes_and_back() {
        assert_eq!(std::mem::size_of::<PackedKind>(), 8);
        // With the counter, 12 bytes: the queue's record of a grain stays at 32.
        assert_eq!(std::mem::size_of::<Tag>(), 12);
        let last_place = crate::scene::MAX_GRAINS as u32 - 1;
        let mut kinds = vec![
            Kind::Nothing,
            Kind::Plate,
            Kind::Lid,
            Kind::Cylinder,
            Kind::Pair {
                partner: 0,
                partner_counter: u32::MAX,
            },
            Kind::Pair {
                partner: last_place,
                partner_counter: 7,
            },
        ];
        for upper in [false, true] {
            kinds.extend((0..2).map(|axis| Kind::Wall { axis, upper }));
            kinds.extend((0..3).map(|axis| Kind::Cross { axis, upper }));
        }
        for kind in kinds {
            assert_eq!(PackedKind::from(kind).kind(), kind);
        }
    }

    /// Small crowded scenes walk slotted cells and are not prefetched for; a dilute gas and a
    /// large one (its state over 6 MiB) keep linked cells, prefetched for once the state
    /// outgrows a core's cache.
    /// Which walk a scene takes changes no trajectory: the fingerprints of
    /// `tests/trajectory.rs` were taken on linked cells and hold on both.
    #[test]
    fn small_crowded_scenes_file_their_cells_in_slots() {
        use crate::presets::{elastic_gas, heated_gas, vibrated_layer, VibratedLayer};
        let walk = |scene: Result<Scene>| {
            let sim = Simulation::new(scene.unwrap()).unwrap();
            (sim.levels.grids[0].slotted(), sim.prefetches())
        };
        assert_eq!(walk(elastic_gas(2000, 0.3, 1)), (true, false));
        assert_eq!(walk(elastic_gas(40_000, 0.3, 1)), (true, false));
        assert_eq!(
            walk(vibrated_layer(&VibratedLayer::default())),
            (true, false)
        );
        let glass = crate::scene::Species {
            diameter: 4.0,
            ..crate::scene::Species::unit()
        };
        let mixture = vibrated_layer(&VibratedLayer {
            ly: 12.0,
            species: vec![crate::scene::Species::unit(), glass],
            composition: vec![0.99, 0.01],
            ..VibratedLayer::default()
        });
        let sim = Simulation::new(mixture.unwrap()).unwrap();
        assert_eq!(sim.levels.grids.len(), 2);
        assert!(sim.levels.grids.iter().all(Grid::slotted) && !sim.prefetches());
        assert_eq!(walk(elastic_gas(60_000, 0.3, 1)), (false, true));
        assert_eq!(walk(heated_gas(2000, 0.0429, 0.5, 1)), (false, false));
        assert_eq!(walk(heated_gas(40_000, 0.0429, 0.5, 1)), (false, true));
    }

    /// The prefetch chain asks for the 27 cells around the cell a crossing grain enters, where
    /// it is predicted next, not around the cell it leaves (which misses the nine cells the
    /// crossing brings in): over a gas's first 1 000 crossings, some across the box's periodic
    /// edges, the cell `walked_from` names is the one the grain is in once it has crossed.
    #[test]
    fn regression_the_prefetch_chain_follows_a_crossing_grain_into_its_new_cell() {
        let mut sim = Simulation::new(crate::presets::elastic_gas(2000, 0.3, 1).unwrap()).unwrap();
        let (mut crossings, mut wrapped) = (0, 0);
        while crossings < 1000 {
            let (i, _) = sim.queue.peek().unwrap();
            let crossing = matches!(sim.queue.tag(i).kind.kind(), Kind::Cross { .. });
            let (here, walked) = {
                let engine = Engine::<false, false>::new(&mut sim);
                let grid = &engine.sim.levels.grids[0];
                (
                    grid.coords(grid.cell_of(i)),
                    walked_from(grid, i, engine.own_crossing(i, true)),
                )
            };
            sim.advance(f64::INFINITY, 1).unwrap();
            assert!(
                sim.counters.events < sim.next_sort,
                "grains were renumbered"
            );
            let grid = &sim.levels.grids[0];
            let there = grid.coords(grid.cell_of(i));
            if crossing {
                assert_eq!(walked, there, "grain {i} crossing from {here:?}");
                crossings += 1;
                wrapped += here.iter().zip(there).any(|(&a, b)| a.abs_diff(b) > 1) as usize;
            } else {
                assert_eq!(walked, here);
            }
        }
        assert!(wrapped > 0, "no crossing went across a periodic edge");
    }

    /// A prefetching run stores a pair event with its partner's counter still to read, and
    /// reads it before anything can change it: the event carries the counter its prediction
    /// saw, a grain predicted again keeps only its latest event, and a run leaves nothing
    /// unread behind it.
    #[test]
    fn a_pair_event_stored_with_its_counter_unread_gets_the_counter_of_its_prediction() {
        let mut sim = Simulation::new(crate::presets::elastic_gas(200, 0.3, 1).unwrap()).unwrap();
        let pair = |partner: usize| Event {
            time: 1.0,
            kind: Kind::pair_found(partner as u32),
        };
        let stored_counter = |sim: &Simulation, k: usize| match sim.event(k).kind {
            Kind::Pair {
                partner_counter, ..
            } => partner_counter,
            kind => panic!("grain {k} holds {kind:?}"),
        };
        for j in [1, 2, 3] {
            for _ in 0..j {
                sim.changed_velocity(j);
            }
        }
        sim.defer_counters = true;
        sim.store_event(0, pair(1));
        sim.store_event(4, pair(2));
        sim.store_event(5, pair(3));
        // Grain 5 is predicted again, with no partner.
        sim.store_event(
            5,
            Event {
                time: 1.0,
                kind: Kind::Cross {
                    axis: 0,
                    upper: true,
                },
            },
        );
        // A collision of grain 1 comes after the predictions: they saw its counter before it.
        sim.changed_velocity(1);
        assert!(sim.unread_counters.is_empty());
        assert_eq!(stored_counter(&sim, 0), 1);
        assert_eq!(stored_counter(&sim, 4), 2);
        assert!(matches!(sim.event(5).kind, Kind::Cross { .. }));
        sim.defer_counters = false;

        let mut large =
            Simulation::new(crate::presets::elastic_gas(20_000, 0.45, 2).unwrap()).unwrap();
        assert!(
            large.prefetches(),
            "the large gas must take the prefetching path"
        );
        large.advance(f64::INFINITY, 5000).unwrap();
        assert!(large.unread_counters.is_empty() && !large.defer_counters);
    }

    /// Every pair that would touch, if nothing changed, is due to be looked at again by then:
    /// its contact comes no earlier than the next event of one of its grains, found by
    /// testing all pairs at stops along dense runs (an elastic gas on cells and on two skins,
    /// and on lists a heated one, whose kicks change velocities between collisions). On
    /// neighbour lists a rebuild looks at no pair it already listed, so a listed pair's
    /// contact must come no earlier than one of its grains' stored events (their next change
    /// of velocity, or a prediction made afresh), and any other pair's no earlier than one of
    /// them leaving its skin.
    #[test]
    fn no_pair_touches_before_one_of_its_grains_is_due() {
        let elastic = || crate::presets::elastic_gas(500, 0.45, 2).unwrap();
        let heated = || crate::presets::heated_gas(500, 0.4, 0.7, 3).unwrap();
        for (gas, skin) in [
            (elastic(), 0.0),
            (elastic(), 0.1),
            (elastic(), 0.25),
            (heated(), 0.25),
        ] {
            let mut scene = gas;
            scene.numerics.neighbour_skin = Some(skin);
            let mut sim = Simulation::new(scene).unwrap();
            let (n, size) = (sim.n(), sim.size);
            let (mut checked, mut rebuilt_since) = (0, 0);
            for _ in 0..40 {
                let before = sim.counters.list_rebuilds;
                sim.advance(f64::INFINITY, 1_000).unwrap();
                rebuilt_since += sim.counters.list_rebuilds - before;
                let now = sim.now;
                let state: Vec<(DVec3, DVec3)> = (0..n)
                    .map(|i| {
                        let f = &sim.grains.flight[i];
                        (f.position + f.velocity * (now - f.t), f.velocity)
                    })
                    .collect();
                for i in 0..n {
                    for j in i + 1..n {
                        let dr = state[i].0 - state[j].0;
                        let dr = DVec3::from_array(std::array::from_fn(|a| {
                            nearest_image(dr[a], size[a])
                        }));
                        let dv = state[i].1 - state[j].1;
                        let apart = sim.radius_at(i) + sim.radius_at(j);
                        let (b, c) = (dr.dot(dv), dr.length_squared() - apart * apart);
                        let disc = b * b - dv.length_squared() * c;
                        if b >= 0.0 || disc < 0.0 {
                            continue;
                        }
                        let contact = now + c.max(0.0) / (-b + disc.sqrt());
                        let listed = sim.lists.as_ref().is_none_or(|l| {
                            l.of(i).iter().any(|&e| crate::neighbours::split(e).0 == j)
                        });
                        let due = |k: usize| match listed {
                            true => sim.grains.flight[k].event_time,
                            false => sim.queue.time(k),
                        };
                        let first = due(i).min(due(j));
                        assert!(
                            contact >= first - 1e-9 * first.abs().max(1.0),
                            "skin {skin}: grains {i} and {j} (listed: {listed}) touch at {contact}, both due later ({} and {})",
                            due(i),
                            due(j)
                        );
                        checked += 1;
                    }
                }
            }
            assert!(checked > 10_000, "{checked} pairs on course to touch");
            assert_eq!(rebuilt_since > 0, skin > 0.0);
        }
    }

    /// A grain whose list centre is more than a reach inside every face lists no neighbour at
    /// a periodic image, so its pair tests may leave the image shifts out: checked on every
    /// row at 30 stops of a dense gas, in boxes of 6 and 12 list reaches.
    #[test]
    fn a_grain_a_reach_inside_every_face_lists_no_image() {
        for n in [500, 4000] {
            let mut sim =
                Simulation::new(crate::presets::elastic_gas(n, 0.45, 4).unwrap()).unwrap();
            let size = sim.size;
            let (mut inside, mut rows) = (0, 0);
            for _ in 0..30 {
                sim.advance(f64::INFINITY, 2_000).unwrap();
                let lists = sim.lists.as_ref().expect("a dense gas runs on lists");
                for i in 0..n {
                    rows += 1;
                    if lists.sees_no_image(i, size) {
                        inside += 1;
                        for &e in lists.of(i) {
                            assert_eq!(crate::neighbours::split(e).1, OWN_IMAGE, "grain {i}");
                        }
                    }
                }
            }
            assert!(
                inside > rows / 5 && inside < rows,
                "{inside} of {rows} rows inside"
            );
        }
    }

    #[test]
    fn nearest_image_is_bit_for_bit_the_rounded_one() {
        let length: f64 = 26.75;
        let mut d: Vec<f64> = vec![0.0, -0.0, f64::MIN_POSITIVE, -f64::MIN_POSITIVE];
        for x in [0.5, 1.5, 2.5] {
            let edge = x * length;
            for e in [edge, -edge] {
                d.extend([e, e.next_up(), e.next_down()]);
            }
        }
        let mut rng = crate::rng::Rng::new(3);
        d.extend((0..100_000).map(|_| (rng.uniform() - 0.5) * 4.0 * length));
        for d in d {
            let rounded = d - length * (d / length).round();
            assert_eq!(
                nearest_image(d, length).to_bits(),
                rounded.to_bits(),
                "d = {d:e}"
            );
        }
    }
}
