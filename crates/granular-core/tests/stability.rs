//! The hard cases of the stability suite (DESIGN.md §4, numbers 1, 2, 3, 4, 6): each finishes
//! in bounded events and time, with no overlap beyond 1e-9σ and no grain lost.
//!
//! Resting grains are the hard part: e(vn) → 1 does not end a Zeno sequence (speeds shrink
//! like k^(-4/3), whose bounce times sum to a finite time), so a grain on the plate is lifted
//! off at the rest speed ½(g + Aω²)t_c, and collisions within t_c of a previous one are
//! elastic. A resting grain then costs about 1/t_c events per unit time: the bound below.

mod common;

use granular_core::{
    presets, Collapse, Container, Drive, Material, Scene, Side, Simulation, Species, Vertical,
};

const CONTACT_TIME: f64 = 1e-3;

/// Events per grain and unit time allowed for a layer at rest: a few contacts per t_c.
fn resting_event_bound(sim: &Simulation, duration: f64) -> u64 {
    (20.0 * sim.n() as f64 * duration / CONTACT_TIME) as u64
}

fn resting_layer(gamma: f64) -> Simulation {
    let mut scene = common::layer(6.0, 6.0, 2.0, gamma, 0.3, 0.7);
    scene.collapse.contact_time = CONTACT_TIME;
    Simulation::new(scene).unwrap()
}

#[test]
fn case_1_a_layer_on_a_still_plate_comes_to_rest_in_bounded_events() {
    let mut sim = resting_layer(0.0);
    let duration = 40.0;
    let (pair, plate) = common::run_checked(&mut sim, duration, 80);
    let events = sim.counters().events;
    let (kinetic, _) = sim.kinetic_energy();
    println!(
        "Γ = 0: {events} events, kinetic energy {kinetic:.2e}, overlap {pair:.1e}/{plate:.1e}"
    );
    assert!(events < resting_event_bound(&sim, duration));
    assert!(pair < 1e-9 && plate < 1e-9);
    // At rest: what is left is the resting-contact jitter, speeds of order g·t_c.
    // Collapse protection leaves the grains rattling in their cages with collisions about t_c
    // apart: a few 1e-5 mgσ per grain at t_c = 1e-3, against 0.02 mgσ at the start.
    assert!(
        kinetic / (sim.n() as f64) < 1e-3,
        "still moving: {kinetic:e}"
    );
}

#[test]
fn case_1_a_layer_below_gamma_1_never_lifts_off() {
    let mut sim = resting_layer(0.8);
    let layer = sim.n();
    assert!(layer > 50);
    let drive = sim.drive().unwrap();
    // Let it settle, then watch the lowest grain ride the plate for ten cycles.
    sim.advance(5.0 * drive.period(), u64::MAX).unwrap();
    let t0 = sim.time();
    let mut highest_gap = 0.0f64;
    for k in 1..=200 {
        sim.advance(t0 + 10.0 * drive.period() * k as f64 / 200.0, u64::MAX)
            .unwrap();
        let snap = granular_core::Snapshot::of(&sim);
        let lowest = (0..sim.n())
            .map(|i| snap.positions[3 * i + 2] - 0.5 * snap.diameters[i])
            .fold(f64::INFINITY, f64::min);
        highest_gap = highest_gap.max(lowest - snap.plate_height);
        assert!(sim.largest_overlap().0 < 1e-9 && sim.largest_plate_overlap() < 1e-9);
    }
    println!(
        "Γ = 0.8: largest gap under the layer {highest_gap:.2e}, {:?}",
        sim.counters()
    );
    assert!(
        highest_gap < 1e-3,
        "the layer left the plate by {highest_gap}"
    );
    assert!(sim.counters().events < resting_event_bound(&sim, sim.time()));
}

/// One grain dropped from height 1 with e0 = 0.1 on a plate with Γ = `gamma`.
fn dropped_ball(gamma: f64) -> Simulation {
    let mut scene = common::layer(6.0, 6.0, 1.0, gamma, 0.3, 0.1);
    scene.collapse.contact_time = CONTACT_TIME;
    let scene = scene.with_grains(vec![[3.0, 3.0, 1.5]], None).unwrap();
    Simulation::new(scene).unwrap()
}

#[test]
fn case_2_a_ball_with_e0_0_1_comes_to_rest_on_a_still_plate_and_stays() {
    let mut sim = dropped_ball(0.0);
    sim.advance(20.0, u64::MAX).unwrap();
    let rest_height = CONTACT_TIME * CONTACT_TIME / 8.0;
    let mut highest = 0.0f64;
    for k in 1..=1000 {
        sim.advance(20.0 + 0.01 * k as f64, u64::MAX).unwrap();
        highest = highest.max(sim.position(0).z - 0.5);
        assert!(sim.position(0).z - 0.5 >= -1e-12);
    }
    println!("still plate: {:?}, highest {highest:.3e}", sim.counters());
    assert!(
        highest <= rest_height * (1.0 + 1e-6),
        "bounces to {highest:e}"
    );
    assert!(sim.counters().resting_lifts > 0);
    assert!(sim.counters().events < (3.0 * sim.time() / CONTACT_TIME) as u64);
}

#[test]
fn case_2_a_ball_at_rest_rides_a_plate_shaken_below_gamma_1() {
    let mut sim = dropped_ball(0.8);
    let drive = sim.drive().unwrap();
    sim.advance(5.0 * drive.period(), u64::MAX).unwrap();
    let t0 = sim.time();
    let (mut gap, mut speed) = (0.0f64, 0.0f64);
    for k in 1..=2000 {
        sim.advance(t0 + 5.0 * drive.period() * k as f64 / 2000.0, u64::MAX)
            .unwrap();
        let (zp, vp) = sim.plate();
        gap = gap.max(sim.position(0).z - 0.5 - zp);
        speed = speed.max((sim.velocity(0).z - vp).abs());
        assert!(sim.position(0).z - 0.5 - zp >= -1e-9);
    }
    // Lifted at ½(g + Aω²)t_c and pulled back by at least (1 − Γ)g.
    let lift = 0.5 * (1.0 + drive.acceleration_bound()) * CONTACT_TIME;
    println!("Γ = 0.8: gap {gap:.2e}, relative speed {speed:.2e} (lift {lift:.2e})");
    assert!(gap <= lift * lift / (2.0 * 0.2) * 1.01, "gap {gap:e}");
    assert!(speed <= 1.01 * lift, "relative speed {speed:e}");
}

#[test]
fn case_3_gamma_just_above_1_and_gamma_90_at_high_frequency() {
    for (gamma, f_star, depth, cycles) in [(1.05, 0.3, 3.0, 6.0), (90.0, 4.0, 2.0, 40.0)] {
        let mut scene = common::layer(10.0, 10.0, depth, gamma, f_star, 0.7);
        scene.collapse.contact_time = CONTACT_TIME;
        let mut sim = Simulation::new(scene).unwrap();
        let duration = cycles * sim.drive().unwrap().period();
        let (pair, plate) = common::run_checked(&mut sim, duration, 100);
        println!(
            "Γ {gamma}: {:?}, overlap {pair:.1e}/{plate:.1e}",
            sim.counters()
        );
        assert!(pair < 1e-9 && plate < 1e-9);
        assert!(sim.counters().events < resting_event_bound(&sim, duration));
    }
}

/// Two unit grains in an elastic periodic box, the second moving at the first with impact
/// parameter b.
fn pair_at_impact_parameter(b: f64) -> Simulation {
    let scene = presets::elastic_gas(2, 0.001, 1).unwrap();
    let l = scene.container.size[0];
    let c = 0.5 * l;
    let scene = scene
        .with_grains(
            vec![[c, c, c], [c - 3.0, c + b, c]],
            Some(vec![[0.0; 3], [1.0, 0.0, 0.0]]),
        )
        .unwrap();
    Simulation::new(scene).unwrap()
}

#[test]
fn case_4_grazing_collisions_happen_exactly_when_the_impact_parameter_is_below_sigma() {
    for eps in [1e-3, 1e-8, 1e-12, 1e-15] {
        let mut sim = pair_at_impact_parameter(1.0 - eps);
        sim.advance(5.0, u64::MAX).unwrap();
        assert_eq!(sim.counters().pair_collisions, 1, "b = 1 − {eps:e}");
        let e = sim.kinetic_energy().0;
        assert!((e - 0.5).abs() < 1e-14, "energy {e}");
        assert!(sim.diagnostics().largest_pair_overlap < 1e-9);
    }
    for eps in [1e-8, 1e-12] {
        let mut sim = pair_at_impact_parameter(1.0 + eps);
        sim.advance(5.0, u64::MAX).unwrap();
        assert_eq!(sim.counters().pair_collisions, 0, "b = 1 + {eps:e}");
    }
}

/// A k × k × k simple cubic stack on a still plate, every grain touching its neighbours, the
/// walls at x = 0 and y = 0 and the plate, with random velocities; the walled box is
/// `width` wide.
fn touching_stack(k: usize, width: f64) -> Simulation {
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    let mut rng = granular_core::rng::Rng::new(5);
    for ix in 0..k {
        for iy in 0..k {
            for iz in 0..k {
                positions.push([0.5 + ix as f64, 0.5 + iy as f64, 0.5 + iz as f64]);
                velocities.push([rng.normal(), rng.normal(), rng.normal()]);
            }
        }
    }
    let scene = Scene {
        container: Container::new(
            [width, width, 2.0 * k as f64],
            Side::Walls,
            Side::Walls,
            Vertical::Plate {
                lid: Some(k as f64 + 2.0),
            },
        ),
        gravity: 1.0,
        drive: Some(Drive::still()),
        species: vec![Species::unit()],
        grain_grain: Material::seed_default(),
        grain_wall: Material::seed_default(),
        pair_materials: Vec::new(),
        wall_materials: Vec::new(),
        collapse: Collapse::with_contact_time(CONTACT_TIME),
        schedule: Vec::new(),
        heating: None,
        numerics: Default::default(),
        seed: 5,
        grains: granular_core::scene::Grains {
            species: vec![0; positions.len()],
            positions,
            velocities,
            angular_velocities: None,
        },
    };
    Simulation::new(scene).unwrap()
}

#[test]
fn case_4_grains_created_exactly_touching_each_other_and_the_walls() {
    let k = 4;
    let width = k as f64 + 0.5;
    let mut sim = touching_stack(k, width);
    for step in 1..=100 {
        sim.advance(0.2 * step as f64, u64::MAX).unwrap();
        assert!(sim.largest_overlap().0 < 1e-9);
        assert!(sim.largest_plate_overlap() < 1e-9);
        for i in 0..sim.n() {
            let p = sim.position(i);
            for a in 0..2 {
                assert!(
                    p[a] >= 0.5 - 1e-9 && p[a] <= width - 0.5 + 1e-9,
                    "grain {i} through a wall: {p}"
                );
            }
            assert!(
                p.z <= k as f64 + 1.5 + 1e-9,
                "grain {i} through the lid: {p}"
            );
        }
    }
    println!("touching stack: {:?}", sim.counters());
    assert!(sim.counters().wall_collisions > 0);
    assert!(sim.counters().events < resting_event_bound(&sim, sim.time()));
}

#[test]
fn regression_a_row_jammed_between_two_walls_stops_with_an_error_instead_of_hanging() {
    // Rows of touching grains exactly as long as the box: the velocity along a row can only
    // bounce between the walls in zero time.
    let mut sim = touching_stack(4, 4.0);
    let err = sim.advance(1.0, u64::MAX).unwrap_err();
    assert!(matches!(err, granular_core::Error::Stalled { .. }), "{err}");
    assert!(err.to_string().contains("jammed"));
}

#[test]
fn regression_a_jam_is_recognised_in_a_run_of_short_calls() {
    // The count of events at one instant used to restart with every call, so a run in chunks
    // shorter than the stall limit went on forever.
    let mut sim = touching_stack(4, 4.0);
    let mut outcome = Ok(granular_core::Progress::EventBudgetUsed);
    for _ in 0..10_000 {
        outcome = sim.advance(1.0, 1000);
        if !matches!(outcome, Ok(granular_core::Progress::EventBudgetUsed)) {
            break;
        }
    }
    assert!(
        matches!(outcome, Err(granular_core::Error::Stalled { .. })),
        "{outcome:?}"
    );
}

#[test]
fn case_6_a_dense_elastic_crystal_near_close_packing() {
    // 4·7³ grains fill the FCC lattice exactly; φ = 0.72 is 97% of close packing.
    let n = 4 * 7 * 7 * 7;
    let mut sim = Simulation::new(presets::elastic_gas(n, 0.72, 2).unwrap()).unwrap();
    let e0 = sim.kinetic_energy().0;
    let mut t = 0.0;
    while (sim.counters().pair_collisions as f64) < 100.0 * n as f64 {
        t += 0.1;
        sim.advance(t, u64::MAX).unwrap();
        assert!(sim.largest_overlap().0 < 1e-9);
    }
    let drift = (sim.kinetic_energy().0 - e0).abs() / e0;
    println!("crystal φ = 0.72: {:?}, drift {drift:.1e}", sim.counters());
    assert!(drift < 1e-10);
}

#[test]
fn case_6_a_random_packing_above_0_6() {
    let n = 2000;
    let scene = presets::random_packing(n, 0.6, 3).unwrap();
    let mut sim = Simulation::new(scene).unwrap();
    let e0 = sim.kinetic_energy().0;
    let mut t = 0.0;
    while (sim.counters().pair_collisions as f64) < 50.0 * n as f64 {
        t += 0.05;
        sim.advance(t, u64::MAX).unwrap();
        assert!(sim.largest_overlap().0 < 1e-9);
    }
    let drift = (sim.kinetic_energy().0 - e0).abs() / e0;
    println!(
        "random packing φ = 0.6: {:?}, drift {drift:.1e}",
        sim.counters()
    );
    assert!(drift < 1e-10);
}

/// Hard case 8: 10⁸ events of an elastic gas at φ = 0.3. Collisions conserve energy and
/// momentum exactly but for rounding, so the drift must stay at the rounding level (a
/// random walk of 10⁸ steps of 10⁻¹⁶ is about 10⁻¹²); nothing may overlap.
#[test]
fn case_8_a_long_elastic_run_keeps_energy_momentum_and_no_overlap() {
    let scene = granular_core::presets::elastic_gas(4000, 0.3, 8).unwrap();
    let mut sim = Simulation::new(scene).unwrap();
    let (e0, _) = sim.kinetic_energy();
    let p_scale = (2.0 * e0 * 4000.0).sqrt();
    let mut largest_overlap = 0.0f64;
    for _ in 0..20 {
        sim.advance(f64::INFINITY, 5_000_000).unwrap();
        largest_overlap = largest_overlap.max(sim.largest_overlap().0);
    }
    let (e, _) = sim.kinetic_energy();
    let c = sim.counters();
    println!(
        "{} events, {} collisions: relative energy drift {:.2e}, |P|/scale {:.2e}, overlap {largest_overlap:.1e}",
        c.events,
        c.pair_collisions,
        (e - e0) / e0,
        sim.momentum().length() / p_scale
    );
    assert_eq!(c.events, 100_000_000);
    assert!(
        ((e - e0) / e0).abs() <= 1e-10,
        "energy drift {}",
        (e - e0) / e0
    );
    assert!(sim.momentum().length() <= 1e-12 * p_scale);
    assert!(largest_overlap <= 1e-10, "overlap {largest_overlap}");
    assert!(sim.diagnostics().largest_pair_overlap <= 1e-10);
}

/// Runs `f` on a thread of its own and fails if it has not finished in `seconds`: a hang
/// fails the test instead of holding the suite.
fn finishes_within<T: Send + 'static>(seconds: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (done, wait) = std::sync::mpsc::channel();
    std::thread::spawn(move || done.send(f()).ok());
    wait.recv_timeout(std::time::Duration::from_secs(seconds))
        .expect("the run did not finish: it hangs")
}

#[test]
fn regression_a_drive_period_longer_than_the_clock_origin_step_does_not_hang() {
    // The clock's origin moves on by whole periods past t = 1024; a period of 10⁴ used to move
    // it by none, again and again, without end.
    let mut scene = presets::vibrated_layer(&presets::VibratedLayer {
        lx: 5.0,
        ly: 5.0,
        depth: 1.0,
        gamma: 0.0,
        f_star: 1e-4,
        ..presets::VibratedLayer::default()
    })
    .unwrap();
    // One ball, which comes to rest on the plate at about 1/t_c events a unit of time.
    scene.grains =
        granular_core::scene::Grains::of_one_species(vec![[2.5, 2.5, 3.0]], vec![[0.0; 3]]);
    scene.collapse.contact_time = CONTACT_TIME;
    let (time, cycles) = finishes_within(60, move || {
        let mut sim = Simulation::new(scene).unwrap();
        sim.advance(1100.0, 50_000_000).unwrap();
        (sim.time(), sim.cycles().unwrap())
    });
    assert_eq!(time, 1100.0);
    assert!((cycles - 0.11).abs() < 1e-12, "{cycles}");
}

#[test]
fn regression_a_grain_grazing_a_cylinder_wall_keeps_the_clock_moving() {
    // One grain created touching the wall and moving along it: the prediction took it at the
    // wall at once, the wall found it not moving out and sent it back, at the same instant,
    // for ever (or until the run was called stuck).
    let mut scene = presets::vibrated_layer(&presets::VibratedLayer {
        container: presets::LayerContainer::Cylinder {
            diameter: 3.7567594477668917,
        },
        depth: 1.0,
        restitution: 0.016527635528529094,
        friction: 0.0,
        ..presets::VibratedLayer::default()
    })
    .unwrap();
    scene.grains = granular_core::scene::Grains::of_one_species(
        vec![[0.9796537265165112, 0.8332853526088644, 3.0]],
        vec![[0.8904865650354701, -0.765771444474742, 0.16389409574477876]],
    );
    scene.collapse.contact_time = CONTACT_TIME;
    let (sim, walls, gap) = finishes_within(60, move || {
        let mut sim = Simulation::new(scene).unwrap();
        sim.advance(2.0, 50_000_000).unwrap();
        let diagnostics = sim.diagnostics();
        let walls = sim.counters().wall_collisions;
        (sim, walls, diagnostics.largest_wall_overlap)
    });
    assert_eq!(sim.time(), 2.0);
    assert!(walls > 0);
    // The wall's resting contact bounds the grazes as the plate's bounds the bounces.
    assert!(
        sim.counters().events < resting_event_bound(&sim, 2.0),
        "{} events",
        sim.counters().events
    );
    assert!(gap < 1e-9, "wall overlap {gap}");
}

#[test]
fn regression_a_run_with_no_event_ever_due_ends_instead_of_panicking() {
    // Two grains at rest in a periodic box: every event is at +∞, and the clock used to be
    // moved on to +∞, leaving it not a number.
    let mut scene = presets::elastic_gas(2, 0.01, 1).unwrap();
    scene.grains.velocities = vec![[0.0; 3]; 2];
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(10.0, u64::MAX).unwrap();
    sim.advance(f64::INFINITY, 10).unwrap();
    assert_eq!(sim.time(), 10.0);
    sim.advance(11.0, u64::MAX).unwrap();
    assert_eq!(sim.time(), 11.0);
}

#[test]
fn regression_a_run_to_a_scheduled_change_after_the_clock_origin_moved_applies_it() {
    // Past t = 1024 the clock counts from a moved origin, and a stop at a change's absolute
    // time could land a rounding error before the change: the change was not applied, the
    // next stop was the same instant, and a run towards N cycles ended early (or a strobe
    // sample spun there for ever).
    let mut scene = presets::vibrated_layer(&presets::VibratedLayer {
        lx: 10.0,
        ly: 6.0,
        depth: 2.0,
        seed: 5,
        ..presets::VibratedLayer::default()
    })
    .unwrap();
    let f0 = scene.drive.unwrap().frequency;
    let cycles = [232u64, 239, 246, 253];
    scene.schedule = cycles
        .iter()
        .map(|&cycle| granular_core::scene::Change {
            cycle,
            phase: 0.5,
            set: granular_core::scene::Setting::Frequency(f0 * (1.0 + 0.1 * (cycle % 3) as f64)),
        })
        .collect();
    let target = 252.99;
    let (reached, changes) = finishes_within(60, move || {
        let mut sim = Simulation::new(scene).unwrap();
        let mut stretches = 0;
        loop {
            let (stop, last) = sim.stop_towards_cycles(target).unwrap();
            sim.advance(stop, u64::MAX).unwrap();
            assert_eq!(sim.time(), stop);
            if last {
                break;
            }
            // The change the stretch ran to is applied: the next one lies beyond it.
            assert!(sim.next_change_time().is_none_or(|next| next > stop));
            stretches += 1;
            assert!(stretches <= cycles.len(), "the stops do not move on");
        }
        (sim.cycles().unwrap(), sim.counters().schedule_changes)
    });
    assert!((reached - target).abs() < 1e-9, "{reached} cycles");
    assert_eq!(changes, 3);
}
