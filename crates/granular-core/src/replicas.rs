//! Independent replicas run side by side: k simulations advanced in one call, one rayon task
//! each, on rayon's global pool (its size follows `RAYON_NUM_THREADS`).
//!
//! A replica shares nothing with the others, and one trajectory stays sequential, so each
//! replica follows bit for bit the trajectory it follows when run alone, whatever the number
//! of threads or of replicas beside it.
//!
//! ```
//! use granular_core::{presets, replicas, Simulation};
//! let mut sims: Vec<Simulation> = (1..=4)
//!     .map(|seed| Simulation::new(presets::elastic_gas(256, 0.3, seed).unwrap()).unwrap())
//!     .collect();
//! for progress in replicas::advance_all(&mut sims, 1.0, u64::MAX) {
//!     progress.unwrap();
//! }
//! assert!(sims.iter().all(|s| s.time() == 1.0));
//! ```

use std::borrow::BorrowMut;

use rayon::prelude::*;

use crate::engine::{End, Progress, Simulation};
use crate::error::Result;

/// Where one replica's call to [`Simulation::advance_towards`] stops: at its `end` (an
/// absolute time, which may be +∞, or a count of drive cycles) or after `max_events` events,
/// whichever comes first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    pub end: End,
    pub max_events: u64,
}

/// Advances every simulation as [`Simulation::advance`]`(until, max_events)` does, in
/// parallel; the results are in the order of `sims`. A replica that fails (e.g.
/// [`crate::Error::Stalled`]) stops where `advance` leaves it and does not stop the others.
pub fn advance_all<S>(sims: &mut [S], until: f64, max_events: u64) -> Vec<Result<Progress>>
where
    S: BorrowMut<Simulation> + Send,
{
    let stops = vec![
        Stop {
            end: End::Time(until),
            max_events
        };
        sims.len()
    ];
    advance_each(sims, &stops)
}

/// Advances simulation k to `stops[k]`, in parallel (replicas started at different times, or
/// run for different numbers of drive cycles, stop at different times); the results are in
/// the order of `sims`.
///
/// # Panics
/// If `stops` and `sims` differ in length.
pub fn advance_each<S>(sims: &mut [S], stops: &[Stop]) -> Vec<Result<Progress>>
where
    S: BorrowMut<Simulation> + Send,
{
    assert_eq!(
        sims.len(),
        stops.len(),
        "one stop per replica: {} replicas, {} stops",
        sims.len(),
        stops.len()
    );
    // One task per replica: a replica is the unit of work, and splitting rayon's work any
    // finer would only add scheduling.
    sims.par_iter_mut()
        .with_max_len(1)
        .zip(stops.par_iter())
        .map(|(sim, stop)| sim.borrow_mut().advance_towards(stop.end, stop.max_events))
        .collect()
}
