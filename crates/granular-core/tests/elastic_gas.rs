//! Elastic hard spheres in equilibrium against exact and near-exact theory.
//!
//! In equilibrium, positions and velocities are uncorrelated, so the collision frequency per
//! grain is exactly ω = 4 n σ² g(σ) √(πT/m) and the pressure exactly P/(nT) = 1 + 4φ g(σ)
//! (Enskog's expressions with the true contact value g(σ)). For g(σ) we take the equation of
//! state of Kolafa, Labík and Malijevský (2004), fitted to the most precise simulations and
//! good to about 1e-4 in the fluid; Carnahan–Starling's is checked too, with its own known
//! error at that φ (it lies 0.26% low at φ = 0.3). Each run is N = 4000 grains, 20 collisions
//! per grain of equilibration, then 12 blocks of 40 collisions per grain (about 10⁶
//! collisions): the tolerance is 3 standard errors over blocks plus the equation of state's
//! error.

mod common;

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
    println!("neighbour skin {} (0: cells)", sim.neighbour_skin());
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

/// Compressibility factor of Carnahan and Starling.
fn carnahan_starling(phi: f64) -> f64 {
    (1.0 + phi + phi * phi - phi.powi(3)) / (1.0 - phi).powi(3)
}

/// Compressibility factor of Kolafa, Labík and Malijevský.
fn kolafa_labik_malijevsky(phi: f64) -> f64 {
    (1.0 + phi + phi * phi - 2.0 / 3.0 * phi.powi(3) * (1.0 + phi)) / (1.0 - phi).powi(3)
}

fn check_against_theory(phi: f64) {
    let n = 4000;
    let density = 6.0 * phi / PI;
    // Enskog's collision rate for a compressibility factor z: g(σ) = (z − 1)/(4φ).
    let enskog_rate = |z: f64| 4.0 * density * (z - 1.0) / (4.0 * phi) * PI.sqrt();
    let (z_klm, z_cs) = (kolafa_labik_malijevsky(phi), carnahan_starling(phi));
    let rate = enskog_rate(z_klm);
    let m = measure(n, phi, 7, 20.0 / rate, 40.0 / rate, 12);
    let eos_error = 1e-4;
    let (rate_dev, z_dev) = ((m.rate.0 - rate) / rate, (m.pressure.0 - z_klm) / z_klm);
    let rate_cs = enskog_rate(z_cs);
    // Carnahan–Starling's own error, on Z and on the contact value g(σ) ∝ Z − 1.
    let cs_error = (z_klm - z_cs).abs() / z_cs + eos_error;
    let cs_contact_error = (z_klm - z_cs).abs() / (z_cs - 1.0) + eos_error;
    println!(
        "phi {phi}: rate {:.4} ± {:.4} (Enskog–KLM {rate:.4}: {rate_dev:+.2e}; Enskog–CS {rate_cs:.4}: {:+.2e}), \
         Z {:.4} ± {:.4} (KLM {z_klm:.4}: {z_dev:+.2e}; CS {z_cs:.4}: {:+.2e}), {:.0} collisions per grain",
        m.rate.0,
        m.rate.1,
        (m.rate.0 - rate_cs) / rate_cs,
        m.pressure.0,
        m.pressure.1,
        (m.pressure.0 - z_cs) / z_cs,
        m.collisions_per_grain
    );
    assert!(m.collisions_per_grain > 100.0);
    assert!(
        rate_dev.abs() < 3.0 * m.rate.1 / rate + eos_error,
        "collision rate off: {rate_dev:+.3e}"
    );
    assert!(
        z_dev.abs() < 3.0 * m.pressure.1 / z_klm + eos_error,
        "pressure off: {z_dev:+.3e}"
    );
    let rate_dev_cs = (m.rate.0 - rate_cs) / rate_cs;
    assert!(
        rate_dev_cs.abs() < 3.0 * m.rate.1 / rate_cs + cs_contact_error,
        "against CS: {rate_dev_cs:+.3e}"
    );
    let z_dev_cs = (m.pressure.0 - z_cs) / z_cs;
    assert!(
        z_dev_cs.abs() < 3.0 * m.pressure.1 / z_cs + cs_error,
        "against CS: {z_dev_cs:+.3e}"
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

/// At φ = 0.45 the engine runs on neighbour lists by default.
#[test]
fn collision_rate_and_pressure_match_enskog_carnahan_starling_at_phi_0_45() {
    check_against_theory(0.45);
}

#[test]
fn energy_and_momentum_are_conserved_over_hundreds_of_collisions_per_grain() {
    for phi in [0.1, 0.3, 0.45] {
        let mut sim = Simulation::new(presets::elastic_gas(2000, phi, 3).unwrap()).unwrap();
        common::assert_elastic_run_conserves(&mut sim, 150.0, &format!("phi {phi}"));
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
