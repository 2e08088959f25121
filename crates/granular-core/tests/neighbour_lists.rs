//! Neighbour lists against cells. The two find the same collisions by different arithmetic
//! (a crossing and a list rebuild each bring a grain's stored position up to date, at
//! different moments), so trajectories agree to round-off at first and then part as round-off
//! grows in a chaotic gas: the first collisions must be the same pairs at the same times, and
//! the physics afterwards must hold on its own (the equation of state in `elastic_gas.rs`,
//! conservation here).

mod common;

use common::with_skin;
use granular_core::presets::{elastic_gas, heated_gas};
use granular_core::{Error, Scene, Simulation};

/// The first `count` pair collisions: grain ids and times.
fn first_collisions(scene: Scene, count: usize) -> (Vec<(u32, u32, f64)>, Simulation) {
    let mut sim = Simulation::new(scene).unwrap();
    sim.record_collisions(0.0, f64::INFINITY, count).unwrap();
    while (sim.counters().pair_collisions as usize) < count {
        sim.advance(f64::INFINITY, 10_000).unwrap();
    }
    let (records, _) = sim.take_collision_records();
    let pairs = records
        .iter()
        .map(|r| (r.first.min(r.second), r.first.max(r.second), r.time))
        .collect();
    (pairs, sim)
}

#[test]
fn lists_and_cells_find_the_same_first_collisions() {
    // Half a collision per grain, in a dense elastic gas and a heated one (kicks change
    // velocities between collisions).
    for scene in [
        elastic_gas(2000, 0.45, 5).unwrap(),
        heated_gas(2000, 0.4, 0.5, 6).unwrap(),
    ] {
        let (cells, c) = first_collisions(with_skin(scene.clone(), 0.0), 1000);
        for skin in [0.1, 0.25, 0.5] {
            let (lists, l) = first_collisions(with_skin(scene.clone(), skin), 1000);
            assert_eq!(c.neighbour_skin(), 0.0);
            assert!(l.neighbour_skin() > 0.0 && l.counters().list_rebuilds > 0);
            assert_eq!(l.counters().cell_crossings, 0);
            for (k, (a, b)) in cells.iter().zip(&lists).enumerate() {
                assert_eq!((a.0, a.1), (b.0, b.1), "collision {k} at skin {skin}");
                assert!((a.2 - b.2).abs() <= 1e-9 * a.2.max(1.0), "{a:?} {b:?}");
            }
        }
    }
}

/// Energy and momentum conserved to round-off over a hundred collisions per grain, no grain
/// ever inside another and every grain reported inside the box, at skins from 0.05 to 0.6
/// and densities up to φ = 0.55.
#[test]
fn a_dense_gas_on_lists_conserves_energy_and_momentum_and_never_overlaps() {
    for (phi, skin) in [(0.35, 0.05), (0.45, 0.25), (0.55, 0.6)] {
        let mut sim = Simulation::new(with_skin(elastic_gas(2000, phi, 3).unwrap(), skin)).unwrap();
        common::assert_elastic_run_conserves(&mut sim, 100.0, &format!("phi {phi}, skin {skin}"));
        assert!(sim.counters().list_rebuilds > 0);
        for i in 0..sim.n() {
            let x = sim.position(i);
            assert!(x
                .to_array()
                .iter()
                .zip(sim.scene().container.size)
                .all(|(&x, l)| (0.0..l).contains(&x)));
        }
    }
}

#[test]
fn the_default_uses_lists_in_dense_periodic_gases_and_cells_elsewhere() {
    let dense = Simulation::new(elastic_gas(500, 0.45, 1).unwrap()).unwrap();
    assert_eq!(dense.neighbour_skin(), 0.3);
    let fluid = Simulation::new(elastic_gas(500, 0.3, 1).unwrap()).unwrap();
    assert_eq!(fluid.neighbour_skin(), 0.0);
    let dilute = Simulation::new(heated_gas(500, 0.0429, 0.5, 1).unwrap()).unwrap();
    assert_eq!(dilute.neighbour_skin(), 0.0);
    // Asked for, the lists are used where they fit at any density.
    let asked = Simulation::new(with_skin(elastic_gas(500, 0.3, 1).unwrap(), 0.2)).unwrap();
    assert_eq!(asked.neighbour_skin(), 0.2);
}

#[test]
fn a_checkpoint_of_a_gas_on_lists_goes_on_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("granular-lists-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gas.ckpt");
    let mut a = Simulation::new(elastic_gas(1000, 0.45, 9).unwrap()).unwrap();
    a.advance(f64::INFINITY, 30_000).unwrap();
    a.save(&path).unwrap();
    let mut b = Simulation::load(&path).unwrap();
    a.advance(f64::INFINITY, 30_000).unwrap();
    b.advance(f64::INFINITY, 30_000).unwrap();
    assert_eq!(a.counters(), b.counters());
    for i in 0..a.n() {
        assert_eq!(a.position(i), b.position(i));
        assert_eq!(a.velocity(i), b.velocity(i));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn refused(scene: Scene) -> String {
    match Simulation::new(scene) {
        Err(Error::InvalidParameter { field, value, .. }) => {
            assert_eq!(field, "numerics.neighbour_skin");
            value
        }
        other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn neighbour_lists_refuse_scenes_they_do_not_fit() {
    let gas = elastic_gas(500, 0.45, 1).unwrap();
    assert_eq!(refused(with_skin(gas.clone(), 1.5)), "1.5");
    assert_eq!(refused(with_skin(gas.clone(), -0.1)), "-0.1");
    assert_eq!(refused(with_skin(gas.clone(), f64::NAN)), "NaN");
    // 500 grains at φ = 0.45 make a box of 8.35σ: three cells of 1 + 2·1 do not fit.
    assert_eq!(refused(with_skin(gas, 1.0)), "1");
    let layer = granular_core::presets::vibrated_layer(&Default::default()).unwrap();
    assert_eq!(refused(with_skin(layer.clone(), 0.2)), "0.2");
    // A layer is left to its cells by default.
    assert_eq!(Simulation::new(layer).unwrap().neighbour_skin(), 0.0);
}

/// Runs 2·10⁴ events recording the collisions, asserts that each was at its pair's contact
/// distance, and returns the species of each pair.
fn species_met_at_contact(sim: &mut Simulation, label: &str) -> Vec<(u32, u32)> {
    sim.record_collisions(0.0, f64::INFINITY, 4000).unwrap();
    sim.advance(f64::INFINITY, 20_000).unwrap();
    let (records, _) = sim.take_collision_records();
    records
        .iter()
        .map(|r| {
            let (a, b) = (r.first as usize, r.second as usize);
            let contact = sim.radius(a) + sim.radius(b);
            let d = r.first_position.distance(r.second_position);
            assert!(
                (d - contact).abs() <= 1e-9,
                "{label}: grains {a} and {b} collide {d} apart, in contact at {contact}"
            );
            (sim.species_of(a), sim.species_of(b))
        })
        .collect()
}

/// Grains of two sizes in one grid (ratio 1.4, so one size class) read each partner's radius
/// by its species: every collision recorded is at the pair's contact distance, on cells and
/// on lists, and an elastic run keeps energy and momentum and never overlaps.
#[test]
fn two_sizes_in_one_grid_collide_at_their_contact_distance() {
    use granular_core::packing::{dense_scene, PackingRequest, Region, SceneOptions};
    use granular_core::Species;
    let species = [1.0, 1.4].map(|d: f64| Species {
        diameter: d,
        mass: d.powi(3),
        inertia_factor: 0.4,
    });
    let request = PackingRequest {
        n: 2000,
        species: species.to_vec(),
        composition: vec![0.5, 0.5],
        packing_fraction: 0.45,
        region: Region::periodic_cube(),
        seed: 3,
    };
    let gas = dense_scene(&request, &SceneOptions::default()).unwrap();
    for skin in [0.0, 0.25] {
        let mut sim = Simulation::new(with_skin(gas.clone(), skin)).unwrap();
        assert_eq!(sim.neighbour_skin() > 0.0, skin > 0.0);
        let met = species_met_at_contact(&mut sim, &format!("skin {skin}"));
        assert!(met.len() > 2000, "{} collisions", met.len());
        let mut sizes_met = [false; 3];
        for (a, b) in met {
            sizes_met[(a + b) as usize] = true;
        }
        assert_eq!(
            sizes_met, [true; 3],
            "small–small, small–large and large–large"
        );
        common::assert_elastic_run_conserves(&mut sim, 20.0, &format!("two sizes, skin {skin}"));
    }
    // With grains of 3σ besides, which get a grid of their own: each grid's tests take the
    // radii of its grains, by species in the grid of two sizes and one in the other.
    let large = Species {
        diameter: 3.0,
        mass: 27.0,
        inertia_factor: 0.4,
    };
    let three = PackingRequest {
        species: vec![species[0], species[1], large],
        composition: vec![0.5, 0.49, 0.01],
        ..request
    };
    let mut sim = Simulation::new(dense_scene(&three, &SceneOptions::default()).unwrap()).unwrap();
    let met = species_met_at_contact(&mut sim, "three sizes");
    let large_met = met.iter().filter(|&&(a, b)| a == 2 || b == 2).count();
    assert!(large_met > 100, "{large_met} collisions of a large grain");
    common::assert_elastic_run_conserves(&mut sim, 20.0, "three sizes");
}
