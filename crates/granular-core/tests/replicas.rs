//! Replicas advanced together follow, bit for bit, the trajectories they follow alone.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};

use granular_core::replicas::{advance_all, advance_in_chunks, Stop};
use granular_core::scene::Grains;
use granular_core::{
    presets, Container, Counters, End, Error, Progress, Scene, Side, Simulation, Snapshot, Vertical,
};

/// Everything a trajectory has reached, floats as bits (so −0 and +0 differ and NaN equals
/// itself), with the counters and error figures.
#[derive(Debug, PartialEq)]
struct State {
    time: u64,
    positions: Vec<u64>,
    velocities: Vec<u64>,
    angular_velocities: Option<Vec<u64>>,
    counters: Counters,
    diagnostics: [u64; 3],
    pair_virial: u64,
}

fn bits(values: &[f64]) -> Vec<u64> {
    values.iter().map(|x| x.to_bits()).collect()
}

fn state(sim: &Simulation) -> State {
    let s = Snapshot::of(sim);
    let d = sim.diagnostics();
    State {
        time: s.time.to_bits(),
        positions: bits(&s.positions),
        velocities: bits(&s.velocities),
        angular_velocities: s.angular_velocities.as_deref().map(bits),
        counters: sim.counters(),
        diagnostics: [
            d.largest_pair_overlap.to_bits(),
            d.largest_wall_overlap.to_bits(),
            d.largest_plate_jump.to_bits(),
        ],
        pair_virial: sim.pair_virial().to_bits(),
    }
}

fn heated_gases() -> Vec<Scene> {
    (1..=4)
        .map(|seed| presets::heated_gas(300, 0.1, 0.8, seed).unwrap())
        .collect()
}

/// Rough layers on a shaken plate: gravity, friction, the plate solver and a schedule-free
/// drive, at different Γ so that the replicas do different amounts of work.
fn layers() -> Vec<Scene> {
    [2.5, 3.0, 3.5]
        .into_iter()
        .map(|gamma| common::layer(10.0, 4.0, 3.0, gamma, 0.3, 0.7))
        .collect()
}

fn simulations(scenes: &[Scene]) -> Vec<Simulation> {
    scenes
        .iter()
        .map(|s| Simulation::new(s.clone()).unwrap())
        .collect()
}

/// The states of every simulation but `skipped`.
fn states_but(sims: &[Simulation], skipped: usize) -> Vec<State> {
    sims.iter()
        .enumerate()
        .filter(|&(k, _)| k != skipped)
        .map(|(_, s)| state(s))
        .collect()
}

fn alone(scenes: &[Scene], until: f64) -> Vec<State> {
    scenes
        .iter()
        .map(|scene| {
            let mut sim = Simulation::new(scene.clone()).unwrap();
            assert_eq!(sim.advance(until, u64::MAX).unwrap(), Progress::ReachedTime);
            state(&sim)
        })
        .collect()
}

fn together(scenes: &[Scene], until: f64) -> Vec<State> {
    let mut sims = simulations(scenes);
    for progress in advance_all(&mut sims, until, u64::MAX) {
        assert_eq!(progress.unwrap(), Progress::ReachedTime);
    }
    sims.iter().map(state).collect()
}

#[test]
fn heated_gases_together_follow_their_trajectories_alone() {
    let scenes = heated_gases();
    let expected = alone(&scenes, 3.0);
    assert_eq!(together(&scenes, 3.0), expected);
    // the replicas differ from each other: the comparison above is not trivially true
    assert_ne!(expected[0].positions, expected[1].positions);
    assert!(expected.iter().all(|s| s.counters.kicks > 0));
}

#[test]
fn vibrated_layers_together_follow_their_trajectories_alone() {
    let scenes = layers();
    let until = 3.0 / scenes[0].drive.unwrap().frequency;
    let expected = alone(&scenes, until);
    assert_eq!(together(&scenes, until), expected);
    assert!(expected.iter().all(|s| s.counters.plate_collisions > 0));
}

#[test]
fn the_number_of_threads_changes_nothing() {
    let scenes = heated_gases();
    let expected = alone(&scenes, 2.0);
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        assert_eq!(
            pool.install(|| together(&scenes, 2.0)),
            expected,
            "{threads} threads"
        );
    }
}

/// Each replica's own stop: a time, or an event budget (which 1 000-event chunks do not
/// divide), so that the replicas arrive after different numbers of chunks.
fn own_stops() -> [Stop; 4] {
    [
        Stop {
            end: End::Time(1.5),
            max_events: u64::MAX,
        },
        Stop {
            end: End::Time(2.5),
            max_events: u64::MAX,
        },
        Stop {
            end: End::Time(f64::INFINITY),
            max_events: 12_345,
        },
        Stop {
            end: End::Time(0.5),
            max_events: u64::MAX,
        },
    ]
}

#[test]
fn chunked_replicas_with_their_own_stops_match_single_runs() {
    // Chunks as the Python bindings run them, on pools of fewer, as many and more threads
    // than replicas lest a replica's chunks depend on which thread takes them.
    let scenes = heated_gases();
    let stops = own_stops();
    let expected: Vec<State> = scenes
        .iter()
        .zip(&stops)
        .map(|(scene, stop)| {
            let mut sim = Simulation::new(scene.clone()).unwrap();
            sim.advance_towards(stop.end, stop.max_events).unwrap();
            state(&sim)
        })
        .collect();
    for threads in [1, 3, 4, 6] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut sims = simulations(&scenes);
        let chunks = std::sync::atomic::AtomicU64::new(0);
        let ended = pool.install(|| {
            advance_in_chunks(&mut sims, &stops, 1_000, &AtomicBool::new(false), |_, _| {
                chunks.fetch_add(1, Ordering::Relaxed);
            })
        });
        let ended: Vec<Progress> = ended.into_iter().map(|e| e.unwrap().unwrap()).collect();
        assert_eq!(
            ended,
            [
                Progress::ReachedTime,
                Progress::ReachedTime,
                Progress::EventBudgetUsed,
                Progress::ReachedTime
            ]
        );
        let got: Vec<State> = sims.iter().map(state).collect();
        assert_eq!(got, expected, "{threads} threads");
        assert_eq!(sims[2].counters().events, 12_345);
        // every chunk but each replica's last ran its 1 000 events
        let events: u64 = sims.iter().map(|s| s.counters().events).sum();
        assert!(chunks.load(Ordering::Relaxed) <= events.div_ceil(1_000) + 4);
    }
}

#[test]
fn a_halt_stops_every_replica_after_its_chunk_and_leaves_it_usable() {
    // Halted after the first chunk anywhere, as Ctrl-C does; each replica then runs on alone
    // to its stop and reaches the state it reaches without the halt.
    let scenes = heated_gases();
    let stops = own_stops();
    let mut sims = simulations(&scenes);
    let halt = AtomicBool::new(false);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let ended = pool.install(|| {
        advance_in_chunks(&mut sims, &stops, 1_000, &halt, |_, _| {
            halt.store(true, Ordering::Relaxed)
        })
    });
    assert!(ended.iter().all(Option::is_none), "{ended:?}");
    // at most one chunk each, for the threads that had taken one when the halt came
    assert!(sims.iter().all(|s| s.counters().events <= 1_000));
    assert!(sims.iter().any(|s| s.counters().events == 1_000));
    for ((sim, stop), scene) in sims.iter_mut().zip(&stops).zip(&scenes) {
        let done = sim.counters().events;
        sim.advance_towards(stop.end, stop.max_events.saturating_sub(done))
            .unwrap();
        let mut straight = Simulation::new(scene.clone()).unwrap();
        straight.advance_towards(stop.end, stop.max_events).unwrap();
        assert_eq!(state(sim), state(&straight));
    }
}

/// Four grains in a row between two walls exactly four diameters apart: events repeat at one
/// instant, and the engine says so.
fn jammed_row() -> Scene {
    let mut scene = presets::elastic_gas(256, 0.1, 1).unwrap();
    scene.container = Container::new(
        [4.0, 3.0, 3.0],
        Side::Walls,
        Side::Periodic,
        Vertical::Periodic,
    );
    let mut velocities = vec![[0.0; 3]; 4];
    velocities[0] = [1.0, 0.0, 0.0];
    scene.grains = Grains {
        species: vec![0; 4],
        positions: (0..4).map(|k| [0.5 + k as f64, 1.5, 1.5]).collect(),
        velocities,
        angular_velocities: None,
    };
    scene
}

#[test]
fn a_failing_replica_does_not_stop_the_others() {
    let mut scenes = heated_gases();
    scenes.insert(1, jammed_row());
    let mut sims = simulations(&scenes);
    let progress = advance_all(&mut sims, 1.0, u64::MAX);
    assert!(matches!(progress[1], Err(Error::Stalled { .. })));
    let expected = alone(&heated_gases(), 1.0);
    assert_eq!(states_but(&sims, 1), expected);
}

#[test]
fn a_failing_replica_in_chunks_does_not_stop_the_others() {
    let mut scenes = heated_gases();
    scenes.insert(1, jammed_row());
    let mut sims = simulations(&scenes);
    let stops = vec![
        Stop {
            end: End::Time(1.0),
            max_events: u64::MAX,
        };
        sims.len()
    ];
    let ended = advance_in_chunks(&mut sims, &stops, 1_000, &AtomicBool::new(false), |_, _| {});
    assert!(matches!(ended[1], Some(Err(Error::Stalled { .. }))));
    let expected = alone(&heated_gases(), 1.0);
    assert_eq!(states_but(&sims, 1), expected);
}

#[test]
fn no_replicas_is_no_work() {
    let mut sims: Vec<Simulation> = Vec::new();
    assert!(advance_all(&mut sims, 1.0, u64::MAX).is_empty());
}
