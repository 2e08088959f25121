//! Pair statistics by separation r, out to r_max: the radial distribution g(r) and the
//! correlation of the fluctuation velocities of two grains along and across the line that
//! joins them (the seed's eq. 5.24), averaged over the pairs in each distance bin and over
//! frames.
//!
//! For grains i and j at separation d = r_j − r_i (the minimum image on periodic axes), with
//! n = d/|d| and c = v − u their fluctuation velocities,
//!
//! - c₁∥c₂∥ = (c_i·n)(c_j·n), the product of the components along the line of centres;
//! - ½ c₁⊥·c₂⊥ = ½ [c_i·c_j − (c_i·n)(c_j·n)], the product of the components across it, per
//!   perpendicular direction so that both compare with ⟨c_x²⟩ = T/m.
//!
//! Both are symmetric in i and j and vanish for independent velocities (an elastic gas in
//! equilibrium); grains moving together (c_i = c_j) give T/m for each. They are in units of σg
//! (velocity squared): divide by T/m of the same grains (from [`SlabFields`]) to compare
//! states.
//!
//! g(r) is the number of pairs in [r_lo, r_hi) over the number expected for as many points
//! spread uniformly over the region sampled: the box, or the slab of heights [z0, z1) across
//! it. On a bounded axis of length L a separation with component x along it fits in the
//! region a fraction 1 − |x|/L of the time; averaged over directions, a pair at distance r
//! fits with probability P(r) = 1 − (r/2) Σ 1/L_a + (2r²/3π) Σ_{a<b} 1/(L_a L_b)
//! − (r³/4π) Π 1/L_a over the bounded axes (the last term only when all three are bounded),
//! exact for r up to the shortest bounded length. The expected count in a bin is then
//! N(N − 1)/(2V) ∫ 4πr² P(r) dr, so that g = 1 exactly on average for uniform points, walls
//! or not.
//!
//! Pairs are found with a cell list of cells at least r_max wide, so the work goes as N times
//! the number of neighbours within r_max, not N². Grains are sorted by cell; each is paired
//! with the grains after it in sorted order in its own and the adjacent cells, in parallel
//! chunks whose partial sums are merged in order.
//!
//! [`SlabFields`]: crate::observables::SlabFields

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{check_positive, Error, Result};
use crate::observables::{add_into, bin_count, check_interval, map_chunks, Frame, Height};

/// What the fluctuation velocities are measured from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum MeanVelocity {
    /// The mass-weighted mean velocity of the sampled grains in each frame.
    Frame,
    /// A given velocity; zero correlates the velocities as they are.
    Fixed([f64; 3]),
}

/// Which pairs are counted, and the distance bins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairSpec {
    /// Largest separation counted, in σ: at most half the box length on a periodic axis (so
    /// that the minimum image is the only image within reach) and at most the length of a
    /// bounded one (so that g can be normalised exactly).
    pub r_max: f64,
    /// Bin width; the bins are [k·dr, (k + 1)·dr), the last one cut at r_max.
    pub dr: f64,
    /// The scale `slab` is measured on.
    pub height: Height,
    /// Only grains whose centre height is in [z0, z1), with vertical separations never
    /// wrapped; None takes every grain, and the whole box as the region g is normalised to.
    pub slab: Option<[f64; 2]>,
    pub mean: MeanVelocity,
}

impl PairSpec {
    /// Every grain, separations up to `r_max` in bins of `dr`, velocities measured from the
    /// mean of each frame.
    pub fn new(r_max: f64, dr: f64) -> PairSpec {
        PairSpec {
            r_max,
            dr,
            height: Height::Absolute,
            slab: None,
            mean: MeanVelocity::Frame,
        }
    }
}

/// The pair statistics in one distance bin, summed over the frames added. Means are NaN while
/// the bin holds no pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairBin {
    /// Distance range [r_lo, r_hi).
    pub r_lo: f64,
    pub r_hi: f64,
    /// Frames added.
    pub samples: u64,
    /// Pairs counted in the bin.
    pub pairs: u64,
    /// Pairs expected for uniformly spread points, summed over the frames.
    pub ideal_pairs: f64,
    /// g = pairs / ideal_pairs, with its Poisson error √pairs / ideal_pairs.
    pub radial_distribution: f64,
    pub radial_distribution_error: f64,
    /// ⟨c₁∥c₂∥⟩ and ½⟨c₁⊥·c₂⊥⟩ over the pairs, each with the standard error it would have
    /// if the pair products were independent (they are not, in a correlated gas: pairs that
    /// share a grain covary).
    pub parallel: f64,
    pub parallel_error: f64,
    pub perpendicular: f64,
    pub perpendicular_error: f64,
}

/// Offsets of the sums kept per bin.
const PAIRS: usize = 0;
const PARALLEL: usize = 1;
const PARALLEL2: usize = 2;
const PERPENDICULAR: usize = 3;
const PERPENDICULAR2: usize = 4;
const IDEAL: usize = 5;
const FIELDS: usize = 6;

/// Cells per grain at most: past that, cells are widened, since empty cells cost memory and
/// time but find no pair.
const CELLS_PER_GRAIN: usize = 4;

/// Accumulates pair statistics over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairCorrelation {
    spec: PairSpec,
    n_bins: usize,
    frames: u64,
    /// Sums per bin: [bin][field].
    sums: Vec<f64>,
}

impl PairCorrelation {
    pub fn new(spec: PairSpec) -> Result<PairCorrelation> {
        check_positive("r_max", spec.r_max)?;
        check_positive("dr", spec.dr)?;
        let n_bins = bin_count("dr", spec.dr, 0.0, spec.r_max)?;
        if let Some([z0, z1]) = spec.slab {
            check_interval("slab[1]", "slab[0]", z0, z1)?;
        }
        if let MeanVelocity::Fixed(u) = spec.mean {
            for (a, x) in u.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Error::invalid(
                        format!("mean[{a}]"),
                        x,
                        "must be a finite number",
                    ));
                }
            }
        }
        Ok(PairCorrelation {
            spec,
            n_bins,
            frames: 0,
            sums: vec![0.0; n_bins * FIELDS],
        })
    }

    pub fn spec(&self) -> &PairSpec {
        &self.spec
    }

    /// Number of distance bins.
    pub fn n_bins(&self) -> usize {
        self.n_bins
    }

    /// Frames added.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The bin edges 0, dr, 2dr, …, r_max (n_bins + 1 of them).
    pub fn edges(&self) -> Vec<f64> {
        (0..=self.n_bins).map(|k| self.edge(k)).collect()
    }

    fn edge(&self, k: usize) -> f64 {
        if k == self.n_bins {
            self.spec.r_max
        } else {
            k as f64 * self.spec.dr
        }
    }

    /// Adds the pairs of one frame. Refuses an r_max beyond half a periodic length or beyond
    /// a bounded one, and two sampled grains at the same place.
    pub fn add(&mut self, frame: &Frame) -> Result<()> {
        frame.check()?;
        let spec = self.spec;
        let region = Region::of(frame, &spec)?;
        let sampled: Vec<usize> = map_chunks(frame.n(), 0, |range| {
            range
                .filter(|&i| region.holds(frame, &spec, i))
                .collect::<Vec<usize>>()
        })
        .concat();
        let mean = match spec.mean {
            MeanVelocity::Fixed(u) => DVec3::from_array(u),
            MeanVelocity::Frame => mean_velocity(frame, &sampled),
        };
        let grid = CellGrid::new(&region, spec.r_max, sampled.len());
        let cell: Vec<usize> = sampled
            .iter()
            .map(|&i| grid.cell_of(region.position(frame, i)))
            .collect();
        let (start, order) = counting_sort(&cell, grid.cells());
        let grain: Vec<usize> = order.iter().map(|&k| sampled[k]).collect();
        let position: Vec<DVec3> = grain.iter().map(|&i| region.position(frame, i)).collect();
        let velocity: Vec<DVec3> = grain.iter().map(|&i| frame.velocity(i) - mean).collect();
        let sorted_cell: Vec<usize> = order.iter().map(|&k| cell[k]).collect();

        let n_bins = self.n_bins;
        let (r_max, dr) = (spec.r_max, spec.dr);
        let r_max2 = r_max * r_max;
        let partials = map_chunks(grain.len(), n_bins * FIELDS, |range| {
            let mut s = vec![0.0; n_bins * FIELDS];
            let mut coincident = None;
            for a in range {
                grid.for_each_neighbour(sorted_cell[a], |c| {
                    for b in start[c].max(a + 1)..start[c + 1] {
                        let d = region.separation(position[a], position[b]);
                        let r2 = d.length_squared();
                        if r2 >= r_max2 {
                            continue;
                        }
                        if r2 == 0.0 {
                            coincident.get_or_insert((a, b));
                            continue;
                        }
                        let r = r2.sqrt();
                        let n = d / r;
                        let (ca, cb) = (velocity[a], velocity[b]);
                        let parallel = ca.dot(n) * cb.dot(n);
                        let perpendicular = 0.5 * (ca.dot(cb) - parallel);
                        let f = &mut s[((r / dr) as usize).min(n_bins - 1) * FIELDS..][..FIELDS];
                        f[PAIRS] += 1.0;
                        f[PARALLEL] += parallel;
                        f[PARALLEL2] += parallel * parallel;
                        f[PERPENDICULAR] += perpendicular;
                        f[PERPENDICULAR2] += perpendicular * perpendicular;
                    }
                });
            }
            (s, coincident)
        });
        if let Some((a, b)) = partials.iter().find_map(|p| p.1) {
            let (i, j) = (grain[a].min(grain[b]), grain[a].max(grain[b]));
            return Err(Error::invalid(
                format!("positions[{j}]"),
                format!("{:?}", frame.position(j).to_array()),
                format!("coincides with positions[{i}]: a pair at no distance has no direction"),
            ));
        }
        for (p, _) in &partials {
            add_into(&mut self.sums, p);
        }
        let m = grain.len() as f64;
        let pair_density = 0.5 * m * (m - 1.0) / region.volume();
        for k in 0..n_bins {
            self.sums[k * FIELDS + IDEAL] +=
                pair_density * region.shell(self.edge(k), self.edge(k + 1));
        }
        self.frames += 1;
        Ok(())
    }

    /// The statistics in bin `k` (from r = 0 up); panics at or past `n_bins()`.
    pub fn bin(&self, k: usize) -> PairBin {
        let f = &self.sums[k * FIELDS..][..FIELDS];
        let pairs = f[PAIRS];
        let mean_and_error = |sum: f64, sum2: f64| {
            if pairs == 0.0 {
                return (f64::NAN, f64::NAN);
            }
            let mean = sum / pairs;
            (mean, ((sum2 / pairs - mean * mean).max(0.0) / pairs).sqrt())
        };
        let (parallel, parallel_error) = mean_and_error(f[PARALLEL], f[PARALLEL2]);
        let (perpendicular, perpendicular_error) =
            mean_and_error(f[PERPENDICULAR], f[PERPENDICULAR2]);
        let ideal = f[IDEAL];
        let (g, g_error) = if ideal > 0.0 {
            (pairs / ideal, pairs.sqrt() / ideal)
        } else {
            (f64::NAN, f64::NAN)
        };
        PairBin {
            r_lo: self.edge(k),
            r_hi: self.edge(k + 1),
            samples: self.frames,
            pairs: pairs as u64,
            ideal_pairs: ideal,
            radial_distribution: g,
            radial_distribution_error: g_error,
            parallel,
            parallel_error,
            perpendicular,
            perpendicular_error,
        }
    }

    /// All bins, from r = 0 up.
    pub fn bins(&self) -> Vec<PairBin> {
        (0..self.n_bins).map(|k| self.bin(k)).collect()
    }
}

/// The region pairs are sampled in: lengths along x, y, z and whether separations wrap.
struct Region {
    length: [f64; 3],
    /// 1/length, for the minimum image.
    inverse: [f64; 3],
    wrap: [bool; 3],
    /// With a slab, the absolute z its lower face lies at in this frame.
    z_origin: Option<f64>,
}

impl Region {
    fn of(frame: &Frame, spec: &PairSpec) -> Result<Region> {
        let mut region = Region {
            length: frame.box_size,
            inverse: [0.0; 3],
            wrap: frame.periodic,
            z_origin: None,
        };
        if let Some([z0, z1]) = spec.slab {
            region.length[2] = z1 - z0;
            region.wrap[2] = false;
            region.z_origin = Some(spec.height.origin(frame) + z0);
        }
        region.inverse = region.length.map(|l| 1.0 / l);
        for a in 0..3 {
            let (limit, what) = match (region.wrap[a], a == 2 && spec.slab.is_some()) {
                (true, _) => (
                    0.5 * region.length[a],
                    format!("half the periodic length box_size[{a}]/2"),
                ),
                (false, true) => (region.length[a], "the slab's thickness".to_string()),
                (false, false) => (region.length[a], format!("the length box_size[{a}]")),
            };
            if spec.r_max > limit {
                return Err(Error::invalid(
                    "r_max",
                    spec.r_max,
                    format!("must not exceed {what} = {limit}"),
                ));
            }
        }
        Ok(region)
    }

    /// Whether grain i is sampled: its centre lies in the slab, if there is one.
    fn holds(&self, frame: &Frame, spec: &PairSpec, i: usize) -> bool {
        match spec.slab {
            Some([z0, z1]) => {
                let z = frame.height(i, spec.height);
                z >= z0 && z < z1
            }
            None => true,
        }
    }

    /// Position of grain i in the region: wrapped on periodic axes, z from the slab's lower
    /// face when there is a slab.
    fn position(&self, frame: &Frame, i: usize) -> DVec3 {
        let mut p = frame.position(i);
        if let Some(z) = self.z_origin {
            p.z -= z;
        }
        p
    }

    /// Separation b − a, the minimum image on wrapping axes.
    fn separation(&self, a: DVec3, b: DVec3) -> DVec3 {
        let mut d = b - a;
        for k in 0..3 {
            if self.wrap[k] {
                d[k] -= self.length[k] * (d[k] * self.inverse[k]).round();
            }
        }
        d
    }

    fn volume(&self) -> f64 {
        self.length.iter().product()
    }

    /// ∫ 4πr² P(r) dr over [a, b): the volume of the shell, less the part of the separations
    /// in it that a bounded region cannot hold.
    fn shell(&self, a: f64, b: f64) -> f64 {
        let inverse: Vec<f64> = (0..3)
            .filter(|&k| !self.wrap[k])
            .map(|k| self.inverse[k])
            .collect();
        let s1: f64 = inverse.iter().sum();
        let mut s2 = 0.0;
        for (k, x) in inverse.iter().enumerate() {
            for y in &inverse[k + 1..] {
                s2 += x * y;
            }
        }
        let s3 = if inverse.len() == 3 {
            inverse.iter().product()
        } else {
            0.0
        };
        let pi = std::f64::consts::PI;
        let delta = |k: i32| b.powi(k) - a.powi(k);
        4.0 * pi
            * (delta(3) / 3.0 - s1 * delta(4) / 8.0 + 2.0 * s2 * delta(5) / (15.0 * pi)
                - s3 * delta(6) / (24.0 * pi))
    }
}

/// Mass-weighted mean velocity of the grains listed (zero for none), summed in fixed chunks.
fn mean_velocity(frame: &Frame, grains: &[usize]) -> DVec3 {
    let partials = map_chunks(grains.len(), 0, |range| {
        range.fold((0.0, DVec3::ZERO), |(m, p), k| {
            let i = grains[k];
            (m + frame.masses[i], p + frame.masses[i] * frame.velocity(i))
        })
    });
    let (mass, momentum) = partials
        .iter()
        .fold((0.0, DVec3::ZERO), |(m, p), s| (m + s.0, p + s.1));
    if mass > 0.0 {
        momentum / mass
    } else {
        DVec3::ZERO
    }
}

/// Start of each cell's run in the sorted order (cells + 1 entries), and the sorted order:
/// items by cell, in their original order within a cell.
fn counting_sort(cell: &[usize], cells: usize) -> (Vec<usize>, Vec<usize>) {
    let mut start = vec![0usize; cells + 1];
    for &c in cell {
        start[c + 1] += 1;
    }
    for c in 0..cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut order = vec![0usize; cell.len()];
    for (k, &c) in cell.iter().enumerate() {
        order[fill[c]] = k;
        fill[c] += 1;
    }
    (start, order)
}

/// A grid of cells at least r_max wide over the region: grains closer than r_max lie in the
/// same or adjacent cells (across the boundary on wrapping axes).
struct CellGrid {
    count: [usize; 3],
    width: [f64; 3],
    wrap: [bool; 3],
}

impl CellGrid {
    fn new(region: &Region, r_max: f64, grains: usize) -> CellGrid {
        // A hair wider than r_max, so that rounding in the cell index never separates two
        // grains closer than r_max by more than one cell.
        let least = r_max * (1.0 + 1e-9);
        let mut count =
            [0, 1, 2].map(|a| ((region.length[a] / least).floor().min(1e9) as usize).max(1));
        let limit = (CELLS_PER_GRAIN * grains).max(1);
        while count.iter().fold(1usize, |p, &c| p.saturating_mul(c)) > limit {
            let a = (0..3).max_by_key(|&a| count[a]).unwrap_or(0);
            count[a] = count[a].div_ceil(2);
        }
        CellGrid {
            count,
            width: [0, 1, 2].map(|a| region.length[a] / count[a] as f64),
            wrap: region.wrap,
        }
    }

    fn cells(&self) -> usize {
        self.count.iter().product()
    }

    /// The cell holding position p; positions outside the region fall in the nearest cell.
    fn cell_of(&self, p: DVec3) -> usize {
        let k = [0, 1, 2].map(|a| {
            let x = (p[a] / self.width[a]).floor();
            (x.max(0.0) as usize).min(self.count[a] - 1)
        });
        (k[2] * self.count[1] + k[1]) * self.count[0] + k[0]
    }

    /// Calls `f` once on each distinct cell adjacent to or equal to cell c.
    fn for_each_neighbour(&self, c: usize, mut f: impl FnMut(usize)) {
        let [nx, ny, _] = self.count;
        let k = [c % nx, (c / nx) % ny, c / (nx * ny)];
        let near = |a: usize| -> ([usize; 3], usize) {
            let (k, n) = (k[a], self.count[a]);
            let mut out = [k; 3];
            let mut len = 1;
            let mut push = |j: usize| {
                if !out[..len].contains(&j) {
                    out[len] = j;
                    len += 1;
                }
            };
            if self.wrap[a] {
                push((k + n - 1) % n);
                push((k + 1) % n);
            } else {
                if k > 0 {
                    push(k - 1);
                }
                if k + 1 < n {
                    push(k + 1);
                }
            }
            (out, len)
        };
        let ((x, lx), (y, ly), (z, lz)) = (near(0), near(1), near(2));
        for &kz in &z[..lz] {
            for &ky in &y[..ly] {
                for &kx in &x[..lx] {
                    f((kz * ny + ky) * nx + kx);
                }
            }
        }
    }
}
