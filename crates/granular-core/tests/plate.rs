//! The plate: exact bounce periods on a still plate, no grain below a moving one.

mod common;

use granular_core::Simulation;

#[test]
fn an_elastic_grain_on_a_still_plate_bounces_with_the_exact_period() {
    let h = 2.0;
    let mut scene = common::layer(6.0, 6.0, 1.0, 0.0, 0.3, 1.0);
    scene.grain_wall.friction = 0.0;
    scene.grain_grain.friction = 0.0;
    let scene = scene
        .with_grains(vec![[3.0, 3.0, 0.5 + h]], Some(vec![[0.0; 3]]))
        .unwrap();
    let mut sim = Simulation::new(scene).unwrap();
    let fall = (2.0 * h).sqrt();
    let mut bounces = Vec::new();
    // 600 bounces take 2400 time units: the clock is re-origined twice on the way.
    while bounces.len() < 600 {
        let before = sim.counters().plate_collisions;
        sim.advance(f64::INFINITY, 1).unwrap();
        if sim.counters().plate_collisions > before {
            bounces.push(sim.time());
        }
    }
    for (k, t) in bounces.iter().enumerate() {
        let expected = fall * (2 * k + 1) as f64;
        assert!(
            (t - expected).abs() < 1e-12 * expected.max(1.0) * 10.0,
            "bounce {k} at {t}, expected {expected}"
        );
    }
    // Back at the top with the starting height, half a period after a bounce.
    let last = *bounces.last().unwrap();
    sim.advance(last + fall, u64::MAX).unwrap();
    assert!(
        (sim.position(0).z - (0.5 + h)).abs() < 1e-10,
        "apex {}",
        sim.position(0).z
    );
    assert!(sim.velocity(0).z.abs() < 1e-10);
}

#[test]
fn no_grain_is_ever_below_a_shaken_plate_or_overlapping_another() {
    for (gamma, f_star) in [(3.0, 0.3), (6.0, 0.5)] {
        let mut sim = Simulation::new(common::layer(30.0, 6.0, 4.0, gamma, f_star, 0.7)).unwrap();
        let duration = 10.0 * sim.drive().unwrap().period();
        let (pair, plate) = common::run_checked(&mut sim, duration, 400);
        println!(
            "Γ {gamma}: overlap {pair:.2e}, below plate {plate:.2e}, {:?}",
            sim.counters()
        );
        assert!(pair < 1e-9, "pair overlap {pair:e}");
        assert!(plate < 1e-9, "below the plate by {plate:e}");
        assert!(sim.counters().plate_collisions > 1000);
    }
}
