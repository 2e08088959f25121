//! granular-core: event-driven simulation of frictional, inelastic hard spheres under gravity,
//! on a shaken plate or in a periodic box.
//!
//! Units: the reference grain diameter σ = 1, its mass m = 1 and gravity g = 1, so time is in
//! √(σ/g).
//!
//! ```
//! use granular_core::{presets, Simulation};
//! let scene = presets::elastic_gas(500, 0.3, 1).unwrap();
//! let mut sim = Simulation::new(scene).unwrap();
//! sim.advance(1.0, u64::MAX).unwrap();
//! assert!(sim.counters().pair_collisions > 0);
//! ```

pub mod cells;
pub mod collision;
pub mod engine;
pub mod error;
pub mod memory;
pub mod neighbours;
pub mod observables;
pub mod packing;
pub mod plate;
pub mod presets;
pub mod queue;
pub mod replicas;
pub mod rng;
pub mod rows;
pub mod sampling;
pub mod scene;
pub mod snapshot;

pub use collision::{Material, RestitutionLaw};
pub use engine::{
    BoundaryMomentum, CollisionRecord, Counters, Diagnostics, End, Progress, Simulation,
};
pub use error::{Error, Result};
pub use plate::Drive;
pub use scene::{Collapse, Container, Numerics, Scene, Side, Species, Vertical};
pub use snapshot::Snapshot;
