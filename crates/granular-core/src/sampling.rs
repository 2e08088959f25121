//! Sampling a run on a schedule: strobed at drive phases, at fixed time intervals, or every
//! so many events. The loop runs here, so a caller's observables are fed without a round trip
//! per event.

use serde::{Deserialize, Serialize};

pub use crate::engine::End;
use crate::engine::{Progress, Simulation};
use crate::error::{check_positive, Error, Result};

/// When to take samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// At each of `phases` (fractions of a drive cycle in [0, 1); phase 0 is the plate at its
    /// rest height moving up) of every `every`-th cycle counted from cycle 0. `every = 2`
    /// strobes at f/2, as the seed does for its period-doubled patterns.
    Strobe { every: u64, phases: Vec<f64> },
    /// Every `interval` of time (√(σ/g)), from the time the run starts.
    Interval { interval: f64 },
    /// Every `events` events of any kind.
    Events { events: u64 },
}

/// What the caller is handed while the run goes on.
pub enum Step<'a> {
    /// The simulation at a sampling instant.
    Sample(&'a Simulation),
    /// The simulation between samples, about every [`PROGRESS_EVENTS`] events: a chance to
    /// report progress or to stop (by returning an error).
    Progress(&'a Simulation),
}

/// Events between two [`Step::Progress`] calls.
pub const PROGRESS_EVENTS: u64 = 1 << 20;

impl Sampling {
    pub fn validate(&self) -> Result<()> {
        match self {
            Sampling::Strobe { every, phases } => {
                if *every == 0 {
                    return Err(Error::invalid(
                        "every",
                        0,
                        "at least 1 cycle between strobes",
                    ));
                }
                if phases.is_empty() {
                    return Err(Error::invalid("phases", "[]", "at least one phase"));
                }
                for (k, &phase) in phases.iter().enumerate() {
                    if !(0.0..1.0).contains(&phase) {
                        return Err(Error::invalid(format!("phases[{k}]"), phase, "in [0, 1)"));
                    }
                    if k > 0 && phase <= phases[k - 1] {
                        return Err(Error::invalid(
                            format!("phases[{k}]"),
                            phase,
                            format!("phases must increase (the one before is {})", phases[k - 1]),
                        ));
                    }
                }
                Ok(())
            }
            Sampling::Interval { interval } => check_positive("interval", *interval),
            Sampling::Events { events } => {
                if *events == 0 {
                    return Err(Error::invalid(
                        "events",
                        0,
                        "at least 1 event between samples",
                    ));
                }
                Ok(())
            }
        }
    }
}

/// Runs `sim` to `end` (an absolute time, or a count of drive cycles), handing it to `on` at
/// every sampling instant and now and then between. Returns the number of samples taken. An
/// error from `on` stops the run there and is returned; the simulation stays usable.
///
/// A strobe instant is found from the drive's present frequency and approached again if a
/// scheduled frequency change moved it; the sample's own phase (`sim.phase()`) is the one to
/// trust.
pub fn run_sampled(
    sim: &mut Simulation,
    end: impl Into<End>,
    sampling: &Sampling,
    mut on: impl FnMut(Step<'_>) -> Result<()>,
) -> Result<u64> {
    sampling.validate()?;
    let end = end.into();
    match end {
        End::Time(t) if !t.is_finite() => {
            return Err(Error::invalid(
                "until",
                t,
                "a sampled run needs a finite end time",
            ))
        }
        // Refuses a scene without a plate and a target that is not finite, by name.
        End::Cycles(_) => {
            end.stop(sim)?;
        }
        End::Time(_) => {}
    }
    let mut samples = 0;
    match sampling {
        Sampling::Events { events } => loop {
            let target = sim.counters().events + events;
            while sim.counters().events < target {
                let left = target - sim.counters().events;
                if sim.advance_towards(end, left.min(PROGRESS_EVENTS))? == Progress::ReachedTime {
                    return Ok(samples);
                }
                if sim.counters().events < target {
                    on(Step::Progress(sim))?;
                }
            }
            samples += 1;
            on(Step::Sample(sim))?;
        },
        Sampling::Interval { interval } => {
            let start = sim.time();
            for k in 1u64.. {
                if !reach(sim, End::Time(start + k as f64 * interval), end, &mut on)? {
                    break;
                }
                samples += 1;
                on(Step::Sample(sim))?;
            }
        }
        Sampling::Strobe { every, phases } => {
            let Some(now) = sim.cycles() else {
                return Err(Error::invalid(
                    "sampling",
                    "strobe",
                    "strobing needs a driven plate; sample by interval instead",
                ));
            };
            // The strobe instants in cycles, in order: each phase of rounds 0, every, 2·every, …
            let per_round = phases.len() as u64;
            let instant =
                |k: u64| ((k / per_round) * every) as f64 + phases[(k % per_round) as usize];
            let mut k = (now / *every as f64).floor() as u64 * per_round;
            while instant(k) < now {
                k += 1;
            }
            while reach_cycle(sim, instant(k), end, &mut on)? {
                samples += 1;
                on(Step::Sample(sim))?;
                // The next instant still ahead (a faster drive may have carried the run past
                // some: those are skipped, not sampled twice).
                let now = sim.cycles().expect("the plate stays");
                k += 1;
                while instant(k) <= now + 1e-9 {
                    k += 1;
                }
            }
            return Ok(samples);
        }
    }
    reach(sim, End::Time(f64::INFINITY), end, &mut on)?;
    Ok(samples)
}

/// Advances to `goal` or to the run's `end`, whichever comes first, through the scheduled
/// changes on the way; true if it reached the goal.
fn reach(
    sim: &mut Simulation,
    goal: End,
    end: End,
    on: &mut impl FnMut(Step<'_>) -> Result<()>,
) -> Result<bool> {
    let mut previous = f64::NAN;
    loop {
        let (to_goal, goal_last) = goal.stop(sim)?;
        let (to_end, end_last) = end.stop(sim)?;
        let (stop, last, reached) = if to_goal <= to_end {
            (to_goal, goal_last, true)
        } else {
            (to_end, end_last, false)
        };
        advance_to(sim, stop, on)?;
        // The same stop again: the change there is applied and the stop is within rounding.
        if last || stop == previous {
            return Ok(reached);
        }
        previous = stop;
    }
}

/// Advances to the first instant at which the drive has done `target` cycles, or to the run's
/// end if that comes first (then false).
fn reach_cycle(
    sim: &mut Simulation,
    target: f64,
    end: End,
    on: &mut impl FnMut(Step<'_>) -> Result<()>,
) -> Result<bool> {
    if !reach(sim, End::Cycles(target), end, on)? {
        return Ok(false);
    }
    // Rounding may leave the clock a hair before the instant, where the phase reads 0.999…
    // instead of 0: step on by the time's resolution.
    for _ in 0..8 {
        if sim.cycles().expect("the plate stays") >= target {
            break;
        }
        let now = sim.time();
        advance_to(sim, now + now.abs().max(1.0) * f64::EPSILON, on)?;
    }
    Ok(true)
}

/// Advances to absolute time `t` in chunks of events, calling `on` between chunks.
fn advance_to(
    sim: &mut Simulation,
    t: f64,
    on: &mut impl FnMut(Step<'_>) -> Result<()>,
) -> Result<()> {
    while sim.advance(t, PROGRESS_EVENTS)? == Progress::EventBudgetUsed {
        on(Step::Progress(sim))?;
    }
    Ok(())
}
