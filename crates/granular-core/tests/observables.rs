//! Observables against answers known independently: exact volumes and hand-computed means
//! and temperatures of hand-placed grains, the Maxwellian and uniformly spread points within
//! their statistical errors, a lattice's shells, and pair sums by brute force.

use std::f64::consts::PI;

use granular_core::observables::{
    inertia_factors, periodic_axes, Component, Frame, GridSpec, Height, HorizontalFields,
    MeanVelocity, PairCorrelation, PairSpec, Reference, SlabBin, SlabFields, SlabSpec,
    VelocityHistogram, VelocityHistogramSpec,
};
use granular_core::presets::{LayerContainer, VibratedLayer};
use granular_core::rng::Rng;
use granular_core::{presets, Error, Side, Simulation, Snapshot, Species};

/// Owned grain arrays that lend a [`Frame`].
#[derive(Default, Clone)]
struct Grains {
    positions: Vec<f64>,
    velocities: Vec<f64>,
    angular_velocities: Option<Vec<f64>>,
    diameters: Vec<f64>,
    masses: Vec<f64>,
    inertia_factors: Option<Vec<f64>>,
}

impl Grains {
    fn push(&mut self, p: [f64; 3], v: [f64; 3], d: f64, m: f64) {
        self.positions.extend(p);
        self.velocities.extend(v);
        self.diameters.push(d);
        self.masses.push(m);
    }

    fn frame(&self, box_size: [f64; 3], periodic: [bool; 3]) -> Frame<'_> {
        Frame {
            box_size,
            periodic,
            positions: &self.positions,
            velocities: &self.velocities,
            angular_velocities: self.angular_velocities.as_deref(),
            diameters: &self.diameters,
            masses: &self.masses,
            inertia_factors: self.inertia_factors.as_deref(),
            phase: 0.0,
            plate_height: 0.0,
        }
    }
}

/// Equal within `tol` relative to b, or absolute when |b| < 1.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn assert_invalid<T: std::fmt::Debug>(result: Result<T, Error>, field: &str, value: &str) {
    match result.expect_err("bad input was accepted") {
        Error::InvalidParameter {
            field: f, value: v, ..
        } => {
            assert_eq!((f.as_str(), v.as_str()), (field, value));
        }
        other => panic!("not an invalid parameter: {other}"),
    }
}

/// Asserts that `f` gives the same result on 1, 2 and 3 threads.
fn same_for_any_thread_count<T: PartialEq + Send>(f: impl Fn() -> T + Sync) {
    let on = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(&f)
    };
    let one = on(1);
    for threads in [2, 3] {
        assert!(on(threads) == one, "{threads} threads differ from one");
    }
}

/// n uniformly random points in a periodic cube of side l, with unit normal velocities.
fn ideal_gas(rng: &mut Rng, n: usize, l: f64) -> Grains {
    let mut g = Grains::default();
    for _ in 0..n {
        let p = [l * rng.uniform(), l * rng.uniform(), l * rng.uniform()];
        let v = [rng.normal(), rng.normal(), rng.normal()];
        g.push(p, v, 1.0, 1.0);
    }
    g
}

/// 30 000 grains of an ideal gas with spins in a periodic cube of side 30: many chunks.
fn large_gas() -> Grains {
    let mut rng = Rng::new(3);
    let mut g = ideal_gas(&mut rng, 30_000, 30.0);
    g.angular_velocities = Some((0..90_000).map(|_| rng.normal()).collect());
    g
}

/// Two frames of 50 random grains of diameter 0.8 in a box of side 4.
fn two_frames() -> (Grains, Grains) {
    let mut rng = Rng::new(5);
    let mut make = || {
        let mut g = Grains::default();
        for _ in 0..50 {
            let p = [
                4.0 * rng.uniform(),
                4.0 * rng.uniform(),
                4.0 * rng.uniform(),
            ];
            g.push(p, [rng.normal(), rng.normal(), rng.normal()], 0.8, 1.0);
        }
        g
    };
    (make(), make())
}

// Fields by height.

/// Random sequential addition of non-overlapping spheres of diameters 1 and 1.4 (alternating)
/// with centres in [0, l)² × [r, h − r], periodic horizontally.
fn packing(rng: &mut Rng, n: usize, l: f64, h: f64) -> Grains {
    let mut g = Grains::default();
    let mut placed: Vec<([f64; 3], f64)> = Vec::new();
    while placed.len() < n {
        let d = if placed.len().is_multiple_of(2) {
            1.0
        } else {
            1.4
        };
        let p = [
            l * rng.uniform(),
            l * rng.uniform(),
            0.5 * d + (h - d) * rng.uniform(),
        ];
        let free = placed.iter().all(|(q, e)| {
            let mut r2 = 0.0;
            for a in 0..3 {
                let mut x = p[a] - q[a];
                if a < 2 {
                    x -= l * (x / l).round();
                }
                r2 += x * x;
            }
            r2 >= (0.5 * (d + e)).powi(2)
        });
        if free {
            placed.push((p, d));
            g.push(p, [0.0; 3], d, d * d * d);
        }
    }
    g
}

#[test]
fn volume_fraction_integrates_to_the_grain_volume_for_any_dz() {
    let mut rng = Rng::new(11);
    let (l, h) = (8.0, 6.0);
    let g = packing(&mut rng, 100, l, h);
    let total: f64 = g.diameters.iter().map(|d| PI * d * d * d / 6.0).sum();
    let frame = g.frame([l, l, h], [true, true, false]);
    for dz in [0.013, 0.1, 0.37, 1.0, 1.4, 2.5, 6.0, 10.0] {
        let mut s = SlabFields::new(SlabSpec::heights(0.0, h, dz)).unwrap();
        s.add(&frame).unwrap();
        let sum: f64 = s
            .bins()
            .iter()
            .map(|b| b.volume_fraction * l * l * dz)
            .sum();
        println!("dz = {dz}: Σ ν A dz = {sum:.15}, grain volume {total:.15}");
        assert!(close(sum, total, 1e-12), "dz = {dz}: {sum} vs {total}");
        let grains: f64 = s.bins().iter().map(|b| b.number).sum();
        assert_eq!(grains, 100.0);
    }
}

#[test]
fn a_snapshot_of_a_run_is_read_whole() {
    let mut sim = Simulation::new(presets::elastic_gas(500, 0.3, 1).unwrap()).unwrap();
    sim.advance(0.5, u64::MAX).unwrap();
    let snapshot = Snapshot::of(&sim);
    let periodic = periodic_axes(&sim.scene().container);
    assert_eq!(periodic, [true; 3]);
    let frame = Frame::of(&snapshot, periodic);
    let [lx, ly, lz] = snapshot.box_size;
    let dz = 0.7;
    let mut s = SlabFields::new(SlabSpec::heights(-1.0, lz + 1.0, dz)).unwrap();
    s.add(&frame).unwrap();
    let volume: f64 = s
        .bins()
        .iter()
        .map(|b| b.volume_fraction * lx * ly * dz)
        .sum();
    let number: f64 = s.bins().iter().map(|b| b.number).sum();
    println!(
        "volume {volume:.12} (500 π/6 = {:.12}), grains {number}",
        500.0 * PI / 6.0
    );
    assert!(close(volume, 500.0 * PI / 6.0, 1e-12));
    assert_eq!(number, 500.0);
}

/// ∫ π (r² − (z − c)²) dz from a to b, both within the sphere.
fn disc_integral(c: f64, r: f64, a: f64, b: f64) -> f64 {
    PI * (r * r * (b - a) - ((b - c).powi(3) - (a - c).powi(3)) / 3.0)
}

#[test]
fn a_sphere_across_slab_boundaries_gives_the_cap_volumes() {
    let mut g = Grains::default();
    g.push([1.0, 1.0, 2.3], [0.0; 3], 1.0, 1.0);
    let area = 16.0;
    let frame = g.frame([4.0, 4.0, 5.0], [true, true, false]);
    let mut s = SlabFields::new(SlabSpec::heights(0.0, 5.0, 1.0)).unwrap();
    s.add(&frame).unwrap();
    // The plane z = 2 cuts a cap of height 0.2 off the bottom: π·0.2²·(1.5 − 0.2)/3.
    let cap = PI * 0.04 * 1.3 / 3.0;
    let nu: Vec<f64> = s.bins().iter().map(|b| b.volume_fraction).collect();
    println!("ν by unit slab: {nu:?}");
    assert!(close(nu[1] * area, cap, 1e-14));
    assert!(close(nu[2] * area, PI / 6.0 - cap, 1e-14));
    assert_eq!([nu[0], nu[3], nu[4]], [0.0; 3]);
    assert_eq!(s.bin(2, 0).number, 1.0);

    // Five slabs of 0.25 cut a sphere of radius 0.5 centred at 1.1.
    let mut g = Grains::default();
    g.push([1.0, 1.0, 1.1], [0.0; 3], 1.0, 1.0);
    let frame = g.frame([4.0, 4.0, 5.0], [true, true, false]);
    let mut s = SlabFields::new(SlabSpec::heights(0.0, 2.0, 0.25)).unwrap();
    s.add(&frame).unwrap();
    let planes = [0.6, 0.75, 1.0, 1.25, 1.5, 1.6];
    for k in 0..5 {
        let exact = disc_integral(1.1, 0.5, planes[k], planes[k + 1]);
        let got = s.bin(k + 2, 0).volume_fraction * area * 0.25;
        println!("slab {k}: {got:.15} exact {exact:.15}");
        assert!(close(got, exact, 1e-13), "slab {k}: {got} vs {exact}");
    }
}

/// Three grains in [0, 1), one in [1, 2), none in [2, 3).
fn hand_placed() -> Grains {
    let mut g = Grains::default();
    g.push([0.5, 0.5, 0.3], [1.0, 0.0, 0.0], 1.0, 1.0);
    g.push([2.5, 0.5, 0.6], [-1.0, 2.0, 1.0], 1.2, 2.0);
    g.push([1.5, 1.5, 0.9], [3.0, -2.0, 3.0], 1.0, 1.0);
    g.push([3.5, 1.5, 1.5], [5.0, 5.0, 5.0], 1.0, 1.0);
    g.angular_velocities = Some(vec![
        0.0, 0.0, 2.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, 0.0, //
        0.0, 3.0, 0.0,
    ]);
    g
}

#[test]
fn hand_placed_grains_give_the_exact_slab_means_and_temperatures() {
    let mut g = hand_placed();
    g.inertia_factors = Some(vec![0.4, 0.5, 0.4, 0.4]);
    let frame = g.frame([4.0, 2.0, 3.0], [true, true, false]);
    let mut s = SlabFields::new(SlabSpec::heights(0.0, 3.0, 1.0)).unwrap();
    s.add(&frame).unwrap();
    let b = s.bin(0, 0);
    println!("{b:?}");
    // M = 4, P = (2, 2, 5): u = (0.5, 0.5, 1.25); c = (0.5, −0.5, −1.25), (−1.5, 1.5, −0.25),
    // (2.5, −2.5, 1.75); Σ m c_x² = Σ m c_y² = 11, Σ m c_z² = 4.75.
    assert_eq!(b.number, 3.0);
    assert_eq!(b.grain_samples, 3);
    assert_eq!(b.velocity, [0.5, 0.5, 1.25]);
    assert!(close(b.temperature, 26.75 / 9.0, 1e-15));
    assert!(close(b.temperature_horizontal, 22.0 / 6.0, 1e-15));
    assert!(close(b.temperature_vertical, 4.75 / 3.0, 1e-15));
    // I = K m σ²/4 = 0.1, 0.36, 0.1: Σ I ω² = 0.4 + 0.36.
    assert!(close(b.temperature_rotational, 0.76 / 9.0, 1e-15));

    let b = s.bin(1, 0);
    assert_eq!(b.velocity, [5.0; 3]);
    assert_eq!(b.temperature, 0.0);
    assert!(close(b.temperature_rotational, 0.1 * 9.0 / 3.0, 1e-15));

    let b = s.bin(2, 0);
    assert_eq!((b.number, b.volume_fraction), (0.0, 0.0));
    assert!(b.velocity.iter().all(|v| v.is_nan()));
    assert!(b.temperature.is_nan() && b.temperature_rotational.is_nan());

    // Uniform spheres when no inertia factors are given: I₂ = 0.4·2·1.44/4 = 0.288.
    g.inertia_factors = None;
    let mut s = SlabFields::new(SlabSpec::heights(0.0, 3.0, 1.0)).unwrap();
    s.add(&g.frame([4.0, 2.0, 3.0], [true, true, false]))
        .unwrap();
    assert!(close(
        s.bin(0, 0).temperature_rotational,
        0.688 / 9.0,
        1e-15
    ));

    // A smooth frame has no rotational temperature.
    g.angular_velocities = None;
    let mut s = SlabFields::new(SlabSpec::heights(0.0, 3.0, 1.0)).unwrap();
    s.add(&g.frame([4.0, 2.0, 3.0], [true, true, false]))
        .unwrap();
    assert!(s.bin(0, 0).temperature_rotational.is_nan());
    assert!(close(s.bin(0, 0).temperature, 26.75 / 9.0, 1e-15));
}

#[test]
fn frames_land_in_their_phase_bin() {
    let spec = SlabSpec {
        n_phase: 4,
        ..SlabSpec::heights(0.0, 4.0, 1.0)
    };
    let mut s = SlabFields::new(spec).unwrap();
    // (phase, height): the height marks which frame went where.
    let frames = [(0.1, 0.5), (0.3, 1.5), (0.6, 2.5), (0.95, 3.5), (0.35, 1.5)];
    for (phase, z) in frames {
        let mut g = Grains::default();
        g.push([1.0, 1.0, z], [phase, 0.0, 0.0], 0.2, 1.0);
        let mut f = g.frame([2.0, 2.0, 4.0], [true, true, false]);
        f.phase = phase;
        s.add(&f).unwrap();
    }
    assert_eq!(
        (0..4).map(|k| s.frames(k)).collect::<Vec<_>>(),
        [1, 2, 1, 1]
    );
    for (ip, iz) in [(0, 0), (1, 1), (2, 2), (3, 3)] {
        for jz in 0..4 {
            let expected = if jz == iz { 1.0 } else { 0.0 };
            assert_eq!(s.bin(jz, ip).number, expected, "phase {ip}, z {jz}");
        }
    }
    assert!(close(s.bin(1, 1).velocity[0], 0.325, 1e-15));
    assert_eq!((s.bin(0, 1).phase_lo, s.bin(0, 1).phase_hi), (0.25, 0.5));

    // Heights above the plate follow it.
    let mut g = Grains::default();
    g.push([1.0, 1.0, 3.2], [0.0; 3], 0.2, 1.0);
    let mut f = g.frame([2.0, 2.0, 4.0], [true, true, false]);
    f.plate_height = 1.0;
    let mut s = SlabFields::new(SlabSpec {
        height: Height::AbovePlate,
        ..SlabSpec::heights(0.0, 4.0, 1.0)
    })
    .unwrap();
    s.add(&f).unwrap();
    assert_eq!(s.bin(2, 0).number, 1.0);
}

#[test]
fn two_frames_accumulate_to_their_average() {
    // ν and number average over the frames; velocities pool over the grain samples.
    let (a, b) = two_frames();
    let (size, periodic) = ([4.0; 3], [true, true, false]);
    let spec = SlabSpec::heights(-1.0, 5.0, 0.5);
    let one = |g: &Grains| {
        let mut s = SlabFields::new(spec).unwrap();
        s.add(&g.frame(size, periodic)).unwrap();
        s
    };
    let (sa, sb) = (one(&a), one(&b));
    let mut both = SlabFields::new(spec).unwrap();
    both.add(&a.frame(size, periodic)).unwrap();
    both.add(&b.frame(size, periodic)).unwrap();
    for iz in 0..both.n_z() {
        let (x, y, z) = (sa.bin(iz, 0), sb.bin(iz, 0), both.bin(iz, 0));
        assert_eq!(z.samples, 2);
        assert!(close(
            z.volume_fraction,
            0.5 * (x.volume_fraction + y.volume_fraction),
            1e-15
        ));
        assert_eq!(z.number, 0.5 * (x.number + y.number));
        assert_eq!(z.grain_samples, x.grain_samples + y.grain_samples);
        if z.grain_samples > 0 {
            // Unit masses: the pooled mean is the count-weighted mean of the two.
            let part = |b: &SlabBin| {
                if b.grain_samples > 0 {
                    b.velocity[0] * b.grain_samples as f64
                } else {
                    0.0
                }
            };
            let pooled = (part(&x) + part(&y)) / z.grain_samples as f64;
            assert!(close(z.velocity[0], pooled, 1e-13));
        }
    }
}

#[test]
fn slab_fields_do_not_depend_on_the_thread_count() {
    let g = large_gas();
    same_for_any_thread_count(|| {
        let mut s = SlabFields::new(SlabSpec::heights(0.0, 30.0, 0.3)).unwrap();
        s.add(&g.frame([30.0; 3], [true; 3])).unwrap();
        s
    });
}

#[test]
fn bad_slab_input_is_refused_by_name_and_value() {
    let heights = SlabSpec::heights(0.0, 1.0, 0.1);
    for (dz, text) in [(0.0, "0"), (-0.5, "-0.5"), (f64::NAN, "NaN")] {
        assert_invalid(SlabFields::new(SlabSpec { dz, ..heights }), "dz", text);
    }
    assert_invalid(
        SlabFields::new(SlabSpec {
            dz: 1e-12,
            ..heights
        }),
        "dz",
        "0.000000000001",
    );
    for z_max in [1.0f64, 0.0, -2.0, f64::NAN] {
        let spec = SlabSpec {
            z_min: 1.0,
            z_max,
            ..heights
        };
        assert_invalid(SlabFields::new(spec), "z_max", &z_max.to_string());
    }
    assert_invalid(
        SlabFields::new(SlabSpec {
            n_phase: 0,
            ..heights
        }),
        "n_phase",
        "0",
    );

    // A frame whose arrays disagree, a bad box, a bad phase.
    let mut g = Grains::default();
    g.push([1.0, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    let mut short = g.clone();
    short.velocities.pop();
    let mut s = SlabFields::new(heights).unwrap();
    assert_invalid(
        s.add(&short.frame([1.0; 3], [false; 3])),
        "velocities (length)",
        "2",
    );
    assert_invalid(
        s.add(&g.frame([1.0, 0.0, 1.0], [false; 3])),
        "box_size[1]",
        "0",
    );
    let mut f = g.frame([1.0; 3], [false; 3]);
    f.phase = f64::INFINITY;
    assert_invalid(s.add(&f), "phase", "inf");
}

#[test]
fn bad_frames_are_refused_by_name_and_value_everywhere() {
    let mut g = Grains::default();
    g.push([1.0, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    g.push([1.5, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    g.angular_velocities = Some(vec![0.0; 6]);
    g.inertia_factors = Some(vec![0.4; 2]);
    type Spoil = fn(&mut Grains, &mut f64, &mut f64);
    let cases: [(Spoil, &str, &str); 9] = [
        (
            |g, _, _| g.positions[4] = f64::NAN,
            "positions[1, 1]",
            "NaN",
        ),
        (
            |g, _, _| g.velocities[2] = f64::INFINITY,
            "velocities[0, 2]",
            "inf",
        ),
        (
            |g, _, _| g.angular_velocities.as_mut().unwrap()[3] = f64::NAN,
            "angular_velocities[1, 0]",
            "NaN",
        ),
        (|g, _, _| g.diameters[1] = -1.0, "diameters[1]", "-1"),
        (|g, _, _| g.masses[0] = 0.0, "masses[0]", "0"),
        (
            |g, _, _| g.inertia_factors.as_mut().unwrap()[1] = -0.1,
            "inertia_factors[1]",
            "-0.1",
        ),
        (|_, phase, _| *phase = 1.0, "phase", "1"),
        (|_, phase, _| *phase = -0.25, "phase", "-0.25"),
        (|_, _, plate| *plate = f64::NAN, "plate_height", "NaN"),
    ];
    for (spoil, field, value) in cases {
        let mut bad = g.clone();
        let (mut phase, mut plate) = (0.0, 0.0);
        spoil(&mut bad, &mut phase, &mut plate);
        let mut frame = bad.frame([2.0; 3], [true; 3]);
        frame.phase = phase;
        frame.plate_height = plate;
        let mut slab = SlabFields::new(SlabSpec::heights(0.0, 2.0, 0.5)).unwrap();
        assert_invalid(slab.add(&frame), field, value);
        let mut grid = HorizontalFields::new(GridSpec {
            height: Height::Absolute,
            nx: 2,
            ny: 2,
            quantile: 0.0,
        })
        .unwrap();
        assert_invalid(grid.add(&frame), field, value);
        let mut hist = VelocityHistogram::new(VelocityHistogramSpec {
            component: Component::X,
            height: Height::Absolute,
            z0: 0.0,
            z1: 2.0,
            edges: vec![-1.0, 1.0],
            reference: Reference::Slab,
        })
        .unwrap();
        assert_invalid(hist.add(&frame), field, value);
        // Nothing was added.
        assert_eq!((slab.frames(0), grid.frames(), hist.frames()), (0, 0, 0));
    }
}

// Fields on a horizontal grid.

#[test]
fn hand_placed_grains_give_the_exact_grid_fields() {
    // Cell x ∈ [0, 2): heights 1, 3, 2; cell [2, 4): height 0.7.
    let mut first = Grains::default();
    first.push([0.5, 0.5, 1.0], [1.0, 0.0, -1.0], 1.0, 1.0);
    first.push([1.5, 0.5, 3.0], [0.0, 2.0, 0.5], 1.0, 2.0);
    first.push([1.0, 0.5, 2.0], [-3.0, 1.0, 0.0], 1.0, 1.0);
    first.push([3.0, 0.5, 0.7], [4.0, 0.0, 2.0], 1.0, 1.0);
    let size = [4.0, 1.0, 5.0];
    let spec = GridSpec {
        height: Height::Absolute,
        nx: 2,
        ny: 1,
        quantile: 0.0,
    };
    let mut h = HorizontalFields::new(spec).unwrap();
    h.add(&first.frame(size, [true, true, false])).unwrap();
    let c = h.cell(0, 0);
    println!("{c:?}");
    assert_eq!((c.x_lo, c.x_hi, c.y_lo, c.y_hi), (0.0, 2.0, 0.0, 1.0));
    assert_eq!(
        (c.number, c.mean_height, c.bottom, c.top),
        (3.0, 2.0, 1.0, 3.0)
    );
    assert_eq!(c.momentum, [-2.0, 5.0, 0.0]);
    let c = h.cell(1, 0);
    assert_eq!(
        (c.number, c.mean_height, c.bottom, c.top),
        (1.0, 0.7, 0.7, 0.7)
    );
    assert_eq!(c.momentum, [4.0, 0.0, 2.0]);

    // Quartiles of 1, 2, 3 interpolate halfway between the order statistics.
    let mut q = HorizontalFields::new(GridSpec {
        quantile: 0.25,
        ..spec
    })
    .unwrap();
    q.add(&first.frame(size, [true, true, false])).unwrap();
    assert_eq!((q.cell(0, 0).bottom, q.cell(0, 0).top), (1.5, 2.5));

    // A second frame with the right cell empty and the left one holding one grain at 4.
    let mut second = Grains::default();
    second.push([0.2, 0.5, 4.0], [0.0, 0.0, 6.0], 1.0, 1.0);
    h.add(&second.frame(size, [true, true, false])).unwrap();
    let c = h.cell(0, 0);
    assert_eq!((c.samples, c.occupied), (2, 2));
    assert_eq!(c.number, 2.0);
    assert_eq!(c.mean_height, 10.0 / 4.0);
    assert_eq!((c.bottom, c.top), ((1.0 + 4.0) / 2.0, (3.0 + 4.0) / 2.0));
    assert_eq!(c.momentum, [-1.0, 2.5, 3.0]);
    let c = h.cell(1, 0);
    assert_eq!((c.occupied, c.number, c.bottom, c.top), (1, 0.5, 0.7, 0.7));
    assert_eq!(c.momentum, [2.0, 0.0, 1.0]);

    // Two rows: y picks the row; heights above the plate follow it.
    let mut rows = Grains::default();
    rows.push([1.0, 0.2, 1.5], [0.0; 3], 1.0, 1.0);
    rows.push([1.0, 1.8, 2.5], [0.0; 3], 1.0, 1.0);
    let mut f = rows.frame([2.0, 2.0, 5.0], [true, true, false]);
    f.plate_height = 0.5;
    let mut h = HorizontalFields::new(GridSpec {
        height: Height::AbovePlate,
        nx: 1,
        ny: 2,
        quantile: 0.0,
    })
    .unwrap();
    h.add(&f).unwrap();
    assert_eq!(h.cell(0, 0).mean_height, 1.0);
    assert_eq!(h.cell(0, 1).mean_height, 2.0);
    assert_eq!(h.cells()[1], h.cell(0, 1));
}

#[test]
fn grid_fields_do_not_depend_on_the_thread_count() {
    let g = large_gas();
    same_for_any_thread_count(|| {
        let mut h = HorizontalFields::new(GridSpec {
            height: Height::Absolute,
            nx: 7,
            ny: 5,
            quantile: 0.1,
        })
        .unwrap();
        h.add(&g.frame([30.0; 3], [true; 3])).unwrap();
        h
    });
}

#[test]
fn bad_grid_input_is_refused_by_name_and_value() {
    let grid = GridSpec {
        height: Height::Absolute,
        nx: 3,
        ny: 1,
        quantile: 0.0,
    };
    assert_invalid(HorizontalFields::new(GridSpec { nx: 0, ..grid }), "nx", "0");
    assert_invalid(HorizontalFields::new(GridSpec { ny: 0, ..grid }), "ny", "0");
    assert_invalid(
        HorizontalFields::new(GridSpec {
            quantile: 0.7,
            ..grid
        }),
        "quantile",
        "0.7",
    );
    // A later frame of another box.
    let mut g = Grains::default();
    g.push([1.0, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    let mut h = HorizontalFields::new(grid).unwrap();
    h.add(&g.frame([2.0; 3], [true; 3])).unwrap();
    assert_invalid(
        h.add(&g.frame([3.0, 2.0, 2.0], [true; 3])),
        "box_size[0]",
        "3",
    );
}

// Scaled velocity histograms.

/// Equal within `tol` relative to b.
fn relative(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs()
}

/// Standard normal distribution function, by Simpson's rule on the density (error < 10⁻¹³).
fn normal_cdf(w: f64) -> f64 {
    if w.is_infinite() {
        return if w > 0.0 { 1.0 } else { 0.0 };
    }
    let panels = 4000;
    let h = w.abs() / panels as f64;
    let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * PI).sqrt();
    let mut s = phi(0.0) + phi(w.abs());
    for k in 1..panels {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * phi(k as f64 * h);
    }
    0.5 + w.signum() * s * h / 3.0
}

fn rayleigh_cdf(w: f64) -> f64 {
    if w <= 0.0 {
        0.0
    } else {
        1.0 - (-0.5 * w * w).exp()
    }
}

/// Counts (bins, then below and above) against a distribution function, over the bins with an
/// expected count of at least 5: the largest deviation in multinomial standard deviations, the
/// chi-square and its degrees of freedom.
fn compare(h: &VelocityHistogram, cdf: impl Fn(f64) -> f64) -> (f64, f64, usize) {
    let e = h.edges();
    let n = h.total() as f64;
    let mut observed: Vec<u64> = h.counts().to_vec();
    let mut p: Vec<f64> = e.windows(2).map(|w| cdf(w[1]) - cdf(w[0])).collect();
    observed.extend([h.below(), h.above()]);
    p.extend([cdf(e[0]), 1.0 - cdf(e[e.len() - 1])]);
    let (mut worst, mut chi2, mut dof) = (0.0f64, 0.0, 0);
    for (&o, &p) in observed.iter().zip(&p) {
        let expected = n * p;
        if p == 0.0 {
            assert_eq!(o, 0);
        }
        if expected >= 5.0 {
            let sd = (n * p * (1.0 - p)).sqrt();
            worst = worst.max((o as f64 - expected).abs() / sd);
            chi2 += (o as f64 - expected).powi(2) / expected;
            dof += 1;
        }
    }
    (worst, chi2, dof - 1)
}

/// Upper 10⁻⁴ point of chi-square with `dof` degrees of freedom (Wilson–Hilferty).
fn chi2_limit(dof: usize) -> f64 {
    let k = dof as f64;
    let z = 3.719;
    k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3)
}

#[test]
fn a_maxwellian_sample_scales_to_the_unit_normal() {
    let mut rng = Rng::new(2024);
    let (n_slab, n_out) = (200_000, 20_000);
    let mean = [0.3, -0.2, 0.5];
    let temperature = [1.7, 1.7, 2.4];
    let mut g = Grains::default();
    for k in 0..n_slab + n_out {
        let m: f64 = if k % 3 == 0 { 2.5 } else { 1.0 };
        let inside = k < n_slab;
        let z = if inside {
            2.0 + 5.0 * rng.uniform()
        } else {
            7.0 + 3.0 * rng.uniform()
        };
        let p = [20.0 * rng.uniform(), 20.0 * rng.uniform(), z];
        let mut v: [f64; 3] =
            std::array::from_fn(|a| mean[a] + (temperature[a] / m).sqrt() * rng.normal());
        if !inside {
            v[0] += 100.0;
        }
        g.push(p, v, 1.0, m);
    }
    let frame = g.frame([20.0, 20.0, 10.0], [true, true, false]);
    let edges: Vec<f64> = (0..=20).map(|k| -5.0 + 0.5 * k as f64).collect();
    let spec = |component, reference| VelocityHistogramSpec {
        component,
        height: Height::Absolute,
        z0: 2.0,
        z1: 7.0,
        edges: edges.clone(),
        reference,
    };
    let fixed = |a: usize| Reference::Fixed {
        velocity: mean,
        temperature: temperature[a],
    };
    for (name, component, reference) in [
        ("x, slab", Component::X, Reference::Slab),
        ("z, slab", Component::Z, Reference::Slab),
        ("x, fixed", Component::X, fixed(0)),
        ("y, fixed", Component::Y, fixed(1)),
        ("z, fixed", Component::Z, fixed(2)),
    ] {
        let mut h = VelocityHistogram::new(spec(component, reference)).unwrap();
        h.add(&frame).unwrap();
        assert_eq!(h.total(), n_slab as u64);
        let (worst, chi2, dof) = compare(&h, normal_cdf);
        let m = h.moments().unwrap();
        println!(
            "{name}: worst bin {worst:.2} sd, chi2 {chi2:.1} / {dof} dof; mean {:.5} ± {:.5}, \
             variance {:.5} ± {:.5}, skewness {:.5} ± {:.5}, excess kurtosis {:.5} ± {:.5}",
            m.mean,
            m.mean_error,
            m.variance,
            m.variance_error,
            m.skewness,
            m.skewness_error,
            m.excess_kurtosis,
            m.excess_kurtosis_error
        );
        assert!(worst < 4.0, "{name}: a bin is {worst} sd off");
        assert!(chi2 < chi2_limit(dof), "{name}: chi2 {chi2} for {dof} dof");
        assert!(m.mean.abs() < 4.0 * m.mean_error);
        assert!((m.variance - 1.0).abs() < 4.0 * m.variance_error);
        assert!(m.skewness.abs() < 4.0 * m.skewness_error);
        assert!(m.excess_kurtosis.abs() < 4.0 * m.excess_kurtosis_error);
        // The errors are those of a normal sample, √(6/n) and √(24/n), within the scatter of
        // the sixth and eighth moments they are estimated from.
        assert!(relative(
            m.skewness_error,
            (6.0 / n_slab as f64).sqrt(),
            0.1
        ));
        assert!(relative(
            m.excess_kurtosis_error,
            (24.0 / n_slab as f64).sqrt(),
            0.25
        ));
        let density = h.density().unwrap();
        let centre = density[10];
        assert!((centre - (normal_cdf(0.5) - 0.5) / 0.5).abs() < 0.01);
    }

    // The horizontal magnitude follows the unit Rayleigh law: mean √(π/2), variance (4 − π)/2.
    let edges: Vec<f64> = (0..=24).map(|k| 0.25 * k as f64).collect();
    let mut h = VelocityHistogram::new(VelocityHistogramSpec {
        edges,
        ..spec(Component::Horizontal, Reference::Slab)
    })
    .unwrap();
    h.add(&frame).unwrap();
    let (worst, chi2, dof) = compare(&h, rayleigh_cdf);
    let m = h.moments().unwrap();
    println!(
        "horizontal: worst bin {worst:.2} sd, chi2 {chi2:.1} / {dof} dof; mean {:.5} ± {:.5} \
         (√(π/2) = {:.5}), variance {:.5} ± {:.5} ((4 − π)/2 = {:.5})",
        m.mean,
        m.mean_error,
        (PI / 2.0).sqrt(),
        m.variance,
        m.variance_error,
        (4.0 - PI) / 2.0
    );
    assert!(worst < 4.0 && chi2 < chi2_limit(dof));
    assert!((m.mean - (PI / 2.0).sqrt()).abs() < 4.0 * m.mean_error);
    assert!((m.variance - (4.0 - PI) / 2.0).abs() < 4.0 * m.variance_error);
}

#[test]
fn hand_placed_grains_give_the_exact_scaled_velocities() {
    // In the slab [1, 2): masses 1, 4, 1 with v_x = 2.5, 0, 0.5 (the last on the slab's lower
    // face). M = 6, P_x = 3: u_x = 0.5, c_x = 2, −0.5, 0; T_x = (4 + 1 + 0)/3 = 5/3, so
    // w = c √(m/T_x) = 2s, −s, 0 with s = √(3/5). A fourth grain, above the slab, is left out.
    let mut g = Grains::default();
    g.push([0.5, 0.5, 1.2], [2.5, 1.0, 0.0], 1.0, 1.0);
    g.push([1.5, 0.5, 1.7], [0.0, -2.0, 0.0], 1.0, 4.0);
    g.push([2.5, 0.5, 1.0], [0.5, 1.0, 0.0], 1.0, 1.0);
    g.push([3.5, 0.5, 2.0], [100.0, 0.0, 0.0], 1.0, 1.0);
    let frame = g.frame([4.0, 1.0, 3.0], [true, true, false]);
    let spec = VelocityHistogramSpec {
        component: Component::X,
        height: Height::Absolute,
        z0: 1.0,
        z1: 2.0,
        edges: vec![-1.0, 0.0, 1.0, 2.0],
        reference: Reference::Slab,
    };
    let mut h = VelocityHistogram::new(spec.clone()).unwrap();
    h.add(&frame).unwrap();
    assert_eq!(h.counts(), [1, 1, 1]);
    assert_eq!((h.below(), h.above(), h.total()), (0, 0, 3));
    assert_eq!(h.density().unwrap(), [1.0 / 3.0; 3]);
    // Deviations from the mean s/3: 5s/3, −4s/3, −s/3, so μ₂ = 14s²/9, μ₃ = 20s³/27,
    // μ₄ = 98s⁴/27: skewness 10/(7√14), excess kurtosis 98·81/(27·196) − 3 = −3/2.
    let s = 0.6f64.sqrt();
    let m = h.moments().unwrap();
    println!("{m:?}");
    assert_eq!(m.count, 3);
    assert!(close(m.mean, s / 3.0, 1e-15));
    assert!(close(m.variance, 14.0 * 0.6 / 9.0, 1e-14));
    assert!(close(m.skewness, 10.0 / (7.0 * 14.0f64.sqrt()), 1e-13));
    assert!(close(m.excess_kurtosis, -1.5, 1e-13));

    // The same mean and temperature given as fixed values give the same histogram.
    let fixed = |temperature| VelocityHistogramSpec {
        reference: Reference::Fixed {
            velocity: [0.5, 0.0, 0.0],
            temperature,
        },
        ..spec.clone()
    };
    let mut f = VelocityHistogram::new(fixed(5.0 / 3.0)).unwrap();
    f.add(&frame).unwrap();
    assert_eq!(f.counts(), h.counts());
    assert!(close(f.moments().unwrap().variance, m.variance, 1e-14));
    // A colder reference, T_x = 0.6: w = 2/√0.6 ≈ 2.58 falls above the last edge,
    // −0.5·√(4/0.6) ≈ −1.29 below the first, 0 in [0, 1).
    let mut f = VelocityHistogram::new(fixed(0.6)).unwrap();
    f.add(&frame).unwrap();
    assert_eq!((f.counts(), f.below(), f.above()), (&[0, 1, 0][..], 1, 1));

    // The horizontal magnitude about u = (0.5, −1): c_h = (2, 2), (−0.5, −1), (0, 2) with
    // Σ m |c_h|² = 8 + 4·1.25 + 4 = 17, T_h = 17/6 and w = |c_h| √(m/T_h) = √(48/17),
    // √(30/17), √(24/17) ≈ 1.68, 1.33, 1.19.
    let mut r = VelocityHistogram::new(VelocityHistogramSpec {
        component: Component::Horizontal,
        edges: vec![0.0, 0.5, 1.0, 1.5, 2.0],
        ..spec
    })
    .unwrap();
    r.add(&frame).unwrap();
    let w = [48.0f64, 30.0, 24.0].map(|x| (x / 17.0).sqrt());
    assert!(close(
        r.moments().unwrap().mean,
        w.iter().sum::<f64>() / 3.0,
        1e-14
    ));
    assert_eq!(r.counts(), [0, 0, 2, 1]);
}

#[test]
fn an_empty_slab_has_no_histogram() {
    let mut g = Grains::default();
    g.push([0.5, 0.5, 0.5], [1.0, 0.0, 0.0], 1.0, 1.0);
    let frame = g.frame([1.0; 3], [true; 3]);
    let spec = VelocityHistogramSpec {
        component: Component::X,
        height: Height::Absolute,
        z0: 0.6,
        z1: 0.9,
        edges: vec![-1.0, 1.0],
        reference: Reference::Slab,
    };
    let mut h = VelocityHistogram::new(spec.clone()).unwrap();
    assert_invalid(h.moments(), "slab", "[0.6, 0.9)");
    h.add(&frame).unwrap();
    assert_invalid(h.density(), "slab", "[0.6, 0.9)");
    // One grain in the slab has no temperature of its own: the frame is skipped.
    let mut h = VelocityHistogram::new(VelocityHistogramSpec { z0: 0.0, ..spec }).unwrap();
    h.add(&frame).unwrap();
    assert_eq!((h.frames(), h.skipped(), h.total()), (1, 1, 0));
    assert_invalid(h.moments(), "slab", "[0, 0.9)");
}

#[test]
fn histogram_counts_add_over_frames() {
    let (a, b) = two_frames();
    let spec = VelocityHistogramSpec {
        component: Component::Z,
        height: Height::Absolute,
        z0: 0.0,
        z1: 4.0,
        edges: vec![-3.0, -1.0, 0.0, 1.0, 3.0],
        reference: Reference::Fixed {
            velocity: [0.0; 3],
            temperature: 1.0,
        },
    };
    let hist = |gs: &[&Grains]| {
        let mut h = VelocityHistogram::new(spec.clone()).unwrap();
        for g in gs {
            h.add(&g.frame([4.0; 3], [true, true, false])).unwrap();
        }
        h
    };
    let (ha, hb, hab) = (hist(&[&a]), hist(&[&b]), hist(&[&a, &b]));
    for k in 0..4 {
        assert_eq!(hab.counts()[k], ha.counts()[k] + hb.counts()[k]);
    }
    assert_eq!((hab.total(), hab.frames()), (100, 2));
}

#[test]
fn histograms_do_not_depend_on_the_thread_count() {
    let g = large_gas();
    same_for_any_thread_count(|| {
        let mut v = VelocityHistogram::new(VelocityHistogramSpec {
            component: Component::Horizontal,
            height: Height::Absolute,
            z0: 3.0,
            z1: 27.0,
            edges: vec![0.0, 0.5, 1.0, 2.0, 4.0],
            reference: Reference::Slab,
        })
        .unwrap();
        v.add(&g.frame([30.0; 3], [true; 3])).unwrap();
        v
    });
}

#[test]
fn bad_histogram_input_is_refused_by_name_and_value() {
    let hist = VelocityHistogramSpec {
        component: Component::X,
        height: Height::Absolute,
        z0: 0.0,
        z1: 1.0,
        edges: vec![0.0, 1.0],
        reference: Reference::Slab,
    };
    let with_edges = |edges: Vec<f64>| {
        VelocityHistogram::new(VelocityHistogramSpec {
            edges,
            ..hist.clone()
        })
    };
    assert_invalid(with_edges(vec![]), "edges", "0 edges");
    assert_invalid(with_edges(vec![1.0]), "edges", "1 edges");
    assert_invalid(with_edges(vec![0.0, 1.0, 1.0]), "edges[2]", "1");
    assert_invalid(with_edges(vec![0.0, 2.0, 1.0]), "edges[2]", "1");
    assert_invalid(with_edges(vec![f64::NAN, 1.0]), "edges[0]", "NaN");
    assert_invalid(
        VelocityHistogram::new(VelocityHistogramSpec {
            z1: 0.0,
            ..hist.clone()
        }),
        "z1",
        "0",
    );
    assert_invalid(
        VelocityHistogram::new(VelocityHistogramSpec {
            reference: Reference::Fixed {
                velocity: [0.0; 3],
                temperature: 0.0,
            },
            ..hist.clone()
        }),
        "temperature",
        "0",
    );
    assert_invalid("vertical".parse::<Component>(), "component", "vertical");
}

// Pair statistics.

/// The region, sampled grains and sums of pairs by direct O(N²) enumeration.
struct BruteForce {
    pairs: Vec<u64>,
    parallel: Vec<f64>,
    perpendicular: Vec<f64>,
    /// Σ |term|, the scale of the rounding in a sum.
    parallel_scale: Vec<f64>,
    perpendicular_scale: Vec<f64>,
}

/// Every pair of sampled grains, separations by the minimum image on periodic axes (never
/// vertically with a slab). Positions must already lie in [0, L) on periodic axes.
fn brute_force(frame: &Frame, spec: &PairSpec) -> BruteForce {
    let n_bins = (spec.r_max / spec.dr - 1e-9).ceil() as usize;
    let mut wrap = frame.periodic;
    let origin = match spec.height {
        Height::Absolute => 0.0,
        Height::AbovePlate => frame.plate_height,
    };
    let grains: Vec<usize> = (0..frame.n())
        .filter(|&i| match spec.slab {
            Some([z0, z1]) => {
                let z = frame.positions[3 * i + 2] - origin;
                z >= z0 && z < z1
            }
            None => true,
        })
        .collect();
    if spec.slab.is_some() {
        wrap[2] = false;
    }
    let v = |i: usize| [0, 1, 2].map(|a| frame.velocities[3 * i + a]);
    let mean = match spec.mean {
        MeanVelocity::Fixed(u) => u,
        MeanVelocity::Frame => {
            let mass: f64 = grains.iter().map(|&i| frame.masses[i]).sum();
            [0, 1, 2].map(|a| {
                grains
                    .iter()
                    .map(|&i| frame.masses[i] * v(i)[a])
                    .sum::<f64>()
                    / mass
            })
        }
    };
    let c = |i: usize| [0, 1, 2].map(|a| v(i)[a] - mean[a]);
    let mut out = BruteForce {
        pairs: vec![0; n_bins],
        parallel: vec![0.0; n_bins],
        perpendicular: vec![0.0; n_bins],
        parallel_scale: vec![0.0; n_bins],
        perpendicular_scale: vec![0.0; n_bins],
    };
    for (x, &i) in grains.iter().enumerate() {
        for &j in &grains[x + 1..] {
            let mut d = [0.0; 3];
            for a in 0..3 {
                d[a] = frame.positions[3 * j + a] - frame.positions[3 * i + a];
                if wrap[a] {
                    let l = frame.box_size[a];
                    d[a] -= l * (d[a] / l).round();
                }
            }
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r >= spec.r_max {
                continue;
            }
            let k = ((r / spec.dr) as usize).min(n_bins - 1);
            let (ci, cj) = (c(i), c(j));
            let along = |w: [f64; 3]| (w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / r;
            let parallel = along(ci) * along(cj);
            let dot = ci[0] * cj[0] + ci[1] * cj[1] + ci[2] * cj[2];
            let perpendicular = 0.5 * (dot - parallel);
            out.pairs[k] += 1;
            out.parallel[k] += parallel;
            out.perpendicular[k] += perpendicular;
            out.parallel_scale[k] += parallel.abs();
            out.perpendicular_scale[k] += perpendicular.abs();
        }
    }
    out
}

/// n random grains in [0, size) with normal velocities and masses 1 or 2.
fn random_grains(rng: &mut Rng, n: usize, size: [f64; 3]) -> Grains {
    let mut g = Grains::default();
    for k in 0..n {
        let p = size.map(|l| l * rng.uniform());
        let v = [rng.normal() + 0.3, rng.normal(), rng.normal() - 0.2];
        g.push(p, v, 1.0, if k % 2 == 0 { 1.0 } else { 2.0 });
    }
    g
}

#[test]
fn pair_sums_equal_a_brute_force_enumeration() {
    let mut rng = Rng::new(17);
    let frame_mean = PairSpec::new(2.9, 0.1);
    let cases = [
        // Walls below and above; cells of exactly 2 across the periodic axes.
        (
            "layer",
            [6.0, 7.0, 8.0],
            [true, true, false],
            300,
            frame_mean,
        ),
        // Two cells a side on a periodic cube: the neighbours on either side are one cell.
        (
            "cube, two cells",
            [6.0; 3],
            [true; 3],
            300,
            PairSpec {
                r_max: 2.95,
                dr: 0.25,
                mean: MeanVelocity::Fixed([0.1, 0.0, -0.3]),
                ..frame_mean
            },
        ),
        // Many more cells than grains: cells are widened.
        (
            "dilute",
            [40.0; 3],
            [true; 3],
            6000,
            PairSpec::new(0.95, 0.05),
        ),
        // Walls all round.
        (
            "closed box",
            [5.0, 6.0, 7.0],
            [false; 3],
            400,
            PairSpec::new(4.9, 0.3),
        ),
        // A slab above the plate, not wrapped vertically though the box is.
        (
            "slab",
            [6.0, 6.0, 8.0],
            [true; 3],
            400,
            PairSpec {
                r_max: 2.5,
                dr: 0.2,
                height: Height::AbovePlate,
                slab: Some([1.5, 4.5]),
                mean: MeanVelocity::Frame,
            },
        ),
    ];
    for (name, size, periodic, n, spec) in cases {
        let g = random_grains(&mut rng, n, size);
        let mut frame = g.frame(size, periodic);
        frame.plate_height = 0.7;
        let mut p = PairCorrelation::new(spec).unwrap();
        p.add(&frame).unwrap();
        let exact = brute_force(&frame, &spec);
        assert_eq!(p.n_bins(), exact.pairs.len(), "{name}");
        let total: u64 = exact.pairs.iter().sum();
        println!("{name}: {total} pairs in {} bins", p.n_bins());
        assert!(total > 500, "{name}: too few pairs to test anything");
        for (k, b) in p.bins().iter().enumerate() {
            assert_eq!(b.pairs, exact.pairs[k], "{name}, bin {k}");
            if b.pairs == 0 {
                assert!(b.parallel.is_nan() && b.perpendicular.is_nan());
                continue;
            }
            let count = b.pairs as f64;
            let par = exact.parallel[k] / count;
            let perp = exact.perpendicular[k] / count;
            let tol = |scale: f64| 1e-12 * scale / count;
            assert!(
                (b.parallel - par).abs() <= tol(exact.parallel_scale[k]),
                "{name}, bin {k}: parallel {} vs {par}",
                b.parallel
            );
            assert!(
                (b.perpendicular - perp).abs() <= tol(exact.perpendicular_scale[k]),
                "{name}, bin {k}: perpendicular {} vs {perp}",
                b.perpendicular
            );
        }
    }
}

#[test]
fn a_cubic_lattice_has_its_shells_and_its_checkerboard_correlations() {
    // 6³ sites of spacing a = 1.5 in a periodic cube of side 9, velocity ±x̂ by the parity of
    // the site. A shell of sites (i, j, k)·a holds z sites per grain at distance a√(i²+j²+k²);
    // its pairs have c₁·c₂ = (−1)^(i+j+k) and, by cubic symmetry, ⟨n_x²⟩ = 1/3, so that
    // ⟨c₁∥c₂∥⟩ = ½⟨c₁⊥·c₂⊥⟩ = (−1)^(i+j+k)/3.
    let (a, sites) = (1.5, 6);
    let mut g = Grains::default();
    for i in 0..sites {
        for j in 0..sites {
            for k in 0..sites {
                let sign = if (i + j + k) % 2 == 0 { 1.0 } else { -1.0 };
                let p = [i, j, k].map(|x| a * x as f64);
                g.push(p, [sign, 0.0, 0.0], 1.0, 1.0);
            }
        }
    }
    let n = g.diameters.len() as f64;
    let l = a * sites as f64;
    let mut p = PairCorrelation::new(PairSpec::new(4.0, 0.13)).unwrap();
    p.add(&g.frame([l; 3], [true; 3])).unwrap();
    // (squared distance in a², sites per grain, parity): 3a = 4.5 lies beyond r_max = 4.
    let shells = [
        (1.0, 6.0, -1.0),
        (2.0, 12.0, 1.0),
        (3.0, 8.0, -1.0),
        (4.0, 6.0, 1.0),
        (5.0, 24.0, -1.0),
        (6.0, 24.0, 1.0),
    ];
    let mut expected = vec![None; p.n_bins()];
    for (d2, z, parity) in shells {
        let r: f64 = a * f64::sqrt(d2);
        expected[(r / 0.13) as usize] = Some((n * z / 2.0, parity / 3.0));
    }
    for (k, b) in p.bins().iter().enumerate() {
        match expected[k] {
            Some((pairs, correlation)) => {
                println!(
                    "[{:.2}, {:.2}): {} pairs, g = {:.3}, parallel {}, perpendicular {}",
                    b.r_lo, b.r_hi, b.pairs, b.radial_distribution, b.parallel, b.perpendicular
                );
                assert_eq!(b.pairs as f64, pairs, "bin {k}");
                assert!(close(b.parallel, correlation, 1e-12));
                assert!(close(b.perpendicular, correlation, 1e-12));
                // Uniform points would put N(N − 1)/(2V)·4π(r_hi³ − r_lo³)/3 pairs here.
                let ideal = n * (n - 1.0) / (2.0 * l.powi(3)) * 4.0 * PI / 3.0
                    * (b.r_hi.powi(3) - b.r_lo.powi(3));
                assert!(close(b.ideal_pairs, ideal, 1e-12));
                assert!(close(b.radial_distribution, pairs / ideal, 1e-12));
            }
            None => assert_eq!(b.pairs, 0, "bin {k}"),
        }
    }
    assert_eq!(p.edges().last(), Some(&4.0));
}

#[test]
fn three_hand_placed_grains_give_their_exact_pair_products() {
    // Grains 1 and 2 meet across the periodic face x = 0: d = (−1, 0, 0). Grain 3 sits 1.2
    // above grain 1, and at d = (1, 0, 1.2) from grain 2 through the same face.
    let mut g = Grains::default();
    g.push([0.5, 2.0, 2.0], [1.0, 2.0, 3.0], 1.0, 1.0);
    g.push([3.5, 2.0, 2.0], [4.0, 5.0, 6.0], 1.0, 1.0);
    g.push([0.5, 2.0, 3.2], [0.0, 0.0, 1.0], 1.0, 1.0);
    let mut p = PairCorrelation::new(PairSpec {
        mean: MeanVelocity::Fixed([0.0; 3]),
        ..PairSpec::new(2.0, 0.5)
    })
    .unwrap();
    p.add(&g.frame([4.0; 3], [true; 3])).unwrap();
    // [1, 1.5): pair 1–2 with c∥ products (−1)(−4) = 4 and ½(32 − 4) = 14; pair 1–3 with 3·1
    // and ½(3 − 3) = 0.
    let b = p.bin(2);
    println!("{b:?}");
    assert_eq!(b.pairs, 2);
    assert_eq!((b.parallel, b.perpendicular), (3.5, 7.0));
    assert!(close(b.parallel_error, (0.25f64 / 2.0).sqrt(), 1e-15));
    assert!(close(b.perpendicular_error, (49.0f64 / 2.0).sqrt(), 1e-15));
    // [1.5, 2): pair 2–3 at √2.44 with c₂·n = 11.2/√2.44 and c₃·n = 1.2/√2.44.
    let b = p.bin(3);
    let parallel = 11.2 * 1.2 / 2.44;
    assert_eq!(b.pairs, 1);
    assert!(close(b.parallel, parallel, 1e-14));
    assert!(close(b.perpendicular, 0.5 * (6.0 - parallel), 1e-14));
    assert_eq!((p.bin(0).pairs, p.bin(1).pairs), (0, 0));
    assert!(p.bin(0).parallel.is_nan());
    // Three points in 64σ³: N(N − 1)/(2V)·4π(2³ − 1.5³)/3 uniform pairs in the last bin.
    let ideal = 3.0 / 64.0 * 4.0 * PI / 3.0 * (8.0 - 3.375);
    assert!(close(p.bin(3).ideal_pairs, ideal, 1e-14));
}

/// Largest |g − 1| over the bins, in units of the error given.
fn worst_deviation(values: impl Iterator<Item = (f64, f64)>) -> f64 {
    values.fold(0.0f64, |w, (x, e)| w.max((x - 1.0).abs() / e))
}

#[test]
fn independent_maxwellian_velocities_are_uncorrelated_and_uniform_points_have_g_one() {
    let mut rng = Rng::new(29);
    let g = ideal_gas(&mut rng, 20_000, 30.0);
    let frame = g.frame([30.0; 3], [true; 3]);
    for mean in [MeanVelocity::Frame, MeanVelocity::Fixed([0.0; 3])] {
        let mut p = PairCorrelation::new(PairSpec {
            mean,
            ..PairSpec::new(5.0, 0.25)
        })
        .unwrap();
        p.add(&frame).unwrap();
        let bins = p.bins();
        let pairs: u64 = bins.iter().map(|b| b.pairs).sum();
        let (mut par, mut perp) = (0.0f64, 0.0f64);
        for b in &bins {
            par = par.max(b.parallel.abs() / b.parallel_error);
            perp = perp.max(b.perpendicular.abs() / b.perpendicular_error);
            // Unit temperature: each product has variance ⟨c_x²⟩² = 1, ¼·2 = ½ across.
            let n = b.pairs as f64;
            assert!(relative(b.parallel_error, 1.0 / n.sqrt(), 0.1));
            assert!(relative(
                b.perpendicular_error,
                0.5f64.sqrt() / n.sqrt(),
                0.1
            ));
        }
        let worst_g = worst_deviation(
            bins.iter()
                .map(|b| (b.radial_distribution, b.radial_distribution_error)),
        );
        println!(
            "{mean:?}: {pairs} pairs; largest |parallel| {par:.2}, |perpendicular| {perp:.2}, \
             |g − 1| {worst_g:.2} standard errors"
        );
        assert!(par < 4.0 && perp < 4.0 && worst_g < 4.0);
    }
}

#[test]
fn uniform_points_between_walls_and_in_a_slab_have_g_one() {
    // On a bounded axis separations near r_max fit half as often as in a periodic box; the
    // normalisation must allow for it. Pair counts of one frame covary through the walls, so
    // the error is taken from the scatter between independent frames.
    let mut rng = Rng::new(31);
    let cases = [
        (
            "walls in x and z",
            [20.0; 3],
            [false, true, false],
            PairSpec::new(10.0, 1.0),
        ),
        (
            "walls all round",
            [14.0; 3],
            [false; 3],
            PairSpec::new(7.0, 0.7),
        ),
        (
            "slab of a periodic box",
            [20.0; 3],
            [true; 3],
            PairSpec {
                slab: Some([5.0, 12.0]),
                ..PairSpec::new(6.0, 0.6)
            },
        ),
    ];
    let frames = 24;
    for (name, size, periodic, spec) in cases {
        let mut all = PairCorrelation::new(spec).unwrap();
        let mut each: Vec<Vec<f64>> = Vec::new();
        for _ in 0..frames {
            let g = random_grains(&mut rng, 2000, size);
            let frame = g.frame(size, periodic);
            let mut one = PairCorrelation::new(spec).unwrap();
            one.add(&frame).unwrap();
            all.add(&frame).unwrap();
            each.push(one.bins().iter().map(|b| b.radial_distribution).collect());
        }
        let k = frames as f64;
        let worst = worst_deviation((0..all.n_bins()).map(|b| {
            let mean = each.iter().map(|g| g[b]).sum::<f64>() / k;
            let var = each.iter().map(|g| (g[b] - mean).powi(2)).sum::<f64>() / (k - 1.0);
            (mean, (var / k).sqrt())
        }));
        let last = all.bin(all.n_bins() - 1);
        println!(
            "{name}: |g − 1| at most {worst:.2} standard errors; last bin g = {:.4} ± {:.4}",
            last.radial_distribution, last.radial_distribution_error
        );
        assert!(worst < 4.0, "{name}");
        // The accumulated frames give the pooled ratio.
        let pooled = all.bin(3);
        assert_eq!(pooled.samples, frames as u64);
        assert!(close(
            pooled.radial_distribution,
            pooled.pairs as f64 / pooled.ideal_pairs,
            1e-15
        ));
    }
}

#[test]
fn pair_statistics_do_not_depend_on_the_thread_count() {
    let g = large_gas();
    same_for_any_thread_count(|| {
        let mut p = PairCorrelation::new(PairSpec::new(2.5, 0.1)).unwrap();
        p.add(&g.frame([30.0; 3], [true; 3])).unwrap();
        p
    });
}

#[test]
fn bad_pair_input_is_refused_by_name_and_value() {
    let spec = PairSpec::new(1.0, 0.1);
    for (r_max, text) in [(0.0, "0"), (-1.0, "-1"), (f64::NAN, "NaN")] {
        assert_invalid(
            PairCorrelation::new(PairSpec { r_max, ..spec }),
            "r_max",
            text,
        );
    }
    for (dr, text) in [(0.0, "0"), (f64::NAN, "NaN"), (1e-9, "0.000000001")] {
        assert_invalid(PairCorrelation::new(PairSpec { dr, ..spec }), "dr", text);
    }
    assert_invalid(
        PairCorrelation::new(PairSpec {
            slab: Some([2.0, 1.0]),
            ..spec
        }),
        "slab[1]",
        "1",
    );
    assert_invalid(
        PairCorrelation::new(PairSpec {
            mean: MeanVelocity::Fixed([0.0, f64::NAN, 0.0]),
            ..spec
        }),
        "mean[1]",
        "NaN",
    );

    // r_max against the box of the frame: half a periodic length, a whole bounded one, the
    // slab's thickness.
    let mut g = Grains::default();
    g.push([1.0, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    g.push([2.0, 1.0, 1.0], [0.0; 3], 1.0, 1.0);
    let add = |spec: PairSpec, size: [f64; 3], periodic: [bool; 3]| {
        PairCorrelation::new(spec)
            .unwrap()
            .add(&g.frame(size, periodic))
    };
    let r = |r_max| PairSpec::new(r_max, 0.1);
    assert!(add(r(2.0), [10.0, 4.0, 10.0], [true; 3]).is_ok());
    assert_invalid(add(r(2.5), [10.0, 4.0, 10.0], [true; 3]), "r_max", "2.5");
    assert!(add(r(3.0), [3.0, 10.0, 10.0], [false, true, true]).is_ok());
    assert_invalid(
        add(r(3.5), [3.0, 10.0, 10.0], [false, true, true]),
        "r_max",
        "3.5",
    );
    let slab = PairSpec {
        slab: Some([0.0, 1.0]),
        ..r(1.5)
    };
    assert_invalid(add(slab, [10.0; 3], [true; 3]), "r_max", "1.5");

    // Two sampled grains at one place.
    g.push([2.0, 1.0, 1.0], [1.0; 3], 1.0, 1.0);
    let mut p = PairCorrelation::new(r(2.0)).unwrap();
    assert_invalid(
        p.add(&g.frame([10.0; 3], [true; 3])),
        "positions[2]",
        "[2.0, 1.0, 1.0]",
    );
    assert_eq!(p.frames(), 0);
}

// A live run.

#[test]
fn every_observable_reads_a_snapshot_of_a_live_layer() {
    // A shaken rough layer between walls in x, of two species of different inertia factors.
    let scene = presets::vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 8.0,
        container: LayerContainer::Box {
            x: Side::Walls,
            y: Side::Periodic,
        },
        depth: 3.0,
        species: vec![
            Species::unit(),
            Species {
                diameter: 1.2,
                mass: 1.728,
                inertia_factor: 0.5,
            },
        ],
        composition: vec![0.5, 0.5],
        ..VibratedLayer::default()
    })
    .unwrap();
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(12.0, u64::MAX).unwrap();
    let snapshot = Snapshot::of(&sim);
    let periodic = periodic_axes(&sim.scene().container);
    assert_eq!(periodic, [false, true, false]);
    let k = inertia_factors(sim.scene(), &snapshot).unwrap();
    for (i, &s) in snapshot.species.iter().enumerate() {
        assert_eq!(k[i], [0.4, 0.5][s as usize]);
    }
    assert!(k.contains(&0.5) && k.contains(&0.4));
    let mut stray = snapshot.clone();
    stray.species[3] = 2;
    assert_invalid(inertia_factors(sim.scene(), &stray), "species[3]", "2");
    let frame = Frame {
        inertia_factors: Some(&k),
        ..Frame::of(&snapshot, periodic)
    };
    let n = snapshot.n();
    let [lx, ly, _] = snapshot.box_size;
    println!(
        "{n} grains at t = {}, phase {:.3}, plate at {:.4}",
        snapshot.time, snapshot.phase, snapshot.plate_height
    );

    // Heights above the plate: the volume of every grain, and one slab holding them all with
    // the rotational temperature summed by hand, I = K m σ²/4.
    let dz = 0.25;
    let mut s = SlabFields::new(SlabSpec {
        height: Height::AbovePlate,
        ..SlabSpec::heights(0.0, 400.0, dz)
    })
    .unwrap();
    s.add(&frame).unwrap();
    let volume: f64 = s
        .bins()
        .iter()
        .map(|b| b.volume_fraction * lx * ly * dz)
        .sum();
    let grain_volume: f64 = snapshot
        .diameters
        .iter()
        .map(|d| PI * d * d * d / 6.0)
        .sum();
    assert!(close(volume, grain_volume, 1e-12));
    let mut whole = SlabFields::new(SlabSpec {
        height: Height::AbovePlate,
        ..SlabSpec::heights(0.0, 400.0, 400.0)
    })
    .unwrap();
    whole.add(&frame).unwrap();
    let w = snapshot.angular_velocities.as_ref().unwrap();
    let rotational: f64 = (0..n)
        .map(|i| {
            let inertia = 0.25 * k[i] * snapshot.masses[i] * snapshot.diameters[i].powi(2);
            inertia * (w[3 * i].powi(2) + w[3 * i + 1].powi(2) + w[3 * i + 2].powi(2))
        })
        .sum::<f64>()
        / (3.0 * n as f64);
    let b = whole.bin(0, 0);
    println!(
        "T = {:.4}, T_rot = {:.4}",
        b.temperature, b.temperature_rotational
    );
    assert_eq!(b.grain_samples, n as u64);
    assert!(close(b.temperature_rotational, rotational, 1e-12));

    // The grid counts every grain and carries the total momentum.
    let mut h = HorizontalFields::new(GridSpec {
        height: Height::AbovePlate,
        nx: 10,
        ny: 1,
        quantile: 0.0,
    })
    .unwrap();
    h.add(&frame).unwrap();
    let cells = h.cells();
    assert_eq!(cells.iter().map(|c| c.number).sum::<f64>(), n as f64);
    for a in 0..3 {
        let total: f64 = (0..n)
            .map(|i| snapshot.masses[i] * snapshot.velocities[3 * i + a])
            .sum();
        let grid: f64 = cells.iter().map(|c| c.momentum[a]).sum();
        assert!((grid - total).abs() <= 1e-12 * (1.0 + total.abs()), "{a}");
    }

    // The histogram samples every grain in its slab.
    let mut v = VelocityHistogram::new(VelocityHistogramSpec {
        component: Component::Z,
        height: Height::AbovePlate,
        z0: 0.0,
        z1: 3.0,
        edges: (0..=16).map(|k| -4.0 + 0.5 * k as f64).collect(),
        reference: Reference::Slab,
    })
    .unwrap();
    v.add(&frame).unwrap();
    let in_slab = (0..n)
        .filter(|&i| {
            let z = snapshot.positions[3 * i + 2] - snapshot.plate_height;
            (0.0..3.0).contains(&z)
        })
        .count();
    assert_eq!(v.total(), in_slab as u64);
    println!("vertical velocity in [0, 3): {:?}", v.moments().unwrap());

    // Pairs near the plate, against the brute-force enumeration.
    let spec = PairSpec {
        height: Height::AbovePlate,
        slab: Some([0.0, 3.0]),
        ..PairSpec::new(3.0, 0.25)
    };
    let mut p = PairCorrelation::new(spec).unwrap();
    p.add(&frame).unwrap();
    let exact = brute_force(&frame, &spec);
    for (k, b) in p.bins().iter().enumerate() {
        assert_eq!(b.pairs, exact.pairs[k], "bin {k}");
        if b.pairs > 0 {
            let tol = 1e-12 * exact.parallel_scale[k] / b.pairs as f64;
            assert!((b.parallel - exact.parallel[k] / b.pairs as f64).abs() <= tol);
        }
    }
    // Hard spheres of diameter 1σ and more: no pair in the bins below 0.75σ.
    assert!(p.bins().iter().take(3).all(|b| b.pairs == 0));
}

/// Running averages survive a round trip through bytes exactly, and go on averaging as if
/// never stopped; bytes of another kind or cut short are refused.
#[test]
fn accumulators_round_trip_through_bytes_and_go_on_exactly() {
    use granular_core::observables::{from_bytes, to_bytes};
    let mut sim =
        Simulation::new(granular_core::presets::elastic_gas(400, 0.2, 3).unwrap()).unwrap();
    let periodic = periodic_axes(&sim.scene().container);
    let side = sim.scene().container.size[2];
    let mut slabs = SlabFields::new(SlabSpec::heights(0.0, side, side / 7.0)).unwrap();
    let mut pairs = PairCorrelation::new(PairSpec::new(3.0, 0.1)).unwrap();
    let mut frames = Vec::new();
    for k in 1..=4 {
        sim.advance(k as f64, u64::MAX).unwrap();
        frames.push(Snapshot::of(&sim));
    }
    for f in &frames[..2] {
        slabs.add(&Frame::of(f, periodic)).unwrap();
        pairs.add(&Frame::of(f, periodic)).unwrap();
    }
    let mut slabs_again: SlabFields = from_bytes(&to_bytes(&slabs).unwrap()).unwrap();
    let mut pairs_again: PairCorrelation = from_bytes(&to_bytes(&pairs).unwrap()).unwrap();
    for f in &frames[2..] {
        slabs.add(&Frame::of(f, periodic)).unwrap();
        slabs_again.add(&Frame::of(f, periodic)).unwrap();
        pairs.add(&Frame::of(f, periodic)).unwrap();
        pairs_again.add(&Frame::of(f, periodic)).unwrap();
    }
    assert_eq!(slabs, slabs_again);
    assert_eq!(pairs, pairs_again);
    let bytes = to_bytes(&slabs).unwrap();
    assert!(from_bytes::<PairCorrelation>(&bytes).is_err());
    let err = from_bytes::<SlabFields>(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(err.to_string().contains("accumulator"), "{err}");
}
