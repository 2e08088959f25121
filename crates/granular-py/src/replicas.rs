//! Binding of `granular_core::replicas`: several simulations advanced together on rayon's
//! pool, without the GIL.
//!
//! Each replica runs in chunks of events (at most `chunk_events` each), and a free thread takes
//! the next chunk of whichever replica has waited longest, so no replica waits for another.
//! Meanwhile the calling thread takes the GIL back every 50 ms to report progress and check
//! for signals, so Ctrl-C raises KeyboardInterrupt within one chunk, every simulation left
//! consistent at the event it stopped at. A replica that fails stops alone; its exception is
//! handed back in its place. A panic inside the engine is caught here and raised as `RunError`.
//!
//! Units: times in √(σ/g).

use std::any::Any;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::thread;
use std::time::Duration;

use granular_core::replicas::{advance_in_chunks, Stop};
use granular_core::{End, Progress, Simulation};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBool;

use crate::{core_error, invalid, PySimulation, RunError};

/// Where a replica stands: running, or how its run ended.
enum Outcome {
    /// Still has time and events to go.
    Running,
    /// Reached its time (true) or used its event budget (false).
    Done(bool),
    Failed(granular_core::Error),
}

/// How long this thread waits for the replicas between looks at progress and signals.
const POLL: Duration = Duration::from_millis(50);

/// A replica's time, event count and drive cycles, as its last chunk left them, for this
/// thread to show while the workers run.
struct Published {
    time: AtomicU64,
    events: AtomicU64,
    /// The cycles' bits, NaN for a replica without a plate.
    cycles: AtomicU64,
}

impl Published {
    fn of(sim: &Simulation) -> Published {
        let published = Published {
            time: AtomicU64::new(0),
            events: AtomicU64::new(0),
            cycles: AtomicU64::new(0),
        };
        published.publish(sim);
        published
    }

    fn publish(&self, sim: &Simulation) {
        self.time.store(sim.time().to_bits(), Ordering::Relaxed);
        self.events.store(sim.counters().events, Ordering::Relaxed);
        let cycles = sim.cycles().unwrap_or(f64::NAN);
        self.cycles.store(cycles.to_bits(), Ordering::Relaxed);
    }

    fn time(&self) -> f64 {
        f64::from_bits(self.time.load(Ordering::Relaxed))
    }

    fn events(&self) -> u64 {
        self.events.load(Ordering::Relaxed)
    }

    fn cycles(&self) -> Option<f64> {
        Some(f64::from_bits(self.cycles.load(Ordering::Relaxed))).filter(|c| !c.is_nan())
    }
}

/// The text a panic carries, if it carries one.
fn panic_text(payload: &(dyn Any + Send)) -> &str {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("no message")
}

/// Advances `simulations[k]` to absolute time `until[k]` (√(σ/g), may be inf), or until its
/// drive has turned `cycles[k]` in all (counted through scheduled changes; exactly one of the
/// two lists), or by `max_events[k]` events, whichever comes first, all together in chunks of
/// at most `chunk_events` events per replica. While they run, and once at the end, `progress`,
/// if given, is called with the times, event counts and drive cycles (None without a plate) of
/// all simulations, as their latest chunks left them.
/// Returns, for each simulation in order, True when it reached its end, False when its event
/// budget ran out first, or the exception (RunError) that stopped it.
#[pyfunction]
#[pyo3(signature = (simulations, *, until=None, cycles=None, max_events, chunk_events, progress=None))]
pub(crate) fn advance_replicas<'py>(
    py: Python<'py>,
    simulations: Vec<Bound<'py, PySimulation>>,
    until: Option<Vec<f64>>,
    cycles: Option<Vec<f64>>,
    max_events: Vec<u64>,
    chunk_events: u64,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Vec<Py<PyAny>>> {
    let n = simulations.len();
    let (name, ends) = match (until, cycles) {
        (Some(t), None) => ("until", t.into_iter().map(End::Time).collect::<Vec<_>>()),
        (None, Some(c)) => ("cycles", c.into_iter().map(End::Cycles).collect()),
        _ => {
            return Err(PyValueError::new_err(
                "advance_replicas takes exactly one of until= or cycles=",
            ))
        }
    };
    for (name, len) in [(name, ends.len()), ("max_events", max_events.len())] {
        if len != n {
            return Err(invalid(
                name,
                format!("{len} values"),
                format!("must give one value per simulation ({n})"),
            ));
        }
    }
    if chunk_events == 0 {
        return Err(invalid("chunk_events", 0, "must be an integer >= 1"));
    }
    for (k, sim) in simulations.iter().enumerate() {
        if let Some(j) = simulations[..k].iter().position(|s| s.is(sim)) {
            return Err(invalid(
                format!("simulations[{k}]"),
                sim.repr()?,
                format!("is simulations[{j}]; each simulation is advanced once per call"),
            ));
        }
    }
    let mut refs: Vec<PyRefMut<'py, PySimulation>> = simulations
        .iter()
        .map(|s| s.try_borrow_mut())
        .collect::<Result<_, _>>()?;
    for (k, (r, &end)) in refs.iter().zip(&ends).enumerate() {
        match end {
            End::Time(t) => {
                let now = r.inner.time();
                if t.is_nan() || t < now {
                    return Err(invalid(
                        format!("until[{k}]"),
                        t,
                        format!("must not be NaN nor before the simulation's current time ({now})"),
                    ));
                }
            }
            End::Cycles(_) => {
                end.stop(&r.inner).map_err(core_error)?;
            }
        }
    }

    let mut outcome: Vec<Outcome> = max_events
        .iter()
        .map(|&budget| {
            if budget == 0 {
                Outcome::Done(false)
            } else {
                Outcome::Running
            }
        })
        .collect();
    let active: Vec<usize> = (0..n)
        .filter(|&k| matches!(outcome[k], Outcome::Running))
        .collect();
    let stops: Vec<Stop> = active
        .iter()
        .map(|&k| Stop {
            end: ends[k],
            max_events: max_events[k],
        })
        .collect();
    let published: Vec<Published> = refs.iter().map(|r| Published::of(&r.inner)).collect();
    let mut running: Vec<&mut Simulation> = refs
        .iter_mut()
        .zip(&outcome)
        .filter(|(_, o)| matches!(o, Outcome::Running))
        .map(|(r, _)| &mut r.inner)
        .collect();
    let show = |published: &[Published]| -> PyResult<()> {
        if let Some(progress) = &progress {
            let times: Vec<f64> = published.iter().map(Published::time).collect();
            let events: Vec<u64> = published.iter().map(Published::events).collect();
            let cycles: Vec<Option<f64>> = published.iter().map(Published::cycles).collect();
            progress.call1((times, events, cycles))?;
        }
        Ok(())
    };

    let halt = AtomicBool::new(false);
    let finished = (Mutex::new(false), Condvar::new());
    let (ended, interrupted) = thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let ended = panic::catch_unwind(AssertUnwindSafe(|| {
                advance_in_chunks(&mut running, &stops, chunk_events, &halt, |j, sim| {
                    published[active[j]].publish(sim)
                })
            }));
            *finished.0.lock().expect("never held across a panic") = true;
            finished.1.notify_all();
            ended
        });
        // This thread holds the GIL only between waits: to show progress and to check for
        // signals, so that Ctrl-C halts every replica after its current chunk.
        let mut interrupted = None;
        loop {
            let done = py.detach(|| {
                let guard = finished.0.lock().expect("never held across a panic");
                *finished
                    .1
                    .wait_timeout_while(guard, POLL, |done| !*done)
                    .expect("never held across a panic")
                    .0
            });
            if done {
                break;
            }
            if interrupted.is_none() {
                if let Err(error) = show(&published).and_then(|()| py.check_signals()) {
                    halt.store(true, Ordering::Relaxed);
                    interrupted = Some(error);
                }
            }
        }
        let ended = worker
            .join()
            .expect("the worker catches the engine's panics");
        (ended, interrupted)
    });
    let ended = ended.map_err(|payload| {
        RunError::new_err(format!(
            "the engine failed inside a run of replicas (a bug, please report it): {}; \
             the simulations it was advancing may be inconsistent",
            panic_text(payload.as_ref())
        ))
    })?;
    if let Some(error) = interrupted {
        return Err(error);
    }
    show(&published)?;
    for (&k, ended) in active.iter().zip(ended) {
        outcome[k] = match ended {
            Some(Ok(Progress::ReachedTime)) => Outcome::Done(true),
            Some(Ok(Progress::EventBudgetUsed)) => Outcome::Done(false),
            Some(Err(e)) => Outcome::Failed(e),
            None => unreachable!("replicas halt only when this thread was interrupted"),
        };
    }
    Ok(outcome
        .into_iter()
        .map(|o| match o {
            Outcome::Done(reached) => PyBool::new(py, reached).to_owned().into_any().unbind(),
            Outcome::Failed(e) => core_error(e).into_value(py).into_any(),
            Outcome::Running => unreachable!("every replica that ran has its outcome from the run"),
        })
        .collect())
}
