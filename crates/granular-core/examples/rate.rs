//! The event rate of a scene run from Rust alone, to compare with the same run from Python.
//!
//! `cargo run --release -p granular-core --example rate -- SCENE.toml WARMUP_EVENTS TIMED_EVENTS`
//!
//! Reads the scene, runs `WARMUP_EVENTS` events untimed and then `TIMED_EVENTS` events timed,
//! and prints one JSON line: the seconds, the events and pair collisions of the timed run,
//! events per second, and how many pair tests ran at once
//! ([`pair_test_width`](granular_core::engine::pair_test_width)).

use std::process::ExitCode;
use std::time::Instant;

use granular_core::memory::HugePages;
use granular_core::{Scene, Simulation};

/// As the Python extension allocates.
#[global_allocator]
static ALLOCATOR: HugePages = HugePages;

fn main() -> ExitCode {
    match run() {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("rate: {message}");
            eprintln!("usage: rate SCENE.toml WARMUP_EVENTS TIMED_EVENTS");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<String, String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, warmup, timed] = args.as_slice() else {
        return Err(format!("expected 3 arguments, got {}", args.len()));
    };
    let events = |name: &str, text: &str| {
        text.parse::<u64>()
            .map_err(|e| format!("{name} = {text:?}: {e}"))
    };
    let (warmup, timed) = (
        events("WARMUP_EVENTS", warmup)?,
        events("TIMED_EVENTS", timed)?,
    );
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let scene = Scene::from_toml(&text).map_err(|e| format!("{path}: {e}"))?;
    let mut sim = Simulation::new(scene).map_err(|e| e.to_string())?;

    sim.advance(f64::INFINITY, warmup)
        .map_err(|e| e.to_string())?;
    let before = sim.counters();
    let start = Instant::now();
    sim.advance(f64::INFINITY, timed)
        .map_err(|e| e.to_string())?;
    let seconds = start.elapsed().as_secs_f64();
    let after = sim.counters();

    let events = after.events - before.events;
    Ok(format!(
        "{{\"seconds\": {seconds:e}, \"events\": {events}, \"pair_collisions\": {}, \"events_per_second\": {:e}, \"pair_test_width\": {}}}",
        after.pair_collisions - before.pair_collisions,
        events as f64 / seconds,
        granular_core::engine::pair_test_width(),
    ))
}
