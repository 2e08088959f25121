//! Elastic hard spheres in equilibrium against exact and near-exact theory.
//!
//! In equilibrium, positions and velocities are uncorrelated, so the collision frequency per
//! grain is exactly ω = 4 n σ² g(σ) √(πT/m) and the pressure exactly P/(nT) = 1 + 4φ g(σ)
//! (Enskog's expressions with the true contact value g(σ)). The Carnahan–Starling contact
//! value g(σ) = (1 − φ/2)/(1 − φ)³ is within 0.3% of the true one up to φ = 0.3 (its
//! compressibility factor is within ~0.1% of simulations there), so the tolerance below is
//! 3 standard errors of the run plus that model error.

use granular_core::{presets, Simulation};
use std::f64::consts::PI;

struct Measured {
    rate: (f64, f64),
    pressure: (f64, f64),
    collisions_per_grain: f64,
}

/// Runs `blocks` blocks of `block_time` after `warmup` and returns the collision rate per grain
/// and the compressibility factor with their standard errors over blocks.
fn measure(n: usize, phi: f64, seed: u64, warmup: f64, block_time: f64, blocks: usize) -> Measured {
    let mut sim = Simulation::new(presets::elastic_gas(n, phi, seed).unwrap()).unwrap();
    sim.advance(warmup, u64::MAX).unwrap();
    let volume = sim.scene().container.size.iter().product::<f64>();
    // Zero total momentum: 3(N − 1)/2 T = kinetic energy.
    let temperature = 2.0 * sim.kinetic_energy().0 / (3.0 * (n as f64 - 1.0));
    let (mut rates, mut zs) = (Vec::new(), Vec::new());
    let start = sim.counters().pair_collisions;
    for _ in 0..blocks {
        let (c0, w0, t0) = (
            sim.counters().pair_collisions,
            sim.pair_virial(),
            sim.time(),
        );
        sim.advance(t0 + block_time, u64::MAX).unwrap();
        let dt = sim.time() - t0;
        let collisions = (sim.counters().pair_collisions - c0) as f64;
        rates.push(2.0 * collisions / (n as f64 * dt));
        let pressure = (n as f64 * temperature + (sim.pair_virial() - w0) / (3.0 * dt)) / volume;
        zs.push(pressure * volume / (n as f64 * temperature));
    }
    let stats = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() as f64 - 1.0);
        (m, (var / x.len() as f64).sqrt())
    };
    Measured {
        rate: stats(&rates),
        pressure: stats(&zs),
        collisions_per_grain: 2.0 * (sim.counters().pair_collisions - start) as f64 / n as f64,
    }
    .normalised(temperature)
}

impl Measured {
    /// Rates in units where T = 1.
    fn normalised(mut self, temperature: f64) -> Measured {
        self.rate.0 /= temperature.sqrt();
        self.rate.1 /= temperature.sqrt();
        self
    }
}

fn carnahan_starling_contact(phi: f64) -> f64 {
    (1.0 - 0.5 * phi) / (1.0 - phi).powi(3)
}

fn check_against_theory(phi: f64) {
    let n = 4000;
    let g = carnahan_starling_contact(phi);
    let density = 6.0 * phi / PI;
    let rate = 4.0 * density * g * PI.sqrt();
    // 12 blocks of about 40 collisions per grain each, after 20 per grain of equilibration.
    let m = measure(n, phi, 7, 20.0 / rate, 40.0 / rate, 12);
    let z = 1.0 + 4.0 * phi * g;
    let model = 0.003;
    let rate_dev = (m.rate.0 - rate) / rate;
    let z_dev = (m.pressure.0 - z) / z;
    println!(
        "phi {phi}: rate {:.4} ± {:.4} (Enskog–CS {rate:.4}, {rate_dev:+.2e}), Z {:.4} ± {:.4} (CS {z:.4}, {z_dev:+.2e}), {:.0} collisions per grain",
        m.rate.0, m.rate.1, m.pressure.0, m.pressure.1, m.collisions_per_grain
    );
    assert!(m.collisions_per_grain > 100.0);
    assert!(
        rate_dev.abs() < 3.0 * m.rate.1 / rate + model,
        "collision rate off: {rate_dev:+.3e}"
    );
    assert!(
        z_dev.abs() < 3.0 * m.pressure.1 / z + model,
        "pressure off: {z_dev:+.3e}"
    );
}

#[test]
fn collision_rate_and_pressure_match_enskog_carnahan_starling_at_phi_0_1() {
    check_against_theory(0.1);
}

#[test]
fn collision_rate_and_pressure_match_enskog_carnahan_starling_at_phi_0_3() {
    check_against_theory(0.3);
}

#[test]
fn energy_and_momentum_are_conserved_over_hundreds_of_collisions_per_grain() {
    for phi in [0.1, 0.3, 0.45] {
        let n = 2000;
        let mut sim = Simulation::new(presets::elastic_gas(n, phi, 3).unwrap()).unwrap();
        let e0 = sim.kinetic_energy().0;
        let mut t = 0.0;
        while 2.0 * sim.counters().pair_collisions as f64 / (n as f64) < 150.0 {
            t += 1.0;
            sim.advance(t, u64::MAX).unwrap();
        }
        let drift = (sim.kinetic_energy().0 - e0).abs() / e0;
        let p = sim.momentum().length();
        let overlap = sim.largest_overlap().0;
        println!(
            "phi {phi}: drift {drift:.2e}, |p| {p:.2e}, overlap {overlap:.2e}, {:?}",
            sim.diagnostics()
        );
        assert!(drift <= 1e-10, "energy drift {drift:e}");
        assert!(p <= 1e-9 * (n as f64), "momentum {p:e}");
        assert!(overlap < 1e-9 && sim.diagnostics().largest_pair_overlap < 1e-9);
    }
}

#[test]
fn same_scene_and_seed_give_the_same_trajectory_bit_for_bit_however_the_run_is_split() {
    let scene = presets::elastic_gas(1000, 0.3, 11).unwrap();
    let mut a = Simulation::new(scene.clone()).unwrap();
    let mut b = Simulation::new(scene).unwrap();
    a.advance(6.0, u64::MAX).unwrap();
    for k in 1..=12 {
        b.advance(0.5 * k as f64, u64::MAX).unwrap();
        let _ = b.largest_overlap();
    }
    assert_eq!(a.counters(), b.counters());
    for i in 0..a.n() {
        assert_eq!(a.position(i), b.position(i));
        assert_eq!(a.velocity(i), b.velocity(i));
    }
}
