//! The numerical settings that trade speed against error (DESIGN.md §7): each changes what a
//! run costs and bounds its error, never the physics beyond that bound.

mod common;

use granular_core::presets::elastic_gas;
use granular_core::scene::{Heating, Species};
use granular_core::{Collapse, Material, Scene, Simulation};

fn pairs(scene: Scene, until: f64) -> (Vec<(f64, u32, u32)>, u64) {
    let mut sim = Simulation::new(scene).unwrap();
    sim.record_collisions(0.0, until, 1 << 20).unwrap();
    sim.advance(until, u64::MAX).unwrap();
    let (records, dropped) = sim.take_collision_records();
    assert_eq!(dropped, 0);
    let list = records
        .iter()
        .map(|r| (r.time, r.first.min(r.second), r.first.max(r.second)))
        .collect();
    (list, sim.counters().cell_crossings)
}

/// Wider cells find the same collisions, in the same order, at the same times (up to the
/// round-off of advancing grains at different crossing times), with fewer crossings.
#[test]
fn cell_width_changes_the_cost_not_the_collisions() {
    let gas = elastic_gas(500, 0.3, 4).unwrap();
    let mut wide = gas.clone();
    wide.numerics.cell_width = 2.5;
    let (narrow_pairs, narrow_crossings) = pairs(gas, 0.5);
    let (wide_pairs, wide_crossings) = pairs(wide, 0.5);
    assert!(
        narrow_pairs.len() > 300,
        "{} collisions",
        narrow_pairs.len()
    );
    for (k, (a, b)) in narrow_pairs.iter().zip(&wide_pairs).take(300).enumerate() {
        assert_eq!((a.1, a.2), (b.1, b.2), "collision {k}");
        assert!(
            (a.0 - b.0).abs() <= 1e-9,
            "collision {k}: {} against {}",
            a.0,
            b.0
        );
    }
    assert!(
        2 * wide_crossings < narrow_crossings,
        "{wide_crossings} crossings with wide cells, {narrow_crossings} with narrow"
    );
}

/// The plate solver stops within `root_tolerance` of contact: the gap it leaves is never
/// larger (plus what the clock's resolution allows), and a looser tolerance leaves larger gaps.
#[test]
fn root_tolerance_bounds_the_gap_left_at_plate_contacts() {
    let mut gaps = Vec::new();
    for tolerance in [1e-12, 1e-6, 1e-4] {
        let mut scene = common::layer(20.0, 10.0, 3.0, 3.0, 0.3, 0.7);
        scene.numerics.root_tolerance = tolerance;
        let mut sim = Simulation::new(scene).unwrap();
        let (pair, plate) = common::run_checked(&mut sim, 20.0, 10);
        let d = sim.diagnostics();
        assert!(sim.counters().plate_collisions > 1000);
        assert!(
            d.largest_plate_gap <= tolerance + 1e-12,
            "gap {} at tolerance {tolerance}",
            d.largest_plate_gap
        );
        assert!(pair <= 1e-9 && plate <= 1e-9, "overlaps {pair}, {plate}");
        gaps.push(d.largest_plate_gap);
    }
    assert!(gaps[2] > 100.0 * gaps[0].max(1e-15), "gaps {gaps:?}");
}

/// A smooth gas of one species without heating or collapse protection keeps no angular
/// velocities, previous collision times, kick order or species per grain, and fits 150 bytes
/// a grain where its cells are linked, as in a gas of 10⁶ grains (a state of more than 6 MiB);
/// a smaller gas files its cells' grains in rows of four slots (16 bytes
/// a cell, 1.6 cells a grain at φ = 0.3) instead, for speed, and fits 175. Rotation,
/// protection, heating and a second species each add their own array.
#[test]
fn each_grain_holds_only_what_the_scene_needs() {
    let large = Simulation::new(elastic_gas(1_000_000, 0.3, 1).unwrap()).unwrap();
    assert!(
        large.bytes_per_grain() <= 150.0,
        "{} bytes per grain at N = 10⁶",
        large.bytes_per_grain()
    );
    let gas = elastic_gas(4000, 0.3, 1).unwrap();
    let bytes = |change: &dyn Fn(&mut Scene)| {
        let mut scene = gas.clone();
        change(&mut scene);
        Simulation::new(scene).unwrap().bytes_per_grain()
    };
    let smooth = bytes(&|_| {});
    assert!(smooth <= 175.0, "{smooth} bytes per grain");
    for (what, change, added) in [
        (
            "rotation",
            &(|s: &mut Scene| s.grain_grain = Material::seed_default()) as &dyn Fn(&mut Scene),
            24.0,
        ),
        (
            "collapse protection",
            &|s: &mut Scene| s.collapse = Collapse::with_contact_time(1e-5),
            8.0,
        ),
        (
            "heating",
            &|s: &mut Scene| {
                s.heating = Some(Heating {
                    strength: 1.0,
                    kick_interval: None,
                    pairs: 1,
                })
            },
            4.0,
        ),
        (
            "a second species",
            &|s: &mut Scene| {
                let heavier = Species {
                    mass: 2.0 * s.species[0].mass,
                    ..s.species[0]
                };
                s.species.push(heavier);
                s.grains.species[0] = 1;
            },
            2.0,
        ),
    ] {
        let more = bytes(change) - smooth;
        assert!(
            (more - added).abs() < 1e-9,
            "{what} adds {more} bytes per grain"
        );
    }
}
