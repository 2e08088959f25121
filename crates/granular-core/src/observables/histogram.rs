//! Histograms of one velocity component of the grains in a slab z ∈ [z0, z1), scaled so that a
//! Maxwellian is the unit normal (the seed's fig. 4.5), and the moments of the same sample.
//!
//! A grain's velocity is taken relative to the slab's mass-weighted mean velocity u and scaled
//! by √(T_comp/m) with its own mass m: w = c·√(m/T_comp), c = v − u. For a Cartesian component
//! T_comp = Σ m c_a² / N; for the horizontal magnitude |c_h| = √(c_x² + c_y²),
//! T_comp = Σ m |c_h|² / (2N) and a Maxwellian gives the unit Rayleigh density w·e^(−w²/2).
//! The reference u and T_comp are those of the grains in the slab in the same frame, or fixed
//! values (for instance an average over many frames from [`SlabFields`]).
//!
//! With the per-frame reference and N grains in the slab, the scaled variance of equal masses
//! is 1 by construction and the higher moments carry biases of order 1/N. A slab that has given
//! no sample has neither density nor moments: asking for them is an error naming the slab.
//!
//! [`SlabFields`]: crate::observables::SlabFields

use serde::{Deserialize, Serialize};
use std::str::FromStr;

use crate::error::{check_positive, Error, Result};
use crate::observables::{check_interval, map_chunks, Frame, Height, MAX_BINS};

/// Which velocity component is histogrammed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Component {
    X,
    Y,
    Z,
    /// The magnitude of the horizontal part, √(c_x² + c_y²).
    Horizontal,
}

impl Component {
    pub fn name(self) -> &'static str {
        match self {
            Component::X => "x",
            Component::Y => "y",
            Component::Z => "z",
            Component::Horizontal => "horizontal",
        }
    }

    /// Degrees of freedom the component's temperature averages over.
    fn dimensions(self) -> f64 {
        match self {
            Component::Horizontal => 2.0,
            _ => 1.0,
        }
    }

    /// The component of a fluctuation velocity c (signed, or the horizontal magnitude).
    fn of(self, c: glam::DVec3) -> f64 {
        match self {
            Component::X => c.x,
            Component::Y => c.y,
            Component::Z => c.z,
            Component::Horizontal => c.x.hypot(c.y),
        }
    }
}

impl FromStr for Component {
    type Err = Error;

    /// "x", "y", "z" or "horizontal".
    fn from_str(s: &str) -> Result<Component> {
        match s {
            "x" => Ok(Component::X),
            "y" => Ok(Component::Y),
            "z" => Ok(Component::Z),
            "horizontal" => Ok(Component::Horizontal),
            _ => Err(Error::invalid(
                "component",
                s,
                "must be one of x, y, z, horizontal",
            )),
        }
    }
}

/// What velocities are measured from and scaled by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Reference {
    /// The mass-weighted mean velocity and the component temperature of the slab's grains in
    /// each frame; frames with no grain or zero temperature in the slab are skipped.
    Slab,
    /// A given mean velocity and component temperature T_comp.
    Fixed {
        velocity: [f64; 3],
        temperature: f64,
    },
}

/// Which grains, which component, which bins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VelocityHistogramSpec {
    pub component: Component,
    pub height: Height,
    /// The slab [z0, z1) holding the grain centres that are sampled.
    pub z0: f64,
    pub z1: f64,
    /// Increasing bin edges of the scaled velocity w: bin k is `[edges[k], edges[k + 1])`.
    pub edges: Vec<f64>,
    pub reference: Reference,
}

/// Moments of the scaled sample, each with its standard error for independent samples (delta
/// method, from the sample's own moments up to the eighth, so valid for non-Gaussian tails).
/// Variance, skewness and kurtosis are the 1/N (population) estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    pub count: u64,
    pub mean: f64,
    pub mean_error: f64,
    pub variance: f64,
    pub variance_error: f64,
    /// μ₃/μ₂^(3/2).
    pub skewness: f64,
    pub skewness_error: f64,
    /// μ₄/μ₂² − 3.
    pub excess_kurtosis: f64,
    pub excess_kurtosis_error: f64,
}

impl Moments {
    /// Moments of `count` samples from their power sums Σ w^k, k = 0..=8.
    pub fn from_power_sums(count: u64, sums: &[f64; 9]) -> Moments {
        let n = count as f64;
        let raw = sums.map(|s| s / n);
        let mean = raw[1];
        let mut mu = [0.0; 9];
        for (k, m) in mu.iter_mut().enumerate() {
            let mut binomial = 1.0;
            for (j, r) in raw.iter().enumerate().take(k + 1) {
                *m += binomial * r * (-mean).powi((k - j) as i32);
                binomial *= (k - j) as f64 / (j + 1) as f64;
            }
        }
        mu[1] = 0.0;
        Moments::from_central(count, mean, &mu)
    }

    /// Moments of `count` samples of mean `mean` and central moments μ_k, k = 0..=8.
    pub fn from_central(count: u64, mean: f64, mu: &[f64; 9]) -> Moments {
        let n = count as f64;
        // Covariance of the influence functions of the central moments j and k, n·Cov(m_j, m_k).
        let cov = |j: usize, k: usize| {
            let (jf, kf) = (j as f64, k as f64);
            mu[j + k] - mu[j] * mu[k] - kf * mu[k - 1] * mu[j + 1] - jf * mu[j - 1] * mu[k + 1]
                + jf * kf * mu[j - 1] * mu[k - 1] * mu[2]
        };
        // Standard error of f(m2, m3, m4) with gradient g.
        let error = |g: [f64; 3]| {
            let mut v = 0.0;
            for a in 0..3 {
                for b in 0..3 {
                    v += g[a] * g[b] * cov(a + 2, b + 2);
                }
            }
            (v.max(0.0) / n).sqrt()
        };
        let m2 = mu[2];
        Moments {
            count,
            mean,
            mean_error: (m2 / n).sqrt(),
            variance: m2,
            variance_error: error([1.0, 0.0, 0.0]),
            skewness: mu[3] / m2.powf(1.5),
            skewness_error: error([-1.5 * mu[3] / m2.powf(2.5), 1.0 / m2.powf(1.5), 0.0]),
            excess_kurtosis: mu[4] / (m2 * m2) - 3.0,
            excess_kurtosis_error: error([-2.0 * mu[4] / m2.powi(3), 0.0, 1.0 / (m2 * m2)]),
        }
    }
}

/// Accumulates a scaled velocity histogram and its moments over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VelocityHistogram {
    spec: VelocityHistogramSpec,
    /// Counts per bin, then below the first edge, then at or above the last.
    counts: Vec<u64>,
    /// Σ w^k, k = 0..=8, over every sample (inside the edges or not).
    sums: [f64; 9],
    frames: u64,
    skipped: u64,
}

impl VelocityHistogram {
    pub fn new(spec: VelocityHistogramSpec) -> Result<VelocityHistogram> {
        check_interval("z1", "z0", spec.z0, spec.z1)?;
        let e = &spec.edges;
        if e.len() < 2 || e.len() > MAX_BINS {
            return Err(Error::invalid(
                "edges",
                format!("{} edges", e.len()),
                format!("must be between 2 and {MAX_BINS} increasing numbers"),
            ));
        }
        for (k, &x) in e.iter().enumerate() {
            if !x.is_finite() || (k > 0 && x <= e[k - 1]) {
                return Err(Error::invalid(
                    format!("edges[{k}]"),
                    x,
                    match k {
                        0 => "must be a finite number".to_string(),
                        _ => format!(
                            "must be a finite number greater than edges[{}] = {}",
                            k - 1,
                            e[k - 1]
                        ),
                    },
                ));
            }
        }
        if let Reference::Fixed {
            velocity,
            temperature,
        } = spec.reference
        {
            for (a, v) in velocity.iter().enumerate() {
                if !v.is_finite() {
                    return Err(Error::invalid(
                        format!("velocity[{a}]"),
                        v,
                        "must be a finite number",
                    ));
                }
            }
            check_positive("temperature", temperature)?;
        }
        let bins = e.len() - 1;
        Ok(VelocityHistogram {
            spec,
            counts: vec![0; bins + 2],
            sums: [0.0; 9],
            frames: 0,
            skipped: 0,
        })
    }

    pub fn spec(&self) -> &VelocityHistogramSpec {
        &self.spec
    }

    /// Adds the grains of one frame whose centre is in the slab.
    pub fn add(&mut self, frame: &Frame) -> Result<()> {
        frame.check()?;
        let (z0, z1) = (self.spec.z0, self.spec.z1);
        let height = self.spec.height;
        let grains: Vec<usize> = map_chunks(frame.n(), 0, |range| {
            range
                .filter(|&i| {
                    let z = frame.height(i, height);
                    z >= z0 && z < z1
                })
                .collect::<Vec<usize>>()
        })
        .concat();
        let component = self.spec.component;
        let (mean, temperature) = match self.spec.reference {
            Reference::Fixed {
                velocity,
                temperature,
            } => (glam::DVec3::from_array(velocity), temperature),
            Reference::Slab => {
                let n = grains.len();
                let sums = map_chunks(n, 0, |range| {
                    range.fold((0.0, glam::DVec3::ZERO), |(m, p), k| {
                        let i = grains[k];
                        (m + frame.masses[i], p + frame.masses[i] * frame.velocity(i))
                    })
                });
                let (mass, momentum) = sums
                    .iter()
                    .fold((0.0, glam::DVec3::ZERO), |(m, p), s| (m + s.0, p + s.1));
                let mean = momentum / mass;
                let energy: f64 = map_chunks(n, 0, |range| {
                    range
                        .map(|k| {
                            let i = grains[k];
                            let c = component.of(frame.velocity(i) - mean);
                            frame.masses[i] * c * c
                        })
                        .sum::<f64>()
                })
                .iter()
                .sum();
                let temperature = energy / (component.dimensions() * n as f64);
                if !(temperature > 0.0 && temperature.is_finite()) {
                    self.skipped += 1;
                    return Ok(());
                }
                (mean, temperature)
            }
        };
        let edges = &self.spec.edges;
        let bins = edges.len() - 1;
        let partials = map_chunks(grains.len(), bins + 2, |range| {
            let mut counts = vec![0u64; bins + 2];
            let mut sums = [0.0; 9];
            for k in range {
                let i = grains[k];
                let w =
                    component.of(frame.velocity(i) - mean) * (frame.masses[i] / temperature).sqrt();
                let slot = if w < edges[0] {
                    bins
                } else if w >= edges[bins] {
                    bins + 1
                } else {
                    edges.partition_point(|&e| e <= w) - 1
                };
                counts[slot] += 1;
                let mut power = 1.0;
                for s in sums.iter_mut() {
                    *s += power;
                    power *= w;
                }
            }
            (counts, sums)
        });
        for (counts, sums) in &partials {
            for (a, b) in self.counts.iter_mut().zip(counts) {
                *a += b;
            }
            for (a, b) in self.sums.iter_mut().zip(sums) {
                *a += b;
            }
        }
        self.frames += 1;
        Ok(())
    }

    pub fn edges(&self) -> &[f64] {
        &self.spec.edges
    }

    /// Samples per bin.
    pub fn counts(&self) -> &[u64] {
        &self.counts[..self.counts.len() - 2]
    }

    /// Samples below the first edge.
    pub fn below(&self) -> u64 {
        self.counts[self.counts.len() - 2]
    }

    /// Samples at or above the last edge.
    pub fn above(&self) -> u64 {
        self.counts[self.counts.len() - 1]
    }

    /// All samples, inside the edges or not.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Frames added (those skipped included).
    pub fn frames(&self) -> u64 {
        self.frames + self.skipped
    }

    /// Frames skipped for want of grains or of a temperature in the slab.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Probability density per bin: count / (total · width), normalised over all samples so
    /// that it compares directly with the unit normal (or Rayleigh) density. An error while the
    /// slab has given no sample.
    pub fn density(&self) -> Result<Vec<f64>> {
        self.check_samples()?;
        let total = self.total() as f64;
        Ok(self
            .counts()
            .iter()
            .zip(self.spec.edges.windows(2))
            .map(|(&c, e)| c as f64 / (total * (e[1] - e[0])))
            .collect())
    }

    /// Mean, variance, skewness and excess kurtosis of every sample, with standard errors. An
    /// error while the slab has given no sample.
    pub fn moments(&self) -> Result<Moments> {
        self.check_samples()?;
        Ok(Moments::from_power_sums(self.total(), &self.sums))
    }

    /// A histogram of nothing has no density and no moments: refuse it by naming the slab.
    fn check_samples(&self) -> Result<()> {
        if self.total() > 0 {
            return Ok(());
        }
        Err(Error::invalid(
            "slab",
            format!("[{}, {})", self.spec.z0, self.spec.z1),
            format!(
                "gave no sample in the {} frames added ({} of them skipped for want of a \
                 temperature)",
                self.frames(),
                self.skipped
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_of_normal_moments_are_the_textbook_ones() {
        let n = 10_000;
        let normal = [1.0, 0.0, 1.0, 0.0, 3.0, 0.0, 15.0, 0.0, 105.0];
        let m = Moments::from_central(n, 0.0, &normal);
        assert!((m.mean_error - 0.01).abs() < 1e-15);
        // Var(m2) = 2/n, Var(skewness) = 6/n, Var(excess kurtosis) = 24/n.
        assert!((m.variance_error - (2.0f64 / 1e4).sqrt()).abs() < 1e-15);
        assert!((m.skewness_error - (6.0f64 / 1e4).sqrt()).abs() < 1e-15);
        assert!((m.excess_kurtosis_error - (24.0f64 / 1e4).sqrt()).abs() < 1e-15);
        assert_eq!(m.excess_kurtosis, 0.0);
    }

    #[test]
    fn a_two_point_sample_has_exact_moments() {
        // Equal numbers of ±1: variance 1, kurtosis −2 exactly; its sample skewness
        // ≈ −2·mean has variance 4/n and the sample kurtosis does not vary to first order.
        let mut sums = [0.0; 9];
        for (k, s) in sums.iter_mut().enumerate() {
            *s = 500.0 + 500.0 * (-1.0f64).powi(k as i32);
        }
        let m = Moments::from_power_sums(1000, &sums);
        assert_eq!(m.mean, 0.0);
        assert_eq!(m.variance, 1.0);
        assert_eq!(m.variance_error, 0.0);
        assert_eq!(m.skewness, 0.0);
        assert!((m.skewness_error - (4.0f64 / 1000.0).sqrt()).abs() < 1e-15);
        assert_eq!(m.excess_kurtosis, -2.0);
        assert_eq!(m.excess_kurtosis_error, 0.0);
    }

    #[test]
    fn central_moments_from_power_sums_remove_the_mean() {
        // Samples 1, 2, 3, 6: mean 3, deviations −2, −1, 0, 3.
        let w = [1.0f64, 2.0, 3.0, 6.0];
        let sums: [f64; 9] = std::array::from_fn(|k| w.iter().map(|x| x.powi(k as i32)).sum());
        let m = Moments::from_power_sums(4, &sums);
        assert_eq!(m.mean, 3.0);
        assert!((m.variance - 14.0 / 4.0).abs() < 1e-12);
        let skew = (18.0 / 4.0) / (14.0f64 / 4.0).powf(1.5);
        assert!((m.skewness - skew).abs() < 1e-12);
        let kurt = (98.0 / 4.0) / (14.0f64 / 4.0).powi(2) - 3.0;
        assert!((m.excess_kurtosis - kurt).abs() < 1e-12);
    }

    #[test]
    fn components_are_read_by_name() {
        assert_eq!(
            "horizontal".parse::<Component>().unwrap(),
            Component::Horizontal
        );
        assert_eq!("z".parse::<Component>().unwrap().name(), "z");
        assert!("w".parse::<Component>().is_err());
    }
}
