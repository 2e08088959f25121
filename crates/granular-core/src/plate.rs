//! The driven bottom plate: its motion, and the first time a falling grain meets it.
//!
//! The contact time solves a transcendental equation (a parabola against a sinusoid). The
//! solver advances conservatively: with h(t) the gap between the grain's bottom and the plate
//! and h'' ≥ −M (M = g + max|z̈_p|), the parabola h + h's − Ms²/2 is a lower bound of h, so
//! stepping to its first zero can never step over a root, and every reported root has h ≥ 0
//! in exact arithmetic: never a root inside an overlap.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::{check_non_negative, check_positive, Result};

/// Plate height z_p(t) = amplitude · sin(2π · frequency · t) about z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Drive {
    /// A, in σ.
    pub amplitude: f64,
    /// f, in 1/√(σ/g).
    pub frequency: f64,
}

/// Gap below which a grain counts as touching the plate, in σ.
pub const CONTACT_GAP: f64 = 1e-12;

/// The touching tolerance at time `t` for a grain approaching at `speed`: the fixed gap, or
/// what the time's own resolution allows, whichever is larger.
#[inline]
pub fn contact_tolerance(t: f64, speed: f64) -> f64 {
    CONTACT_GAP + 4.0 * speed.abs() * f64::EPSILON * t.abs().max(1.0)
}

/// Iterations after which the solver hands back its current time for a re-check instead of
/// going on; the engine then predicts again from there, so no grain can stall the run.
const MAX_ITERATIONS: usize = 200;

impl Drive {
    pub fn still() -> Drive {
        Drive {
            amplitude: 0.0,
            frequency: 1.0,
        }
    }

    /// Γ = A(2πf)²/g and f* = f√(H/g) for a layer of depth H (all in σ, g = `gravity`).
    pub fn from_gamma(gamma: f64, frequency: f64, gravity: f64) -> Drive {
        let omega = TAU * frequency;
        Drive {
            amplitude: gamma * gravity / (omega * omega),
            frequency,
        }
    }

    pub fn validate(&self) -> Result<()> {
        check_non_negative("drive.amplitude", self.amplitude)?;
        check_positive("drive.frequency", self.frequency)
    }

    pub fn omega(&self) -> f64 {
        TAU * self.frequency
    }

    pub fn period(&self) -> f64 {
        1.0 / self.frequency
    }

    pub fn gamma(&self, gravity: f64) -> f64 {
        if gravity == 0.0 {
            return f64::INFINITY;
        }
        self.acceleration_bound() / gravity
    }

    pub fn height(&self, t: f64) -> f64 {
        self.amplitude * (self.omega() * t).sin()
    }

    pub fn velocity(&self, t: f64) -> f64 {
        let w = self.omega();
        self.amplitude * w * (w * t).cos()
    }

    pub fn acceleration(&self, t: f64) -> f64 {
        let w = self.omega();
        -self.amplitude * w * w * (w * t).sin()
    }

    /// The plate's highest reach.
    pub fn max_height(&self) -> f64 {
        self.amplitude
    }

    /// max |z̈_p|.
    pub fn acceleration_bound(&self) -> f64 {
        let w = self.omega();
        self.amplitude * w * w
    }

    /// Phase of the drive in [0, 1) at time t.
    pub fn phase(&self, t: f64) -> f64 {
        (t * self.frequency).rem_euclid(1.0)
    }

    /// First time in [t0, t_limit] at which a grain whose bottom is at `bottom0` with vertical
    /// velocity `vz0` at t0 (falling freely under `gravity`) touches the plate while moving
    /// towards it faster than `rest_speed` (the resting-contact threshold; see the engine).
    ///
    /// Returns `None` when there is no such time in the window. A return value may also be a
    /// re-check time (after `MAX_ITERATIONS` steps of a near-grazing approach): the caller
    /// verifies the gap before acting on it.
    pub fn first_contact(
        &self,
        gravity: f64,
        t0: f64,
        bottom0: f64,
        vz0: f64,
        rest_speed: f64,
        t_limit: f64,
    ) -> Option<f64> {
        let curvature = gravity + self.acceleration_bound();
        let gap = |t: f64| {
            let s = t - t0;
            (
                bottom0 + s * (vz0 - 0.5 * gravity * s) - self.height(t),
                vz0 - gravity * s - self.velocity(t),
            )
        };
        // A grain above the plate's highest reach cannot meet it before it falls to that height.
        let mut t = t0;
        let clearance = bottom0 - self.max_height();
        if clearance > 0.0 {
            let reach = time_to_fall(clearance, vz0, gravity)?;
            t = t0 + reach;
            if t > t_limit {
                return None;
            }
        }
        for _ in 0..MAX_ITERATIONS {
            let (h, dh) = gap(t);
            if h <= contact_tolerance(t, dh) {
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

    /// Brute force: the first sign change of the gap on a fine grid.
    fn scan(d: &Drive, g: f64, bottom0: f64, vz0: f64, t_end: f64, steps: usize) -> Option<f64> {
        let gap = |t: f64| bottom0 + t * (vz0 - 0.5 * g * t) - d.height(t);
        let dt = t_end / steps as f64;
        (1..=steps).map(|k| k as f64 * dt).find(|&t| gap(t) < 0.0)
    }

    #[test]
    fn first_root_matches_a_fine_scan_and_never_lies_inside_the_plate() {
        let mut state = 12345u64;
        let mut uniform = || {
            state = state.wrapping_add(0x9E3779B97F4A7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let d = Drive::from_gamma(0.5 + 8.0 * uniform(), 0.05 + 0.5 * uniform(), 1.0);
            let t0 = 0.0;
            let bottom0 = d.height(t0) + 1e-6 + 3.0 * uniform();
            let vz0 = 4.0 * (uniform() - 0.5);
            let t_end = 3.0 * d.period();
            let found = d.first_contact(1.0, t0, bottom0, vz0, 0.0, t_end);
            let fine = scan(&d, 1.0, bottom0, vz0, t_end, 400_000);
            match (found, fine) {
                (Some(t), Some(ts)) => {
                    let dt = t_end / 400_000.0;
                    assert!(
                        t <= ts + 1e-12 && t >= ts - dt - 1e-9,
                        "found {t}, scan {ts}"
                    );
                    let gap = bottom0 + t * (vz0 - 0.5 * t) - d.height(t);
                    assert!(gap >= -1e-12, "root inside the plate: gap {gap}");
                }
                (None, None) => {}
                other => panic!("solver and scan disagree: {other:?}"),
            }
        }
    }

    #[test]
    fn a_grain_above_the_reach_never_iterates_before_falling_to_it() {
        let d = Drive::from_gamma(3.0, 0.1, 1.0);
        // Falls from 10σ above the reach: nothing can happen in the first √20 time units.
        let fall = (20.0f64).sqrt();
        let t = d.first_contact(1.0, 0.0, d.max_height() + 10.0, 0.0, 0.0, 0.99 * fall);
        assert_eq!(t, None);
    }

    #[test]
    fn a_still_plate_is_met_at_the_free_fall_time() {
        let d = Drive::still();
        let t = d.first_contact(1.0, 0.0, 2.0, 0.0, 0.0, 10.0).unwrap();
        assert!((t - 2.0).abs() < 1e-9, "{t}");
    }
}
