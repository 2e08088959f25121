//! Hard case 9: every kind of bad input is a typed error naming the field and the value,
//! raised before anything runs.

mod common;

use granular_core::presets::{elastic_gas, vibrated_layer, VibratedLayer};
use granular_core::scene::MAX_SPECIES;
use granular_core::{Error, Scene, Simulation, Species, Vertical};

fn assert_names(result: Result<impl std::fmt::Debug, Error>, field: &str, value: &str) {
    let err = result.expect_err("bad input was accepted");
    let text = err.to_string();
    assert!(text.contains(field), "'{text}' does not name {field}");
    assert!(
        text.contains(value),
        "'{text}' does not give the value {value}"
    );
}

/// `scene` with `change` made to it, validated.
fn validated(scene: &Scene, change: &dyn Fn(&mut Scene)) -> Result<(), Error> {
    let mut s = scene.clone();
    change(&mut s);
    s.validate()
}

fn layer_with(change: impl Fn(&mut VibratedLayer)) -> Result<Scene, Error> {
    let mut p = VibratedLayer {
        lx: 10.0,
        ly: 10.0,
        depth: 2.0,
        ..VibratedLayer::default()
    };
    change(&mut p);
    vibrated_layer(&p)
}

#[test]
fn preset_parameters_out_of_range_are_named_with_their_value() {
    assert_names(layer_with(|p| p.restitution = 1.5), "restitution", "1.5");
    assert_names(
        layer_with(|p| p.restitution = f64::NAN),
        "restitution",
        "NaN",
    );
    assert_names(layer_with(|p| p.friction = -1.0), "friction", "-1");
    assert_names(layer_with(|p| p.beta0 = 2.0), "beta0", "2");
    assert_names(layer_with(|p| p.depth = 0.0), "depth", "0");
    assert_names(layer_with(|p| p.depth = -3.0), "depth", "-3");
    assert_names(layer_with(|p| p.gamma = -1.0), "gamma", "-1");
    assert_names(layer_with(|p| p.f_star = 0.0), "f_star", "0");
    assert_names(layer_with(|p| p.lx = 1.0), "lx", "1");
    assert_names(elastic_gas(100, 0.9, 1), "packing_fraction", "0.9");
    assert_names(elastic_gas(100, f64::NAN, 1), "packing_fraction", "NaN");
    assert_names(elastic_gas(1, 0.3, 1), "n", "1");
}

#[test]
fn an_impossible_packing_is_refused() {
    // 1000 grains cannot start on a lattice at φ = 0.72 (only n = 4m³ reaches that).
    assert_names(elastic_gas(1000, 0.72, 1), "packing_fraction", "0.72");
}

#[test]
fn bad_scene_fields_are_named() {
    let good = layer_with(|_| {}).unwrap();
    let check = |change: &dyn Fn(&mut Scene), field: &str, value: &str| {
        let mut s = good.clone();
        change(&mut s);
        assert_names(Simulation::new(s), field, value);
    };
    check(
        &|s| s.species[0].diameter = f64::NAN,
        "species[0].diameter",
        "NaN",
    );
    check(
        &|s| s.species[0].diameter = -1.0,
        "species[0].diameter",
        "-1",
    );
    check(&|s| s.species[0].mass = 0.0, "species[0].mass", "0");
    check(
        &|s| s.species = vec![Species::unit(); MAX_SPECIES + 1],
        "species",
        "65537 species",
    );
    check(
        &|s| s.grain_grain.restitution = 1.2,
        "grain_grain.restitution",
        "1.2",
    );
    check(
        &|s| s.grain_wall.restitution = -0.1,
        "grain_wall.restitution",
        "-0.1",
    );
    check(
        &|s| s.grain_grain.friction = -0.5,
        "grain_grain.friction",
        "-0.5",
    );
    check(
        &|s| s.collapse.contact_time = 0.0,
        "collapse.contact_time",
        "0",
    );
    check(
        &|s| s.numerics.cell_width = 0.5,
        "numerics.cell_width",
        "0.5",
    );
    check(
        &|s| s.numerics.root_tolerance = 0.0,
        "numerics.root_tolerance",
        "0",
    );
    check(&|s| s.gravity = -1.0, "gravity", "-1");
    check(&|s| s.drive = None, "drive", "none");
    check(
        &|s| s.drive.as_mut().unwrap().frequency = 0.0,
        "drive.frequency",
        "0",
    );
    check(
        &|s| s.grains.positions[3][2] = f64::INFINITY,
        "positions[3]",
        "inf",
    );
    check(
        &|s| s.grains.velocities[2][0] = f64::NAN,
        "velocities[2]",
        "NaN",
    );
    check(
        &|s| s.container.z = Vertical::Plate { lid: Some(0.5) },
        "lid",
        "0.5",
    );
}

#[test]
fn overlapping_grains_grains_outside_and_a_lid_below_the_layer_are_refused() {
    let good = layer_with(|_| {}).unwrap();
    let mut s = good.clone();
    s.grains.positions[1] = s.grains.positions[0];
    s.grains.positions[1][0] += 0.5;
    let err = Simulation::new(s).unwrap_err();
    assert!(matches!(err, Error::Overlap { .. }), "{err}");
    assert!(err.to_string().contains("overlap"));

    let mut s = good.clone();
    s.grains.positions[0][2] = 0.2;
    let err = Simulation::new(s).unwrap_err();
    assert!(
        matches!(err, Error::OutsideContainer { grain: 0, .. }),
        "{err}"
    );

    let mut s = good.clone();
    s.grains.positions[0][0] = 10.5;
    assert!(matches!(
        Simulation::new(s).unwrap_err(),
        Error::OutsideContainer { .. }
    ));

    let mut s = good.clone();
    let top = s.grains.positions.iter().map(|p| p[2]).fold(0.0, f64::max);
    let lid = top - 0.2;
    s.container.z = Vertical::Plate { lid: Some(lid) };
    let err = Simulation::new(s).unwrap_err();
    assert!(
        err.to_string().contains("lid") || err.to_string().contains("outside"),
        "{err}"
    );
}

#[test]
fn a_malformed_scene_text_is_a_format_error() {
    assert!(matches!(
        Scene::from_toml("gravity = 'a'"),
        Err(Error::Format(_))
    ));
    assert!(matches!(Scene::from_json("{"), Err(Error::Format(_))));
    let good = layer_with(|_| {}).unwrap();
    let text = good
        .to_toml()
        .unwrap()
        .replace("restitution = 0.7", "restitution = 7.0");
    assert_names(Scene::from_toml(&text), "restitution", "7");
}

#[test]
fn scenes_round_trip_through_toml_and_json() {
    let scene = layer_with(|_| {}).unwrap();
    assert_eq!(Scene::from_toml(&scene.to_toml().unwrap()).unwrap(), scene);
    assert_eq!(Scene::from_json(&scene.to_json().unwrap()).unwrap(), scene);
    let gas = elastic_gas(200, 0.2, 4).unwrap();
    assert_eq!(Scene::from_toml(&gas.to_toml().unwrap()).unwrap(), gas);
}

#[test]
fn a_scene_without_grains_is_refused() {
    let scene = layer_with(|_| {}).unwrap();
    let err = scene.with_grains(Vec::new(), None).unwrap_err();
    assert!(err.to_string().contains("positions"), "{err}");
}

#[test]
fn advancing_to_a_time_in_the_past_changes_nothing() {
    let mut sim = Simulation::new(elastic_gas(100, 0.2, 1).unwrap()).unwrap();
    sim.advance(2.0, u64::MAX).unwrap();
    let (time, counters) = (sim.time(), sim.counters());
    sim.advance(1.0, u64::MAX).unwrap();
    assert_eq!((sim.time(), sim.counters()), (time, counters));
}

#[test]
fn regression_a_huge_dilute_box_builds_few_cells_instead_of_exhausting_memory() {
    let scene = elastic_gas(10, 1e-9, 1).unwrap();
    assert!(scene.container.size[0] > 100.0);
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(1.0, u64::MAX).unwrap();
    assert_eq!(sim.largest_overlap().0, 0.0);
}

#[test]
fn more_grains_than_a_scene_may_hold_are_refused_by_name() {
    assert_names(elastic_gas(200_000_000, 0.3, 1), "n", "200000000");
    assert_names(layer_with(|p| p.depth = 1e7), "depth", "10000000");
}

/// The scenes' own fields: mixtures, containers, drives, schedules, heating, materials.
#[test]
fn bad_mixture_container_drive_schedule_and_heating_fields_are_named() {
    use granular_core::collision::Material;
    use granular_core::plate::Modulation;
    use granular_core::presets::{gamma_ramp, heated_gas, LayerContainer};
    use granular_core::scene::{Change, PairMaterial, Setting, Shape, WallMaterial};

    let glass = Species {
        diameter: 4.0,
        mass: 18.0,
        inertia_factor: 0.4,
    };
    let mixture = |composition: Vec<f64>| {
        layer_with(move |p| {
            p.lx = 30.0;
            p.ly = 30.0;
            p.species = vec![Species::unit(), glass];
            p.composition = composition.clone();
        })
    };
    assert_names(mixture(vec![0.9]), "composition", "0.9");
    assert_names(mixture(vec![0.9, -0.1]), "composition", "-0.1");
    assert_names(mixture(vec![0.5, 0.6]), "composition", "1.1");
    assert_names(
        layer_with(|p| p.container = LayerContainer::Cylinder { diameter: -3.0 }),
        "diameter",
        "-3",
    );
    assert_names(
        layer_with(|p| p.container = LayerContainer::Cylinder { diameter: f64::NAN }),
        "diameter",
        "NaN",
    );
    assert_names(
        layer_with(|p| p.subharmonic = -0.01),
        "subharmonic",
        "-0.01",
    );
    assert_names(layer_with(|p| p.phase = f64::INFINITY), "phase", "inf");

    let layer = layer_with(|_| {}).unwrap();
    let with = |change: &dyn Fn(&mut Scene)| validated(&layer, change);
    assert_names(
        with(&|s| {
            s.container.shape = Shape::Cylinder;
            s.container.x = granular_core::Side::Walls;
            s.container.y = granular_core::Side::Walls;
            s.container.size[1] = 9.0;
        }),
        "container.shape",
        "cylinder",
    );
    assert_names(
        with(&|s| s.container.shape = Shape::Cylinder),
        "container.shape",
        "cylinder",
    );
    assert_names(
        with(&|s| s.species[0].diameter = -1.0),
        "species[0].diameter",
        "-1",
    );
    assert_names(with(&|s| s.species[0].mass = 0.0), "species[0].mass", "0");
    assert_names(
        with(&|s| s.drive.as_mut().unwrap().subharmonic_amplitude = f64::NAN),
        "drive.subharmonic_amplitude",
        "NaN",
    );
    assert_names(
        with(&|s| {
            s.drive.as_mut().unwrap().modulation = Some(Modulation {
                depth: 1.0,
                frequency: 0.0,
            })
        }),
        "drive.modulation.frequency",
        "0",
    );
    assert_names(
        with(&|s| {
            s.pair_materials = vec![PairMaterial {
                species: [0, 3],
                material: Material::seed_default(),
            }]
        }),
        "pair_materials[0].species[1]",
        "3",
    );
    assert_names(
        with(&|s| {
            s.wall_materials = vec![WallMaterial {
                species: 0,
                material: Material {
                    restitution: 1.5,
                    ..Material::seed_default()
                },
            }]
        }),
        "wall_materials[0].material",
        "1.5",
    );
    let change = |cycle: u64, phase: f64, set: Setting| Change { cycle, phase, set };
    assert_names(
        with(&|s| s.schedule = vec![change(3, 1.0, Setting::Gamma(3.0))]),
        "schedule[0].phase",
        "1",
    );
    assert_names(
        with(&|s| {
            s.schedule = vec![
                change(5, 0.0, Setting::Gamma(3.0)),
                change(4, 0.5, Setting::Gamma(2.0)),
            ]
        }),
        "schedule[1].cycle",
        "4.5",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(1, 0.0, Setting::Gamma(-1.0))]),
        "schedule[0].set.gamma",
        "-1",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(1, 0.0, Setting::Frequency(0.0))]),
        "schedule[0].set.frequency",
        "0",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(1, 0.0, Setting::PhaseShift(f64::NAN))]),
        "schedule[0].set.phase_shift",
        "NaN",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(1, 0.0, Setting::Restitution(1.2))]),
        "schedule[0].set.restitution",
        "1.2",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(1, 0.0, Setting::Friction(-0.5))]),
        "schedule[0].set.friction",
        "-0.5",
    );
    assert_names(gamma_ramp(3.5, 3.0, 0.0, 40, true), "step", "0");
    assert_names(gamma_ramp(3.5, 3.0, 0.1, 0, true), "every_cycles", "0");
    assert_names(gamma_ramp(-3.5, 3.0, 0.1, 40, true), "from", "-3.5");

    let gas = heated_gas(200, 0.1, 0.8, 1).unwrap();
    let heat = |change: &dyn Fn(&mut Scene)| validated(&gas, change);
    assert_names(heat(&|s| s.gravity = 1.0), "gravity", "1");
    assert_names(
        heat(&|s| s.heating.as_mut().unwrap().strength = -2.0),
        "heating.strength",
        "-2",
    );
    assert_names(
        heat(&|s| s.heating.as_mut().unwrap().kick_interval = Some(0.0)),
        "heating.kick_interval",
        "0",
    );
    assert_names(
        heat(&|s| s.heating.as_mut().unwrap().pairs = 101),
        "heating.pairs",
        "101",
    );
    assert_names(heated_gas(200, 0.1, 1.0, 1), "restitution", "1");
    assert_names(heated_gas(200, 0.1, 1.3, 1), "restitution", "1.3");
    // A schedule needs a drive to be timed by.
    assert_names(
        heat(&|s| s.schedule = vec![change(1, 0.0, Setting::Friction(0.0))]),
        "schedule",
        "1 changes",
    );
}

/// Values that passed the old checks and then exhausted memory, overflowed an index or sent
/// grains to infinity: each is refused by name before anything is built.
#[test]
fn regression_values_too_large_to_simulate_are_refused_before_anything_is_built() {
    use granular_core::plate::Modulation;
    use granular_core::presets::heated_gas;
    use granular_core::scene::{Change, Setting};

    let layer = layer_with(|_| {}).unwrap();
    let with = |change: &dyn Fn(&mut Scene)| validated(&layer, change);
    assert_names(with(&|s| s.gravity = 1e300), "gravity", "1e300");
    assert_names(
        with(&|s| s.container.size[2] = 1e-300),
        "container.size[2]",
        "1e-300",
    );
    assert_names(
        with(&|s| s.container.size[0] = 1e300),
        "container.size[0]",
        "1e300",
    );
    assert_names(
        with(&|s| s.container.z = Vertical::Plate { lid: Some(1e300) }),
        "lid",
        "1e300",
    );
    assert_names(
        with(&|s| s.drive.as_mut().unwrap().amplitude = 1e10),
        "drive.amplitude",
        "1e10",
    );
    assert_names(
        with(&|s| s.collapse.contact_time = 1e300),
        "collapse.contact_time",
        "1e300",
    );
    let change = |set: Setting| Change {
        cycle: 1,
        phase: 0.0,
        set,
    };
    assert_names(
        with(&|s| s.schedule = vec![change(Setting::Gamma(1e10))]),
        "schedule[0].set",
        "drive.amplitude",
    );
    assert_names(
        with(&|s| s.schedule = vec![change(Setting::Frequency(1e300))]),
        "schedule[0].set",
        "drive.frequency",
    );
    assert_names(
        with(&|s| {
            s.schedule = vec![
                change(Setting::SubharmonicAmplitude(0.01)),
                change(Setting::Modulation(Modulation {
                    depth: 1e300,
                    frequency: 1e300,
                })),
            ]
        }),
        "schedule[1].set",
        "drive.modulation.depth",
    );
    assert_names(layer_with(|p| p.f_star = 1e300), "f_star", "1e300");

    let gas = heated_gas(200, 0.1, 0.8, 1).unwrap();
    let heat = |change: &dyn Fn(&mut Scene)| validated(&gas, change);
    assert_names(
        heat(&|s| s.heating.as_mut().unwrap().kick_interval = Some(1e-300)),
        "heating.kick_interval",
        "1e-300",
    );
    assert_names(
        heat(&|s| s.heating.as_mut().unwrap().strength = 1e300),
        "heating.strength",
        "1e300",
    );
}

/// A misspelt field used to be dropped without a word, leaving its default in force (a gas
/// written with `[heatng]` was simply not heated).
#[test]
fn regression_a_scene_text_with_an_unknown_field_is_refused_by_name() {
    let text = granular_core::presets::heated_gas(200, 0.1, 0.8, 1)
        .unwrap()
        .to_toml()
        .unwrap();
    let misspelt = [
        ("heatng", text.replacen("[heating]", "[heatng]", 1)),
        (
            "root_tolerence",
            text.replacen(
                "[grains]",
                "[numerics]\nroot_tolerence = 1e-6\n\n[grains]",
                1,
            ),
        ),
        ("gravty", text.replacen("gravity = ", "gravty = ", 1)),
    ];
    for (name, misspelt) in misspelt {
        assert_ne!(misspelt, text, "{name}");
        let Err(err) = Scene::from_toml(&misspelt) else {
            panic!("the unknown field {name} was accepted");
        };
        assert!(matches!(err, Error::Format(_)), "{err}");
        assert!(
            err.to_string().contains(name),
            "'{err}' does not name {name}"
        );
    }
}
