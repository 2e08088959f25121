//! Scenes and checks shared by the integration tests.
#![allow(dead_code)]

use granular_core::presets::{vibrated_layer, VibratedLayer};
use granular_core::{Scene, Simulation};

/// A layer preset with the given size, Γ, f* and restitution (μ = 0.5, β0 = 0.35).
pub fn layer(lx: f64, ly: f64, depth: f64, gamma: f64, f_star: f64, restitution: f64) -> Scene {
    vibrated_layer(&VibratedLayer {
        lx,
        ly,
        depth,
        gamma,
        f_star,
        restitution,
        ..VibratedLayer::default()
    })
    .unwrap()
}

/// Largest pair overlap and largest depth below the plate, checked at `samples` times spread
/// over `duration`; also asserts every grain is still inside the periodic box.
pub fn run_checked(sim: &mut Simulation, duration: f64, samples: usize) -> (f64, f64) {
    let (mut pair, mut plate) = (0.0f64, f64::NEG_INFINITY);
    let t0 = sim.time();
    let size = sim.scene().container.size;
    for k in 1..=samples {
        sim.advance(t0 + duration * k as f64 / samples as f64, u64::MAX)
            .unwrap();
        pair = pair.max(sim.largest_overlap().0);
        plate = plate.max(sim.largest_plate_overlap());
        for i in 0..sim.n() {
            let p = sim.position(i);
            assert!(p.is_finite(), "grain {i} lost: {p}");
            assert!(
                p.x >= 0.0 && p.x < size[0] && p.y >= 0.0 && p.y < size[1],
                "grain {i} left the box: {p}"
            );
        }
    }
    let d = sim.diagnostics();
    (
        pair.max(d.largest_pair_overlap),
        plate.max(d.largest_wall_overlap),
    )
}

/// Runs an elastic gas for `collisions_per_grain` pair collisions per grain and asserts that
/// its kinetic energy and momentum are kept to round-off, that no two grains ever overlapped
/// and that none overlaps now.
pub fn assert_elastic_run_conserves(sim: &mut Simulation, collisions_per_grain: f64, label: &str) {
    let n = sim.n() as f64;
    let e0 = sim.kinetic_energy().0;
    let mut t = sim.time();
    while 2.0 * sim.counters().pair_collisions as f64 / n < collisions_per_grain {
        t += 0.5;
        sim.advance(t, u64::MAX).unwrap();
    }
    let drift = (sim.kinetic_energy().0 - e0).abs() / e0;
    let p = sim.momentum().length();
    let overlap = sim.largest_overlap().0;
    println!(
        "{label}: drift {drift:.2e}, |p| {p:.2e}, overlap {overlap:.2e}, {:?}, {:?}",
        sim.diagnostics(),
        sim.counters()
    );
    assert!(drift <= 1e-10, "{label}: energy drift {drift:e}");
    assert!(p <= 1e-9 * n, "{label}: momentum {p:e}");
    assert!(
        overlap < 1e-9 && sim.diagnostics().largest_pair_overlap < 1e-9,
        "{label}: overlap {overlap:e}, {:?}",
        sim.diagnostics()
    );
}

/// `scene` on neighbour lists of skin `skin` (largest diameters; 0 for cells).
pub fn with_skin(mut scene: Scene, skin: f64) -> Scene {
    scene.numerics.neighbour_skin = Some(skin);
    scene
}
