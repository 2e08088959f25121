//! Fields by height (the seed's eqs. 6.1–6.4): volume fraction ν(z), mean velocity u(z) and
//! granular temperatures T(z), T_x(z), T_z(z), T_rot(z) in horizontal slabs, optionally
//! resolved by drive phase, averaged over any number of frames.
//!
//! Volume fraction assigns each sphere's volume to the slabs it cuts by the exact sphere–slab
//! intersection, so Σ ν·A·dz over the bins is the volume of the grains inside the range for
//! any dz. Velocities and temperatures are sums over grains whose centre lies in the slab,
//! pooled over all frames of the phase bin:
//!
//! - u = Σ m v / Σ m, the mass-weighted (barycentric) mean velocity;
//! - T = Σ m |v − u|² / (3N), T_x = Σ m [(v_x − u_x)² + (v_y − u_y)²] / (2N) (horizontal),
//!   T_z = Σ m (v_z − u_z)² / N, with N the number of grain samples: the mean fluctuation
//!   kinetic energy per grain, so grains of several masses share one temperature in
//!   equipartition. There is no N/(N − 1) correction for u being estimated from the sample.
//! - T_rot = Σ I |ω|² / (3N), NaN when no frame had angular velocities.
//!
//! Heights are not wrapped for the volume on a periodic vertical axis: the part of a sphere
//! that crosses z = L_z is counted above L_z.

use crate::error::{check_positive, Error, Result};
use crate::observables::{
    add_into, bin_count, check_count, check_interval, check_phase, map_chunks, MAX_BINS,
};
use crate::observables::{Frame, Height};
use serde::{Deserialize, Serialize};

/// Where the slabs lie and how finely the drive phase is resolved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlabSpec {
    pub height: Height,
    /// The range [z_min, z_max), cut into bins of width dz; the last bin ends at
    /// z_min + n_z·dz ≥ z_max when the range is not a whole number of bins.
    pub z_min: f64,
    pub z_max: f64,
    pub dz: f64,
    /// Number of equal bins of the drive phase in [0, 1); 1 for no phase resolution.
    pub n_phase: usize,
}

impl SlabSpec {
    /// Absolute heights [z_min, z_max) in bins of dz, without phase resolution.
    pub fn heights(z_min: f64, z_max: f64, dz: f64) -> SlabSpec {
        SlabSpec {
            height: Height::Absolute,
            z_min,
            z_max,
            dz,
            n_phase: 1,
        }
    }
}

/// The averages in one (height, phase) bin. Number and ν are NaN only while no frame has been
/// added to the phase bin; the conditional means (velocity, temperatures) are NaN while no
/// grain centre has fallen in the bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlabBin {
    /// Height range [z_lo, z_hi) and phase range [phase_lo, phase_hi).
    pub z_lo: f64,
    pub z_hi: f64,
    pub phase_lo: f64,
    pub phase_hi: f64,
    /// Frames added to this phase bin.
    pub samples: u64,
    /// Grain centres counted in the bin, summed over those frames.
    pub grain_samples: u64,
    /// Mean number of grain centres in the bin per frame.
    pub number: f64,
    /// Volume fraction ν: grain volume in the slab over the slab volume A·dz, mean per frame.
    pub volume_fraction: f64,
    /// Mass-weighted mean velocity u.
    pub velocity: [f64; 3],
    /// T = m⟨|c|²⟩/3 with c = v − u.
    pub temperature: f64,
    /// T_x = m⟨c_x² + c_y²⟩/2.
    pub temperature_horizontal: f64,
    /// T_z = m⟨c_z²⟩.
    pub temperature_vertical: f64,
    /// T_rot = I⟨|ω|²⟩/3.
    pub temperature_rotational: f64,
}

/// Offsets of the sums kept per bin.
const COUNT: usize = 0;
const MASS: usize = 1;
const MOMENTUM: usize = 2;
const MV2: usize = 5;
const ROT_COUNT: usize = 8;
const ROT: usize = 9;
const NU: usize = 10;
const FIELDS: usize = 11;

/// Accumulates slab fields over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlabFields {
    spec: SlabSpec,
    n_z: usize,
    /// Frames per phase bin.
    frames: Vec<u64>,
    /// Sums per bin, phase-major: [phase][z][field].
    sums: Vec<f64>,
}

impl SlabFields {
    pub fn new(spec: SlabSpec) -> Result<SlabFields> {
        check_positive("dz", spec.dz)?;
        check_interval("z_max", "z_min", spec.z_min, spec.z_max)?;
        check_count("n_phase", spec.n_phase)?;
        let n_z = bin_count("dz", spec.dz, spec.z_min, spec.z_max)?;
        if n_z.saturating_mul(spec.n_phase) > MAX_BINS {
            return Err(Error::invalid(
                "n_phase",
                spec.n_phase,
                format!("with {n_z} height bins gives more than the {MAX_BINS} bins allowed"),
            ));
        }
        Ok(SlabFields {
            spec,
            n_z,
            frames: vec![0; spec.n_phase],
            sums: vec![0.0; n_z * spec.n_phase * FIELDS],
        })
    }

    pub fn spec(&self) -> &SlabSpec {
        &self.spec
    }

    /// Number of height bins.
    pub fn n_z(&self) -> usize {
        self.n_z
    }

    pub fn n_phase(&self) -> usize {
        self.spec.n_phase
    }

    /// The phase bin a frame of drive phase `phase` in [0, 1) falls in.
    pub fn phase_bin(&self, phase: f64) -> Result<usize> {
        check_phase(phase)?;
        let k = (phase * self.spec.n_phase as f64).floor() as usize;
        Ok(k.min(self.spec.n_phase - 1))
    }

    /// Adds one frame to the phase bin of its drive phase.
    pub fn add(&mut self, frame: &Frame) -> Result<()> {
        frame.check()?;
        let k = self.phase_bin(frame.phase)?;
        let n_z = self.n_z;
        let (z_min, dz) = (self.spec.z_min, self.spec.dz);
        let z_top = z_min + n_z as f64 * dz;
        let height = self.spec.height;
        let slab_volume = frame.area() * dz;
        let bin_of = |z: f64| (((z - z_min) / dz).floor().max(0.0) as usize).min(n_z - 1);
        let partials = map_chunks(frame.n(), n_z * FIELDS, |range| {
            let mut s = vec![0.0; n_z * FIELDS];
            for i in range {
                let z = frame.height(i, height);
                let r = 0.5 * frame.diameters[i];
                if z + r > z_min && z - r < z_top {
                    for b in bin_of(z - r)..=bin_of(z + r) {
                        let lo = z_min + b as f64 * dz;
                        let v = sphere_below(z, r, lo + dz) - sphere_below(z, r, lo);
                        s[b * FIELDS + NU] += v / slab_volume;
                    }
                }
                if !(z >= z_min && z < z_top) {
                    continue;
                }
                let f = &mut s[bin_of(z) * FIELDS..][..FIELDS];
                let m = frame.masses[i];
                let v = frame.velocity(i);
                f[COUNT] += 1.0;
                f[MASS] += m;
                for a in 0..3 {
                    f[MOMENTUM + a] += m * v[a];
                    f[MV2 + a] += m * v[a] * v[a];
                }
                if let Some(w) = frame.angular_velocity(i) {
                    f[ROT_COUNT] += 1.0;
                    f[ROT] += frame.inertia(i) * w.length_squared();
                }
            }
            s
        });
        let sums = &mut self.sums[k * n_z * FIELDS..][..n_z * FIELDS];
        for p in &partials {
            add_into(sums, p);
        }
        self.frames[k] += 1;
        Ok(())
    }

    /// Frames added to phase bin `ip`.
    pub fn frames(&self, ip: usize) -> u64 {
        self.frames[ip]
    }

    /// The averages in height bin `iz` (from z_min up) and phase bin `ip`; panics outside
    /// `n_z() × n_phase()`.
    pub fn bin(&self, iz: usize, ip: usize) -> SlabBin {
        let f = &self.sums[(ip * self.n_z + iz) * FIELDS..][..FIELDS];
        let frames = self.frames[ip];
        let per_frame = |x: f64| {
            if frames == 0 {
                f64::NAN
            } else {
                x / frames as f64
            }
        };
        let n = f[COUNT];
        let mass = f[MASS];
        let mut velocity = [f64::NAN; 3];
        let mut fluctuation = [f64::NAN; 3];
        if n > 0.0 {
            for a in 0..3 {
                velocity[a] = f[MOMENTUM + a] / mass;
                fluctuation[a] =
                    (f[MV2 + a] - f[MOMENTUM + a] * f[MOMENTUM + a] / mass).max(0.0) / n;
            }
        }
        let np = self.spec.n_phase as f64;
        let z_lo = self.spec.z_min + iz as f64 * self.spec.dz;
        SlabBin {
            z_lo,
            z_hi: z_lo + self.spec.dz,
            phase_lo: ip as f64 / np,
            phase_hi: (ip + 1) as f64 / np,
            samples: frames,
            grain_samples: n as u64,
            number: per_frame(n),
            volume_fraction: per_frame(f[NU]),
            velocity,
            temperature: fluctuation.iter().sum::<f64>() / 3.0,
            temperature_horizontal: (fluctuation[0] + fluctuation[1]) / 2.0,
            temperature_vertical: fluctuation[2],
            temperature_rotational: if f[ROT_COUNT] > 0.0 {
                f[ROT] / (3.0 * f[ROT_COUNT])
            } else {
                f64::NAN
            },
        }
    }

    /// All bins, phase-major: `bins()[ip * n_z + iz] == bin(iz, ip)`.
    pub fn bins(&self) -> Vec<SlabBin> {
        (0..self.spec.n_phase)
            .flat_map(|ip| (0..self.n_z).map(move |iz| self.bin(iz, ip)))
            .collect()
    }
}

/// Volume of the part of a sphere of centre height `z` and radius `r` below the plane at `h`:
/// a cap of height t = h − (z − r), clamped to [0, 2r], has volume π t² (3r − t) / 3.
pub fn sphere_below(z: f64, r: f64, h: f64) -> f64 {
    let t = (h - z + r).clamp(0.0, 2.0 * r);
    std::f64::consts::PI * t * t * (3.0 * r - t) / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn cap_volumes_are_exact_at_the_ends_and_the_middle() {
        let r = 0.7;
        let whole = 4.0 / 3.0 * PI * r * r * r;
        assert_eq!(sphere_below(2.0, r, 1.0), 0.0);
        assert!((sphere_below(2.0, r, 3.0) - whole).abs() < 1e-15);
        assert!((sphere_below(2.0, r, 2.0) - whole / 2.0).abs() < 1e-15);
        // A cap of height r/2: π (r/2)² (3r − r/2) / 3 = 5π r³ / 24.
        let cap = sphere_below(2.0, r, 2.0 - r / 2.0);
        assert!((cap - 5.0 * PI * r.powi(3) / 24.0).abs() < 1e-15);
    }

    #[test]
    fn phase_bins_cover_the_unit_interval() {
        let spec = SlabSpec {
            n_phase: 4,
            ..SlabSpec::heights(0.0, 1.0, 0.5)
        };
        let s = SlabFields::new(spec).unwrap();
        assert_eq!(s.phase_bin(0.0).unwrap(), 0);
        assert_eq!(s.phase_bin(0.26).unwrap(), 1);
        assert_eq!(s.phase_bin(0.999_999).unwrap(), 3);
        assert_eq!(s.phase_bin(1.0 - f64::EPSILON / 2.0).unwrap(), 3);
        for phase in [1.0, 1.6, -0.1, f64::NAN] {
            assert!(s.phase_bin(phase).is_err(), "phase {phase} accepted");
        }
    }

    #[test]
    fn range_not_a_whole_number_of_bins_is_covered() {
        let s = SlabFields::new(SlabSpec::heights(0.0, 1.05, 0.5)).unwrap();
        assert_eq!(s.n_z(), 3);
        let s = SlabFields::new(SlabSpec::heights(0.0, 1.1, 0.1)).unwrap();
        assert_eq!(s.n_z(), 11);
    }
}
