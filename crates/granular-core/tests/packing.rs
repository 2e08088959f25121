//! Dense initial states by growth: packings at φ ≥ 0.6 of one size, of two sizes (ratio 1.4,
//! half and half; ratio 4, one percent large), periodic and on a floor, and of one size in a
//! box walled all round, checked against code of their own: overlaps pair by pair, φ from
//! the grain volumes, the counts per species, bit-for-bit determinism, the Carnahan–Starling
//! contact value of a dilute packing, and runs of the scenes made from them. Targets beyond
//! jamming and bad requests are refused by name.

use std::f64::consts::PI;
use std::time::Instant;

use granular_core::packing::{
    dense_scene, grow, Packing, PackingRequest, Region, SceneOptions, MAX_PACKING_FRACTION,
};
use granular_core::{Error, Material, Simulation, Species};

/// Uniform spheres of the reference grain's density: mass d³.
fn species(diameters: &[f64]) -> Vec<Species> {
    diameters
        .iter()
        .map(|&d| Species {
            diameter: d,
            mass: d * d * d,
            inertia_factor: 0.4,
        })
        .collect()
}

fn request(
    n: usize,
    diameters: &[f64],
    composition: &[f64],
    phi: f64,
    region: Region,
) -> PackingRequest {
    PackingRequest {
        n,
        species: species(diameters),
        composition: composition.to_vec(),
        packing_fraction: phi,
        region,
        seed: 7,
    }
}

/// A box with walls on every side, its shape a cube.
fn walled_cube() -> Region {
    Region {
        size: [1.0; 3],
        periodic: [false; 3],
        fitted: [true; 3],
    }
}

/// Grows the packing and prints its cost.
fn timed(name: &str, request: &PackingRequest) -> Packing {
    let start = Instant::now();
    let packing = grow(request).unwrap();
    println!(
        "{name}: N = {}, φ = {:.15}, size {:?}, {} events ({:.0} per grain), {:.2} s",
        packing.positions.len(),
        packing.packing_fraction,
        packing.size,
        packing.events,
        packing.events as f64 / packing.positions.len() as f64,
        start.elapsed().as_secs_f64()
    );
    packing
}

fn radius(packing: &Packing, i: usize) -> f64 {
    0.5 * packing.species[packing.grain_species[i] as usize].diameter
}

/// Largest overlap over all pairs, relative to the contact distance, through the nearest
/// periodic image; asserts on the way that every grain is inside the region.
fn largest_overlap(packing: &Packing) -> f64 {
    let (size, periodic) = (packing.size, packing.periodic);
    let p = &packing.positions;
    for (i, x) in p.iter().enumerate() {
        let r = radius(packing, i);
        for a in 0..3 {
            if periodic[a] {
                assert!(
                    (0.0..size[a]).contains(&x[a]),
                    "grain {i} at {x:?} is outside"
                );
            } else {
                assert!(
                    x[a] >= r && x[a] <= size[a] - r,
                    "grain {i} at {x:?} crosses a wall"
                );
            }
        }
    }
    let mut worst = f64::NEG_INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = separation(packing, i, j);
            let contact = radius(packing, i) + radius(packing, j);
            worst = worst.max(1.0 - d / contact);
        }
    }
    worst
}

fn separation(packing: &Packing, i: usize, j: usize) -> f64 {
    let (p, size) = (&packing.positions, packing.size);
    let mut d2 = 0.0;
    for a in 0..3 {
        let mut d = p[i][a] - p[j][a];
        if packing.periodic[a] {
            d -= size[a] * (d / size[a]).round();
        }
        d2 += d * d;
    }
    d2.sqrt()
}

/// φ from the grains' own volumes and the region's lengths.
fn packing_fraction(packing: &Packing) -> f64 {
    let volume: f64 = (0..packing.positions.len())
        .map(|i| 4.0 / 3.0 * PI * radius(packing, i).powi(3))
        .sum();
    volume / packing.size.iter().product::<f64>()
}

fn count(packing: &Packing, k: u32) -> usize {
    packing.grain_species.iter().filter(|&&s| s == k).count()
}

/// Grows, then checks the grain count, φ against the target, the fixed lengths of the region
/// and the ratios of the fitted ones, and the overlaps.
fn check(name: &str, request: &PackingRequest) -> Packing {
    let packing = timed(name, request);
    assert_eq!(packing.positions.len(), request.n);
    assert_eq!(packing.grain_species.len(), request.n);
    let phi = request.packing_fraction;
    let measured = packing_fraction(&packing);
    assert!(
        (measured - phi).abs() <= 1e-12 * phi,
        "φ is {measured} instead of {phi}"
    );
    assert!((packing.packing_fraction - measured).abs() <= 1e-12 * phi);
    let region = request.region;
    let fitted: Vec<usize> = (0..3).filter(|&a| region.fitted[a]).collect();
    for a in 0..3 {
        if !region.fitted[a] {
            assert_eq!(packing.size[a], region.size[a]);
        }
        let ratio = |a: usize, b: usize| packing.size[a] / packing.size[b];
        let asked = |a: usize, b: usize| region.size[a] / region.size[b];
        for &b in &fitted {
            if region.fitted[a] {
                assert!((ratio(a, b) - asked(a, b)).abs() <= 1e-14 * asked(a, b));
            }
        }
    }
    let overlap = largest_overlap(&packing);
    println!("{name}: largest overlap {overlap:.3e} of a contact distance");
    assert!(overlap <= 1e-12, "grains overlap by {overlap}");
    packing
}

#[test]
fn one_size_in_a_periodic_cube_reaches_0_62() {
    check(
        "one size, periodic cube, φ = 0.62",
        &request(3000, &[1.0], &[1.0], 0.62, Region::periodic_cube()),
    );
}

/// Walls order the grains next to them into layers with gaps, which lowers the densest
/// packing the box can reach (about 0.59 for a thousand grains, 0.61 for three thousand).
#[test]
fn one_size_in_a_box_walled_on_every_side_reaches_0_58() {
    check(
        "one size, walled box, φ = 0.58",
        &request(1000, &[1.0], &[1.0], 0.58, walled_cube()),
    );
}

#[test]
fn two_sizes_half_and_half_reach_0_63() {
    let packing = check(
        "ratio 1.4, half and half, φ = 0.63",
        &request(
            3000,
            &[1.0, 1.4],
            &[0.5, 0.5],
            0.63,
            Region::periodic_cube(),
        ),
    );
    assert_eq!((count(&packing, 0), count(&packing, 1)), (1500, 1500));
}

#[test]
fn size_ratio_4_with_one_percent_large_reaches_0_65() {
    let packing = check(
        "ratio 4, 1% large, φ = 0.65",
        &request(
            3000,
            &[1.0, 4.0],
            &[0.99, 0.01],
            0.65,
            Region::periodic_cube(),
        ),
    );
    assert_eq!((count(&packing, 0), count(&packing, 1)), (2970, 30));
}

/// A layer grown between a floor and a ceiling becomes a scene on a still plate; under
/// gravity it settles for a few thousand events without an overlap or a grain below the plate.
#[test]
fn a_layer_on_a_floor_at_0_6_settles_on_a_plate() {
    let req = request(2000, &[1.0], &[1.0], 0.6, Region::layer(14.0, 14.0));
    let packing = check("one size, layer 14 × 14, φ = 0.6", &req);
    let height = 2000.0 * PI / 6.0 / (0.6 * 14.0 * 14.0);
    assert!((packing.size[2] - height).abs() <= 1e-12 * height);

    let options = SceneOptions {
        grain_grain: Material::seed_default(),
        grain_wall: Material::seed_default(),
        temperature: 0.0,
    };
    let scene = packing.clone().into_scene(&options).unwrap();
    scene.validate().unwrap();
    assert!(scene.has_plate() && scene.gravity == 1.0);
    assert_eq!(scene.grains.positions, packing.positions);
    assert!(scene.grains.velocities.iter().all(|v| *v == [0.0; 3]));
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(f64::INFINITY, 5000).unwrap();
    assert!(sim.counters().pair_collisions > 1000);
    let overlap = sim
        .largest_overlap()
        .0
        .max(sim.diagnostics().largest_pair_overlap);
    assert!(
        overlap <= 1e-10,
        "grains overlap by {overlap} after settling"
    );
    assert!(sim.largest_plate_overlap() <= 1e-10);
}

/// The dense packing as an elastic gas at T = 1: the engine takes it and runs a few thousand
/// collisions without overlap, conserving the energy.
#[test]
fn a_dense_gas_runs_from_the_packing() {
    let req = request(
        1000,
        &[1.0, 1.4],
        &[0.5, 0.5],
        0.62,
        Region::periodic_cube(),
    );
    let scene = dense_scene(&req, &SceneOptions::default()).unwrap();
    assert!(!scene.has_plate() && scene.gravity == 0.0);
    let mut sim = Simulation::new(scene).unwrap();
    let (energy, _) = sim.kinetic_energy();
    assert!((energy - 1.5 * 1000.0).abs() < 1e-9 * energy);
    sim.advance(f64::INFINITY, 20_000).unwrap();
    assert!(sim.counters().pair_collisions > 10_000);
    let (after, _) = sim.kinetic_energy();
    assert!((after - energy).abs() < 1e-9 * energy, "{energy} → {after}");
    assert!(sim.momentum().length() < 1e-9);
    let overlap = sim
        .largest_overlap()
        .0
        .max(sim.diagnostics().largest_pair_overlap);
    assert!(overlap <= 1e-10, "grains overlap by {overlap}");
}

#[test]
fn the_same_seed_gives_the_same_packing_bit_for_bit() {
    let req = request(500, &[1.0, 1.4], &[0.5, 0.5], 0.6, Region::periodic_cube());
    let bits =
        |p: &Packing| -> Vec<u64> { p.positions.iter().flatten().map(|x| x.to_bits()).collect() };
    let first = grow(&req).unwrap();
    let again = grow(&req).unwrap();
    assert_eq!(bits(&first), bits(&again));
    assert_eq!(first, again);
    let other = grow(&PackingRequest { seed: 8, ..req }).unwrap();
    assert_ne!(bits(&first), bits(&other));
}

/// The growth at φ = 0.3 passes through an equilibrium fluid, so its end state has the
/// contact value of hard spheres there, g(σ) = (1 − φ/2)/(1 − φ)³ (Carnahan–Starling):
/// a quadratic fit of g(r) over σ ≤ r ≤ 1.2σ, extrapolated to contact, within 6% (three
/// standard errors of four packings of 4000 grains).
#[test]
fn a_dilute_packing_has_the_carnahan_starling_contact_value() {
    let (phi, n, bins, width) = (0.3, 4000, 10, 0.02);
    let mut histogram = vec![0.0; bins];
    let seeds = [1, 2, 3, 4];
    for seed in seeds {
        let req = PackingRequest {
            seed,
            ..request(n, &[1.0], &[1.0], phi, Region::periodic_cube())
        };
        let packing = grow(&req).unwrap();
        for i in 0..n {
            for j in i + 1..n {
                let k = ((separation(&packing, i, j) - 1.0) / width).floor();
                if (0.0..bins as f64).contains(&k) {
                    histogram[k as usize] += 1.0;
                }
            }
        }
    }
    let density = phi * 6.0 / PI;
    let pairs = 0.5 * n as f64 * seeds.len() as f64;
    // g in each shell [r, r + w): pairs found over pairs of an ideal gas there.
    let points: Vec<(f64, f64)> = (0..bins)
        .map(|k| {
            let (r0, r1) = (1.0 + k as f64 * width, 1.0 + (k + 1) as f64 * width);
            let shell = 4.0 / 3.0 * PI * (r1.powi(3) - r0.powi(3));
            (
                0.5 * (r0 + r1) - 1.0,
                histogram[k] / (pairs * density * shell),
            )
        })
        .collect();
    let contact = quadratic_intercept(&points);
    let carnahan_starling = (1.0 - phi / 2.0) / (1.0 - phi).powi(3);
    println!("g(σ) = {contact:.3}, Carnahan–Starling {carnahan_starling:.3}");
    assert!(
        (contact / carnahan_starling - 1.0).abs() < 0.06,
        "g(σ) = {contact}, Carnahan–Starling gives {carnahan_starling}"
    );
}

/// The value at x = 0 of the least-squares parabola through the points.
fn quadratic_intercept(points: &[(f64, f64)]) -> f64 {
    // Normal equations for y = c0 + c1 x + c2 x², solved by Cramer's rule.
    let mut m = [[0.0; 3]; 3];
    let mut v = [0.0; 3];
    for &(x, y) in points {
        let powers = [1.0, x, x * x];
        for a in 0..3 {
            v[a] += powers[a] * y;
            for b in 0..3 {
                m[a][b] += powers[a] * powers[b];
            }
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let mut first = m;
    for a in 0..3 {
        first[a][0] = v[a];
    }
    det(&first) / det(&m)
}

#[test]
fn a_target_beyond_random_close_packing_is_refused_as_jammed() {
    for (diameters, composition, phi) in [
        (&[1.0][..], &[1.0][..], 0.66),
        (&[1.0, 1.4], &[0.5, 0.5], 0.69),
    ] {
        let req = request(500, diameters, composition, phi, Region::periodic_cube());
        let start = Instant::now();
        let err = grow(&req).expect_err("a target beyond random close packing was reached");
        let seconds = start.elapsed().as_secs_f64();
        println!("φ = {phi}: {err} ({seconds:.2} s)");
        let text = err.to_string();
        assert!(
            text.contains("packing_fraction") && text.contains(&phi.to_string()),
            "{text}"
        );
        assert!(text.contains("jammed"), "{text}");
        assert!(matches!(err, Error::InvalidParameter { .. }));
    }
}

fn assert_names<T: std::fmt::Debug>(result: Result<T, Error>, field: &str, value: &str) {
    let err = result.expect_err("bad input was accepted");
    assert!(matches!(err, Error::InvalidParameter { .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains(field), "'{text}' does not name {field}");
    assert!(text.contains(value), "'{text}' does not give {value}");
}

#[test]
fn bad_requests_are_refused_by_name() {
    let good = request(500, &[1.0, 1.4], &[0.5, 0.5], 0.6, Region::periodic_cube());
    let with = |change: &dyn Fn(&mut PackingRequest)| {
        let mut r = good.clone();
        change(&mut r);
        grow(&r)
    };
    assert_names(with(&|r| r.n = 0), "n", "0");
    // Eight grains fill a periodic cube of side 2.5 at φ = 0.6: too short for the big ones.
    assert_names(with(&|r| r.n = 8), "n", "8");
    assert_names(with(&|r| r.species.clear()), "species", "[]");
    assert_names(
        with(&|r| r.species[1].diameter = -1.4),
        "species[1].diameter",
        "-1.4",
    );
    assert_names(
        with(&|r| r.species[0].diameter = f64::NAN),
        "species[0].diameter",
        "NaN",
    );
    assert_names(with(&|r| r.species[1].mass = 0.0), "species[1].mass", "0");
    assert_names(
        with(&|r| r.species[0].inertia_factor = 1.5),
        "species[0].inertia_factor",
        "1.5",
    );
    assert_names(
        with(&|r| r.composition = vec![0.5, 0.6]),
        "composition",
        "1.1",
    );
    assert_names(with(&|r| r.composition = vec![1.0]), "composition", "[1.0]");
    assert_names(
        with(&|r| r.composition = vec![1.5, -0.5]),
        "composition[0]",
        "1.5",
    );
    assert_names(
        with(&|r| r.packing_fraction = 0.8),
        "packing_fraction",
        "0.8",
    );
    assert_names(
        with(&|r| r.packing_fraction = MAX_PACKING_FRACTION + 1e-4),
        "packing_fraction",
        "0.7001",
    );
    assert_names(
        with(&|r| r.packing_fraction = f64::NAN),
        "packing_fraction",
        "NaN",
    );
    assert_names(with(&|r| r.packing_fraction = 0.0), "packing_fraction", "0");
    assert_names(
        with(&|r| r.region.size = [1.0, f64::NAN, 1.0]),
        "region.size[1]",
        "NaN",
    );
    assert_names(
        with(&|r| r.region.size = [1.0, 1.0, -1.0]),
        "region.size[2]",
        "-1",
    );
    assert_names(
        with(&|r| r.region.fitted = [false; 3]),
        "region.fitted",
        "[false, false, false]",
    );
    // A fixed periodic length must hold three of the largest grains, a walled one a grain.
    assert_names(
        with(&|r| r.region = Region::layer(4.0, 10.0)),
        "region.size[0]",
        "4",
    );
    assert_names(
        with(&|r| {
            r.region = Region {
                size: [10.0, 10.0, 1.2],
                periodic: [true, true, false],
                fitted: [true, true, false],
            }
        }),
        "region.size[2]",
        "1.2",
    );

    let options = SceneOptions::default();
    let with_options = |change: &dyn Fn(&mut SceneOptions)| {
        let mut o = options;
        change(&mut o);
        dense_scene(&good, &o)
    };
    assert_names(with_options(&|o| o.temperature = -1.0), "temperature", "-1");
    assert_names(
        with_options(&|o| o.grain_grain.restitution = 1.5),
        "grain_grain.restitution",
        "1.5",
    );
    assert_names(
        with_options(&|o| o.grain_wall.friction = f64::NAN),
        "grain_wall.friction",
        "NaN",
    );
}
