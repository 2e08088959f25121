//! Ready-made scenes. Each checks its own arguments first, naming them as a caller spells them.

use std::f64::consts::PI;

use crate::collision::{Material, RestitutionLaw};
use crate::error::{check_positive, check_range, Error, Result};
use crate::plate::Drive;
use crate::rng::Rng;
use crate::scene::{
    Change, Collapse, Container, Grains, Heating, Scene, Setting, Shape, Side, Species, Vertical,
};

/// Elastic smooth hard spheres in a periodic cube, no gravity, at temperature T = 1
/// (m⟨v_x²⟩ = 1), zero total momentum, starting from a face-centred cubic lattice.
pub fn elastic_gas(n: usize, packing_fraction: f64, seed: u64) -> Result<Scene> {
    if !(2..=crate::scene::MAX_GRAINS).contains(&n) {
        return Err(Error::invalid(
            "n",
            n,
            format!("between 2 and {} grains", crate::scene::MAX_GRAINS),
        ));
    }
    check_range("packing_fraction", packing_fraction, 1e-9, 0.74)?;
    if packing_fraction == 0.0 {
        return Err(Error::invalid(
            "packing_fraction",
            0,
            "must be greater than 0",
        ));
    }
    let side = (n as f64 * PI / 6.0 / packing_fraction).cbrt();
    let mut rng = Rng::new(seed);
    let positions = fcc_sites(n, side, packing_fraction)?;
    let velocities = thermal_velocities(n, 1.0, &mut rng);
    let container = Container::new(
        [side; 3],
        Side::Periodic,
        Side::Periodic,
        Vertical::Periodic,
    );
    let scene = Scene {
        container,
        gravity: 0.0,
        drive: None,
        species: vec![Species::unit()],
        grain_grain: Material::smooth_elastic(),
        grain_wall: Material::smooth_elastic(),
        pair_materials: Vec::new(),
        wall_materials: Vec::new(),
        collapse: Collapse::with_contact_time(0.0),
        schedule: Vec::new(),
        heating: None,
        numerics: Default::default(),
        seed,
        grains: Grains::of_one_species(positions, velocities),
    };
    scene.validate()?;
    Ok(scene)
}

/// Smooth grains with a constant restitution e in a periodic cube without gravity, starting
/// as [`elastic_gas`] does (T = 1): the homogeneous cooling state of the seed's chapter 5.
/// Collapse protection is the TC model at its default t_c.
pub fn free_cooling(n: usize, packing_fraction: f64, restitution: f64, seed: u64) -> Result<Scene> {
    check_range("restitution", restitution, 0.0, 1.0)?;
    let mut scene = elastic_gas(n, packing_fraction, seed)?;
    let material = Material {
        restitution,
        law: RestitutionLaw::Constant,
        friction: 0.0,
        beta0: -1.0,
    };
    scene.grain_grain = material;
    scene.grain_wall = material;
    scene.collapse = Collapse::default();
    scene.validate()?;
    Ok(scene)
}

/// van Noije–Ernst Sonine coefficient a₂ of white-noise-heated inelastic hard spheres in d = 3
/// (seed eq. 5.12), for a dilute homogeneous gas to first order in Sonine polynomials.
/// Simulated gases at φ = 0.005 give 0.0261 at e = 0.5 and −0.0127 at e = 0.9 (against 0.0256
/// and −0.0118); denser ones lie above it (at e = 0.5, about 0.029 at φ = 0.0429).
pub fn sonine_a2_heated(restitution: f64) -> f64 {
    let (e, d) = (restitution, 3.0);
    16.0 * (1.0 - e) * (1.0 - 2.0 * e * e)
        / (73.0 + 56.0 * d - 24.0 * e * d - 105.0 * e + 30.0 * (1.0 - e) * e * e)
}

/// van Noije–Ernst Sonine coefficient a₂ of the homogeneous cooling state in d = 3.
pub fn sonine_a2_cooling(restitution: f64) -> f64 {
    let (e, d) = (restitution, 3.0);
    16.0 * (1.0 - e) * (1.0 - 2.0 * e * e)
        / (9.0 + 24.0 * d + (8.0 * d - 41.0) * e + 30.0 * (1.0 - e) * e * e)
}

/// Carnahan–Starling contact value g(σ) at packing fraction φ.
pub fn contact_value(packing_fraction: f64) -> f64 {
    let phi = packing_fraction;
    (1.0 - 0.5 * phi) / (1.0 - phi).powi(3)
}

/// Enskog collision frequency per grain, 4nσ²g(σ)√(πT/m), for unit grains.
pub fn enskog_collision_frequency(packing_fraction: f64, temperature: f64) -> f64 {
    let number_density = packing_fraction * 6.0 / PI;
    4.0 * number_density * contact_value(packing_fraction) * (PI * temperature).sqrt()
}

/// A white-noise-heated gas (seed 5.2): [`free_cooling`]'s grains with the heating strength
/// that balances their collisional loss at T = 1: F = (1 − e²)(1 + 3a₂/16)/3 · ν_E(1), a₂
/// from van Noije and Ernst. The gas settles near T = 1 (1.001 ± 0.001 at e = 0.9, φ = 0.0429);
/// denser or more inelastic gases lose less than Enskog's estimate and settle warmer (2000
/// grains at e = 0.5: T = 1.020 at φ = 0.0429, 1.12 at φ = 0.214).
pub fn heated_gas(n: usize, packing_fraction: f64, restitution: f64, seed: u64) -> Result<Scene> {
    let mut scene = free_cooling(n, packing_fraction, restitution, seed)?;
    let e = restitution;
    let a2 = sonine_a2_heated(e);
    let loss = (1.0 - e * e) * (1.0 + 3.0 * a2 / 16.0) / 3.0;
    let strength = loss * enskog_collision_frequency(packing_fraction, 1.0);
    if strength == 0.0 {
        return Err(Error::invalid(
            "restitution",
            restitution,
            "an elastic gas loses no energy to balance; use elastic_gas",
        ));
    }
    scene.heating = Some(Heating {
        strength,
        kick_interval: None,
        pairs: 1,
    });
    scene.validate()?;
    Ok(scene)
}

/// Elastic smooth hard spheres at a random, disordered packing fraction up to about 0.63:
/// random positions in the periodic cube relaxed by repeatedly pushing every overlapping pair
/// apart along its line of centres (slightly inflated, so that the final grains have gaps),
/// then thermal velocities as in [`elastic_gas`].
pub fn random_packing(n: usize, packing_fraction: f64, seed: u64) -> Result<Scene> {
    check_range("packing_fraction", packing_fraction, 1e-9, 0.63)?;
    let mut scene = elastic_gas(n, packing_fraction.min(0.5), seed)?;
    let side = (n as f64 * PI / 6.0 / packing_fraction).cbrt();
    scene.container.size = [side; 3];
    let mut rng = Rng::new(seed ^ 0x5EED_5EED_5EED);
    let mut positions: Vec<glam::DVec3> = (0..n)
        .map(|_| glam::DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * side)
        .collect();
    // Pushing apart grains of diameter 1 + 1e-3 until they overlap by less than 1e-3 leaves
    // unit grains with gaps.
    let margin = 1e-3;
    let inflated = 1.0 + margin;
    let mut grid = crate::cells::Grid::new(&scene, inflated);
    let mut push = vec![glam::DVec3::ZERO; n];
    const SWEEPS: usize = 20_000;
    for sweep in 0..=SWEEPS {
        if sweep == SWEEPS {
            return Err(Error::invalid(
                "packing_fraction",
                packing_fraction,
                "did not relax to a packing without overlaps; use at most 0.62",
            ));
        }
        grid.fill(&positions);
        push.iter_mut().for_each(|p| *p = glam::DVec3::ZERO);
        let mut worst = 0.0f64;
        for i in 0..n {
            grid.for_each_neighbour(grid.cell_of(i), |j, shift| {
                if j <= i {
                    return;
                }
                let d = positions[i] - (positions[j] + shift);
                let r = d.length();
                let overlap = inflated - r;
                if overlap > 0.0 {
                    worst = worst.max(overlap);
                    let normal = if r > 0.0 { d / r } else { glam::DVec3::X };
                    push[i] += 0.5 * overlap * normal;
                    push[j] -= 0.5 * overlap * normal;
                }
            });
        }
        if worst < margin {
            break;
        }
        for (p, dp) in positions.iter_mut().zip(&push) {
            *p = (*p + *dp).rem_euclid(glam::DVec3::splat(side));
        }
    }
    scene.grains.positions = positions
        .iter()
        .map(|p| {
            let mut a = p.to_array();
            // rem_euclid can round up to the side itself.
            a.iter_mut().for_each(|x| {
                if *x >= side {
                    *x -= side
                }
            });
            a
        })
        .collect();
    scene.validate()?;
    Ok(scene)
}

/// `n` sites of a face-centred cubic lattice filling a periodic cube of side `side`, spread
/// evenly over the 4m³ sites of the smallest lattice that holds them.
fn fcc_sites(n: usize, side: f64, packing_fraction: f64) -> Result<Vec<[f64; 3]>> {
    let mut m = 1usize;
    while 4 * m * m * m < n {
        m += 1;
    }
    let a = side / m as f64;
    if a / 2f64.sqrt() < 1.0 {
        // Largest φ with nearest neighbours (a/√2) at contact: π/6 · n / (a³ with a = √2).
        let reachable = PI / 6.0 * n as f64 / (2.0 * 2f64.sqrt() * (m * m * m) as f64);
        return Err(Error::invalid(
            "packing_fraction",
            packing_fraction,
            format!(
                "too dense for a lattice start with this n (at most {reachable:.3}); choose n = 4m³ for up to 0.74"
            ),
        ));
    }
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let total = 4 * m * m * m;
    let site = |k: usize| {
        let b = basis[k % 4];
        let c = k / 4;
        let (ix, iy, iz) = (c % m, (c / m) % m, c / (m * m));
        [
            (ix as f64 + b[0] + 0.25) * a,
            (iy as f64 + b[1] + 0.25) * a,
            (iz as f64 + b[2] + 0.25) * a,
        ]
    };
    Ok((0..n).map(|k| site(k * total / n)).collect())
}

/// Gaussian velocities at temperature `temperature` (unit mass) with zero mean.
fn thermal_velocities(n: usize, temperature: f64, rng: &mut Rng) -> Vec<[f64; 3]> {
    let mut v: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.normal(), rng.normal(), rng.normal()])
        .collect();
    let mut mean = [0.0; 3];
    for vi in &v {
        for a in 0..3 {
            mean[a] += vi[a] / n as f64;
        }
    }
    let mut sq = 0.0;
    for vi in &mut v {
        for a in 0..3 {
            vi[a] -= mean[a];
            sq += vi[a] * vi[a];
        }
    }
    let scale = (3.0 * n as f64 * temperature / sq).sqrt();
    for vi in &mut v {
        for c in vi.iter_mut() {
            *c *= scale;
        }
    }
    v
}

/// The outline of a vibrated layer's container.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LayerContainer {
    /// An lx × ly box, each horizontal axis periodic or walled.
    Box { x: Side, y: Side },
    /// A vertical cylinder of this diameter, in σ (the seed's circular containers, 294σ).
    Cylinder { diameter: f64 },
}

/// The seed's quasi-static ramp (section 4.4.1) as a schedule: Γ goes from `from` to `to` in
/// steps of `step`, one step every `every_cycles` drive cycles, each at phase 0 (where the
/// plate is at its rest height whatever Γ, so the change is immediate); with `back`, it then
/// returns to `from` the same way. The scene's own Γ is `from`.
pub fn gamma_ramp(
    from: f64,
    to: f64,
    step: f64,
    every_cycles: u64,
    back: bool,
) -> Result<Vec<Change>> {
    check_positive("from", from)?;
    check_positive("to", to)?;
    check_positive("step", step)?;
    if every_cycles == 0 {
        return Err(Error::invalid(
            "every_cycles",
            0.0,
            "must be at least 1 (cycles between steps)",
        ));
    }
    let steps = ((to - from).abs() / step).round() as u64;
    if steps == 0 || steps > 1_000_000 {
        return Err(Error::invalid(
            "step",
            step,
            format!(
                "must divide |to - from| = {} into 1 to 10^6 steps",
                (to - from).abs()
            ),
        ));
    }
    // Each value is computed from the ends, so the ramp lands exactly on `to` and back on `from`.
    let level = |k: u64| from + (to - from) * k as f64 / steps as f64;
    let down = (1..=steps).map(|k| (k, level(k)));
    let up = (1..=steps).map(|k| (steps + k, level(steps - k)));
    let changes = down.chain(up.take(if back { steps as usize } else { 0 }));
    Ok(changes
        .map(|(k, gamma)| Change {
            cycle: k * every_cycles,
            phase: 0.0,
            set: Setting::Gamma(gamma),
        })
        .collect())
}

/// Parameters of a vibrated layer, named as in the Python API.
#[derive(Debug, Clone, PartialEq)]
pub struct VibratedLayer {
    /// Horizontal extent along x and y, in σ (ignored for a cylinder).
    pub lx: f64,
    pub ly: f64,
    pub container: LayerContainer,
    /// Side walls (and lid) move with the plate, as a shaken container's do.
    pub walls_shake: bool,
    /// Layer depth N (H = Nσ): the layer holds as many grains as fill N·area·σ at one grain
    /// volume per σ³ of the reference grain (for mixtures: of the mean grain volume).
    pub depth: f64,
    /// Γ = A(2πf)²/g.
    pub gamma: f64,
    /// f* = f·√(H/g).
    pub f_star: f64,
    /// A₂/A of the subharmonic term A₂ sin(πft + Δφ).
    pub subharmonic: f64,
    /// Δφ, radians.
    pub phase: f64,
    /// The species (empty: one species of unit grains) and their number fractions.
    pub species: Vec<Species>,
    pub composition: Vec<f64>,
    /// e0 of the velocity-dependent restitution, grain–grain and grain–wall.
    pub restitution: f64,
    /// μ, grain–grain and grain–wall.
    pub friction: f64,
    /// β0, grain–grain and grain–wall.
    pub beta0: f64,
    pub seed: u64,
}

impl Default for VibratedLayer {
    /// The seed's quasi-2d layer of section 4.4.1, at Γ = 3.
    fn default() -> Self {
        VibratedLayer {
            lx: 200.0,
            ly: 10.0,
            container: LayerContainer::Box {
                x: Side::Periodic,
                y: Side::Periodic,
            },
            walls_shake: true,
            depth: 4.45,
            gamma: 3.0,
            f_star: 0.3,
            subharmonic: 0.0,
            phase: 0.0,
            species: Vec::new(),
            composition: Vec::new(),
            restitution: 0.7,
            friction: 0.5,
            beta0: 0.35,
            seed: 1,
        }
    }
}

/// Horizontal and vertical lattice spacing of the initial layer, in σ.
const LATTICE_SPACING: f64 = 1.1;

/// A layer of grains on a plate shaken as A·sin(2πft) (+ A₂ sin(πft + Δφ)), in a box or a
/// cylinder, with small random velocities; they fall onto the plate as the run starts.
/// One species of unit grains starts on a jittered lattice just above the plate; a mixture
/// starts from random non-overlapping positions at φ ≈ 0.25 (largest grains placed first).
pub fn vibrated_layer(p: &VibratedLayer) -> Result<Scene> {
    let (size, x, y, shape, area) = match p.container {
        LayerContainer::Box { x, y } => {
            for (name, value, side) in [("lx", p.lx, x), ("ly", p.ly, y)] {
                check_positive(name, value)?;
                if side == Side::Periodic && value < 3.0 {
                    return Err(Error::invalid(
                        name,
                        value,
                        "a periodic side must be at least 3 diameters",
                    ));
                }
            }
            ([p.lx, p.ly], x, y, Shape::Box, p.lx * p.ly)
        }
        LayerContainer::Cylinder { diameter } => {
            check_positive("diameter", diameter)?;
            if diameter < 3.0 {
                return Err(Error::invalid(
                    "diameter",
                    diameter,
                    "at least 3 grain diameters",
                ));
            }
            let area = PI * 0.25 * diameter * diameter;
            (
                [diameter, diameter],
                Side::Walls,
                Side::Walls,
                Shape::Cylinder,
                area,
            )
        }
    };
    check_positive("depth", p.depth)?;
    check_range("gamma", p.gamma, 0.0, crate::plate::MAX_GAMMA)?;
    check_positive("f_star", p.f_star)?;
    // f = f*/√N within the drive's bounds, said in the preset's own terms.
    check_range(
        "f_star",
        p.f_star,
        0.0,
        crate::plate::MAX_FREQUENCY * p.depth.sqrt(),
    )?;
    check_range("subharmonic", p.subharmonic, 0.0, 1.0)?;
    if !p.phase.is_finite() {
        return Err(Error::invalid("phase", p.phase, "must be finite"));
    }
    check_range("restitution", p.restitution, 0.0, 1.0)?;
    check_range("friction", p.friction, 0.0, 1e3)?;
    check_range("beta0", p.beta0, -1.0, 1.0)?;
    let (species, composition) = mixture(p)?;
    let mean_volume: f64 = species
        .iter()
        .zip(&composition)
        .map(|(s, c)| c * s.diameter.powi(3))
        .sum();
    let grains = (p.depth * area / mean_volume).round();
    if grains > crate::scene::MAX_GRAINS as f64 {
        return Err(Error::invalid(
            "depth",
            p.depth,
            format!(
                "area·depth = {grains:.3e} grains, more than {}",
                crate::scene::MAX_GRAINS
            ),
        ));
    }
    let n = grains as usize;
    if n == 0 {
        return Err(Error::invalid(
            "depth",
            p.depth,
            "holds no grain in this area",
        ));
    }
    let gravity = 1.0;
    let frequency = p.f_star * (gravity / p.depth).sqrt();
    let mut drive = Drive::from_gamma(p.gamma, frequency, gravity);
    drive.subharmonic_amplitude = p.subharmonic * drive.amplitude;
    drive.phase_shift = p.phase;
    let material = Material {
        restitution: p.restitution,
        law: RestitutionLaw::VelocityDependent {
            crossover_velocity: 1.0,
        },
        friction: p.friction,
        beta0: if p.friction == 0.0 { -1.0 } else { p.beta0 },
    };
    let mut rng = Rng::new(p.seed);
    let inside = |q: [f64; 2], r: f64| match shape {
        Shape::Box => {
            let fits =
                |v: f64, l: f64, side: Side| side == Side::Periodic || (v >= r && v <= l - r);
            fits(q[0], size[0], x) && fits(q[1], size[1], y)
        }
        Shape::Cylinder => {
            let c = 0.5 * size[0];
            ((q[0] - c).powi(2) + (q[1] - c).powi(2)).sqrt() <= c - r
        }
    };
    let one_unit_species = species.len() == 1 && species[0] == Species::unit();
    let (grain_species, positions, top) = if one_unit_species {
        let (mut positions, layers) = layer_lattice(n, size[0], size[1], &inside, &mut rng)
            .map_err(|_| match shape {
                Shape::Box => Error::invalid(
                    if size[0] <= size[1] { "lx" } else { "ly" },
                    size[0].min(size[1]),
                    "no site of the starting lattice fits the box",
                ),
                Shape::Cylinder => Error::invalid(
                    "diameter",
                    size[0],
                    "no site of the starting lattice fits a cylinder this narrow: \
                     give a diameter of 3.5 or more, or place the grains by hand (positions)",
                ),
            })?;
        // A phase-shifted subharmonic starts the plate above its rest height.
        let lift = drive.motion().height(0.0).max(0.0);
        if lift > 0.0 {
            for q in &mut positions {
                q[2] += lift;
            }
        }
        (
            vec![0; n],
            positions,
            LATTICE_SPACING * layers as f64 + lift,
        )
    } else {
        let counts = split(n, &composition);
        mixed_layer(
            &species,
            &counts,
            size,
            &inside,
            drive.max_height(),
            &mut rng,
        )?
    };
    let velocities = (0..n)
        .map(|_| [0.1 * rng.normal(), 0.1 * rng.normal(), 0.1 * rng.normal()])
        .collect();
    let height = 2.0 * drive.max_height() + 2.0 * top + 10.0;
    let mut container = Container::new(
        [size[0], size[1], height],
        x,
        y,
        Vertical::Plate { lid: None },
    );
    container.shape = shape;
    container.walls_shake = p.walls_shake && (x == Side::Walls || y == Side::Walls);
    let scene = Scene {
        container,
        gravity,
        drive: Some(drive),
        species,
        grain_grain: material,
        grain_wall: material,
        pair_materials: Vec::new(),
        wall_materials: Vec::new(),
        collapse: Collapse::default(),
        schedule: Vec::new(),
        heating: None,
        numerics: Default::default(),
        seed: p.seed,
        grains: Grains {
            species: grain_species,
            positions,
            velocities,
            angular_velocities: None,
        },
    };
    scene.validate()?;
    Ok(scene)
}

/// The layer's species and number fractions, checked by the names the caller uses.
fn mixture(p: &VibratedLayer) -> Result<(Vec<Species>, Vec<f64>)> {
    if p.species.is_empty() {
        if !p.composition.is_empty() && p.composition != [1.0] {
            return Err(Error::invalid(
                "composition",
                format!("{:?}", p.composition),
                "needs species= to go with it",
            ));
        }
        return Ok((vec![Species::unit()], vec![1.0]));
    }
    crate::scene::check_species(&p.species)?;
    let composition = if p.composition.is_empty() && p.species.len() == 1 {
        vec![1.0]
    } else {
        p.composition.clone()
    };
    crate::scene::check_composition(&composition, p.species.len())?;
    Ok((p.species.clone(), composition))
}

/// Counts per species from number fractions, by largest remainder (deterministic).
pub fn split(n: usize, composition: &[f64]) -> Vec<usize> {
    let exact: Vec<f64> = composition.iter().map(|c| c * n as f64).collect();
    let mut counts: Vec<usize> = exact.iter().map(|x| x.floor() as usize).collect();
    let mut order: Vec<usize> = (0..composition.len()).collect();
    order.sort_by(|&a, &b| {
        let (ra, rb) = (exact[a] - exact[a].floor(), exact[b] - exact[b].floor());
        rb.total_cmp(&ra).then(a.cmp(&b))
    });
    let mut left = n - counts.iter().sum::<usize>();
    for k in order {
        if left == 0 {
            break;
        }
        counts[k] += 1;
        left -= 1;
    }
    counts
}

/// A jittered square lattice, filled layer by layer from just above the plate at rest height,
/// using only the sites where a grain fits the container.
fn layer_lattice(
    n: usize,
    lx: f64,
    ly: f64,
    inside: &dyn Fn([f64; 2], f64) -> bool,
    rng: &mut Rng,
) -> Result<(Vec<[f64; 3]>, usize)> {
    let nx = ((lx / LATTICE_SPACING).floor() as usize).max(1);
    let ny = ((ly / LATTICE_SPACING).floor() as usize).max(1);
    let (sx, sy) = (lx / nx as f64, ly / ny as f64);
    // Jitter keeps every pair at least 1 + (s − 1)/10 apart.
    let jitter = |s: f64| 0.45 * (s - 1.0);
    let reach = [jitter(sx), jitter(sy)];
    let sites: Vec<(usize, usize)> = (0..nx * ny)
        .map(|cell| (cell % nx, cell / nx))
        .filter(|&(ix, iy)| {
            let centre = [(ix as f64 + 0.5) * sx, (iy as f64 + 0.5) * sy];
            // Every jittered position of the site must fit.
            [-1.0, 1.0].iter().all(|&a| {
                [-1.0, 1.0]
                    .iter()
                    .all(|&b| inside([centre[0] + a * reach[0], centre[1] + b * reach[1]], 0.5))
            })
        })
        .collect();
    if sites.is_empty() {
        return Err(Error::invalid(
            "lx",
            lx,
            "no lattice site fits the container",
        ));
    }
    let per_layer = sites.len();
    let layers = n.div_ceil(per_layer);
    let mut positions = Vec::with_capacity(n);
    for k in 0..n {
        let (layer, (ix, iy)) = (k / per_layer, sites[k % per_layer]);
        let mut wobble = |s: f64| jitter(s) * (2.0 * rng.uniform() - 1.0);
        let x = (ix as f64 + 0.5) * sx + wobble(sx);
        let y = (iy as f64 + 0.5) * sy + wobble(sy);
        let z = 0.5
            + 0.5 * (LATTICE_SPACING - 1.0)
            + layer as f64 * LATTICE_SPACING
            + wobble(LATTICE_SPACING).abs();
        positions.push([x.rem_euclid(lx), y.rem_euclid(ly), z]);
    }
    Ok((positions, layers))
}

/// Random non-overlapping positions for a mixture, largest grains first, in a slab above the
/// plate's highest reach tall enough for φ ≈ 0.25. Returns species, positions and slab height.
fn mixed_layer(
    species: &[Species],
    counts: &[usize],
    size: [f64; 2],
    inside: &dyn Fn([f64; 2], f64) -> bool,
    reach: f64,
    rng: &mut Rng,
) -> Result<(Vec<u32>, Vec<[f64; 3]>, f64)> {
    let volume: f64 = species
        .iter()
        .zip(counts)
        .map(|(s, &c)| c as f64 * PI / 6.0 * s.diameter.powi(3))
        .sum();
    let d_max = species.iter().map(|s| s.diameter).fold(0.0, f64::max);
    let height = (volume / (0.25 * size[0] * size[1])).max(d_max) + d_max;
    let mut order: Vec<usize> = (0..species.len()).collect();
    order.sort_by(|&a, &b| species[b].diameter.total_cmp(&species[a].diameter));
    // A hash grid of cells d_max wide for the overlap checks.
    let cells = [
        ((size[0] / d_max).floor() as usize).max(1),
        ((size[1] / d_max).floor() as usize).max(1),
        ((height / d_max).ceil() as usize).max(1),
    ];
    let width = [size[0] / cells[0] as f64, size[1] / cells[1] as f64, d_max];
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); cells[0] * cells[1] * cells[2]];
    let bottom = reach;
    let mut placed_species = Vec::new();
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut radii: Vec<f64> = Vec::new();
    for &k in &order {
        let r = species[k].radius();
        for _ in 0..counts[k] {
            let mut attempts = 0;
            loop {
                attempts += 1;
                if attempts > 100_000 {
                    return Err(Error::invalid(
                        "depth",
                        volume,
                        "could not place the mixture's grains without overlaps; lower the depth or the size ratio",
                    ));
                }
                let q = [
                    rng.uniform() * size[0],
                    rng.uniform() * size[1],
                    bottom + r + rng.uniform() * (height - 2.0 * r).max(0.0),
                ];
                if !inside([q[0], q[1]], r) {
                    continue;
                }
                let c = [0, 1, 2].map(|a| {
                    ((((q[a] - if a == 2 { bottom } else { 0.0 }) / width[a]).floor()) as i64)
                        .clamp(0, cells[a] as i64 - 1)
                });
                let mut free = true;
                'search: for dz in -1..=1i64 {
                    for dy in -1..=1i64 {
                        for dx in -1..=1i64 {
                            let m = [c[0] + dx, c[1] + dy, c[2] + dz];
                            if m[2] < 0 || m[2] >= cells[2] as i64 {
                                continue;
                            }
                            let mx = m[0].rem_euclid(cells[0] as i64) as usize;
                            let my = m[1].rem_euclid(cells[1] as i64) as usize;
                            let b = mx + cells[0] * (my + cells[1] * m[2] as usize);
                            for &j in &buckets[b] {
                                let pj: [f64; 3] = positions[j];
                                let mut d2 = 0.0;
                                for a in 0..3 {
                                    let mut d = q[a] - pj[a];
                                    if a < 2 {
                                        d -= size[a] * (d / size[a]).round();
                                    }
                                    d2 += d * d;
                                }
                                let contact = r + radii[j] + 1e-9;
                                if d2 < contact * contact {
                                    free = false;
                                    break 'search;
                                }
                            }
                        }
                    }
                }
                if free {
                    let b = c[0] as usize + cells[0] * (c[1] as usize + cells[1] * c[2] as usize);
                    buckets[b].push(positions.len());
                    positions.push(q);
                    radii.push(r);
                    placed_species.push(k as u32);
                    break;
                }
            }
        }
    }
    Ok((placed_species, positions, height))
}

impl Scene {
    /// The same scene with grains placed by hand (all of species 0 unless the scene's own
    /// species list says otherwise); velocities default to zero.
    pub fn with_grains(
        mut self,
        positions: Vec<[f64; 3]>,
        velocities: Option<Vec<[f64; 3]>>,
    ) -> Result<Scene> {
        let n = positions.len();
        let velocities = velocities.unwrap_or_else(|| vec![[0.0; 3]; n]);
        if velocities.len() != n {
            return Err(Error::invalid(
                "velocities",
                format!("{} rows", velocities.len()),
                format!("one row per position ({n})"),
            ));
        }
        self.grains = Grains::of_one_species(positions, velocities);
        self.validate()?;
        Ok(self)
    }
}
