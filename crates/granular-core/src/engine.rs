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

use crate::cells::Grid;
use crate::collision::{collide, ContactBody, Material};
use crate::error::{Error, Result};
use crate::plate::{contact_tolerance, Drive};
use crate::queue::EventQueue;
use crate::scene::{Scene, Side, Vertical};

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
    /// Leaving the current cell along `axis`, upwards or downwards.
    Cross {
        axis: u8,
        upper: bool,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub time: f64,
    pub kind: Kind,
}

const NO_EVENT: Event = Event {
    time: f64::INFINITY,
    kind: Kind::Nothing,
};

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
    /// Pair events found stale (the partner changed since) and predicted again.
    pub stale_events: u64,
    /// Collisions made elastic by collapse protection (within t_c of a previous one).
    pub protected_collisions: u64,
    /// Plate contacts that ended with the resting-contact lift.
    pub resting_lifts: u64,
}

/// Error figures of the run, gathered as it goes (DESIGN.md §7).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Largest overlap of two grains at the moment they collided, in σ.
    pub largest_pair_overlap: f64,
    /// Largest depth of a grain below the plate, side wall or lid at contact, in σ.
    pub largest_wall_overlap: f64,
}

/// Why `advance` returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// The requested time was reached.
    ReachedTime,
    /// The event budget of this call was used up before the requested time.
    EventBudgetUsed,
}

/// What a pair prediction reads of a neighbour, in one 64-byte cache line: its position and
/// velocity at its own time `t`, and its radius.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C, align(64))]
pub struct Flight {
    pub position: DVec3,
    pub t: f64,
    pub velocity: DVec3,
    pub radius: f64,
}

/// Per-grain state, in arrays.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Grains {
    pub flight: Vec<Flight>,
    /// Angular velocity (empty in a smooth scene).
    pub angular_velocity: Vec<DVec3>,
    /// Bumped whenever the grain's velocity changes; invalidates partners' predictions.
    pub counter: Vec<u32>,
    /// Time of the grain's previous collision, for collapse protection.
    pub last_collision: Vec<f64>,
    pub species: Vec<u32>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
}

/// A running simulation: the scene it started from and everything that has evolved since.
#[derive(Debug, Clone)]
pub struct Simulation {
    scene: Scene,
    grains: Grains,
    events: Vec<Event>,
    queue: EventQueue,
    grid: Grid,
    /// Current time, counted from `epoch`.
    now: f64,
    /// Absolute time of the local origin (whole drive periods).
    epoch: f64,
    counters: Counters,
    diagnostics: Diagnostics,
    /// Σ (r_i − r_j)·J_i over every pair collision: the collisional part of the pressure.
    pair_virial: f64,
    // Fixed for the run, unpacked from the scene:
    gravity: f64,
    drive: Option<Drive>,
    lid: Option<f64>,
    walls: [bool; 2],
    size: DVec3,
    periodic: [bool; 3],
    grain_grain: Material,
    grain_wall: Material,
    contact_time: f64,
    rest_speed: f64,
    rough: bool,
}

impl Simulation {
    /// Validates the scene and builds the simulation at t = 0.
    pub fn new(scene: Scene) -> Result<Simulation> {
        scene.validate()?;
        let n = scene.n();
        let rough = scene.is_rough();
        let g = &scene.grains;
        let species = g.species.clone();
        let sp = |i: usize| scene.species[species[i] as usize];
        let grains = Grains {
            flight: (0..n)
                .map(|i| Flight {
                    position: DVec3::from_array(g.positions[i]),
                    t: 0.0,
                    velocity: DVec3::from_array(g.velocities[i]),
                    radius: sp(i).radius(),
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
            counter: vec![0; n],
            last_collision: vec![f64::NEG_INFINITY; n],
            inv_mass: (0..n).map(|i| 1.0 / sp(i).mass).collect(),
            inv_inertia: (0..n)
                .map(|i| {
                    let inertia = sp(i).inertia();
                    if inertia > 0.0 {
                        1.0 / inertia
                    } else {
                        0.0
                    }
                })
                .collect(),
            species,
        };
        let mut grid = Grid::new(&scene, scene.max_diameter());
        let positions: Vec<DVec3> = grains.flight.iter().map(|f| f.position).collect();
        grid.fill(&positions);
        let c = scene.container;
        let (drive, lid) = match c.z {
            Vertical::Plate { lid } => (scene.drive, lid),
            Vertical::Periodic => (None, None),
        };
        let contact_time = scene.collapse.contact_time;
        // A grain resting on the plate leaves it at this speed, so its next contact comes no
        // sooner than t_c even when the plate accelerates upwards at its fastest.
        let rest_speed = drive.map_or(0.0, |d| {
            0.5 * (scene.gravity + d.acceleration_bound()) * contact_time
        });
        let mut sim = Simulation {
            grains,
            events: vec![NO_EVENT; n],
            queue: EventQueue::new(n),
            grid,
            now: 0.0,
            epoch: 0.0,
            counters: Counters::default(),
            diagnostics: Diagnostics::default(),
            pair_virial: 0.0,
            gravity: scene.gravity,
            drive,
            lid,
            walls: [c.x == Side::Walls, c.y == Side::Walls],
            size: DVec3::from_array(c.size),
            periodic: [
                c.x == Side::Periodic,
                c.y == Side::Periodic,
                c.z == Vertical::Periodic,
            ],
            grain_grain: scene.grain_grain,
            grain_wall: scene.grain_wall,
            contact_time,
            rest_speed,
            rough,
            scene,
        };
        sim.dispatch(|s| s.predict_all());
        Ok(sim)
    }

    /// Runs the hot loop monomorphised for this scene.
    fn dispatch<T>(&mut self, f: impl FnOnce(&mut Dyn<'_>) -> T) -> T {
        match (self.gravity > 0.0, self.rough) {
            (false, false) => f(&mut Dyn::A(Engine::<false, false> { sim: self })),
            (false, true) => f(&mut Dyn::B(Engine::<false, true> { sim: self })),
            (true, false) => f(&mut Dyn::C(Engine::<true, false> { sim: self })),
            (true, true) => f(&mut Dyn::D(Engine::<true, true> { sim: self })),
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
        let drive = self.drive.ok_or_else(|| {
            Error::invalid("cycles", cycles, "needs a driven plate; give time= instead")
        })?;
        Ok(self.time() + cycles * drive.period())
    }

    /// Drive cycles elapsed (None without a plate).
    pub fn cycles(&self) -> Option<f64> {
        self.drive.map(|d| self.time() * d.frequency)
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    pub fn diagnostics(&self) -> Diagnostics {
        self.diagnostics
    }

    pub fn is_rough(&self) -> bool {
        self.rough
    }

    /// Σ (r_i − r_j)·J_i over every pair collision since t = 0 (J_i the impulse on i). The
    /// collisional pressure over a window of length Δt is ΔΣ / (3 V Δt).
    pub fn pair_virial(&self) -> f64 {
        self.pair_virial
    }

    pub fn drive(&self) -> Option<Drive> {
        self.drive
    }

    /// Plate height and velocity now (0, 0 without a plate).
    pub fn plate(&self) -> (f64, f64) {
        self.drive
            .map_or((0.0, 0.0), |d| (d.height(self.now), d.velocity(self.now)))
    }

    /// Drive phase in [0, 1) now (0 without a plate).
    pub fn phase(&self) -> f64 {
        self.drive.map_or(0.0, |d| d.phase(self.now))
    }

    /// Position of grain i now, wrapped into the box along periodic axes.
    pub fn position(&self, i: usize) -> DVec3 {
        let f = &self.grains.flight[i];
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
        let f = &self.grains.flight[i];
        let dt = self.now - f.t;
        let mut v = f.velocity;
        v.z -= self.gravity * dt;
        v
    }

    /// Angular velocity of grain i (zero in a smooth scene).
    pub fn angular_velocity(&self, i: usize) -> DVec3 {
        self.grains
            .angular_velocity
            .get(i)
            .copied()
            .unwrap_or(DVec3::ZERO)
    }

    pub fn species_of(&self, i: usize) -> u32 {
        self.grains.species[i]
    }

    pub fn radius(&self, i: usize) -> f64 {
        self.grains.flight[i].radius
    }

    pub fn mass(&self, i: usize) -> f64 {
        1.0 / self.grains.inv_mass[i]
    }

    /// Translational and rotational kinetic energy now.
    pub fn kinetic_energy(&self) -> (f64, f64) {
        let translational = (0..self.n())
            .map(|i| 0.5 * self.mass(i) * self.velocity(i).length_squared())
            .sum();
        let rotational = if self.rough {
            let g = &self.grains;
            (0..self.n())
                .map(|i| 0.5 * g.angular_velocity[i].length_squared() / g.inv_inertia[i])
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
        let radii: Vec<f64> = self.grains.flight.iter().map(|f| f.radius).collect();
        crate::cells::largest_overlap(&self.scene, &positions, &radii)
    }

    /// Largest depth of any grain below the plate now (≤ 0 when every grain is above it).
    pub fn largest_plate_overlap(&self) -> f64 {
        let (zp, _) = self.plate();
        (0..self.n())
            .map(|i| zp - (self.position(i).z - self.grains.flight[i].radius))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Replaces the grain–grain and grain–wall materials mid-run (the seed removes friction at
    /// t = 0 of a measurement). Predictions do not depend on materials, so nothing is redone.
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
        self.grain_grain = grain_grain;
        self.grain_wall = grain_wall;
        self.scene.grain_grain = grain_grain;
        self.scene.grain_wall = grain_wall;
        Ok(())
    }
}

/// The engine for one combination of flight and roughness.
struct Engine<'a, const GRAVITY: bool, const ROUGH: bool> {
    sim: &'a mut Simulation,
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
        for i in 0..self.sim.n() {
            self.predict(i);
        }
    }

    fn run(&mut self, until: f64, max_events: u64) -> Result<Progress> {
        let mut until_local = until - self.sim.epoch;
        let mut done = 0u64;
        let stall_limit = 1000 * self.sim.n() as u64 + 100_000;
        let mut same_instant = 0u64;
        loop {
            let Some((i, t)) = self.sim.queue.peek() else {
                unreachable!("a validated scene has grains, and each keeps one queue entry");
            };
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
                same_instant += 1;
                if same_instant > stall_limit {
                    return Err(Error::Stalled {
                        time: self.sim.epoch + t,
                        events: same_instant,
                    });
                }
            } else {
                same_instant = 0;
            }
            if t > REORIGIN_AFTER {
                let shift = self.reorigin(t);
                until_local -= shift;
                continue;
            }
            done += 1;
            self.sim.now = t;
            self.sim.counters.events += 1;
            let event = self.sim.events[i];
            match event.kind {
                Kind::Pair {
                    partner,
                    partner_counter,
                } => {
                    let j = partner as usize;
                    if self.sim.grains.counter[j] == partner_counter {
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
                Kind::Lid => self.hit_flat_wall(i, 2, true),
                Kind::Wall { axis, upper } => self.hit_flat_wall(i, axis as usize, upper),
                Kind::Nothing => {
                    unreachable!("only events at +∞ are empty, and those end the loop")
                }
            }
        }
    }

    /// Shifts every stored time back by whole drive periods (or whole time units).
    fn reorigin(&mut self, t: f64) -> f64 {
        let sim = &mut *self.sim;
        let period = sim.drive.map_or(1.0, |d| d.period());
        let shift = (t / period).floor() * period;
        for f in sim.grains.flight.iter_mut() {
            f.t -= shift;
        }
        for x in sim.grains.last_collision.iter_mut() {
            *x -= shift;
        }
        for e in sim.events.iter_mut() {
            e.time -= shift;
        }
        sim.queue.shift_times(shift);
        sim.now -= shift;
        sim.epoch += shift;
        shift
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

    /// Position and velocity of grain j at the current time, without touching its state.
    #[inline]
    fn state_now(&self, j: usize) -> (DVec3, DVec3) {
        let f = &self.sim.grains.flight[j];
        let dt = self.sim.now - f.t;
        let mut p = f.position + f.velocity * dt;
        let mut v = f.velocity;
        if GRAVITY {
            p.z -= 0.5 * self.sim.gravity * dt * dt;
            v.z -= self.sim.gravity * dt;
        }
        (p, v)
    }

    /// Predicts grain i's earliest event from now and schedules it.
    fn predict(&mut self, i: usize) {
        self.advance_grain(i);
        let sim = &*self.sim;
        let now = sim.now;
        let g = &sim.grains;
        let Flight {
            position: p,
            velocity: v,
            radius: r,
            ..
        } = g.flight[i];
        let cell = sim.grid.cell_of(i);
        let k = sim.grid.coords(cell);
        let mut best = NO_EVENT;

        // Leaving the cell. Under gravity only z sees a parabola.
        for a in 0..3 {
            let axis = &sim.grid.axes[a];
            let (lo, hi) = (axis.lower(k[a]), axis.upper(k[a]));
            let accel = if GRAVITY && a == 2 { sim.gravity } else { 0.0 };
            if let Some((dt, upper)) = leave_slab(p[a], v[a], accel, lo, hi) {
                if now + dt < best.time {
                    best = Event {
                        time: now + dt,
                        kind: Kind::Cross {
                            axis: a as u8,
                            upper,
                        },
                    };
                }
            }
        }

        // Side walls, only from the cells next to them.
        for a in 0..2 {
            if !sim.walls[a] {
                continue;
            }
            let count = sim.grid.axes[a].count;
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

        // The lid, from the top row of cells.
        if let Some(lid) = sim.lid {
            if k[2] + 1 == sim.grid.axes[2].count && v.z > 0.0 {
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
        sim.grid.for_each_neighbour(cell, |j, shift| {
            if j == i {
                return;
            }
            let (pj, vj) = self.state_now(j);
            let dr = p - (pj + shift);
            let dv = v - vj;
            let b = dr.dot(dv);
            if b >= 0.0 {
                return;
            }
            let contact = r + g.flight[j].radius;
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
            if t < best.time && t < sim.events[j].time {
                best = Event {
                    time: t,
                    kind: Kind::Pair {
                        partner: j as u32,
                        partner_counter: g.counter[j],
                    },
                };
            }
        });

        // The plate, only for grains whose cell reaches below the plate's highest reach, and
        // only within the window before the best event so far.
        if let Some(drive) = sim.drive {
            if sim.grid.axes[2].lower(k[2]) - r <= drive.max_height() {
                if let Some(t) =
                    drive.first_contact(sim.gravity, now, p.z - r, v.z, sim.rest_speed, best.time)
                {
                    if t < best.time {
                        best = Event {
                            time: t,
                            kind: Kind::Plate,
                        };
                    }
                }
            }
        }

        self.sim.events[i] = best;
        self.sim.queue.schedule(i, best.time);
    }

    fn cross(&mut self, i: usize, a: usize, upper: bool) {
        self.advance_grain(i);
        let sim = &mut *self.sim;
        sim.counters.cell_crossings += 1;
        let mut k = sim.grid.coords(sim.grid.cell_of(i));
        let count = sim.grid.axes[a].count;
        if upper {
            if k[a] + 1 == count {
                k[a] = 0;
                sim.grains.flight[i].position[a] -= sim.size[a];
            } else {
                k[a] += 1;
            }
        } else if k[a] == 0 {
            k[a] = count - 1;
            sim.grains.flight[i].position[a] += sim.size[a];
        } else {
            k[a] -= 1;
        }
        let c = sim.grid.cell_at(k);
        sim.grid.move_to(i, c);
        self.predict(i);
    }

    fn protected(&self, i: usize, j: Option<usize>) -> bool {
        let sim = &*self.sim;
        let tc = sim.contact_time;
        let recent = |k: usize| sim.now - sim.grains.last_collision[k] < tc;
        tc > 0.0 && (recent(i) || j.is_some_and(recent))
    }

    fn body(&self, i: usize) -> ContactBody {
        let g = &self.sim.grains;
        ContactBody {
            velocity: g.flight[i].velocity,
            angular_velocity: if ROUGH {
                g.angular_velocity[i]
            } else {
                DVec3::ZERO
            },
            inv_mass: g.inv_mass[i],
            radius: g.flight[i].radius,
            inv_inertia: g.inv_inertia[i],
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
                dr[a] -= sim.size[a] * (dr[a] / sim.size[a]).round();
            }
        }
        let d = dr.length();
        let overlap = g.flight[i].radius + g.flight[j].radius - d;
        if overlap > sim.diagnostics.largest_pair_overlap {
            sim.diagnostics.largest_pair_overlap = overlap;
        }
        let normal = dr / d;
        let out = collide::<ROUGH>(
            normal,
            &self.body(i),
            &self.body(j),
            &self.sim.grain_grain,
            elastic,
        );
        let sim = &mut *self.sim;
        sim.pair_virial += dr.dot(out.impulse);
        let g = &mut sim.grains;
        g.flight[i].velocity += out.dv1;
        g.flight[j].velocity += out.dv2;
        if ROUGH {
            g.angular_velocity[i] += out.dw1;
            g.angular_velocity[j] += out.dw2;
        }
        for k in [i, j] {
            g.counter[k] = g.counter[k].wrapping_add(1);
            g.last_collision[k] = sim.now;
        }
        sim.counters.pair_collisions += 1;
        sim.counters.protected_collisions += elastic as u64;
    }

    /// Collision with the infinite-mass wall moving at `wall_velocity`, normal pointing into
    /// the container.
    fn collide_wall(&mut self, i: usize, normal: DVec3, wall_velocity: DVec3) {
        let elastic = self.protected(i, None);
        let wall = ContactBody::wall(wall_velocity);
        let out = collide::<ROUGH>(normal, &self.body(i), &wall, &self.sim.grain_wall, elastic);
        let sim = &mut *self.sim;
        let g = &mut sim.grains;
        g.flight[i].velocity += out.dv1;
        if ROUGH {
            g.angular_velocity[i] += out.dw1;
        }
        g.counter[i] = g.counter[i].wrapping_add(1);
        g.last_collision[i] = sim.now;
        sim.counters.protected_collisions += elastic as u64;
    }

    fn hit_plate(&mut self, i: usize) {
        self.advance_grain(i);
        let drive = self.sim.drive.expect("plate events need a drive");
        let now = self.sim.now;
        let (zp, up) = (drive.height(now), drive.velocity(now));
        let g = &self.sim.grains;
        let gap = g.flight[i].position.z - g.flight[i].radius - zp;
        let approach = g.flight[i].velocity.z - up;
        let rest = self.sim.rest_speed;
        if gap > contact_tolerance(now, approach) || approach >= 0.5 * rest {
            // A re-check time from the solver: nothing touches yet.
            self.predict(i);
            return;
        }
        if -gap > self.sim.diagnostics.largest_wall_overlap {
            self.sim.diagnostics.largest_wall_overlap = -gap;
        }
        if approach < 0.0 {
            self.collide_wall(i, DVec3::Z, DVec3::new(0.0, 0.0, up));
        }
        // Resting contact: a grain that would stay on the plate leaves it at the rest speed,
        // which bounds the number of contacts per unit time (the Zeno sequence of e(vn) does not).
        let sim = &mut *self.sim;
        let separation = sim.grains.flight[i].velocity.z - up;
        if separation < rest {
            sim.grains.flight[i].velocity.z = up + rest;
            sim.counters.resting_lifts += 1;
            if approach >= 0.0 {
                let g = &mut sim.grains;
                g.counter[i] = g.counter[i].wrapping_add(1);
                g.last_collision[i] = sim.now;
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
            radius: r,
            ..
        } = g.flight[i];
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
        self.collide_wall(i, normal, DVec3::ZERO);
        self.sim.counters.wall_collisions += 1;
        self.predict(i);
    }
}

/// Time to leave the slab [lo, hi] for a point at x moving at v with acceleration −accel, and
/// whether it leaves through the top. A point on the wrong side by round-off leaves at once
/// only if it is moving out; one that has just come in stays.
#[inline]
fn leave_slab(x: f64, v: f64, accel: f64, lo: f64, hi: f64) -> Option<(f64, bool)> {
    if accel == 0.0 {
        if v > 0.0 && hi.is_finite() {
            Some((((hi - x) / v).max(0.0), true))
        } else if v < 0.0 && lo.is_finite() {
            Some((((lo - x) / v).max(0.0), false))
        } else {
            None
        }
    } else {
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
