//! One collision at a time through the whole engine, against the closed form of Walton's
//! operator (seed eqs. 1.4–1.9) written out here with the scene's own numbers: a species
//! pair's own material, a species' own wall material, the moment of inertia I = Kmσ²/4 with
//! K = 2/5, and the velocity of a side wall that shakes with the plate, z_p = A sin 2πft.
//! Each scene has one or two grains and one event that changes a velocity, so nothing else
//! can hide an error: the operator's own unit tests build their bodies themselves, and would
//! not see the engine hand it the wrong material, inertia or wall.

use glam::DVec3;
use granular_core::collision::RestitutionLaw;
use granular_core::scene::{Grains, PairMaterial, WallMaterial};
use granular_core::{
    Collapse, Container, Drive, Material, Scene, Side, Simulation, Species, Vertical,
};

/// A material of constant restitution.
fn material(restitution: f64, friction: f64, beta0: f64) -> Material {
    Material {
        restitution,
        law: RestitutionLaw::Constant,
        friction,
        beta0,
    }
}

fn scene(container: Container, gravity: f64, drive: Option<Drive>, species: Vec<Species>) -> Scene {
    Scene {
        container,
        gravity,
        drive,
        species,
        grain_grain: material(0.7, 0.0, 0.35),
        grain_wall: material(0.7, 0.0, 0.35),
        pair_materials: Vec::new(),
        wall_materials: Vec::new(),
        collapse: Collapse::with_contact_time(1e-5),
        schedule: Vec::new(),
        heating: None,
        numerics: Default::default(),
        seed: 1,
        grains: Grains {
            species: Vec::new(),
            positions: Vec::new(),
            velocities: Vec::new(),
            angular_velocities: None,
        },
    }
}

/// Runs event by event until `done` says the collision has happened; the velocities are then
/// read at the instant of the collision.
fn run_until(sim: &mut Simulation, done: impl Fn(&Simulation) -> bool) {
    for _ in 0..10_000 {
        if done(sim) {
            return;
        }
        sim.advance(f64::INFINITY, 1).unwrap();
    }
    panic!("the collision never came: {:?}", sim.counters());
}

fn assert_close(what: &str, got: DVec3, want: DVec3) {
    assert!(
        (got - want).length() <= 1e-12 * want.length().max(1.0),
        "{what}: {got} against {want}"
    );
}

#[test]
fn a_pair_of_two_species_collides_with_its_own_material() {
    // Species 0 (m = 1) and 1 (m = 2) head on; their pair's material (e = 0.9) differs from
    // grain_grain's (e = 0.7). After: v₁' − v₂' = −e (v₁ − v₂), momentum kept.
    let container = Container::new(
        [8.0, 8.0, 8.0],
        Side::Periodic,
        Side::Periodic,
        Vertical::Periodic,
    );
    let heavy = Species {
        diameter: 1.0,
        mass: 2.0,
        inertia_factor: 0.4,
    };
    let mut scene = scene(container, 0.0, None, vec![Species::unit(), heavy]);
    scene.pair_materials = vec![PairMaterial {
        species: [1, 0],
        material: material(0.9, 0.0, 0.35),
    }];
    scene.grains = Grains {
        species: vec![0, 1],
        positions: vec![[2.0, 4.0, 4.0], [4.0, 4.0, 4.0]],
        velocities: vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        angular_velocities: None,
    };
    let mut sim = Simulation::new(scene).unwrap();
    run_until(&mut sim, |s| s.counters().pair_collisions == 1);
    let (e, m1, m2) = (0.9, 1.0, 2.0);
    let (u1, u2) = (1.0, -1.0);
    let p = m1 * u1 + m2 * u2;
    let v2 = (p + m1 * e * (u1 - u2)) / (m1 + m2);
    let v1 = v2 - e * (u1 - u2);
    assert_close("light grain", sim.velocity(0), DVec3::new(v1, 0.0, 0.0));
    assert_close("heavy grain", sim.velocity(1), DVec3::new(v2, 0.0, 0.0));
}

/// A grain moving +x with a sliding speed along y hits the wall at x = L: the wall's
/// material (e = 0.5, μ = 10, β₀ = 0.35) is the species' own, not grain_grain's.
fn wall_hit(walls_shake: bool) -> (Simulation, Drive) {
    let drive = Drive::sinusoidal(0.5, 0.5);
    let container = Container {
        walls_shake,
        ..Container::new(
            [6.0, 6.0, 60.0],
            Side::Walls,
            Side::Periodic,
            Vertical::Plate { lid: None },
        )
    };
    let mut scene = scene(container, 1.0, Some(drive), vec![Species::unit()]);
    scene.grain_grain = material(0.9, 0.0, -1.0);
    scene.wall_materials = vec![WallMaterial {
        species: 0,
        material: material(0.5, 10.0, 0.35),
    }];
    scene.grains = Grains {
        species: vec![0],
        positions: vec![[3.0, 3.0, 40.0]],
        velocities: vec![[2.0, 0.5, 0.0]],
        angular_velocities: Some(vec![[0.0; 3]]),
    };
    (Simulation::new(scene).unwrap(), drive)
}

/// Walton's operator for a sphere (radius R, K = 2/5) against a wall moving at `wall`, with
/// outward normal `n` from the wall to the grain, in the sticking branch (β = β₀): the
/// normal velocity reverses by e, the contact point's tangential velocity by β₀.
fn against_wall(v: DVec3, w: DVec3, wall: DVec3, n: DVec3, e: f64, beta0: f64) -> (DVec3, DVec3) {
    let (radius, k) = (0.5, 0.4);
    let contact = -radius * n;
    let u = v + w.cross(contact) - wall;
    let (un, ut) = (u.dot(n) * n, u - u.dot(n) * n);
    let impulse = -(1.0 + e) * un - (1.0 + beta0) * k / (1.0 + k) * ut;
    (
        v + impulse,
        w + contact.cross(impulse) / (k * radius * radius),
    )
}

/// Runs the grain of [`wall_hit`] to its wall and checks its velocity and spin just after
/// against [`against_wall`] with the wall moving at `wall`. It flies freely until then: it
/// hits at t = 1.25 with v_z = −g t and ω = 0. Returns the time of the hit.
fn assert_walton_at_the_wall(sim: &mut Simulation, wall: impl Fn(f64) -> DVec3) -> f64 {
    run_until(sim, |s| s.counters().wall_collisions == 1);
    let t = sim.time();
    assert!((t - 1.25).abs() < 1e-12, "hit at {t}");
    let before = DVec3::new(2.0, 0.5, -t);
    let (v, w) = against_wall(before, DVec3::ZERO, wall(t), -DVec3::X, 0.5, 0.35);
    assert_close("velocity", sim.velocity(0), v);
    assert_close("angular velocity", sim.angular_velocity(0), w);
    t
}

#[test]
fn a_wall_collision_takes_the_species_wall_material_and_the_inertia_two_fifths() {
    let (mut sim, _) = wall_hit(false);
    let t = assert_walton_at_the_wall(&mut sim, |_| DVec3::ZERO);
    // The contact point's tangential velocity is −β₀ times what it was.
    let contact = 0.5 * DVec3::X;
    let slip = sim.velocity(0) + sim.angular_velocity(0).cross(contact);
    assert_close(
        "slip",
        DVec3::new(0.0, slip.y, slip.z),
        DVec3::new(0.0, -0.35 * 0.5, 0.35 * t),
    );
}

#[test]
fn a_wall_that_shakes_with_the_plate_enters_the_friction_with_its_velocity() {
    let (mut sim, drive) = wall_hit(true);
    let omega = std::f64::consts::TAU * drive.frequency;
    let wall = |t: f64| DVec3::new(0.0, 0.0, drive.amplitude * omega * (omega * t).cos());
    let t = assert_walton_at_the_wall(&mut sim, wall);
    assert!(wall(t).z.abs() > 0.5, "the wall moved at {} then", wall(t));
}
