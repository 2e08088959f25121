//! Observables computed from a snapshot: fields by height ([`slab`]), fields on a horizontal
//! grid ([`horizontal`]), scaled velocity histograms and their moments ([`histogram`]), and the
//! radial distribution and velocity correlations of pairs by separation ([`pair`]).
//!
//! Every analysis reads a [`Frame`], a borrowed view of one configuration, so it depends on
//! nothing but the numbers: plain arrays (from numpy, or a file) or a [`Snapshot`] of a live
//! run, with [`periodic_axes`] and [`inertia_factors`] taken from its scene. Each is an
//! accumulator: `add` frames one at a time (samples, drive cycles) and read the averages at the
//! end, as often as wanted. Work over grains is split into chunks whose size
//! depends only on the input, which rayon runs in parallel and whose partial sums are merged in
//! chunk order, so every result is bit-identical whatever the number of threads.
//!
//! Units: σ = 1, m = 1, g = 1; temperatures are energies (m·velocity²).

use serde::{Deserialize, Serialize};
use std::ops::Range;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{check_non_negative, check_positive, Error, Result};
use crate::scene::{Container, Scene, Side, Vertical};
use crate::snapshot::Snapshot;

pub mod collisions;
pub mod histogram;
pub mod horizontal;
pub mod pair;
pub mod slab;

pub use collisions::CollisionRates;
pub use histogram::{Component, Moments, Reference, VelocityHistogram, VelocityHistogramSpec};
pub use horizontal::{GridCell, GridSpec, HorizontalFields};
pub use pair::{MeanVelocity, PairBin, PairCorrelation, PairSpec};
pub use slab::{SlabBin, SlabFields, SlabSpec};

/// K = 4I/(mσ²) assumed when a frame gives no inertia factors: a uniform sphere.
pub const UNIFORM_SPHERE_INERTIA_FACTOR: f64 = 0.4;

/// Most bins (or grid cells) one accumulator may hold, so that a tiny bin width is refused
/// rather than exhausting memory.
pub const MAX_BINS: usize = 10_000_000;

/// Fewest items per parallel work unit. Chunk lengths depend only on the input sizes, never on
/// the thread count, so that sums do not either.
const CHUNK: usize = 4096;

/// One configuration, borrowed: n grains with flat row-major (n, 3) vectors.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Box lengths; horizontal area A = Lx·Ly.
    pub box_size: [f64; 3],
    /// Which axes are periodic (positions on them are taken modulo the box length).
    pub periodic: [bool; 3],
    pub positions: &'a [f64],
    pub velocities: &'a [f64],
    /// None in a smooth scene.
    pub angular_velocities: Option<&'a [f64]>,
    pub diameters: &'a [f64],
    pub masses: &'a [f64],
    /// K = 4I/(mσ²) per grain; None means uniform spheres (K = 2/5).
    pub inertia_factors: Option<&'a [f64]>,
    /// Drive phase in [0, 1) (0 without a plate).
    pub phase: f64,
    /// Plate position, the origin of heights measured [`Height::AbovePlate`].
    pub plate_height: f64,
}

impl<'a> Frame<'a> {
    /// A view of a snapshot. A snapshot carries no inertia factors: grains are taken as uniform
    /// spheres; set `inertia_factors` to override (from [`inertia_factors`] of the scene).
    ///
    /// ```
    /// use granular_core::observables::{inertia_factors, periodic_axes, Frame};
    /// use granular_core::{presets, Simulation, Snapshot};
    /// let sim = Simulation::new(presets::elastic_gas(100, 0.2, 1).unwrap()).unwrap();
    /// let snapshot = Snapshot::of(&sim);
    /// let k = inertia_factors(sim.scene(), &snapshot).unwrap();
    /// let frame = Frame {
    ///     inertia_factors: Some(&k),
    ///     ..Frame::of(&snapshot, periodic_axes(&sim.scene().container))
    /// };
    /// assert_eq!(frame.periodic, [true; 3]);
    /// ```
    pub fn of(s: &'a Snapshot, periodic: [bool; 3]) -> Self {
        Frame {
            box_size: s.box_size,
            periodic,
            positions: &s.positions,
            velocities: &s.velocities,
            angular_velocities: s.angular_velocities.as_deref(),
            diameters: &s.diameters,
            masses: &s.masses,
            inertia_factors: None,
            phase: s.phase,
            plate_height: s.plate_height,
        }
    }

    /// Number of grains (the length of `diameters`).
    pub fn n(&self) -> usize {
        self.diameters.len()
    }

    /// Checks that every array has one entry (or row of 3) per grain, that every number is
    /// finite, that box lengths, diameters and masses are positive and inertia factors not
    /// negative, and that the phase is in [0, 1). A bad entry is named by its index, as in
    /// `positions[12, 2]`.
    pub fn check(&self) -> Result<()> {
        let n = self.n();
        let rows = |field: &str, len: usize| -> Result<()> {
            if len != 3 * n {
                return Err(Error::invalid(
                    format!("{field} (length)"),
                    len,
                    format!("must be 3 × the number of diameters = {}", 3 * n),
                ));
            }
            Ok(())
        };
        rows("positions", self.positions.len())?;
        rows("velocities", self.velocities.len())?;
        if let Some(w) = self.angular_velocities {
            rows("angular_velocities", w.len())?;
        }
        let ones = |field: &str, len: usize| -> Result<()> {
            if len != n {
                return Err(Error::invalid(
                    format!("{field} (length)"),
                    len,
                    format!("must be the number of diameters = {n}"),
                ));
            }
            Ok(())
        };
        ones("masses", self.masses.len())?;
        if let Some(k) = self.inertia_factors {
            ones("inertia_factors", k.len())?;
        }
        for (k, &l) in self.box_size.iter().enumerate() {
            check_positive(&format!("box_size[{k}]"), l)?;
        }
        let finite_rows = |field: &str, flat: &[f64]| -> Result<()> {
            match flat.iter().position(|x| !x.is_finite()) {
                Some(k) => Err(Error::invalid(
                    format!("{field}[{}, {}]", k / 3, k % 3),
                    flat[k],
                    "must be a finite number",
                )),
                None => Ok(()),
            }
        };
        finite_rows("positions", self.positions)?;
        finite_rows("velocities", self.velocities)?;
        if let Some(w) = self.angular_velocities {
            finite_rows("angular_velocities", w)?;
        }
        let each = |field: &str, values: &[f64], check: fn(&str, f64) -> Result<()>| match values
            .iter()
            .position(|&x| check("", x).is_err())
        {
            Some(i) => check(&format!("{field}[{i}]"), values[i]),
            None => Ok(()),
        };
        each("diameters", self.diameters, check_positive)?;
        each("masses", self.masses, check_positive)?;
        if let Some(k) = self.inertia_factors {
            each("inertia_factors", k, check_non_negative)?;
        }
        check_phase(self.phase)?;
        if !self.plate_height.is_finite() {
            return Err(Error::invalid(
                "plate_height",
                self.plate_height,
                "must be a finite number",
            ));
        }
        Ok(())
    }

    /// Position of grain i, wrapped into [0, L) on periodic axes.
    pub fn position(&self, i: usize) -> DVec3 {
        let mut p = row(self.positions, i);
        for a in 0..3 {
            if self.periodic[a] {
                p[a] = p[a].rem_euclid(self.box_size[a]);
            }
        }
        p
    }

    pub fn velocity(&self, i: usize) -> DVec3 {
        row(self.velocities, i)
    }

    /// Angular velocity of grain i; None in a smooth scene.
    pub fn angular_velocity(&self, i: usize) -> Option<DVec3> {
        self.angular_velocities.map(|w| row(w, i))
    }

    /// Moment of inertia I = K m σ² / 4 of grain i.
    pub fn inertia(&self, i: usize) -> f64 {
        let k = self
            .inertia_factors
            .map_or(UNIFORM_SPHERE_INERTIA_FACTOR, |k| k[i]);
        0.25 * k * self.masses[i] * self.diameters[i] * self.diameters[i]
    }

    /// Height of grain i on the given scale.
    pub fn height(&self, i: usize, height: Height) -> f64 {
        self.position(i).z - height.origin(self)
    }

    /// Horizontal area A = Lx·Ly.
    pub fn area(&self) -> f64 {
        self.box_size[0] * self.box_size[1]
    }
}

/// Which axes of a container are periodic: a horizontal one unless it has walls (a cylinder
/// has walls all round), the vertical one only without a plate.
pub fn periodic_axes(container: &Container) -> [bool; 3] {
    let horizontal = |side: Side| side == Side::Periodic && !container.is_cylinder();
    [
        horizontal(container.x),
        horizontal(container.y),
        container.z == Vertical::Periodic,
    ]
}

/// K = 4I/(mσ²) of every grain of a snapshot, from the species of the scene it was taken in.
pub fn inertia_factors(scene: &Scene, snapshot: &Snapshot) -> Result<Vec<f64>> {
    snapshot
        .species
        .iter()
        .enumerate()
        .map(|(i, &k)| match scene.species.get(k as usize) {
            Some(species) => Ok(species.inertia_factor),
            None => Err(Error::invalid(
                format!("species[{i}]"),
                k,
                format!(
                    "must name one of the scene's {} species",
                    scene.species.len()
                ),
            )),
        })
        .collect()
}

/// The scale heights are measured on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Height {
    /// z as stored.
    Absolute,
    /// z − plate height of the frame (follows the plate through the drive cycle).
    AbovePlate,
}

impl Height {
    /// The z this scale counts from in a frame.
    pub fn origin(self, frame: &Frame) -> f64 {
        match self {
            Height::Absolute => 0.0,
            Height::AbovePlate => frame.plate_height,
        }
    }
}

/// Checks that a drive phase is a finite number in [0, 1).
pub(crate) fn check_phase(phase: f64) -> Result<()> {
    if !(0.0..1.0).contains(&phase) {
        return Err(Error::invalid(
            "phase",
            phase,
            "must be a finite number in [0, 1)",
        ));
    }
    Ok(())
}

fn row(flat: &[f64], i: usize) -> DVec3 {
    DVec3::new(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2])
}

/// Runs `f` on consecutive ranges of `0..n`, in parallel, and returns the results in range
/// order. Each range holds at least [`CHUNK`] items and at least `partial` (the length of the
/// partial sums one range returns), so the partials never take much more memory than the input.
/// A single range runs on the calling thread: handing it to the pool would cost more than it.
pub(crate) fn map_chunks<T: Send>(
    n: usize,
    partial: usize,
    f: impl Fn(Range<usize>) -> T + Sync,
) -> Vec<T> {
    let len = CHUNK.max(partial);
    let range = |c: usize| c * len..((c + 1) * len).min(n);
    match n.div_ceil(len) {
        0 => Vec::new(),
        1 => vec![f(range(0))],
        chunks => (0..chunks).into_par_iter().map(|c| f(range(c))).collect(),
    }
}

/// Adds `b` into `a` element by element.
pub(crate) fn add_into(a: &mut [f64], b: &[f64]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

/// Number of bins of width `width` that cover `[lo, hi)` (a ratio within 10⁻⁹ of an integer
/// counts as that integer), refusing absurd counts by `field`.
pub(crate) fn bin_count(field: &str, width: f64, lo: f64, hi: f64) -> Result<usize> {
    let count = ((hi - lo) / width - 1e-9).ceil();
    if count.is_nan() || count > MAX_BINS as f64 {
        return Err(Error::invalid(
            field,
            width,
            format!("gives {count} bins, more than the {MAX_BINS} allowed"),
        ));
    }
    Ok((count as usize).max(1))
}

/// Checks that a bin or grid count is at least 1 and at most [`MAX_BINS`].
pub(crate) fn check_count(field: &str, count: usize) -> Result<()> {
    if count == 0 || count > MAX_BINS {
        return Err(Error::invalid(
            field,
            count,
            format!("must be an integer in [1, {MAX_BINS}]"),
        ));
    }
    Ok(())
}

/// Checks that `lo < hi`, both finite, naming `field` (the upper end) in the error.
pub(crate) fn check_interval(field: &str, lo_name: &str, lo: f64, hi: f64) -> Result<()> {
    if !lo.is_finite() {
        return Err(Error::invalid(lo_name, lo, "must be a finite number"));
    }
    if !hi.is_finite() || hi <= lo {
        return Err(Error::invalid(
            field,
            hi,
            format!("must be a finite number greater than {lo_name} = {lo}"),
        ));
    }
    Ok(())
}

/// An accumulator's whole state as bytes (CBOR, every f64 exact), so running averages can be
/// kept with a checkpoint and a resumed run goes on averaging exactly where it stopped.
pub fn to_bytes<T: Serialize>(accumulator: &T) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    ciborium::into_writer(accumulator, &mut bytes)
        .map_err(|e| Error::invalid("accumulator", "state", format!("cannot be encoded: {e}")))?;
    Ok(bytes)
}

/// The accumulator [`to_bytes`] wrote; refuses bytes that are not one.
pub fn from_bytes<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T> {
    ciborium::from_reader(bytes).map_err(|e| {
        Error::invalid(
            "accumulator",
            format!("{} bytes", bytes.len()),
            format!("not a saved accumulator of this kind: {e}"),
        )
    })
}
