//! Sampling schedules, the collision record and the momentum delivered to the boundaries.

use glam::DVec3;
use granular_core::presets::{elastic_gas, vibrated_layer, VibratedLayer};
use granular_core::sampling::{run_sampled, Sampling, Step};
use granular_core::scene::{Change, Setting};
use granular_core::{Error, Side, Simulation};

fn small_layer(change: impl Fn(&mut VibratedLayer)) -> Simulation {
    let mut p = VibratedLayer {
        lx: 12.0,
        ly: 5.0,
        depth: 2.0,
        ..VibratedLayer::default()
    };
    change(&mut p);
    let mut scene = vibrated_layer(&p).unwrap();
    scene.collapse.contact_time = 1e-4;
    Simulation::new(scene).unwrap()
}

/// Strobes land on their cycle and phase, also across a scheduled change of frequency.
#[test]
fn strobes_land_on_their_phases_of_every_kth_cycle() {
    let mut sim = small_layer(|_| {});
    let f = sim.drive().unwrap().frequency;
    let mut scene = sim.scene().clone();
    scene.schedule = vec![Change {
        cycle: 3,
        phase: 0.5,
        set: Setting::Frequency(1.25 * f),
    }];
    sim = Simulation::new(scene).unwrap();
    let sampling = Sampling::Strobe {
        every: 2,
        phases: vec![0.0, 0.25],
    };
    let until = 12.0 / f;
    let mut seen = Vec::new();
    let taken = run_sampled(&mut sim, until, &sampling, |step| {
        if let Step::Sample(s) = step {
            seen.push((s.cycles().unwrap(), s.phase()));
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(sim.counters().schedule_changes, 1);
    assert_eq!(taken as usize, seen.len());
    // 12 periods of the first frequency hold 3.5 + 8.5·1.25 = 14.1 cycles.
    let expected: Vec<f64> = (0..8)
        .flat_map(|k| [2.0 * k as f64, 2.0 * k as f64 + 0.25])
        .filter(|&c| c <= 14.125)
        .collect();
    assert_eq!(seen.len(), expected.len(), "{seen:?}");
    for ((cycles, phase), target) in seen.iter().zip(&expected) {
        assert!(
            (cycles - target).abs() < 1e-9,
            "sample at cycle {cycles}, due at {target}"
        );
        // At or just after its instant, never a hair before (phase 0 must not read 0.999…).
        assert!(
            *cycles >= *target,
            "sample at cycle {cycles} before {target}"
        );
        assert!((phase - target.fract()).abs() < 1e-9, "phase {phase}");
    }
    assert!((sim.time() - until).abs() < 1e-12);
}

#[test]
fn interval_and_event_sampling_come_on_time_and_on_count() {
    let mut sim = Simulation::new(elastic_gas(300, 0.2, 1).unwrap()).unwrap();
    let mut times = Vec::new();
    let n = run_sampled(
        &mut sim,
        5.0,
        &Sampling::Interval { interval: 0.5 },
        |step| {
            if let Step::Sample(s) = step {
                times.push(s.time());
            }
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(n, 10);
    for (k, t) in times.iter().enumerate() {
        assert_eq!(*t, 0.5 * (k + 1) as f64);
    }
    let start = sim.counters().events;
    let mut counts = Vec::new();
    run_sampled(&mut sim, 6.0, &Sampling::Events { events: 1000 }, |step| {
        if let Step::Sample(s) = step {
            counts.push(s.counters().events - start);
        }
        Ok(())
    })
    .unwrap();
    assert!(!counts.is_empty());
    for (k, c) in counts.iter().enumerate() {
        assert_eq!(*c, 1000 * (k as u64 + 1));
    }
    assert_eq!(sim.time(), 6.0);
}

/// An error from the caller (an interrupt) stops the run where it is, and it goes on later.
#[test]
fn a_sampled_run_stopped_by_its_caller_stays_usable() {
    let mut sim = Simulation::new(elastic_gas(300, 0.2, 1).unwrap()).unwrap();
    let mut calls = 0;
    let stopped = run_sampled(
        &mut sim,
        50.0,
        &Sampling::Interval { interval: 1.0 },
        |step| {
            calls += 1;
            if calls == 3 {
                let time = match step {
                    Step::Sample(s) | Step::Progress(s) => s.time(),
                };
                Err(Error::Interrupted { time })
            } else {
                Ok(())
            }
        },
    );
    assert!(stopped.is_err());
    assert_eq!(sim.time(), 3.0);
    run_sampled(&mut sim, 5.0, &Sampling::Interval { interval: 1.0 }, |_| {
        Ok(())
    })
    .unwrap();
    assert_eq!(sim.time(), 5.0);
}

#[test]
fn bad_sampling_is_named() {
    let bad = [
        (
            Sampling::Strobe {
                every: 0,
                phases: vec![0.0],
            },
            "every",
        ),
        (
            Sampling::Strobe {
                every: 1,
                phases: vec![],
            },
            "phases",
        ),
        (
            Sampling::Strobe {
                every: 1,
                phases: vec![0.5, 1.0],
            },
            "phases[1]",
        ),
        (
            Sampling::Strobe {
                every: 1,
                phases: vec![-0.1],
            },
            "phases[0]",
        ),
        (
            Sampling::Strobe {
                every: 1,
                phases: vec![0.5, 0.2],
            },
            "phases[1]",
        ),
        (Sampling::Interval { interval: 0.0 }, "interval"),
        (Sampling::Interval { interval: f64::NAN }, "interval"),
        (Sampling::Events { events: 0 }, "events"),
    ];
    for (sampling, field) in bad {
        let err = sampling.validate().unwrap_err().to_string();
        assert!(err.contains(field), "{err}");
    }
    let mut gas = Simulation::new(elastic_gas(100, 0.2, 1).unwrap()).unwrap();
    let strobe = Sampling::Strobe {
        every: 1,
        phases: vec![0.0],
    };
    let err = run_sampled(&mut gas, 1.0, &strobe, |_| Ok(())).unwrap_err();
    assert!(err.to_string().contains("plate"), "{err}");
    let err = run_sampled(
        &mut gas,
        f64::INFINITY,
        &Sampling::Events { events: 5 },
        |_| Ok(()),
    );
    assert!(err.unwrap_err().to_string().contains("until"));
    assert_eq!(gas.time(), 0.0, "nothing ran");
}

/// Records hold touching, approaching pairs, one per collision in the window; in an
/// equilibrium gas at T = 1 the normal relative speed of colliding pairs has ⟨g_n²⟩ = 4T/m
/// (relative velocities of variance 2T/m per component, weighted by g_n at collision).
#[test]
fn the_collision_record_holds_every_collision_of_its_window_as_it_was_before() {
    let mut sim = Simulation::new(elastic_gas(2000, 0.1, 2).unwrap()).unwrap();
    sim.advance(5.0, u64::MAX).unwrap();
    let before = sim.counters().pair_collisions;
    sim.record_collisions(5.0, 25.0, 1 << 20).unwrap();
    sim.advance(30.0, u64::MAX).unwrap();
    let (records, dropped) = sim.take_collision_records();
    assert_eq!(dropped, 0);
    assert!(records.len() > 20_000);
    assert!(records.iter().all(|r| r.time >= 5.0 && r.time <= 25.0));
    assert!(records.windows(2).all(|w| w[0].time <= w[1].time));
    let mut gn2 = 0.0;
    for r in &records {
        let dr = r.first_position - r.second_position;
        assert!(
            (dr.length() - 1.0).abs() < 1e-9,
            "not touching: {}",
            dr.length()
        );
        let gn = (r.first_velocity - r.second_velocity).dot(dr / dr.length());
        assert!(gn < 0.0, "not approaching");
        gn2 += gn * gn;
    }
    let m = records.len() as f64;
    let mean = gn2 / m;
    // g_n² is exponential with mean 4 under this weighting: standard error 4/√m.
    assert!((mean - 4.0).abs() < 4.0 * 4.0 / m.sqrt(), "⟨g_n²⟩ = {mean}");
    // Every collision of the window, none outside it.
    let mut again = Simulation::new(elastic_gas(2000, 0.1, 2).unwrap()).unwrap();
    again.advance(25.0, u64::MAX).unwrap();
    let in_window = again.counters().pair_collisions - before;
    assert_eq!(records.len() as u64, in_window);
    let (none, _) = sim.take_collision_records();
    assert!(none.is_empty());
    // A full record keeps its first `limit` and counts the rest.
    sim.record_collisions(30.0, 31.0, 10).unwrap();
    sim.advance(31.0, u64::MAX).unwrap();
    let (kept, dropped) = sim.take_collision_records();
    assert_eq!(kept.len(), 10);
    assert!(dropped > 0);
    assert!(sim
        .record_collisions(2.0, 1.0, 10)
        .unwrap_err()
        .to_string()
        .contains("to"));
    assert!(sim
        .record_collisions(0.0, 1.0, 0)
        .unwrap_err()
        .to_string()
        .contains("limit"));
}

/// Newton's third law, in total: what the grains gained is what the boundaries and gravity
/// gave, P(t) − P(0) = −M g t ẑ − Σ (momentum delivered to the boundaries), to rounding.
/// Checked in a walled box on a shaking plate with shaking walls and in a cylinder.
#[test]
fn the_momentum_delivered_to_the_boundaries_balances_the_grains_and_gravity() {
    for container in [
        granular_core::presets::LayerContainer::Box {
            x: Side::Walls,
            y: Side::Walls,
        },
        granular_core::presets::LayerContainer::Cylinder { diameter: 12.0 },
    ] {
        let mut sim = small_layer(|p| {
            p.container = container;
            p.gamma = 4.0;
        });
        let mass: f64 = (0..sim.n()).map(|i| sim.mass(i)).sum();
        let p0 = sim.momentum();
        let cycles = 6.0;
        sim.advance(sim.time_after_cycles(cycles).unwrap(), u64::MAX)
            .unwrap();
        let b = sim.boundary_momentum();
        let delivered = b.plate
            + b.lid
            + b.walls[0][0]
            + b.walls[0][1]
            + b.walls[1][0]
            + b.walls[1][1]
            + b.cylinder;
        let gravity = DVec3::new(0.0, 0.0, -mass * sim.time());
        let residual = sim.momentum() - p0 - gravity + delivered;
        let scale = mass * sim.time();
        println!(
            "{container:?}: plate {:?}, residual {residual:?} of {scale}",
            b.plate
        );
        assert!(residual.length() <= 1e-10 * scale, "residual {residual}");
        // Over whole cycles the container carries the weight: the mean force the grains
        // press on it with is M g downwards, up to the layer's momentum at the two ends.
        let mean_force = -delivered.z / sim.time();
        let bound = (sim.momentum() - p0).length() / sim.time() + 1e-9 * mass;
        assert!(
            (mean_force - mass).abs() <= bound,
            "{mean_force} against {mass}"
        );
        assert!(b.plate.z < 0.0, "the plate is pressed down");
    }
}

/// Collisions per grain per unit time by height in an elastic gas at φ = 0.1: the same in
/// every slab (to the counting error) as the whole gas's rate, which is Enskog's
/// 4nσ²g(σ)√(πT/m) with the Carnahan–Starling g(σ) (accurate to about 1% at this density);
/// each collision counted once for each grain.
#[test]
fn collision_rates_by_height_are_enskogs_in_a_uniform_gas() {
    use granular_core::observables::{periodic_axes, CollisionRates, Frame, SlabFields, SlabSpec};
    use granular_core::presets::enskog_collision_frequency;
    use granular_core::Snapshot;
    let n = 2000;
    let mut sim = Simulation::new(elastic_gas(n, 0.1, 3).unwrap()).unwrap();
    sim.advance(5.0, u64::MAX).unwrap();
    let side = sim.scene().container.size[2];
    let spec = SlabSpec::heights(0.0, side, side / 5.0);
    let mut fields = SlabFields::new(spec).unwrap();
    let periodic = periodic_axes(&sim.scene().container);
    let (start, duration) = (sim.time(), 20.0);
    sim.record_collisions(start, start + duration, 1 << 22)
        .unwrap();
    let before = sim.counters().pair_collisions;
    run_sampled(
        &mut sim,
        start + duration,
        &Sampling::Interval { interval: 0.25 },
        |step| {
            if let Step::Sample(s) = step {
                let snapshot = Snapshot::of(s);
                fields.add(&Frame::of(&snapshot, periodic))?;
            }
            Ok(())
        },
    )
    .unwrap();
    let (records, dropped) = sim.take_collision_records();
    assert_eq!(dropped, 0);
    let collisions = sim.counters().pair_collisions - before;
    assert_eq!(records.len() as u64, collisions);
    let mut rates = CollisionRates::new(spec).unwrap();
    rates.add(&records, Some(side)).unwrap();
    assert_eq!(rates.counts()[0].iter().sum::<u64>(), 2 * collisions);
    let whole = 2.0 * collisions as f64 / n as f64 / duration;
    let enskog = enskog_collision_frequency(0.1, 1.0);
    println!("collision rate {whole:.4} per grain per unit time, Enskog {enskog:.4}");
    assert!(
        (whole / enskog - 1.0).abs() < 0.02,
        "{whole} against {enskog}"
    );
    for (k, rate) in rates.per_grain_per_cycle(&fields, duration).unwrap()[0]
        .iter()
        .enumerate()
    {
        // Poisson error of the slab's count, and that of its mean occupancy.
        let count = rates.counts()[0][k] as f64;
        let error = whole * (1.0 / count + 1.0 / (n as f64 / 5.0 * 80.0)).sqrt();
        assert!(
            (rate - whole).abs() < 4.0 * error,
            "slab {k}: {rate} against {whole}"
        );
    }
    // A spec binned otherwise is refused.
    let other = SlabFields::new(SlabSpec::heights(0.0, side, side / 4.0)).unwrap();
    assert!(rates.per_grain_per_cycle(&other, duration).is_err());
}
