//! Independent replicas run side by side: k simulations advanced in one call, one rayon task
//! each, on rayon's global pool (its size follows `RAYON_NUM_THREADS`).
//!
//! A replica shares nothing with the others, and one trajectory stays sequential, so each
//! replica follows bit for bit the trajectory it follows when run alone, whatever the number
//! of threads or of replicas beside it. [`advance_each`] runs each replica in one call;
//! [`advance_in_chunks`] runs them chunk by chunk, as a caller that shows progress and
//! listens for Ctrl-C needs, with no replica waiting for another between chunks.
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
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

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
    one_stop_each(sims.len(), stops.len());
    // One task per replica: a replica is the unit of work, and splitting rayon's work any
    // finer would only add scheduling.
    sims.par_iter_mut()
        .with_max_len(1)
        .zip(stops.par_iter())
        .map(|(sim, stop)| sim.borrow_mut().advance_towards(stop.end, stop.max_events))
        .collect()
}

fn one_stop_each(replicas: usize, stops: usize) {
    assert_eq!(
        replicas, stops,
        "one stop per replica: {replicas} replicas, {stops} stops"
    );
}

/// One replica of [`advance_in_chunks`]: its simulation, the events its budget has left, and
/// how its run ended, once it has.
struct Replica<'a, S> {
    sim: &'a mut S,
    left: u64,
    ended: Option<Result<Progress>>,
}

/// Advances simulation k to `stops[k]` in chunks of at most `chunk_events` events, each one
/// call to [`Simulation::advance_towards`], on rayon's pool; the results are in the order of
/// `sims`. Chunk by chunk, a free thread takes the replica that has waited longest, so that no
/// replica waits for another between chunks, and k replicas keep every thread busy until fewer
/// than the threads are left, whether k is a multiple of the threads or not.
///
/// After each chunk `after_chunk(k, sim)` is called on the thread that ran it (to publish
/// progress). Once `halt` is set each replica stops after its current chunk, and the result of
/// one that has not reached its stop is `None`: a caller that sets it (on Ctrl-C) finds every
/// simulation at the event it reached.
/// Each replica's chunks are those it would run alone in chunks of `chunk_events`, so it
/// follows the same trajectory bit for bit.
///
/// # Panics
/// If `stops` and `sims` differ in length, or `chunk_events` is 0.
pub fn advance_in_chunks<S, F>(
    sims: &mut [S],
    stops: &[Stop],
    chunk_events: u64,
    halt: &AtomicBool,
    after_chunk: F,
) -> Vec<Option<Result<Progress>>>
where
    S: BorrowMut<Simulation> + Send,
    F: Fn(usize, &Simulation) + Sync,
{
    one_stop_each(sims.len(), stops.len());
    assert!(chunk_events > 0, "chunks of at least one event");
    let replicas: Vec<Mutex<Replica<S>>> = sims
        .iter_mut()
        .zip(stops)
        .map(|(sim, stop)| {
            Mutex::new(Replica {
                sim,
                left: stop.max_events,
                ended: None,
            })
        })
        .collect();
    // The replicas waiting for a thread, longest waiting first. A thread that finds none
    // leaves: the replicas still running are then fewer than the threads still working, and
    // each goes on with its own.
    let waiting = Mutex::new((0..replicas.len()).collect::<VecDeque<usize>>());
    let next = || {
        waiting
            .lock()
            .expect("no thread panics holding it")
            .pop_front()
    };
    let threads = rayon::current_num_threads().min(replicas.len());
    rayon::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|_| {
                while let Some(k) = next() {
                    let mut replica = replicas[k].lock().expect("one thread at a time takes it");
                    let chunk = replica.left.min(chunk_events);
                    let sim = replica.sim.borrow_mut();
                    let before = sim.counters().events;
                    let progress = sim.advance_towards(stops[k].end, chunk);
                    let done = sim.counters().events - before;
                    after_chunk(k, sim);
                    replica.left -= done;
                    match progress {
                        Ok(Progress::EventBudgetUsed) if replica.left > 0 => {
                            if !halt.load(Ordering::Relaxed) {
                                drop(replica);
                                waiting
                                    .lock()
                                    .expect("no thread panics holding it")
                                    .push_back(k);
                            }
                        }
                        ended => replica.ended = Some(ended),
                    }
                }
            });
        }
    });
    replicas
        .into_iter()
        .map(|r| r.into_inner().expect("every chunk returned").ended)
        .collect()
}
