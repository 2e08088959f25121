//! Walton's hard-sphere collision operator (seed §1.2.2, eqs. 1.1–1.11; DESIGN.md §2).
//!
//! Conventions. Bodies 1 and 2 touch; the unit normal n̂ = (r1 − r2)/|r1 − r2| points from 2
//! to 1. With v12 = v1 − v2 the normal relative velocity is vn = (v12·n̂) n̂ (approaching when
//! v12·n̂ < 0), and the relative surface velocity at the contact point (r1 − R1 n̂ on body 1,
//! r2 + R2 n̂ on body 2) is vs = v12 − vn + n̂ × (R1 ω1 + R2 ω2). The restitutions are defined
//! by v*n = −e vn and v*s = −β vs, a star marking post-collision values.
//!
//! The update is one impulse J on body 1 at the contact point and −J on body 2:
//! Δv1 = J/m1, Δv2 = −J/m2, Δω1 = I1⁻¹ (−R1 n̂) × J, Δω2 = I2⁻¹ (R2 n̂) × (−J), with
//! J = −m_n (1 + e) vn − m_t (1 + β) vs, 1/m_n = 1/m1 + 1/m2 and
//! 1/m_t = 1/m_n + R1²/I1 + R2²/I2. Every Δ here is post minus pre. This conserves linear
//! momentum and the angular momentum Σ (r × m v + I ω) exactly at contact (|r1 − r2| = R1 + R2)
//! for any masses, sizes and inertia factors, and changes the kinetic energy by
//! ΔE = (m_n/2)(e² − 1)|vn|² + (m_t/2)(β² − 1)|vs|² ≤ 0.
//!
//! The seed prints eqs. 1.4–1.7 with Δv = pre − post and eqs. 1.8–1.9 with Δω = post − pre;
//! the tests check this operator against those equations with that reading.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{check_non_negative, check_positive, check_range, Result};

/// How the normal restitution depends on the normal impact speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[serde(deny_unknown_fields)]
pub enum RestitutionLaw {
    /// e = e0 at every speed.
    Constant,
    /// e(vn) = max[e0, 1 - (1 - e0) (|vn| / crossover_velocity)^(3/4)] (seed eq. 1.10).
    VelocityDependent { crossover_velocity: f64 },
}

/// Material parameters of one kind of contact (grain–grain or grain–wall).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// e0: normal restitution at high impact speed, in [0, 1].
    pub restitution: f64,
    pub law: RestitutionLaw,
    /// mu: Coulomb friction coefficient, >= 0. Zero means smooth.
    pub friction: f64,
    /// beta0: largest tangential restitution, in [-1, 1].
    pub beta0: f64,
}

impl Material {
    /// Smooth, perfectly elastic contact: e = 1, mu = 0, beta0 = -1.
    pub fn smooth_elastic() -> Material {
        Material {
            restitution: 1.0,
            law: RestitutionLaw::Constant,
            friction: 0.0,
            beta0: -1.0,
        }
    }

    /// The seed's values (e0, mu, beta0) = (0.7, 0.5, 0.35), velocity-dependent e with a
    /// crossover speed of 1 (sqrt(g sigma) in the seed's units).
    pub fn seed_default() -> Material {
        Material {
            restitution: 0.7,
            law: RestitutionLaw::VelocityDependent {
                crossover_velocity: 1.0,
            },
            friction: 0.5,
            beta0: 0.35,
        }
    }

    /// Checks every parameter; errors name the field as `{prefix}.restitution` etc.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_range(&format!("{prefix}.restitution"), self.restitution, 0.0, 1.0)?;
        check_non_negative(&format!("{prefix}.friction"), self.friction)?;
        check_range(&format!("{prefix}.beta0"), self.beta0, -1.0, 1.0)?;
        if let RestitutionLaw::VelocityDependent { crossover_velocity } = self.law {
            check_positive(
                &format!("{prefix}.law.crossover_velocity"),
                crossover_velocity,
            )?;
        }
        Ok(())
    }

    /// Normal restitution e at normal impact speed |vn| (the sign of `normal_speed` is ignored).
    #[inline]
    pub fn normal_restitution(&self, normal_speed: f64) -> f64 {
        match self.law {
            RestitutionLaw::Constant => self.restitution,
            RestitutionLaw::VelocityDependent { crossover_velocity } => {
                let x = normal_speed.abs() / crossover_velocity;
                let root = x.sqrt();
                // x^(3/4) = x^(1/2) x^(1/4).
                let x34 = root * root.sqrt();
                self.restitution.max(1.0 - (1.0 - self.restitution) * x34)
            }
        }
    }

    /// True when the contact never exerts a tangential impulse.
    pub fn is_smooth(&self) -> bool {
        self.friction == 0.0 || self.beta0 == -1.0
    }
}

/// One side of a contact. A wall is a body with `inv_mass = 0`, `inv_inertia = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactBody {
    pub velocity: DVec3,
    pub angular_velocity: DVec3,
    pub inv_mass: f64,
    /// Distance from the body's centre to the contact point (sigma/2 for a grain, 0 for a wall).
    pub radius: f64,
    /// 1/I, with I = K m sigma^2 / 4 for a grain; 0 for a wall.
    pub inv_inertia: f64,
}

impl ContactBody {
    /// A plane wall (infinite mass, no rotation) moving with `velocity`.
    pub fn wall(velocity: DVec3) -> ContactBody {
        ContactBody {
            velocity,
            angular_velocity: DVec3::ZERO,
            inv_mass: 0.0,
            radius: 0.0,
            inv_inertia: 0.0,
        }
    }
}

/// Velocity changes of both bodies, and the restitutions the collision used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Impulse acting on body 1 at the contact point (body 2 receives -impulse).
    pub impulse: DVec3,
    pub dv1: DVec3,
    pub dw1: DVec3,
    pub dv2: DVec3,
    pub dw2: DVec3,
    pub restitution: f64,
    pub beta: f64,
}

/// Surface speeds below `SLIP_FLOOR |vn|` are round-off (e.g. of a head-on collision) and count
/// as vs = 0. The tangential impulse this drops is at most m_t (1 + β0) SLIP_FLOOR |vn|.
const SLIP_FLOOR: f64 = 1e-12;

/// Resolves one collision; every change in the [`Outcome`] is post minus pre.
///
/// `normal` is the unit vector n̂ from body 2 to body 1. `elastic` forces e = 1 and β = −1
/// (no tangential impulse, energy conserved), for a collision closely following a previous one.
/// `ROUGH = false` is for smooth scenes: spins are ignored, β = −1 and `dw1 = dw2 = 0`.
/// β = −1 also when μ = 0 or vs = 0 (seed: such collisions are frictionless).
///
/// The formulas are applied whatever the sign of v12·n̂: for a separating pair the normal
/// impulse pushes the bodies towards each other. Callers pass approaching pairs only.
#[inline]
pub fn collide<const ROUGH: bool>(
    normal: DVec3,
    b1: &ContactBody,
    b2: &ContactBody,
    material: &Material,
    elastic: bool,
) -> Outcome {
    let v12 = b1.velocity - b2.velocity;
    let vn = v12.dot(normal);
    let inv_mn = b1.inv_mass + b2.inv_mass;
    let e = if elastic {
        1.0
    } else {
        material.normal_restitution(vn)
    };
    let mut impulse = normal * (-(1.0 + e) * vn / inv_mn);
    let mut beta = -1.0;
    let mut dw1 = DVec3::ZERO;
    let mut dw2 = DVec3::ZERO;

    if ROUGH && !elastic && material.friction != 0.0 {
        let vs = v12 - normal * vn
            + normal.cross(b1.radius * b1.angular_velocity + b2.radius * b2.angular_velocity);
        let vs2 = vs.length_squared();
        if vs2 > (SLIP_FLOOR * vn) * (SLIP_FLOOR * vn) {
            let inv_mt = inv_mn
                + b1.radius * b1.radius * b1.inv_inertia
                + b2.radius * b2.radius * b2.inv_inertia;
            // Seed eq. 1.11 with m_n/m_t in place of 1 + 1/K (equal for equal K). The floor
            // above keeps |vn|/|vs| finite.
            let slide = material.friction * (1.0 + e) * (inv_mt / inv_mn) * vn.abs() / vs2.sqrt();
            beta = material.beta0.min(-1.0 + slide);
            let jt = vs * (-(1.0 + beta) / inv_mt);
            impulse += jt;
            // The normal part of J exerts no torque (n̂ × n̂ = 0).
            let n_x_jt = normal.cross(jt);
            dw1 = n_x_jt * (-b1.radius * b1.inv_inertia);
            dw2 = n_x_jt * (-b2.radius * b2.inv_inertia);
        }
    }

    Outcome {
        impulse,
        dv1: impulse * b1.inv_mass,
        dw1,
        dv2: impulse * -b2.inv_mass,
        dw2,
        restitution: e,
        beta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// splitmix64, mapped to [0, 1).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
        fn unit(&mut self) -> DVec3 {
            loop {
                let v = DVec3::from_array([(); 3].map(|_| self.uniform(-1.0, 1.0)));
                let l2 = v.length_squared();
                if l2 > 1e-4 && l2 <= 1.0 {
                    return v / l2.sqrt();
                }
            }
        }
        fn ball(&mut self, radius: f64) -> DVec3 {
            self.unit() * self.uniform(0.0, radius)
        }
        fn material(&mut self) -> Material {
            let law = if self.next() < 0.5 {
                RestitutionLaw::Constant
            } else {
                RestitutionLaw::VelocityDependent {
                    crossover_velocity: self.uniform(0.1, 3.0),
                }
            };
            Material {
                restitution: self.next(),
                law,
                friction: self.uniform(0.0, 1.5),
                beta0: self.uniform(-1.0, 1.0),
            }
        }
    }

    #[derive(Clone, Copy)]
    struct Grain {
        m: f64,
        i: f64,
        r: f64,
        pos: DVec3,
        v: DVec3,
        w: DVec3,
    }

    impl Grain {
        fn new(m: f64, diameter: f64, k: f64, v: DVec3, w: DVec3) -> Grain {
            let (r, pos) = (diameter / 2.0, DVec3::ZERO);
            let i = k * m * r * r;
            Grain { m, i, r, pos, v, w }
        }
        fn random(rng: &mut Rng, k: f64) -> Grain {
            let (m, d) = (rng.uniform(0.1, 10.0), rng.uniform(0.2, 5.0));
            Grain::new(m, d, k, rng.ball(3.0), rng.ball(3.0))
        }
        fn body(&self) -> ContactBody {
            ContactBody {
                velocity: self.v,
                angular_velocity: self.w,
                inv_mass: 1.0 / self.m,
                radius: self.r,
                inv_inertia: 1.0 / self.i,
            }
        }
        fn after(&self, dv: DVec3, dw: DVec3) -> Grain {
            Grain {
                v: self.v + dv,
                w: self.w + dw,
                ..*self
            }
        }
        fn energy(&self) -> f64 {
            0.5 * (self.m * self.v.length_squared() + self.i * self.w.length_squared())
        }
        fn spin_momentum(&self) -> DVec3 {
            self.pos.cross(self.m * self.v) + self.i * self.w
        }
    }

    fn surface_velocity(n: DVec3, g1: &Grain, g2: &Grain) -> DVec3 {
        let v12 = g1.v - g2.v;
        v12 - v12.dot(n) * n + n.cross(g1.r * g1.w + g2.r * g2.w)
    }

    /// Places the pair in contact along n̂ (from 2 to 1) about 10 away from the origin.
    fn random_pair(rng: &mut Rng, k1: f64, k2: f64) -> (DVec3, Grain, Grain) {
        let n = rng.unit();
        let (mut g1, mut g2) = (Grain::random(rng, k1), Grain::random(rng, k2));
        g1.pos = rng.unit() * rng.uniform(8.0, 12.0);
        g2.pos = g1.pos - (g1.r + g2.r) * n;
        (n, g1, g2)
    }

    fn rough(n: DVec3, g1: &Grain, g2: &Grain, mat: &Material) -> (Outcome, Grain, Grain) {
        let out = collide::<true>(n, &g1.body(), &g2.body(), mat, false);
        (out, g1.after(out.dv1, out.dw1), g2.after(out.dv2, out.dw2))
    }

    #[test]
    fn random_pairs_conserve_momenta_obey_definitions_and_dissipate() {
        let mut rng = Rng(1);
        let mut done = 0;
        while done < 20_000 {
            let (k1, k2) = (rng.uniform(0.1, 0.67), rng.uniform(0.1, 0.67));
            let (n, g1, g2) = random_pair(&mut rng, k1, k2);
            if (g1.v - g2.v).dot(n) >= 0.0 {
                continue;
            }
            done += 1;
            let mat = rng.material();
            let (out, h1, h2) = rough(n, &g1, &g2, &mat);

            let p_scale =
                g1.m * (g1.v.length() + h1.v.length()) + g2.m * (g2.v.length() + h2.v.length());
            let dp = (h1.m * h1.v + h2.m * h2.v) - (g1.m * g1.v + g2.m * g2.v);
            assert!(dp.length() <= 1e-12 * p_scale, "momentum {dp}");

            let l_scale: f64 = [g1, g2, h1, h2]
                .iter()
                .map(|g| g.pos.length() * g.m * g.v.length() + g.i * g.w.length())
                .sum();
            let dl = (h1.spin_momentum() + h2.spin_momentum())
                - (g1.spin_momentum() + g2.spin_momentum());
            assert!(dl.length() <= 1e-12 * l_scale, "angular momentum {dl}");

            let (v12, w12) = (g1.v - g2.v, h1.v - h2.v);
            let vn_scale = v12.length() + w12.length();
            assert!((w12.dot(n) + out.restitution * v12.dot(n)).abs() <= 1e-12 * vn_scale);
            let (vs, ws) = (surface_velocity(n, &g1, &g2), surface_velocity(n, &h1, &h2));
            let vs_scale = vn_scale
                + g1.r * (g1.w.length() + h1.w.length())
                + g2.r * (g2.w.length() + h2.w.length());
            assert!(
                (ws + out.beta * vs).length() <= 1e-12 * vs_scale,
                "surface {ws} {vs}"
            );
            assert!((-1.0..=mat.beta0.max(-1.0)).contains(&out.beta));

            let (e0, e1) = (g1.energy() + g2.energy(), h1.energy() + h2.energy());
            assert!(e1 <= e0 * (1.0 + 1e-12), "energy {e0} -> {e1}");
        }
    }

    #[test]
    fn angle_sweep_never_gains_energy() {
        let mat = Material::seed_default();
        let n = DVec3::X;
        let mut rng = Rng(2);
        for spin in [false, true] {
            for speed in [0.05, 0.5, 1.0, 3.0] {
                for step in 0..=2000 {
                    let theta = std::f64::consts::FRAC_PI_2 * step as f64 / 2000.0;
                    let v12 = -speed * DVec3::new(theta.cos(), theta.sin(), 0.0);
                    let w = |rng: &mut Rng| if spin { rng.ball(3.0) } else { DVec3::ZERO };
                    let g1 = Grain::new(1.0, 1.0, 0.4, 0.5 * v12, w(&mut rng));
                    let g2 = Grain::new(1.0, 1.0, 0.4, -0.5 * v12, w(&mut rng));
                    let (out, h1, h2) = rough(n, &g1, &g2, &mat);
                    let (e0, e1) = (g1.energy() + g2.energy(), h1.energy() + h2.energy());
                    assert!(e1 <= e0 * (1.0 + 1e-12), "theta {theta}: {e0} -> {e1}");
                    assert!((-1.0..=mat.beta0).contains(&out.beta), "beta {}", out.beta);
                }
            }
        }
    }

    /// The seed's eqs. 1.4–1.9 and 1.11 for K1 = K2 = K, on magnitudes and on signs.
    /// Magnitudes: eqs. 1.8–1.9 are dimensionally consistent only when their I_i is read as the
    /// moment of inertia per unit mass, I_i/m_i; with that reading all six agree with ours.
    /// Signs: eqs. 1.4–1.7 give pre − post for Δv, eq. 1.8 gives post − pre for Δω1, and
    /// eq. 1.9 as printed has the opposite sign of post − pre for Δω2. Both spins change
    /// along −n̂ × J; that sign is fixed by eq. 1.3 and β ≡ −v*s/vs, which the random-pair
    /// test checks together with conservation of angular momentum.
    #[test]
    fn equal_k_matches_seed_equations() {
        let mut rng = Rng(3);
        for _ in 0..10_000 {
            let k = rng.uniform(0.1, 0.67);
            let (n, g1, g2) = random_pair(&mut rng, k, k);
            let mat = rng.material();
            let (out, _, _) = rough(n, &g1, &g2, &mat);
            let (e, beta) = (out.restitution, out.beta);
            let v12 = g1.v - g2.v;
            let vn = v12.dot(n) * n;
            let vs = surface_velocity(n, &g1, &g2);
            if mat.friction > 0.0 && vs != DVec3::ZERO {
                let b = mat.beta0.min(
                    -1.0 + mat.friction * (1.0 + e) * (1.0 + 1.0 / k) * vn.length() / vs.length(),
                );
                assert!(
                    (beta - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "eq. 1.11: {beta} {b}"
                );
            }
            let m12 = g1.m * g2.m / (g1.m + g2.m);
            let tang = k * (1.0 + beta) / (k + 1.0);
            let (s1, s2) = (2.0 * g1.r, 2.0 * g2.r);
            let seed = [
                (m12 / g1.m) * (1.0 + e) * vn,
                -(m12 / g2.m) * (1.0 + e) * vn,
                (m12 / g1.m) * tang * vs,
                -(m12 / g2.m) * tang * vs,
                s1 / (2.0 * g1.i / g1.m) * (m12 / g1.m) * tang * n.cross(vs),
                -s2 / (2.0 * g2.i / g2.m) * (m12 / g2.m) * tang * n.cross(vs),
            ];
            let normal_part = |d: DVec3| d.dot(n) * n;
            let ours = [
                normal_part(out.dv1),
                normal_part(out.dv2),
                out.dv1 - normal_part(out.dv1),
                out.dv2 - normal_part(out.dv2),
                out.dw1,
                out.dw2,
            ];
            let seed_sign = [-1.0, -1.0, -1.0, -1.0, 1.0, -1.0];
            for (j, (a, b)) in ours.iter().zip(seed.iter()).enumerate() {
                let scale = [vn.length(), vs.length(), vs.length() / g1.r.min(g2.r)][j / 2];
                assert!(
                    (a.length() - b.length()).abs() <= 1e-12 * scale,
                    "eq. {}: {a} {b}",
                    1.4 + 0.1 * j as f64
                );
                assert!(
                    (seed_sign[j] * *a - *b).length() <= 1e-12 * scale,
                    "sign of eq. {}: {a} {b}",
                    1.4 + 0.1 * j as f64
                );
            }
        }
    }

    #[test]
    fn walls() {
        let mut rng = Rng(4);
        for _ in 0..1000 {
            let g = Grain::random(&mut rng, 0.4);
            let n = rng.unit();
            let wall = ContactBody::wall(rng.ball(2.0));
            let mat = rng.material();
            let out = collide::<true>(n, &g.body(), &wall, &mat, false);
            let (before, after) = (
                (g.v - wall.velocity).dot(n),
                (g.v + out.dv1 - wall.velocity).dot(n),
            );
            let scale = g.v.length() + wall.velocity.length();
            assert!((after + out.restitution * before).abs() <= 1e-12 * scale);
            assert_eq!((out.dv2, out.dw2), (DVec3::ZERO, DVec3::ZERO));
        }
        // Stationary, smooth, elastic: an exact mirror reflection that leaves the spin alone.
        let g = Grain::new(
            0.5,
            1.0,
            0.4,
            DVec3::new(0.3, -1.7, -2.1),
            DVec3::new(1.0, 2.0, 3.0),
        );
        let out = collide::<true>(
            DVec3::Z,
            &g.body(),
            &ContactBody::wall(DVec3::ZERO),
            &Material::smooth_elastic(),
            false,
        );
        assert_eq!(g.v + out.dv1, DVec3::new(0.3, -1.7, 2.1));
        assert_eq!(out.dw1, DVec3::ZERO);
    }

    #[test]
    fn frictionless_cases_and_elastic_override() {
        let mut rng = Rng(5);
        for _ in 0..1000 {
            let (n, g1, g2) = random_pair(&mut rng, 0.4, 0.3);
            let mut mat = rng.material();
            mat.friction = 0.0;
            let out = collide::<true>(n, &g1.body(), &g2.body(), &mat, false);
            assert_eq!(
                (out.beta, out.dw1, out.dw2),
                (-1.0, DVec3::ZERO, DVec3::ZERO)
            );

            // Head-on without spin: vs = 0 exactly.
            let (mut h1, mut h2) = (g1, g2);
            (h1.v, h1.w, h2.v, h2.w) = (-n, DVec3::ZERO, n, DVec3::ZERO);
            mat.friction = 1.0;
            let out = collide::<true>(n, &h1.body(), &h2.body(), &mat, false);
            assert_eq!(
                (out.beta, out.dw1, out.dw2),
                (-1.0, DVec3::ZERO, DVec3::ZERO)
            );

            let out = collide::<true>(n, &g1.body(), &g2.body(), &mat, true);
            assert_eq!((out.restitution, out.beta), (1.0, -1.0));
            let (k1, k2) = (g1.after(out.dv1, out.dw1), g2.after(out.dv2, out.dw2));
            let (e0, e1) = (g1.energy() + g2.energy(), k1.energy() + k2.energy());
            assert!((e1 - e0).abs() <= 1e-12 * e0, "elastic {e0} -> {e1}");
        }
    }

    #[test]
    fn smooth_mode_matches_rough_without_friction_or_spin() {
        let mut rng = Rng(6);
        for _ in 0..1000 {
            let (n, g1, g2) = random_pair(&mut rng, 0.4, 0.5);
            let mut mat = rng.material();
            let smooth = collide::<false>(n, &g1.body(), &g2.body(), &mat, false);
            assert_eq!(
                (smooth.beta, smooth.dw1, smooth.dw2),
                (-1.0, DVec3::ZERO, DVec3::ZERO)
            );
            mat.friction = 0.0;
            let (mut s1, mut s2) = (g1, g2);
            (s1.w, s2.w) = (DVec3::ZERO, DVec3::ZERO);
            assert_eq!(
                collide::<true>(n, &s1.body(), &s2.body(), &mat, false),
                smooth
            );
        }
    }

    #[test]
    fn restitution_law_constructors_and_validation() {
        let seed = Material::seed_default();
        assert!(seed.validate("grain_grain").is_ok() && !seed.is_smooth());
        assert!(Material::smooth_elastic().validate("grain_wall").is_ok());
        assert!(Material::smooth_elastic().is_smooth());
        assert_eq!(seed.normal_restitution(0.0), 1.0);
        assert!((seed.normal_restitution(1.0) - 0.7).abs() < 1e-15);
        assert!((seed.normal_restitution(-0.5) - (1.0 - 0.3 * 0.5f64.powf(0.75))).abs() < 1e-15);
        assert_eq!(seed.normal_restitution(5.0), 0.7);
        let constant = Material {
            law: RestitutionLaw::Constant,
            ..seed
        };
        assert_eq!(constant.normal_restitution(0.0), 0.7);

        let bad = |m: Material, field: &str, value: &str| {
            let msg = m.validate("grain_grain").unwrap_err().to_string();
            assert!(
                msg.contains(&format!("grain_grain.{field}")) && msg.contains(value),
                "{msg}"
            );
        };
        bad(
            Material {
                restitution: 1.5,
                ..seed
            },
            "restitution",
            "1.5",
        );
        bad(
            Material {
                friction: f64::NAN,
                ..seed
            },
            "friction",
            "NaN",
        );
        bad(
            Material {
                friction: -0.1,
                ..seed
            },
            "friction",
            "-0.1",
        );
        bad(Material { beta0: 1.2, ..seed }, "beta0", "1.2");
        let law = RestitutionLaw::VelocityDependent {
            crossover_velocity: 0.0,
        };
        bad(Material { law, ..seed }, "law.crossover_velocity", "0");
    }
}
