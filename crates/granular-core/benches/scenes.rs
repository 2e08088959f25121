//! Criterion benchmarks of the standard scenes (DESIGN.md §7): events per second, with the
//! error figures of the same run printed beside them (energy drift, largest overlaps).
//!
//! `cargo bench -p granular-core` runs them; `cargo test --benches` runs each once, after a
//! warm-up cut short (see [`equilibrated`]). The report in `benchmarks/` runs the same scenes at
//! their full sizes, from 10³ to 10⁶ grains.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use granular_core::presets::{elastic_gas, heated_gas, vibrated_layer, VibratedLayer};
use granular_core::Simulation;
use granular_core::Species;

/// As the Python extension allocates.
#[global_allocator]
static ALLOCATOR: granular_core::memory::HugePages = granular_core::memory::HugePages;

const EVENTS: u64 = 200_000;

/// An equilibrated simulation to clone for each measured batch. Under `cargo test --benches`
/// (no `--bench` argument) each benchmark runs once only to show that it works, so the warm-up
/// is cut to a twentieth.
fn equilibrated(mut sim: Simulation, warmup_events: u64) -> Simulation {
    let benchmarking = std::env::args().any(|a| a == "--bench");
    let events = if benchmarking {
        warmup_events
    } else {
        warmup_events / 20
    };
    sim.advance(f64::INFINITY, events).unwrap();
    sim
}

fn report(name: &str, start: &Simulation, end: &Simulation, energy: fn(&Simulation) -> f64) {
    let (e0, e1) = (energy(start), energy(end));
    let c = end.counters().events - start.counters().events;
    let d = end.diagnostics();
    eprintln!(
        "{name}: {c} events, {} pair collisions, energy change {:+.2e} (relative), largest overlap at contact {:.1e} (pairs) {:.1e} (walls), now {:.1e}",
        end.counters().pair_collisions - start.counters().pair_collisions,
        (e1 - e0) / e0,
        d.largest_pair_overlap,
        d.largest_wall_overlap,
        end.largest_overlap().0,
    );
}

fn bench_scene(c: &mut Criterion, name: &str, sim: Simulation, energy: fn(&Simulation) -> f64) {
    let mut once = sim.clone();
    once.advance(f64::INFINITY, EVENTS).unwrap();
    report(name, &sim, &once, energy);
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(EVENTS));
    group.sample_size(10);
    group.bench_function("events", |b| {
        b.iter_batched(
            || sim.clone(),
            |mut s| {
                s.advance(f64::INFINITY, EVENTS).unwrap();
                s
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn kinetic(sim: &Simulation) -> f64 {
    let (t, r) = sim.kinetic_energy();
    t + r
}

/// At φ = 0.45 the default searches neighbour lists; the same gas on cells beside it.
fn b1_elastic_gas(c: &mut Criterion) {
    for (phi, skin, search) in [
        (0.30, None, ""),
        (0.45, None, ""),
        (0.45, Some(0.0), " cells"),
    ] {
        let mut scene = elastic_gas(32_000, phi, 1).unwrap();
        scene.numerics.neighbour_skin = skin;
        let sim = equilibrated(Simulation::new(scene).unwrap(), 20 * 32_000);
        bench_scene(
            c,
            &format!("B1 elastic gas N=32000 phi={phi}{search}"),
            sim,
            kinetic,
        );
    }
}

fn b3_quasi_2d_layer(c: &mut Criterion) {
    // The seed's quasi-2d layer (section 4.4.1): 200σ × 10σ, 8 900 grains, Γ = 3, f* = 0.3.
    let sim = Simulation::new(vibrated_layer(&VibratedLayer::default()).unwrap()).unwrap();
    let sim = equilibrated(sim, 2_000_000);
    // Inelastic and driven: the energy figure is the change over the batch, not a drift.
    bench_scene(c, "B3 quasi-2d layer N=8900 gamma=3", sim, |s| {
        kinetic(s) + s.potential_energy()
    });
}

fn b2_heated_gas(c: &mut Criterion) {
    for phi in [0.0429, 0.214] {
        let sim = Simulation::new(heated_gas(16_000, phi, 0.5, 1).unwrap()).unwrap();
        let sim = equilibrated(sim, 20 * 16_000);
        // Heated: the energy figure is the change of T over the batch around its steady 1.
        bench_scene(
            c,
            &format!("B2 heated gas e=0.5 N=16000 phi={phi}"),
            sim,
            kinetic,
        );
    }
}

fn b3_smooth_against_frictional(c: &mut Criterion) {
    // The same layer with μ = 0: no angular velocities stored, no rotational work.
    let smooth = VibratedLayer {
        friction: 0.0,
        ..VibratedLayer::default()
    };
    let sim = Simulation::new(vibrated_layer(&smooth).unwrap()).unwrap();
    assert!(!sim.is_rough());
    let sim = equilibrated(sim, 2_000_000);
    bench_scene(c, "B3 quasi-2d layer smooth N=8900 gamma=3", sim, |s| {
        kinetic(s) + s.potential_energy()
    });
}

fn b3_sampling_cost(c: &mut Criterion) {
    use granular_core::observables::{periodic_axes, Frame, Height, SlabFields, SlabSpec};
    use granular_core::sampling::{run_sampled, Sampling, Step};
    use granular_core::Snapshot;
    // Two cycles of B3, bare and with slab fields strobed at four phases of every cycle.
    let sim = Simulation::new(vibrated_layer(&VibratedLayer::default()).unwrap()).unwrap();
    let sim = equilibrated(sim, 2_000_000);
    let until = sim.time_after_cycles(2.0).unwrap();
    let spec = SlabSpec {
        height: Height::AbovePlate,
        z_min: 0.0,
        z_max: 30.0,
        dz: 0.25,
        n_phase: 4,
    };
    let periodic = periodic_axes(&sim.scene().container);
    let mut group = c.benchmark_group("B3 sampling cost, 2 cycles");
    group.sample_size(10);
    group.bench_function("bare", |b| {
        b.iter_batched(
            || sim.clone(),
            |mut s| {
                s.advance(until, u64::MAX).unwrap();
                s
            },
            BatchSize::LargeInput,
        )
    });
    group.bench_function("slab fields at 4 phases per cycle", |b| {
        b.iter_batched(
            || (sim.clone(), SlabFields::new(spec).unwrap()),
            |(mut s, mut fields)| {
                let strobe = Sampling::Strobe {
                    every: 1,
                    phases: vec![0.0, 0.25, 0.5, 0.75],
                };
                run_sampled(&mut s, until, &strobe, |step| {
                    if let Step::Sample(now) = step {
                        fields.add(&Frame::of(&Snapshot::of(now), periodic))?;
                    }
                    Ok(())
                })
                .unwrap();
                (s, fields)
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn b4_3d_layer(c: &mut Criterion) {
    // The seed's figure 4.6 layer, 6 deep at Γ = 3, f* = 0.27, on a 30σ × 30σ patch of its
    // 100σ × 100σ plate (5 400 grains).
    let layer = VibratedLayer {
        lx: 30.0,
        ly: 30.0,
        depth: 6.0,
        f_star: 0.27,
        ..VibratedLayer::default()
    };
    let sim = Simulation::new(vibrated_layer(&layer).unwrap()).unwrap();
    let sim = equilibrated(sim, 2_000_000);
    bench_scene(c, "B4 3d layer 30x30 N=5400 gamma=3", sim, |s| {
        kinetic(s) + s.potential_energy()
    });
}

fn b5_bidisperse_layer(c: &mut Criterion) {
    // The seed's chapter 3 mixture: bronze with 1% glass grains four times larger, 8 deep
    // at Γ = 5.2, f* = 0.8 (its 69 Hz), in a 200σ × 12σ layer, with the small subharmonic
    // (A₂ = 0.01 A, Δφ = π/2) that moves kinks.
    let glass = Species {
        diameter: 4.0,
        mass: 64.0 * 2.5 / 8.9,
        inertia_factor: 0.4,
    };
    let layer = VibratedLayer {
        ly: 12.0,
        depth: 8.0,
        gamma: 5.2,
        f_star: 0.8,
        species: vec![Species::unit(), glass],
        composition: vec![0.99, 0.01],
        subharmonic: 0.01,
        phase: std::f64::consts::FRAC_PI_2,
        ..VibratedLayer::default()
    };
    let sim = Simulation::new(vibrated_layer(&layer).unwrap()).unwrap();
    let sim = equilibrated(sim, 2_000_000);
    bench_scene(c, "B5 bidisperse layer 1% ratio 4 gamma=5.2", sim, |s| {
        kinetic(s) + s.potential_energy()
    });
}

criterion_group!(
    benches,
    b1_elastic_gas,
    b2_heated_gas,
    b3_quasi_2d_layer,
    b3_smooth_against_frictional,
    b3_sampling_cost,
    b4_3d_layer,
    b5_bidisperse_layer
);
criterion_main!(benches);
