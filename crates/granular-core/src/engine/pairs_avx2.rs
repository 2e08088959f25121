//! The pair test of [`Partners::pair_test`] run on four neighbours at once with AVX2: over a
//! grain's neighbour list, or over the grains of its 27 cells gathered first. It is most of
//! the work of an event.
//!
//! Every lane does the scalar test's operations in the scalar test's order (no fused
//! multiply-add; the square root and division are IEEE's), so each lane's contact time is bit
//! for bit the scalar one. Lanes are then taken in list order against the best event so far, as
//! the scalar loop takes them. Only the square-root-saving cut (a pair that cannot beat the best
//! event so far) uses the best event of when the four started: a weaker cut, which lets more
//! pairs reach the square root but never lets one through that could not win, so the event
//! chosen is the scalar loop's.

use std::arch::x86_64::*;
use std::mem::offset_of;

use glam::DVec3;

use super::{Event, Flight, Kind, Partners, Radii};
use crate::neighbours::{load_point, split, transpose_points, OWN_IMAGE, PLACE_BITS};

/// Whether this processor runs the four-wide test (checked once and remembered by std).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

/// A flight record is eight words, two halves of four: (position, t) and (velocity, event
/// time), each loaded whole; records are 64-byte aligned, so each half is 32-byte aligned.
const WORDS: usize = std::mem::size_of::<Flight>() / 8;
const _: () = assert!(WORDS == 8 && std::mem::align_of::<Flight>() >= 32);
const _: () = assert!(offset_of!(Flight, position) == 0 && offset_of!(Flight, t) == 24);
const _: () = assert!(offset_of!(Flight, velocity) == 32 && offset_of!(Flight, event_time) == 56);
const _: () = assert!(std::mem::size_of::<DVec3>() == 24);

/// The pair test of a grain (at p with velocity v and radius r, now) against every entry (a
/// grain and the image it is seen at, as on a neighbour list), four at a time, keeping the
/// earliest contact in `best`. Without `SHIFTED` every entry is seen at its own position and
/// `shift` is not read.
///
/// # Safety
/// The processor must support AVX2 ([`available`]), and every entry must name a grain of
/// `partners` with an image code below 32.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn pair_tests<const GRAVITY: bool, const SHIFTED: bool>(
    partners: &Partners<'_, GRAVITY>,
    shift: &[DVec3; 32],
    entries: &[u32],
    p: DVec3,
    v: DVec3,
    r: f64,
    best: &mut Event,
) {
    // Compiled apart: the radii by species, where the loop holds them, cost a scene of one
    // size 2% more instructions an event.
    match partners.radii {
        Radii::One(_) => tests::<GRAVITY, SHIFTED, true>(partners, shift, entries, p, v, r, best),
        Radii::BySpecies { .. } => {
            tests::<GRAVITY, SHIFTED, false>(partners, shift, entries, p, v, r, best)
        }
    }
}

/// [`pair_tests`] for radii that are all one (`ONE_SIZE`) or by species.
#[target_feature(enable = "avx2")]
unsafe fn tests<const GRAVITY: bool, const SHIFTED: bool, const ONE_SIZE: bool>(
    partners: &Partners<'_, GRAVITY>,
    shift: &[DVec3; 32],
    entries: &[u32],
    p: DVec3,
    v: DVec3,
    r: f64,
    best: &mut Event,
) {
    let now = partners.now;
    let flight = partners.flight.as_ptr() as *const f64;
    let shifts = shift.as_ptr() as *const f64;
    // Macros rather than closures, so that everything is compiled with AVX2.
    macro_rules! splat {
        ($x:expr) => {
            _mm256_set1_pd($x)
        };
    }
    macro_rules! dot {
        ($ax:expr, $ay:expr, $az:expr, $bx:expr, $by:expr, $bz:expr) => {
            _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd($ax, $bx), _mm256_mul_pd($ay, $by)),
                _mm256_mul_pd($az, $bz),
            )
        };
    }
    let (px, py, pz) = (splat!(p.x), splat!(p.y), splat!(p.z));
    let (vx, vy, vz) = (splat!(v.x), splat!(v.y), splat!(v.z));
    let (now4, r4) = (splat!(now), splat!(r));
    let (zero, minus_two, slack) = (splat!(0.0), splat!(-2.0), splat!(1.0 + 1e-12));
    let sign = splat!(-0.0);
    let (g, half_g) = (splat!(partners.gravity), splat!(0.5 * partners.gravity));
    let lane = _mm256_set_epi64x(3, 2, 1, 0);
    let radii = partners.radii;
    // Where every grain has one radius, every contact is at one distance.
    let one_contact = match radii {
        Radii::One(rj) => splat!(r + rj),
        Radii::BySpecies { .. } => zero,
    };
    for group in entries.chunks(4) {
        // A last group of fewer than four repeats its last entry in the lanes left over, which
        // take no part: a scalar test there would branch on data, mispredicted about once a
        // test.
        let live = group.len();
        let mut j = [0usize; 4];
        let mut code = [0usize; 4];
        for k in 0..4 {
            (j[k], code[k]) = split(group[k.min(live - 1)]);
        }
        // The four flight records, each two halves of four words, transposed into one
        // vector per field.
        macro_rules! transposed {
            ($half:expr) => {{
                let row = |k: usize| _mm256_load_pd(flight.add(j[k] * WORDS + $half));
                let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
                let (t0, t1) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
                let (t2, t3) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
                (
                    _mm256_permute2f128_pd::<0x20>(t0, t2),
                    _mm256_permute2f128_pd::<0x20>(t1, t3),
                    _mm256_permute2f128_pd::<0x31>(t0, t2),
                    _mm256_permute2f128_pd::<0x31>(t1, t3),
                )
            }};
        }
        let (x0, y0, z0, t) = transposed!(0);
        let (wx, wy, mut wz, due) = transposed!(4);
        // The partners now: position + velocity·(now − t), and under gravity its fall.
        let age = _mm256_sub_pd(now4, t);
        let qx = _mm256_add_pd(x0, _mm256_mul_pd(wx, age));
        let qy = _mm256_add_pd(y0, _mm256_mul_pd(wy, age));
        let mut qz = _mm256_add_pd(z0, _mm256_mul_pd(wz, age));
        if GRAVITY {
            let fall = _mm256_mul_pd(_mm256_mul_pd(half_g, age), age);
            qz = _mm256_sub_pd(qz, fall);
            wz = _mm256_sub_pd(wz, _mm256_mul_pd(g, age));
        }
        let (drx, dry, drz) = if SHIFTED {
            // The entries' image shifts, one vector per axis.
            let [sx, sy, sz] = transpose_points(code.map(|c| load_point(shifts.add(3 * c))));
            (
                _mm256_sub_pd(px, _mm256_add_pd(qx, sx)),
                _mm256_sub_pd(py, _mm256_add_pd(qy, sy)),
                _mm256_sub_pd(pz, _mm256_add_pd(qz, sz)),
            )
        } else {
            (
                _mm256_sub_pd(px, qx),
                _mm256_sub_pd(py, qy),
                _mm256_sub_pd(pz, qz),
            )
        };
        let (dvx, dvy, dvz) = (
            _mm256_sub_pd(vx, wx),
            _mm256_sub_pd(vy, wy),
            _mm256_sub_pd(vz, wz),
        );
        let b = dot!(drx, dry, drz, dvx, dvy, dvz);
        let taken = _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(live as i64), lane));
        let approaching = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(b, zero), taken);
        if _mm256_movemask_pd(approaching) == 0 {
            continue;
        }
        let contact = if ONE_SIZE {
            one_contact
        } else {
            let radius = _mm256_set_pd(
                radii.of(j[3]),
                radii.of(j[2]),
                radii.of(j[1]),
                radii.of(j[0]),
            );
            _mm256_add_pd(r4, radius)
        };
        let c = _mm256_sub_pd(
            dot!(drx, dry, drz, drx, dry, drz),
            _mm256_mul_pd(contact, contact),
        );
        let bound = _mm256_mul_pd(
            _mm256_mul_pd(_mm256_mul_pd(minus_two, b), splat!(best.time - now)),
            slack,
        );
        let may_win = _mm256_cmp_pd::<_CMP_NGT_UQ>(c, bound);
        let touching = _mm256_cmp_pd::<_CMP_LE_OQ>(c, zero);
        let a = dot!(dvx, dvy, dvz, dvx, dvy, dvz);
        let disc = _mm256_sub_pd(_mm256_mul_pd(b, b), _mm256_mul_pd(a, c));
        let real = _mm256_cmp_pd::<_CMP_NLT_UQ>(disc, zero);
        let found = _mm256_and_pd(
            _mm256_and_pd(approaching, may_win),
            _mm256_or_pd(touching, real),
        );
        let mut mask = _mm256_movemask_pd(found);
        // The square root and the division are the slow steps of a test: a group none of
        // whose lanes can win is left before them.
        if mask == 0 {
            continue;
        }
        let ahead = _mm256_div_pd(
            c,
            _mm256_add_pd(_mm256_xor_pd(b, sign), _mm256_sqrt_pd(disc)),
        );
        let dt = _mm256_blendv_pd(ahead, zero, touching);
        let contact_time = _mm256_add_pd(now4, dt);
        // A contact after the partner's own next event is not one.
        let before_due = _mm256_cmp_pd::<_CMP_LT_OQ>(contact_time, due);
        mask &= _mm256_movemask_pd(before_due);
        if mask == 0 {
            continue;
        }
        // The scalar loop keeps the first lane, in list order, of the earliest time below the
        // best so far: the earliest of the lanes, then the first lane holding it.
        let kept = _mm256_and_pd(found, before_due);
        let held = _mm256_blendv_pd(splat!(f64::INFINITY), contact_time, kept);
        let pairs = _mm256_min_pd(held, _mm256_permute2f128_pd::<1>(held, held));
        let earliest = _mm256_cvtsd_f64(_mm256_min_pd(pairs, _mm256_permute_pd::<0b0101>(pairs)));
        if earliest < best.time {
            let at = _mm256_cmp_pd::<_CMP_EQ_OQ>(held, splat!(earliest));
            let k = (_mm256_movemask_pd(at) & mask).trailing_zeros() as usize;
            let mut t = [0.0f64; 4];
            _mm256_storeu_pd(t.as_mut_ptr(), contact_time);
            *best = Event {
                time: t[k],
                kind: Kind::pair_found(j[k] as u32),
            };
        }
    }
}

/// Whether every entry sees its neighbour at its own position (no periodic image), read
/// eight entries at a time: such a row needs no image shifts, and most rows are such.
///
/// # Safety
/// The processor must support AVX2 ([`available`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn all_own_images(entries: &[u32]) -> bool {
    let own = _mm256_set1_epi32(OWN_IMAGE as i32);
    let lane = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    let mut other = _mm256_setzero_si256();
    for start in (0..entries.len()).step_by(8) {
        let left = (entries.len() - start) as i32;
        let taken = _mm256_cmpgt_epi32(_mm256_set1_epi32(left), lane);
        // SAFETY: only the taken lanes, all within `entries`, are read.
        let e = _mm256_maskload_epi32(entries.as_ptr().add(start) as *const i32, taken);
        let code = _mm256_srli_epi32::<{ PLACE_BITS as i32 }>(e);
        let differs = _mm256_andnot_si256(_mm256_cmpeq_epi32(code, own), taken);
        other = _mm256_or_si256(other, differs);
    }
    _mm256_testz_si256(other, other) == 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::NO_EVENT;
    use crate::neighbours::{entry, image_shifts};
    use crate::rng::Rng;

    /// The event the scalar loop picks from `entries`, the event the four-wide tests pick, and
    /// where the processor runs them the event the eight-wide tests pick, at time 0 among
    /// grains of these flights and radii.
    fn both_ways<const GRAVITY: bool>(
        (flight, radii): (&[Flight], Radii<'_>),
        gravity: f64,
        shift: &[DVec3; 32],
        entries: &[u32],
        shifted: bool,
        (p, v, r): (DVec3, DVec3, f64),
        start: Event,
    ) -> (Event, Event, Option<Event>) {
        let partners = &Partners::<GRAVITY> {
            flight,
            radii,
            now: 0.0,
            gravity,
        };
        let mut scalar = start;
        for &e in entries {
            let (j, code) = split(e);
            let image = if shifted {
                super::super::Image::Shifted(shift[code])
            } else {
                super::super::Image::Own
            };
            partners.pair_test(p, v, r, j, image, &mut scalar);
        }
        let mut wide = start;
        let tests = if shifted {
            pair_tests::<GRAVITY, true>
        } else {
            pair_tests::<GRAVITY, false>
        };
        // SAFETY: the caller has checked AVX2; entries name grains of `partners`, codes < 27.
        unsafe { tests(partners, shift, entries, p, v, r, &mut wide) };
        let eight = super::super::pairs_avx512::available().then(|| {
            let mut eight = start;
            let tests = if shifted {
                super::super::pairs_avx512::pair_tests::<GRAVITY, true>
            } else {
                super::super::pairs_avx512::pair_tests::<GRAVITY, false>
            };
            // SAFETY: the processor has AVX-512F; entries as above.
            unsafe { tests(partners, shift, entries, p, v, r, &mut eight) };
            eight
        });
        (scalar, wide, eight)
    }

    /// Rows of every length up to three loads' worth, own images with now and then another
    /// one anywhere in the row (the last entry included): the eight-wide check answers as
    /// looking at each entry does.
    #[test]
    fn a_row_is_all_own_images_exactly_when_each_entry_is() {
        if !available() {
            return;
        }
        let mut rng = Rng::new(5);
        let (mut own, mut other) = (0, 0);
        for trial in 0..20_000 {
            let len = trial % 25;
            let row: Vec<u32> = (0..len)
                .map(|k| {
                    let code = if rng.uniform() < 0.04 {
                        (rng.uniform() * 27.0) as usize % 27
                    } else {
                        OWN_IMAGE
                    };
                    entry(k * 1000 + trial, code)
                })
                .collect();
            let expected = row.iter().all(|&e| split(e).1 == OWN_IMAGE);
            // SAFETY: the processor has AVX2.
            assert_eq!(unsafe { all_own_images(&row) }, expected, "{row:?}");
            own += expected as usize;
            other += !expected as usize;
        }
        assert!(own > 5000 && other > 5000, "{own} all own, {other} not");
    }

    /// Partners that would meet the grain at the same instant, bit for bit: the scalar loop
    /// keeps the first listed, and so must the wide tests, whichever lanes and groups the
    /// tied partners fall in.
    #[test]
    fn a_tie_goes_to_the_first_partner_listed() {
        if !available() {
            return;
        }
        let shift = image_shifts(DVec3::new(9.0, 9.0, 9.0));
        // Grain 0 at rest; partners on the x axis coming at it, every fourth at 2 (tied), the
        // others farther off.
        let n = 20;
        let tied = |j: usize| j % 4 == 1;
        let flight: Vec<Flight> = (0..=n)
            .map(|j| Flight {
                position: DVec3::new(
                    [2.5, 2.0][tied(j) as usize] * (j > 0) as u8 as f64,
                    0.0,
                    0.0,
                ),
                t: 0.0,
                velocity: DVec3::new(-((j > 0) as u8 as f64), 0.0, 0.0),
                event_time: f64::INFINITY,
            })
            .collect();
        let far: Vec<usize> = (1..=n).filter(|&j| !tied(j)).collect();
        for (first, at) in [(5, 0), (9, 3), (13, 5), (1, 7), (17, 8), (5, 11), (9, 15)] {
            // The tied partner `first` listed after `at` partners that meet later, the other
            // tied ones right after it (in its group and the next), then the rest.
            let mut order = far[..at].to_vec();
            order.push(first);
            order.extend((1..=n).filter(|&j| tied(j) && j != first));
            order.extend(&far[at..]);
            let entries: Vec<u32> = order.iter().map(|&j| entry(j, OWN_IMAGE)).collect();
            let grains = (&flight[..], Radii::One(0.5));
            let grain = (DVec3::ZERO, DVec3::ZERO, 0.5);
            let (scalar, wide, eight) =
                both_ways::<false>(grains, 0.0, &shift, &entries, false, grain, NO_EVENT);
            let partner = |e: Event| match e.kind {
                Kind::Pair { partner, .. } => partner as usize,
                _ => usize::MAX,
            };
            assert_eq!(partner(scalar), first, "{order:?}");
            assert_eq!(partner(wide), first, "four wide, {order:?}");
            if let Some(eight) = eight {
                assert_eq!(partner(eight), first, "eight wide, {order:?}");
            }
        }
    }

    /// Crowds of grains around one, at all ages, some touching it, some partners with earlier
    /// events of their own, and a best event so far that is sometimes beaten: the four-wide
    /// tests, and where the processor runs them the eight-wide ones, must pick the scalar
    /// loop's event, bit for bit, with and without gravity and periodic images.
    #[test]
    fn four_and_eight_at_a_time_pick_the_event_one_at_a_time_picks() {
        if !available() {
            return;
        }
        let mut rng = Rng::new(11);
        let size = DVec3::new(7.0, 8.0, 9.0);
        let shift = image_shifts(size);
        let mut found = 0;
        for trial in 0..4000 {
            let n = 1 + trial % 23;
            let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform();
            let shifted = trial % 3 == 0;
            let codes: Vec<usize> = (0..=n)
                .map(|_| {
                    if shifted {
                        (u(0.0, 27.0) as usize).min(26)
                    } else {
                        13
                    }
                })
                .collect();
            // Each partner stands where the image it is listed at brings it near grain 0; some
            // have events of their own, which a contact must come before.
            let flight: Vec<Flight> = (0..=n)
                .map(|j| Flight {
                    position: DVec3::new(u(-1.6, 1.6), u(-1.6, 1.6), u(-1.6, 1.6))
                        - if j > 0 { shift[codes[j]] } else { DVec3::ZERO },
                    t: u(-0.5, 0.0),
                    velocity: DVec3::new(u(-2.0, 2.0), u(-2.0, 2.0), u(-2.0, 2.0)),
                    event_time: if u(0.0, 1.0) < 0.3 {
                        u(0.0, 0.4)
                    } else {
                        f64::INFINITY
                    },
                })
                .collect();
            // Every grain a species of its own size, or all one size.
            let species: Vec<u16> = (0..=n as u16).collect();
            let sizes: Vec<f64> = (0..=n).map(|_| u(0.3, 0.6)).collect();
            let radii = if trial % 5 == 0 {
                Radii::One(sizes[0])
            } else {
                Radii::BySpecies {
                    species: &species,
                    radius: &sizes,
                }
            };
            let entries: Vec<u32> = (1..=n).map(|j| entry(j, codes[j])).collect();
            let f0 = flight[0];
            let (p, v, r) = (f0.position, f0.velocity, radii.of(0));
            let start = if trial % 4 == 0 {
                NO_EVENT
            } else {
                Event {
                    time: u(0.0, 0.5),
                    kind: Kind::Plate,
                }
            };
            for gravity in [0.0, 1.0] {
                let grains = (&flight[..], radii);
                let grain = (p, v, r);
                let (scalar, wide, eight) = if gravity == 0.0 {
                    both_ways::<false>(grains, gravity, &shift, &entries, shifted, grain, start)
                } else {
                    both_ways::<true>(grains, gravity, &shift, &entries, shifted, grain, start)
                };
                assert_eq!(scalar.time.to_bits(), wide.time.to_bits(), "trial {trial}");
                assert_eq!(scalar.kind, wide.kind, "trial {trial}");
                if let Some(eight) = eight {
                    assert_eq!(scalar.time.to_bits(), eight.time.to_bits(), "trial {trial}");
                    assert_eq!(scalar.kind, eight.kind, "trial {trial}");
                }
                found += matches!(scalar.kind, Kind::Pair { .. }) as usize;
            }
        }
        // The trials must find contacts often, or they test little.
        assert!(found > 2000, "{found} contacts found");
    }
}
