use granular_core::{presets, Simulation};
fn main() {
    let phi: f64 = std::env::args().nth(1).map_or(0.3, |s| s.parse().unwrap());
    let mut sim = Simulation::new(presets::elastic_gas(32000, phi, 1).unwrap()).unwrap();
    sim.advance(f64::INFINITY, 500_000).unwrap();
    let t = std::time::Instant::now();
    sim.advance(f64::INFINITY, 2_000_000).unwrap();
    let c = sim.counters();
    println!("{:.3e} events/s {:?}", 2e6 / t.elapsed().as_secs_f64(), c);
}
