//! The driven bottom plate: its motion, and the first time a falling grain meets it.
//!
//! The contact time solves a transcendental equation (a parabola against a sinusoid). The
//! solver advances conservatively: with h(t) the gap between the grain's bottom and the plate
//! and h'' ≥ −M (M = g + max|z̈_p|), the parabola h + h's − Ms²/2 is a lower bound of h, so
//! stepping to its first zero can never step over a root, and every reported root has h ≥ 0
//! in exact arithmetic: never a root inside an overlap.

use std::f64::consts::{PI, TAU};

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_positive, check_range, Error, Result};
use crate::scene::Setting;

/// Largest amplitude of either sinusoid, in σ, and largest drive or modulation frequency, in
/// 1/√(σ/g), and Γ, that a drive may have: far beyond any experiment, and small enough that
/// the cells, the times and the plate solver's steps all stay finite.
pub const MAX_AMPLITUDE: f64 = 1e6;
pub const MAX_FREQUENCY: f64 = 1e6;
pub const MAX_GAMMA: f64 = 1e6;

/// Plate height z_p(t) = A·sin(2πft) + A₂·sin(πft + Δφ(t)), with Δφ(t) = Δφ₀ + D·sin(2πf_m t).
///
/// The second term is the small subharmonic perturbation of the seed's chapter 3 (A₂ ≈ 0.01 A)
/// whose phase moves kinks; D·sin(2πf_m t) is its slow modulation (the seed's f_ms/f_mr).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// A, in σ.
    pub amplitude: f64,
    /// f, in 1/√(σ/g).
    pub frequency: f64,
    /// A₂, in σ.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub subharmonic_amplitude: f64,
    /// Δφ₀, in radians.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub phase_shift: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modulation: Option<Modulation>,
}

/// Δφ(t) = Δφ₀ + depth·sin(2π·frequency·t).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Modulation {
    /// D, in radians.
    pub depth: f64,
    /// f_m, in 1/√(σ/g).
    pub frequency: f64,
}

/// Only +0 is left out: a −0 is written, so that it reads back bit for bit.
fn is_zero(x: &f64) -> bool {
    x.to_bits() == 0
}

/// The touching tolerance at time `t` for a grain approaching at `speed`: the scene's gap
/// (`numerics.root_tolerance`), or what the time's own resolution allows, whichever is larger.
#[inline]
pub fn contact_tolerance(t: f64, speed: f64, gap: f64) -> f64 {
    gap + 4.0 * speed.abs() * f64::EPSILON * t.abs().max(1.0)
}

/// Iterations after which the solver hands back its current time for a re-check instead of
/// going on; the engine then predicts again from there, so no grain can stall the run.
const MAX_ITERATIONS: usize = 200;

impl Drive {
    pub fn still() -> Drive {
        Drive::sinusoidal(0.0, 1.0)
    }

    /// z_p = A sin 2πft, without subharmonic.
    pub fn sinusoidal(amplitude: f64, frequency: f64) -> Drive {
        Drive {
            amplitude,
            frequency,
            subharmonic_amplitude: 0.0,
            phase_shift: 0.0,
            modulation: None,
        }
    }

    /// Γ = A(2πf)²/g and f* = f√(H/g) for a layer of depth H (all in σ, g = `gravity`).
    pub fn from_gamma(gamma: f64, frequency: f64, gravity: f64) -> Drive {
        let omega = TAU * frequency;
        Drive::sinusoidal(gamma * gravity / (omega * omega), frequency)
    }

    /// The same drive with amplitude set for Γ at its frequency.
    pub fn with_gamma(&self, gamma: f64, gravity: f64) -> Drive {
        let omega = self.omega();
        Drive {
            amplitude: gamma * gravity / (omega * omega),
            ..*self
        }
    }

    /// Checks every field against its bounds, and the plate's largest acceleration against
    /// [`MAX_GAMMA`] times `gravity` (or times g where there is none).
    pub fn validate(&self, gravity: f64) -> Result<()> {
        check_range("drive.amplitude", self.amplitude, 0.0, MAX_AMPLITUDE)?;
        check_positive("drive.frequency", self.frequency)?;
        check_range("drive.frequency", self.frequency, 0.0, MAX_FREQUENCY)?;
        check_range(
            "drive.subharmonic_amplitude",
            self.subharmonic_amplitude,
            0.0,
            MAX_AMPLITUDE,
        )?;
        check_finite("drive.phase_shift", self.phase_shift)?;
        if let Some(m) = self.modulation {
            check_range("drive.modulation.depth", m.depth, 0.0, MAX_AMPLITUDE)?;
            check_positive("drive.modulation.frequency", m.frequency)?;
            check_range(
                "drive.modulation.frequency",
                m.frequency,
                0.0,
                MAX_FREQUENCY,
            )?;
        }
        let unit = if gravity > 0.0 { gravity } else { 1.0 };
        let gamma = self.acceleration_bound() / unit;
        if gamma.is_nan() || gamma > MAX_GAMMA {
            return Err(Error::invalid(
                "drive",
                format!("Γ = {}", crate::error::number(gamma)),
                format!("the plate's largest acceleration must be at most {MAX_GAMMA} g"),
            ));
        }
        Ok(())
    }

    /// The drive after a schedule entry that sets `setting`, or None if it leaves the drive
    /// alone (a material change). Γ is set at the present frequency, the amplitude following.
    pub fn with_setting(&self, setting: &Setting, gravity: f64) -> Option<Drive> {
        let mut d = *self;
        match *setting {
            Setting::Gamma(gamma) => d = d.with_gamma(gamma, gravity),
            Setting::Frequency(f) => d.frequency = f,
            Setting::SubharmonicAmplitude(a2) => d.subharmonic_amplitude = a2,
            Setting::PhaseShift(phi) => d.phase_shift = phi,
            Setting::Modulation(m) => d.modulation = (m.depth > 0.0).then_some(m),
            _ => return None,
        }
        Some(d)
    }

    pub fn omega(&self) -> f64 {
        TAU * self.frequency
    }

    pub fn period(&self) -> f64 {
        1.0 / self.frequency
    }

    /// Γ = max|z̈_p| / g.
    pub fn gamma(&self, gravity: f64) -> f64 {
        if gravity == 0.0 {
            return f64::INFINITY;
        }
        self.acceleration_bound() / gravity
    }

    /// The plate's highest reach (and, negated, its lowest).
    pub fn max_height(&self) -> f64 {
        self.amplitude + self.subharmonic_amplitude
    }

    /// A bound on |z̈_p|: A(2πf)² + A₂(πf + max|Δφ'|)² + A₂ max|Δφ''|.
    pub fn acceleration_bound(&self) -> f64 {
        let w = self.omega();
        let main = self.amplitude * w * w;
        if self.subharmonic_amplitude == 0.0 {
            return main;
        }
        let (rate, curve) = self.modulation.map_or((0.0, 0.0), |m| {
            let wm = TAU * m.frequency;
            (m.depth * wm, m.depth * wm * wm)
        });
        let w2 = 0.5 * w + rate;
        main + self.subharmonic_amplitude * (w2 * w2 + curve)
    }

    /// The drive's motion from t = 0.
    pub fn motion(&self) -> PlateMotion {
        PlateMotion {
            drive: *self,
            main_phase: 0.0,
            subharmonic_phase: self.phase_shift,
            modulation_phase: 0.0,
        }
    }

    /// Height at absolute time t (for checks; runs use [`PlateMotion`]).
    pub fn height(&self, t: f64) -> f64 {
        self.motion().height(t)
    }
}

/// A drive in motion on a local clock: the phases of its three sinusoids at local time 0.
/// Shifting the clock or changing a parameter mid-run only changes these phases, so time stays
/// precise over long runs and the plate's position stays continuous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlateMotion {
    pub drive: Drive,
    /// Phase of A·sin(·) at local time 0, radians.
    pub main_phase: f64,
    /// Phase of A₂·sin(·) at local time 0, Δφ₀ included, radians.
    pub subharmonic_phase: f64,
    /// Phase of the modulation at local time 0, radians.
    pub modulation_phase: f64,
}

impl PlateMotion {
    /// Main angle 2πft + φ₁ at local time t.
    #[inline]
    pub fn angle(&self, t: f64) -> f64 {
        self.drive.omega() * t + self.main_phase
    }

    /// Subharmonic angle, its rate and its rate's rate at local time t.
    #[inline]
    fn subharmonic(&self, t: f64) -> (f64, f64, f64) {
        let half = 0.5 * self.drive.omega();
        let base = half * t + self.subharmonic_phase;
        match self.drive.modulation {
            None => (base, half, 0.0),
            Some(m) => {
                let wm = TAU * m.frequency;
                let a = wm * t + self.modulation_phase;
                let (s, c) = a.sin_cos();
                (
                    base + m.depth * s,
                    half + m.depth * wm * c,
                    -m.depth * wm * wm * s,
                )
            }
        }
    }

    pub fn height(&self, t: f64) -> f64 {
        let main = self.drive.amplitude * self.angle(t).sin();
        if self.drive.subharmonic_amplitude == 0.0 {
            return main;
        }
        let (a2, _, _) = self.subharmonic(t);
        main + self.drive.subharmonic_amplitude * a2.sin()
    }

    pub fn velocity(&self, t: f64) -> f64 {
        let w = self.drive.omega();
        let main = self.drive.amplitude * w * self.angle(t).cos();
        if self.drive.subharmonic_amplitude == 0.0 {
            return main;
        }
        let (a2, rate, _) = self.subharmonic(t);
        main + self.drive.subharmonic_amplitude * rate * a2.cos()
    }

    pub fn acceleration(&self, t: f64) -> f64 {
        let w = self.drive.omega();
        let main = -self.drive.amplitude * w * w * self.angle(t).sin();
        if self.drive.subharmonic_amplitude == 0.0 {
            return main;
        }
        let (a2, rate, curve) = self.subharmonic(t);
        let (s, c) = a2.sin_cos();
        main + self.drive.subharmonic_amplitude * (curve * c - rate * rate * s)
    }

    /// Main cycles since local time 0 plus the starting phase: angle/2π, written f·t + φ/2π so
    /// that a whole or half number of periods from phase 0 comes out exactly.
    pub fn cycles(&self, t: f64) -> f64 {
        t * self.drive.frequency + self.main_phase / TAU
    }

    /// Drive phase in [0, 1) at local time t.
    pub fn phase(&self, t: f64) -> f64 {
        self.cycles(t).rem_euclid(1.0)
    }

    /// Moves the local clock's origin forward by `shift` (a whole number of main periods), so
    /// that the same absolute instant has local time t − shift.
    pub fn shift_origin(&mut self, shift: f64, whole_periods: f64) {
        // The subharmonic turns by π per main period.
        self.subharmonic_phase =
            (self.subharmonic_phase + PI * whole_periods.rem_euclid(2.0)).rem_euclid(TAU);
        if let Some(m) = self.drive.modulation {
            self.modulation_phase = (self.modulation_phase
                + (TAU * m.frequency * shift).rem_euclid(TAU))
            .rem_euclid(TAU);
        }
    }

    /// The motion after replacing the drive at local time t, each sinusoid keeping its angle
    /// (so a new frequency keeps the plate's position), and the subharmonic keeping its angle
    /// apart from the change of Δφ₀.
    pub fn with_drive(&self, t: f64, drive: Drive) -> PlateMotion {
        let angle = self.angle(t);
        let (a2, _, _) = self.subharmonic(t);
        let old_modulation = self.drive.modulation.map_or(0.0, |m| {
            m.depth * (TAU * m.frequency * t + self.modulation_phase).sin()
        });
        // The modulation restarts from zero at the change, so Δφ is continuous when only its
        // depth or frequency changes.
        let base = a2 - old_modulation - self.drive.phase_shift + drive.phase_shift;
        let modulation_phase = drive
            .modulation
            .map_or(0.0, |m| (-(TAU * m.frequency * t)).rem_euclid(TAU));
        PlateMotion {
            drive,
            main_phase: (angle - drive.omega() * t).rem_euclid(TAU),
            subharmonic_phase: (base - 0.5 * drive.omega() * t).rem_euclid(TAU),
            modulation_phase,
        }
    }

    /// First local time in [t0, t_limit] at which a grain whose bottom is at `bottom0` with
    /// vertical velocity `vz0` at t0 (falling freely under `gravity`) touches the plate while
    /// moving towards it faster than `rest_speed` (the resting-contact threshold; see the engine).
    ///
    /// Returns `None` when there is no such time in the window. A return value may also be a
    /// re-check time (after `MAX_ITERATIONS` steps of a near-grazing approach): the caller
    /// verifies the gap before acting on it. `tolerance` is the gap that counts as touching.
    #[allow(clippy::too_many_arguments)]
    pub fn first_contact(
        &self,
        gravity: f64,
        t0: f64,
        bottom0: f64,
        vz0: f64,
        rest_speed: f64,
        t_limit: f64,
        tolerance: f64,
    ) -> Option<f64> {
        let curvature = gravity + self.drive.acceleration_bound();
        let gap = |t: f64| {
            let s = t - t0;
            (
                bottom0 + s * (vz0 - 0.5 * gravity * s) - self.height(t),
                vz0 - gravity * s - self.velocity(t),
            )
        };
        // A grain above the plate's highest reach cannot meet it before it falls to that height.
        let mut t = t0;
        let clearance = bottom0 - self.drive.max_height();
        if clearance > 0.0 {
            let reach = time_to_fall(clearance, vz0, gravity)?;
            t = t0 + reach;
            if t > t_limit {
                return None;
            }
        }
        first_root(gap, curvature, t, t_limit, rest_speed, tolerance)
    }

    /// First local time in [t0, t_limit] at which a grain whose top is at `top0` with vertical
    /// velocity `vz0` at t0 touches a lid at height `lid` above the moving plate (a lid that
    /// shakes with it). Same guarantees as [`PlateMotion::first_contact`].
    #[allow(clippy::too_many_arguments)]
    pub fn first_lid_contact(
        &self,
        gravity: f64,
        t0: f64,
        top0: f64,
        vz0: f64,
        lid: f64,
        t_limit: f64,
        tolerance: f64,
    ) -> Option<f64> {
        // gap'' = z̈_p + g ≥ g − max|z̈_p|.
        let curvature = (self.drive.acceleration_bound() - gravity).max(0.0);
        let gap = |t: f64| {
            let s = t - t0;
            (
                lid + self.height(t) - (top0 + s * (vz0 - 0.5 * gravity * s)),
                self.velocity(t) - (vz0 - gravity * s),
            )
        };
        // A grain below the lid's lowest reach cannot meet it before it rises to that height.
        let lowest = lid - self.drive.max_height();
        let mut t = t0;
        if top0 < lowest {
            t = t0 + rise_time(lowest - top0, vz0, gravity)?;
            if t > t_limit {
                return None;
            }
        }
        first_root(gap, curvature, t, t_limit, 0.0, tolerance)
    }
}

/// The conservative first-root search: with gap'' ≥ −M the parabola h + h's − Ms²/2 is a lower
/// bound of the gap, so stepping to its first zero never steps over a root.
#[inline]
fn first_root(
    gap: impl Fn(f64) -> (f64, f64),
    curvature: f64,
    mut t: f64,
    t_limit: f64,
    rest_speed: f64,
    tolerance: f64,
) -> Option<f64> {
    for _ in 0..MAX_ITERATIONS {
        let (h, dh) = gap(t);
        if h <= contact_tolerance(t, dh, tolerance) {
            // Half the rest speed: a grain just lifted off at the rest speed is leaving.
            if dh < 0.5 * rest_speed {
                return Some(t);
            }
            // Touching but separating faster than the rest speed: h keeps growing for at
            // least dh/M, so no contact can begin before then.
            t += dh / curvature;
        } else {
            // First zero of the lower-bound parabola h + dh·s − M s²/2.
            let root = (dh * dh + 2.0 * curvature * h).sqrt();
            let step = if dh <= 0.0 {
                2.0 * h / (root - dh)
            } else {
                (dh + root) / curvature
            };
            if t + step == t {
                // The gap is below what time can resolve here: this is the contact.
                return Some(t);
            }
            t += step;
        }
        if t > t_limit {
            return None;
        }
    }
    Some(t)
}

/// Time for a point rising at `vz` under `gravity` to climb `height` > 0; `None` if it never does.
fn rise_time(height: f64, vz: f64, gravity: f64) -> Option<f64> {
    if vz <= 0.0 {
        return None;
    }
    if gravity == 0.0 {
        return Some(height / vz);
    }
    let disc = vz * vz - 2.0 * gravity * height;
    (disc >= 0.0).then(|| 2.0 * height / (vz + disc.sqrt()))
}

/// Time for a point at height `clearance` > 0 above a level, moving up at `vz`, to fall to it
/// under `gravity`; `None` if it never does.
pub fn time_to_fall(clearance: f64, vz: f64, gravity: f64) -> Option<f64> {
    if gravity > 0.0 {
        Some((vz + (vz * vz + 2.0 * gravity * clearance).sqrt()) / gravity)
    } else if vz < 0.0 {
        Some(clearance / -vz)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::DEFAULT_ROOT_TOLERANCE;

    fn uniform_source(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state = state.wrapping_add(0x9E3779B97F4A7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Brute force: the first sign change of a gap on a fine grid.
    fn scan(gap: impl Fn(f64) -> f64, t0: f64, t_end: f64, steps: usize) -> Option<f64> {
        let dt = (t_end - t0) / steps as f64;
        (1..=steps)
            .map(|k| t0 + k as f64 * dt)
            .find(|&t| gap(t) < 0.0)
    }

    fn check_plate(m: &PlateMotion, t0: f64, bottom0: f64, vz0: f64) {
        let g = 1.0;
        let t_end = t0 + 3.0 * m.drive.period();
        let found = m.first_contact(g, t0, bottom0, vz0, 0.0, t_end, DEFAULT_ROOT_TOLERANCE);
        let gap = |t: f64| {
            let s = t - t0;
            bottom0 + s * (vz0 - 0.5 * g * s) - m.height(t)
        };
        let steps = 400_000;
        let fine = scan(gap, t0, t_end, steps);
        match (found, fine) {
            (Some(t), Some(ts)) => {
                let dt = (t_end - t0) / steps as f64;
                assert!(
                    t <= ts + 1e-12 && t >= ts - dt - 1e-9,
                    "found {t}, scan {ts}"
                );
                assert!(gap(t) >= -1e-12, "root inside the plate: gap {}", gap(t));
            }
            (None, None) => {}
            other => panic!("solver and scan disagree: {other:?} for {m:?}"),
        }
    }

    #[test]
    fn first_root_matches_a_fine_scan_and_never_lies_inside_the_plate() {
        let mut uniform = uniform_source(12345);
        for _ in 0..300 {
            let d = Drive::from_gamma(0.5 + 8.0 * uniform(), 0.05 + 0.5 * uniform(), 1.0);
            let m = d.motion();
            let bottom0 = m.height(0.0) + 1e-6 + 3.0 * uniform();
            check_plate(&m, 0.0, bottom0, 4.0 * (uniform() - 0.5));
        }
    }

    #[test]
    fn subharmonic_and_modulated_plates_keep_the_first_root() {
        let mut uniform = uniform_source(777);
        for k in 0..300 {
            let mut d = Drive::from_gamma(0.5 + 8.0 * uniform(), 0.05 + 0.5 * uniform(), 1.0);
            // A₂ up to 0.3 A, far beyond the seed's 0.01 A, so the second term matters.
            d.subharmonic_amplitude = 0.3 * uniform() * d.amplitude;
            d.phase_shift = TAU * uniform();
            if k % 2 == 0 {
                d.modulation = Some(Modulation {
                    depth: 2.0 * uniform(),
                    frequency: d.frequency * (0.02 + 0.3 * uniform()),
                });
            }
            let mut m = d.motion();
            // Also from a shifted clock, as after a re-origin.
            if k % 3 == 0 {
                let periods = (20.0 * uniform()).floor();
                m.shift_origin(periods * d.period(), periods);
            }
            let t0 = 5.0 * uniform();
            let bottom0 = m.height(t0) + 1e-6 + 3.0 * uniform();
            check_plate(&m, t0, bottom0, 4.0 * (uniform() - 0.5));
        }
    }

    /// z_p = sin πt alone (A = 0, A₂ = 1, f = 1) has z̈_p(1/2) = −π²; and for modulated drives
    /// the velocity and acceleration are the height's derivatives, to a central difference's
    /// error.
    #[test]
    fn velocity_and_acceleration_are_the_heights_derivatives() {
        let alone = Drive {
            amplitude: 0.0,
            frequency: 1.0,
            subharmonic_amplitude: 1.0,
            phase_shift: 0.0,
            modulation: None,
        }
        .motion();
        let pi2 = std::f64::consts::PI.powi(2);
        assert!((alone.acceleration(0.5) + pi2).abs() < 1e-12 * pi2);
        let mut uniform = uniform_source(5);
        for _ in 0..200 {
            let mut d = Drive::from_gamma(0.5 + 8.0 * uniform(), 0.05 + 0.5 * uniform(), 1.0);
            d.subharmonic_amplitude = 0.3 * uniform() * d.amplitude;
            d.phase_shift = TAU * uniform();
            d.modulation = Some(Modulation {
                depth: 2.0 * uniform(),
                frequency: d.frequency * (0.02 + 0.3 * uniform()),
            });
            let m = d.motion();
            let t = 5.0 * uniform();
            let h = 1e-5 * d.period();
            let dz = (m.height(t + h) - m.height(t - h)) / (2.0 * h);
            let dv = (m.velocity(t + h) - m.velocity(t - h)) / (2.0 * h);
            let scale = d.amplitude * d.omega();
            assert!((m.velocity(t) - dz).abs() < 1e-6 * scale, "{d:?} at {t}");
            assert!(
                (m.acceleration(t) - dv).abs() < 1e-6 * scale * d.omega(),
                "{d:?} at {t}"
            );
        }
    }

    #[test]
    fn a_shaking_lid_is_met_first_and_never_inside() {
        let mut uniform = uniform_source(99);
        let g = 1.0;
        for _ in 0..300 {
            let mut d = Drive::from_gamma(0.5 + 8.0 * uniform(), 0.05 + 0.5 * uniform(), 1.0);
            d.subharmonic_amplitude = 0.1 * uniform() * d.amplitude;
            let m = d.motion();
            let lid = 5.0;
            let top0 = lid + m.height(0.0) - 1e-6 - 3.0 * uniform();
            let vz0 = 4.0 * uniform();
            let t_end = 3.0 * d.period();
            let gap = |t: f64| lid + m.height(t) - (top0 + t * (vz0 - 0.5 * g * t));
            let found = m.first_lid_contact(g, 0.0, top0, vz0, lid, t_end, DEFAULT_ROOT_TOLERANCE);
            let steps = 400_000;
            match (found, scan(gap, 0.0, t_end, steps)) {
                (Some(t), Some(ts)) => {
                    assert!(t <= ts + 1e-12 && t >= ts - t_end / steps as f64 - 1e-9);
                    assert!(gap(t) >= -1e-12, "inside the lid: {}", gap(t));
                }
                (None, None) => {}
                other => panic!("solver and scan disagree: {other:?}"),
            }
        }
    }

    #[test]
    fn a_new_frequency_keeps_the_plate_where_it_is() {
        let mut d = Drive::from_gamma(3.0, 0.2, 1.0);
        d.subharmonic_amplitude = 0.01 * d.amplitude;
        let m = d.motion();
        let t = 7.3;
        let mut faster = d;
        faster.frequency = 0.25;
        let n = m.with_drive(t, faster);
        assert!((n.height(t) - m.height(t)).abs() < 1e-13);
        assert!((n.phase(t) - m.phase(t)).abs() < 1e-12);
    }

    #[test]
    fn a_grain_above_the_reach_never_iterates_before_falling_to_it() {
        let m = Drive::from_gamma(3.0, 0.1, 1.0).motion();
        // Falls from 10σ above the reach: nothing can happen in the first √20 time units.
        let fall = (20.0f64).sqrt();
        let t = m.first_contact(
            1.0,
            0.0,
            m.drive.max_height() + 10.0,
            0.0,
            0.0,
            0.99 * fall,
            DEFAULT_ROOT_TOLERANCE,
        );
        assert_eq!(t, None);
    }

    #[test]
    fn a_still_plate_is_met_at_the_free_fall_time() {
        let m = Drive::still().motion();
        let t = m
            .first_contact(1.0, 0.0, 2.0, 0.0, 0.0, 10.0, DEFAULT_ROOT_TOLERANCE)
            .unwrap();
        assert!((t - 2.0).abs() < 1e-9, "{t}");
    }
}
