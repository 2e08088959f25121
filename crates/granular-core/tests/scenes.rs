//! The seed's setups as scenes: mixtures at size ratios 4 and 10, cylinders, shaking side walls
//! and lids, subharmonic drives and schedules. Each is checked against what must hold whatever
//! the parameters: no grain outside the container or inside another, momentum where it is
//! conserved, and a plate that never jumps.

use granular_core::collision::Material;
use granular_core::plate::Modulation;
use granular_core::presets::{gamma_ramp, vibrated_layer, LayerContainer, VibratedLayer};
use granular_core::scene::{Change, Setting};
use granular_core::{Side, Simulation, Species};

/// Bronze (165 µm, 8.9 g/cm³) as the reference grain with glass grains four times larger
/// (650 µm, 2.5 g/cm³): the seed's chapter 3 mixture, mass ratio 4³·2.5/8.9.
fn bronze_and_glass() -> Vec<Species> {
    vec![
        Species::unit(),
        Species {
            diameter: 4.0,
            mass: 64.0 * 2.5 / 8.9,
            inertia_factor: 0.4,
        },
    ]
}

/// Collapse protection at t_c = 10⁻⁴ (4% of a resting layer's collisions elastic): these tests
/// are about containment, and a layer resting on the plate costs about 1/t_c events per grain
/// and unit time.
fn quick(mut scene: granular_core::Scene) -> granular_core::Scene {
    scene.collapse.contact_time = 1e-4;
    scene
}

/// Runs for `cycles`, sampling `samples` times: every grain inside the container (cylinder or
/// box walls, above the plate, below any lid) and no two overlapping, to `tolerance`.
fn run_contained(sim: &mut Simulation, cycles: f64, samples: usize, tolerance: f64) {
    let scene = sim.scene().clone();
    let c = scene.container;
    let start = sim.time();
    let end = sim.time_after_cycles(cycles).unwrap();
    for k in 1..=samples {
        sim.advance(start + (end - start) * k as f64 / samples as f64, u64::MAX)
            .unwrap();
        let (zp, _) = sim.plate();
        for i in 0..sim.n() {
            let p = sim.position(i);
            let r = sim.radius(i);
            assert!(p.is_finite(), "grain {i} lost");
            assert!(
                p.z - r >= zp - tolerance,
                "grain {i} below the plate by {}",
                zp - (p.z - r)
            );
            if c.is_cylinder() {
                let radius = 0.5 * c.size[0];
                let d = ((p.x - radius).powi(2) + (p.y - radius).powi(2)).sqrt();
                assert!(
                    d + r <= radius + tolerance,
                    "grain {i} outside the cylinder by {}",
                    d + r - radius
                );
            }
            for (a, side) in [c.x, c.y].iter().enumerate() {
                if *side == Side::Walls {
                    assert!(
                        p[a] - r >= -tolerance && p[a] + r <= c.size[a] + tolerance,
                        "grain {i} through wall {a}: {p}"
                    );
                }
            }
        }
        let overlap = sim.largest_overlap().0;
        assert!(overlap <= tolerance, "overlap {overlap} at sample {k}");
    }
    let d = sim.diagnostics();
    assert!(d.largest_pair_overlap <= tolerance, "{d:?}");
    assert!(d.largest_wall_overlap <= tolerance, "{d:?}");
}

#[test]
fn a_mixture_of_ratio_4_stays_in_a_shaking_cylinder() {
    let scene = vibrated_layer(&VibratedLayer {
        container: LayerContainer::Cylinder { diameter: 40.0 },
        depth: 3.0,
        gamma: 5.0,
        f_star: 0.4,
        species: bronze_and_glass(),
        composition: vec![0.99, 0.01],
        seed: 3,
        ..VibratedLayer::default()
    })
    .unwrap();
    assert!(scene.container.walls_shake);
    let n = scene.n();
    let mut sim = Simulation::new(quick(scene)).unwrap();
    run_contained(&mut sim, 60.0, 30, 1e-9);
    let c = sim.counters();
    println!("cylinder, ratio 4, {n} grains, 60 cycles: {c:?}");
    assert!(c.wall_collisions > 1000, "the side wall is met: {c:?}");
}

#[test]
/// A shaking lid sweeps through several rows of cells: grains below the top row must still
/// see it coming (they once passed through it).
fn a_shaking_lid_sweeping_several_cell_rows_keeps_a_ratio_4_mixture_below_it() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 40.0,
        ly: 12.0,
        container: LayerContainer::Box {
            x: Side::Walls,
            y: Side::Walls,
        },
        depth: 3.0,
        gamma: 6.0,
        f_star: 0.4,
        species: bronze_and_glass(),
        composition: vec![0.99, 0.01],
        seed: 4,
        ..VibratedLayer::default()
    })
    .unwrap();
    // A lid low enough that the layer reaches it.
    let top = scene
        .grains
        .positions
        .iter()
        .zip(&scene.grains.species)
        .map(|(p, &s)| p[2] + scene.species[s as usize].radius())
        .fold(0.0, f64::max);
    scene.container.z = granular_core::Vertical::Plate {
        lid: Some(top + 2.0),
    };
    scene.container.lid_shakes = true;
    let mut sim = Simulation::new(quick(scene)).unwrap();
    run_contained(&mut sim, 40.0, 20, 1e-9);
    let lid = top + 2.0;
    let (zp, _) = sim.plate();
    for i in 0..sim.n() {
        assert!(sim.position(i).z + sim.radius(i) <= lid + zp + 1e-9);
    }
    println!("box with a shaking lid: {:?}", sim.counters());
}

#[test]
fn case_7_size_ratio_10_and_a_large_grain_resting_on_small_ones() {
    let species = vec![
        Species::unit(),
        Species {
            diameter: 10.0,
            mass: 1000.0,
            inertia_factor: 0.4,
        },
    ];
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 30.003,
        ly: 30.003,
        depth: 2.0,
        gamma: 0.0,
        f_star: 0.3,
        species,
        composition: vec![0.99, 0.01],
        seed: 5,
        ..VibratedLayer::default()
    })
    .unwrap();
    // Two square layers of small grains stacked in columns, 10⁻⁴σ apart (all but touching each
    // other and the plate, and filling the periodic box), and a large grain of a thousand
    // times their mass set down 10⁻³σ above them.
    let (mut species_of, mut positions) = (Vec::new(), Vec::new());
    for layer in 0..2 {
        for ix in 0..30 {
            for iy in 0..30 {
                species_of.push(0);
                let z = 0.5001 + 1.0001 * layer as f64;
                positions.push([0.5 + 1.0001 * ix as f64, 0.5 + 1.0001 * iy as f64, z]);
            }
        }
    }
    species_of.push(1);
    positions.push([15.0, 15.0, 2.0002 + 5.001]);
    let n = positions.len();
    let large = n - 1;
    scene.grains = granular_core::scene::Grains {
        species: species_of,
        positions,
        velocities: vec![[0.0; 3]; n],
        angular_velocities: None,
    };
    let mut sim = Simulation::new(quick(scene)).unwrap();
    // Resting on the small ones: its bottom on the top of the bed, 2σ up.
    sim.advance(0.5, u64::MAX).unwrap();
    let bottom = sim.position(large).z - 5.0;
    assert!(
        (bottom - 2.0).abs() < 0.05,
        "the large grain rests on the bed: bottom at {bottom}"
    );
    // Then for a cycle: the bed, a loose square packing, compacts under the weight and lets
    // the large grain sink; nothing overlaps, nothing is lost, the run does not stall.
    run_contained(&mut sim, 1.0, 4, 1e-9);
    let bottom = sim.position(large).z - 5.0;
    assert!(
        bottom >= -1e-9,
        "the large grain stays above the plate: {bottom}"
    );
    println!(
        "ratio 10: large grain bottom at z = {bottom}, {:?}",
        sim.counters()
    );
}

#[test]
fn a_subharmonic_modulated_plate_never_lets_a_grain_through() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 6.0,
        depth: 4.0,
        gamma: 4.5,
        f_star: 0.35,
        subharmonic: 0.05,
        phase: 1.0,
        seed: 6,
        ..VibratedLayer::default()
    })
    .unwrap();
    let d = scene.drive.as_mut().unwrap();
    d.modulation = Some(Modulation {
        depth: 2.0,
        frequency: d.frequency / 16.0,
    });
    let mut sim = Simulation::new(quick(scene)).unwrap();
    run_contained(&mut sim, 16.0, 64, 1e-12);
}

#[test]
fn a_quasi_static_ramp_applies_each_step_on_time_with_the_plate_continuous() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 5.0,
        depth: 3.0,
        gamma: 3.5,
        subharmonic: 0.01,
        ..VibratedLayer::default()
    })
    .unwrap();
    // Γ from 3.5 down by 0.1 every 4 cycles to 3.0, then back up; friction removed at cycle 2.
    let mut schedule = gamma_ramp(3.5, 3.0, 0.1, 4, true).unwrap();
    assert_eq!(schedule.len(), 10);
    schedule.push(Change {
        cycle: 2,
        phase: 0.0,
        set: Setting::Friction(0.0),
    });
    schedule.sort_by(|a, b| (a.cycle, a.phase).partial_cmp(&(b.cycle, b.phase)).unwrap());
    let steps = schedule.len() as u64;
    scene.schedule = schedule.clone();
    scene.validate().unwrap();
    let mut sim = Simulation::new(scene.clone()).unwrap();
    let period = sim.drive().unwrap().period();
    let window = 0.02 * period;
    for (k, change) in schedule.iter().enumerate() {
        let due = (change.cycle as f64 + change.phase) * period;
        sim.advance(due - window, u64::MAX).unwrap();
        assert_eq!(
            sim.counters().schedule_changes,
            k as u64,
            "change {k} came early"
        );
        let before = sim.drive().unwrap();
        let (z_before, _) = sim.plate();
        sim.advance(due + window, u64::MAX).unwrap();
        assert_eq!(
            sim.counters().schedule_changes,
            k as u64 + 1,
            "change {k} came late"
        );
        let after = sim.drive().unwrap();
        let (z_after, _) = sim.plate();
        // The plate moves by at most its top speed across the window: it never jumps.
        let top_speed =
            |d: granular_core::Drive| d.omega() * (d.amplitude + 0.5 * d.subharmonic_amplitude);
        let bound = top_speed(before).max(top_speed(after)) * 2.0 * window;
        assert!(
            (z_after - z_before).abs() <= bound,
            "plate jumped at change {k}"
        );
        if let Setting::Gamma(gamma) = change.set {
            assert_eq!(
                after,
                before.with_gamma(gamma, 1.0),
                "drive after change {k}"
            );
        }
    }
    assert_eq!(sim.counters().schedule_changes, steps);
    assert_eq!(sim.diagnostics().largest_plate_jump, 0.0);
    assert_eq!(sim.material(0, 0).friction, 0.0);
    assert_eq!(sim.wall_material(0).friction, 0.0);
    // The schedule is part of the scene: the same run again gives the same state, bit for bit.
    let mut again = Simulation::new(scene).unwrap();
    again.advance(sim.time(), u64::MAX).unwrap();
    for i in 0..sim.n() {
        assert_eq!(sim.position(i), again.position(i));
    }
}

#[test]
fn a_step_in_the_subharmonic_phase_waits_for_equal_plate_positions() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 5.0,
        depth: 3.0,
        gamma: 4.0,
        subharmonic: 0.05,
        ..VibratedLayer::default()
    })
    .unwrap();
    scene.schedule = vec![Change {
        cycle: 3,
        phase: 0.1,
        set: Setting::PhaseShift(std::f64::consts::PI / 2.0),
    }];
    let mut sim = Simulation::new(quick(scene)).unwrap();
    let period = sim.drive().unwrap().period();
    sim.advance(6.0 * period, u64::MAX).unwrap();
    assert_eq!(sim.counters().schedule_changes, 1);
    assert_eq!(sim.diagnostics().largest_plate_jump, 0.0);
    assert_eq!(sim.drive().unwrap().phase_shift, std::f64::consts::PI / 2.0);
    assert!(sim.largest_plate_overlap() <= 1e-12);
}

#[test]
fn per_species_materials_are_used_for_their_pairs() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 20.0,
        depth: 2.0,
        species: bronze_and_glass(),
        composition: vec![0.95, 0.05],
        ..VibratedLayer::default()
    })
    .unwrap();
    let glass = Material {
        restitution: 0.9,
        ..Material::seed_default()
    };
    scene.pair_materials = vec![granular_core::scene::PairMaterial {
        species: [1, 0],
        material: glass,
    }];
    scene.wall_materials = vec![granular_core::scene::WallMaterial {
        species: 1,
        material: glass,
    }];
    let sim = Simulation::new(scene).unwrap();
    assert_eq!(sim.material(0, 1), glass);
    assert_eq!(sim.material(1, 0), glass);
    assert_eq!(sim.material(0, 0), Material::seed_default());
    assert_eq!(sim.material(1, 1), Material::seed_default());
    assert_eq!(sim.wall_material(1), glass);
    assert_eq!(sim.wall_material(0), Material::seed_default());
}
