//! Ready-made scenes. Each checks its own arguments first, naming them as a caller spells them.

use std::f64::consts::PI;

use crate::collision::{Material, RestitutionLaw};
use crate::error::{check_positive, check_range, Error, Result};
use crate::plate::Drive;
use crate::rng::Rng;
use crate::scene::{Collapse, Container, Grains, Scene, Side, Species, Vertical};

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
    let container = Container {
        size: [side; 3],
        x: Side::Periodic,
        y: Side::Periodic,
        z: Vertical::Periodic,
    };
    let scene = Scene {
        container,
        gravity: 0.0,
        drive: None,
        species: vec![Species::unit()],
        grain_grain: Material::smooth_elastic(),
        grain_wall: Material::smooth_elastic(),
        collapse: Collapse { contact_time: 0.0 },
        seed,
        grains: Grains::of_one_species(positions, velocities),
    };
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

/// Parameters of a vibrated layer, named as in the Python API.
#[derive(Debug, Clone, PartialEq)]
pub struct VibratedLayer {
    /// Horizontal extent along x and y, in σ.
    pub lx: f64,
    pub ly: f64,
    /// Layer depth N in grain diameters (H = Nσ): the layer holds round(N·lx·ly) grains.
    pub depth: f64,
    /// Γ = A(2πf)²/g.
    pub gamma: f64,
    /// f* = f·√(H/g).
    pub f_star: f64,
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
            depth: 4.45,
            gamma: 3.0,
            f_star: 0.3,
            restitution: 0.7,
            friction: 0.5,
            beta0: 0.35,
            seed: 1,
        }
    }
}

/// Horizontal and vertical lattice spacing of the initial layer, in σ.
const LATTICE_SPACING: f64 = 1.1;

/// A layer of grains on a plate shaken as A·sin(2πft), both horizontal axes periodic, the
/// grains on a jittered lattice just above the plate, with small random velocities; they fall
/// onto the plate as the run starts.
pub fn vibrated_layer(p: &VibratedLayer) -> Result<Scene> {
    for (name, value) in [("lx", p.lx), ("ly", p.ly)] {
        check_positive(name, value)?;
        if value < 3.0 {
            return Err(Error::invalid(
                name,
                value,
                "a periodic side must be at least 3 diameters",
            ));
        }
    }
    check_positive("depth", p.depth)?;
    check_range("gamma", p.gamma, 0.0, 1e6)?;
    check_positive("f_star", p.f_star)?;
    check_range("restitution", p.restitution, 0.0, 1.0)?;
    check_range("friction", p.friction, 0.0, 1e3)?;
    check_range("beta0", p.beta0, -1.0, 1.0)?;
    let grains = (p.depth * p.lx * p.ly).round();
    if grains > crate::scene::MAX_GRAINS as f64 {
        return Err(Error::invalid(
            "depth",
            p.depth,
            format!(
                "lx·ly·depth = {grains:.3e} grains, more than {}",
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
    let drive = Drive::from_gamma(p.gamma, frequency, gravity);
    let material = Material {
        restitution: p.restitution,
        law: RestitutionLaw::VelocityDependent {
            crossover_velocity: 1.0,
        },
        friction: p.friction,
        beta0: if p.friction == 0.0 { -1.0 } else { p.beta0 },
    };
    let mut rng = Rng::new(p.seed);
    let (positions, layers) = layer_lattice(n, p.lx, p.ly, &mut rng);
    let velocities = (0..n)
        .map(|_| [0.1 * rng.normal(), 0.1 * rng.normal(), 0.1 * rng.normal()])
        .collect();
    let height = 2.0 * drive.max_height() + 2.0 * LATTICE_SPACING * layers as f64 + 10.0;
    let scene = Scene {
        container: Container {
            size: [p.lx, p.ly, height],
            x: Side::Periodic,
            y: Side::Periodic,
            z: Vertical::Plate { lid: None },
        },
        gravity,
        drive: Some(drive),
        species: vec![Species::unit()],
        grain_grain: material,
        grain_wall: material,
        collapse: Collapse::default(),
        seed: p.seed,
        grains: Grains::of_one_species(positions, velocities),
    };
    scene.validate()?;
    Ok(scene)
}

/// A jittered square lattice, filled layer by layer from just above the plate at rest height.
fn layer_lattice(n: usize, lx: f64, ly: f64, rng: &mut Rng) -> (Vec<[f64; 3]>, usize) {
    let nx = ((lx / LATTICE_SPACING).floor() as usize).max(1);
    let ny = ((ly / LATTICE_SPACING).floor() as usize).max(1);
    let (sx, sy) = (lx / nx as f64, ly / ny as f64);
    let per_layer = nx * ny;
    let layers = n.div_ceil(per_layer);
    // Jitter keeps every pair at least 1 + (s − 1)/10 apart.
    let jitter = |s: f64| 0.45 * (s - 1.0);
    let mut positions = Vec::with_capacity(n);
    for k in 0..n {
        let (layer, cell) = (k / per_layer, k % per_layer);
        let (ix, iy) = (cell % nx, cell / nx);
        let mut wobble = |s: f64| jitter(s) * (2.0 * rng.uniform() - 1.0);
        let x = (ix as f64 + 0.5) * sx + wobble(sx);
        let y = (iy as f64 + 0.5) * sy + wobble(sy);
        let z = 0.5
            + 0.5 * (LATTICE_SPACING - 1.0)
            + layer as f64 * LATTICE_SPACING
            + wobble(LATTICE_SPACING).abs();
        positions.push([x.rem_euclid(lx), y.rem_euclid(ly), z]);
    }
    (positions, layers)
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
