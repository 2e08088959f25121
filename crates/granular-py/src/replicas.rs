//! Binding of `granular_core::replicas`: several simulations advanced together, each on its
//! own rayon task, without the GIL.
//!
//! The run goes in chunks of events (each replica at most `chunk_events` per chunk); between
//! chunks the GIL is taken back to report progress and check for signals, so Ctrl-C raises
//! KeyboardInterrupt within one chunk, every simulation left consistent at the event it
//! stopped at. A replica that fails stops alone; its exception is handed back in its place.
//! A panic inside the engine is caught here and raised as `RunError`.
//!
//! Units: times in √(σ/g).

use std::any::Any;
use std::panic::{self, AssertUnwindSafe};

use granular_core::replicas::{advance_each, Stop};
use granular_core::{End, Progress, Simulation};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBool;

use crate::{core_error, invalid, PySimulation, RunError};

/// Where a replica stands after a chunk.
enum Outcome {
    /// Still has time and events to go.
    Running,
    /// Reached its time (true) or used its event budget (false).
    Done(bool),
    Failed(granular_core::Error),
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
/// at most `chunk_events` events per replica. After each chunk `progress`, if given, is called
/// with the times, event counts and drive cycles (None without a plate) of all simulations.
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

    let mut left = max_events;
    let mut outcome: Vec<Outcome> = left
        .iter()
        .map(|&budget| {
            if budget == 0 {
                Outcome::Done(false)
            } else {
                Outcome::Running
            }
        })
        .collect();
    loop {
        let active: Vec<usize> = (0..n)
            .filter(|&k| matches!(outcome[k], Outcome::Running))
            .collect();
        if active.is_empty() {
            break;
        }
        let stops: Vec<Stop> = active
            .iter()
            .map(|&k| Stop {
                end: ends[k],
                max_events: left[k].min(chunk_events),
            })
            .collect();
        let mut running: Vec<&mut Simulation> = refs
            .iter_mut()
            .zip(&outcome)
            .filter(|(_, o)| matches!(o, Outcome::Running))
            .map(|(r, _)| &mut r.inner)
            .collect();
        let before: Vec<u64> = running.iter().map(|s| s.counters().events).collect();
        let results = py
            .detach(|| panic::catch_unwind(AssertUnwindSafe(|| advance_each(&mut running, &stops))))
            .map_err(|payload| {
                RunError::new_err(format!(
                    "the engine failed inside a run of replicas (a bug, please report it): {}; \
                     the simulations it was advancing may be inconsistent",
                    panic_text(payload.as_ref())
                ))
            })?;
        for (j, (&k, result)) in active.iter().zip(results).enumerate() {
            left[k] -= running[j].counters().events - before[j];
            outcome[k] = match result {
                Ok(Progress::ReachedTime) => Outcome::Done(true),
                Ok(Progress::EventBudgetUsed) if left[k] == 0 => Outcome::Done(false),
                Ok(Progress::EventBudgetUsed) => Outcome::Running,
                Err(e) => Outcome::Failed(e),
            };
        }
        if let Some(progress) = &progress {
            let times: Vec<f64> = refs.iter().map(|r| r.inner.time()).collect();
            let events: Vec<u64> = refs.iter().map(|r| r.inner.counters().events).collect();
            let cycles: Vec<Option<f64>> = refs.iter().map(|r| r.inner.cycles()).collect();
            progress.call1((times, events, cycles))?;
        }
        py.check_signals()?;
    }
    Ok(outcome
        .into_iter()
        .map(|o| match o {
            Outcome::Done(reached) => PyBool::new(py, reached).to_owned().into_any().unbind(),
            Outcome::Failed(e) => core_error(e).into_value(py).into_any(),
            Outcome::Running => unreachable!("the loop ends when no replica is running"),
        })
        .collect())
}
