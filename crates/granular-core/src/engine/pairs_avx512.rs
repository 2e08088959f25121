//! The four-wide pair tests of [`pairs_avx2`](super::pairs_avx2) eight at a time, on
//! processors with AVX-512: a neighbour list at φ = 0.45 holds about seven grains, one group of
//! eight here against two of four, and a flight record is one 64-byte register.
//!
//! Every lane does the scalar test's operations in the scalar test's order (no fused
//! multiply-add; the square root and division are IEEE's), and lanes are taken in list order
//! against the best event so far, so the event chosen is the scalar loop's bit for bit; only
//! the square-root-saving cut uses the best event of when the eight started, as the four-wide
//! tests do theirs.

use std::arch::x86_64::*;

use glam::DVec3;

use super::{Event, Flight, Kind, Partners, Radii};
use crate::neighbours::split;

/// Whether this processor runs the eight-wide test (checked once and remembered by std).
#[inline]
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f")
}

const WORDS: usize = std::mem::size_of::<Flight>() / 8;
const _: () = assert!(WORDS == 8 && std::mem::align_of::<Flight>() >= 64);

/// [`pairs_avx2::pair_tests`](super::pairs_avx2::pair_tests), eight entries at a time.
///
/// # Safety
/// The processor must support AVX-512F ([`available`]), and every entry must name a grain of
/// `partners` with an image code below 32.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn pair_tests<const GRAVITY: bool, const SHIFTED: bool>(
    partners: &Partners<'_, GRAVITY>,
    shift: &[DVec3; 32],
    entries: &[u32],
    p: DVec3,
    v: DVec3,
    r: f64,
    best: &mut Event,
) {
    match partners.radii {
        Radii::One(_) => tests::<GRAVITY, SHIFTED, true>(partners, shift, entries, p, v, r, best),
        Radii::BySpecies { .. } => {
            tests::<GRAVITY, SHIFTED, false>(partners, shift, entries, p, v, r, best)
        }
    }
}

/// Eight flight records, one register each, transposed into one register per field (x, y,
/// z, t, vx, vy, vz, event time), the records in the lanes in their order.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn transpose(r: [__m512d; 8]) -> [__m512d; 8] {
    // Pairs of records interleaved: word w of record 2m and 2m+1 side by side.
    let a = [
        _mm512_unpacklo_pd(r[0], r[1]),
        _mm512_unpackhi_pd(r[0], r[1]),
        _mm512_unpacklo_pd(r[2], r[3]),
        _mm512_unpackhi_pd(r[2], r[3]),
        _mm512_unpacklo_pd(r[4], r[5]),
        _mm512_unpackhi_pd(r[4], r[5]),
        _mm512_unpacklo_pd(r[6], r[7]),
        _mm512_unpackhi_pd(r[6], r[7]),
    ];
    // Quartets: words w and w + 4 of records 4m..4m+3.
    let low = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
    let high = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
    let b = [
        _mm512_permutex2var_pd(a[0], low, a[2]),
        _mm512_permutex2var_pd(a[0], high, a[2]),
        _mm512_permutex2var_pd(a[1], low, a[3]),
        _mm512_permutex2var_pd(a[1], high, a[3]),
        _mm512_permutex2var_pd(a[4], low, a[6]),
        _mm512_permutex2var_pd(a[4], high, a[6]),
        _mm512_permutex2var_pd(a[5], low, a[7]),
        _mm512_permutex2var_pd(a[5], high, a[7]),
    ];
    // b[0]: words 0 | 4, b[1]: 2 | 6, b[2]: 1 | 5, b[3]: 3 | 7, of records 0–3 (4–7 in b[4..]).
    macro_rules! join {
        ($imm:literal, $q:expr, $s:expr) => {
            _mm512_shuffle_f64x2::<$imm>($q, $s)
        };
    }
    [
        join!(0x44, b[0], b[4]),
        join!(0x44, b[2], b[6]),
        join!(0x44, b[1], b[5]),
        join!(0x44, b[3], b[7]),
        join!(0xEE, b[0], b[4]),
        join!(0xEE, b[2], b[6]),
        join!(0xEE, b[1], b[5]),
        join!(0xEE, b[3], b[7]),
    ]
}

/// [`pair_tests`] for radii that are all one (`ONE_SIZE`) or by species.
#[target_feature(enable = "avx512f")]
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
    macro_rules! splat {
        ($x:expr) => {
            _mm512_set1_pd($x)
        };
    }
    macro_rules! dot {
        ($ax:expr, $ay:expr, $az:expr, $bx:expr, $by:expr, $bz:expr) => {
            _mm512_add_pd(
                _mm512_add_pd(_mm512_mul_pd($ax, $bx), _mm512_mul_pd($ay, $by)),
                _mm512_mul_pd($az, $bz),
            )
        };
    }
    let (px, py, pz) = (splat!(p.x), splat!(p.y), splat!(p.z));
    let (vx, vy, vz) = (splat!(v.x), splat!(v.y), splat!(v.z));
    let (now8, r8) = (splat!(now), splat!(r));
    let (zero, minus_two, slack) = (splat!(0.0), splat!(-2.0), splat!(1.0 + 1e-12));
    let sign = _mm512_set1_epi64(i64::MIN);
    let (g, half_g) = (splat!(partners.gravity), splat!(0.5 * partners.gravity));
    let radii = partners.radii;
    let one_contact = match radii {
        Radii::One(rj) => splat!(r + rj),
        Radii::BySpecies { .. } => zero,
    };
    for group in entries.chunks(8) {
        // A last group of fewer than eight repeats its last entry in the lanes left over,
        // which take no part.
        let live = group.len();
        let taken: __mmask8 = ((1u32 << live) - 1) as __mmask8;
        let mut j = [0usize; 8];
        let mut code = [0i32; 8];
        for k in 0..8 {
            let (jk, ck) = split(group[k.min(live - 1)]);
            j[k] = jk;
            code[k] = ck as i32;
        }
        let [x0, y0, z0, t, wx, wy, mut wz, due] =
            transpose(j.map(|jk| _mm512_load_pd(flight.add(jk * WORDS))));
        let age = _mm512_sub_pd(now8, t);
        let qx = _mm512_add_pd(x0, _mm512_mul_pd(wx, age));
        let qy = _mm512_add_pd(y0, _mm512_mul_pd(wy, age));
        let mut qz = _mm512_add_pd(z0, _mm512_mul_pd(wz, age));
        if GRAVITY {
            let fall = _mm512_mul_pd(_mm512_mul_pd(half_g, age), age);
            qz = _mm512_sub_pd(qz, fall);
            wz = _mm512_sub_pd(wz, _mm512_mul_pd(g, age));
        }
        let (drx, dry, drz) = if SHIFTED {
            // The entries' image shifts, one register per axis, gathered from the table of
            // shifts (three words each).
            let at = _mm256_mullo_epi32(
                _mm256_loadu_si256(code.as_ptr().cast()),
                _mm256_set1_epi32(3),
            );
            let sx = _mm512_i32gather_pd::<8>(at, shifts);
            let sy = _mm512_i32gather_pd::<8>(at, shifts.add(1));
            let sz = _mm512_i32gather_pd::<8>(at, shifts.add(2));
            (
                _mm512_sub_pd(px, _mm512_add_pd(qx, sx)),
                _mm512_sub_pd(py, _mm512_add_pd(qy, sy)),
                _mm512_sub_pd(pz, _mm512_add_pd(qz, sz)),
            )
        } else {
            (
                _mm512_sub_pd(px, qx),
                _mm512_sub_pd(py, qy),
                _mm512_sub_pd(pz, qz),
            )
        };
        let (dvx, dvy, dvz) = (
            _mm512_sub_pd(vx, wx),
            _mm512_sub_pd(vy, wy),
            _mm512_sub_pd(vz, wz),
        );
        let b = dot!(drx, dry, drz, dvx, dvy, dvz);
        let approaching = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(taken, b, zero);
        if approaching == 0 {
            continue;
        }
        let contact = if ONE_SIZE {
            one_contact
        } else {
            let radius = _mm512_set_pd(
                radii.of(j[7]),
                radii.of(j[6]),
                radii.of(j[5]),
                radii.of(j[4]),
                radii.of(j[3]),
                radii.of(j[2]),
                radii.of(j[1]),
                radii.of(j[0]),
            );
            _mm512_add_pd(r8, radius)
        };
        let c = _mm512_sub_pd(
            dot!(drx, dry, drz, drx, dry, drz),
            _mm512_mul_pd(contact, contact),
        );
        let bound = _mm512_mul_pd(
            _mm512_mul_pd(_mm512_mul_pd(minus_two, b), splat!(best.time - now)),
            slack,
        );
        let may_win = _mm512_mask_cmp_pd_mask::<_CMP_NGT_UQ>(approaching, c, bound);
        let touching = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(c, zero);
        let a = dot!(dvx, dvy, dvz, dvx, dvy, dvz);
        let disc = _mm512_sub_pd(_mm512_mul_pd(b, b), _mm512_mul_pd(a, c));
        let real = _mm512_cmp_pd_mask::<_CMP_NLT_UQ>(disc, zero);
        let found = may_win & (touching | real);
        // The square root and the division are the slow steps of a test: a group none of
        // whose lanes can win is left before them.
        if found == 0 {
            continue;
        }
        let minus_b = _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(b), sign));
        let ahead = _mm512_div_pd(c, _mm512_add_pd(minus_b, _mm512_sqrt_pd(disc)));
        let dt = _mm512_mask_blend_pd(touching, ahead, zero);
        let contact_time = _mm512_add_pd(now8, dt);
        // A contact after the partner's own next event is not one.
        let due_first = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(found, contact_time, due);
        if due_first == 0 {
            continue;
        }
        // The scalar loop keeps the first lane, in list order, of the earliest time below the
        // best so far: the earliest of the lanes, then the first lane holding it.
        let held = _mm512_mask_blend_pd(due_first, splat!(f64::INFINITY), contact_time);
        let earliest = _mm512_reduce_min_pd(held);
        if earliest < best.time {
            let at = _mm512_mask_cmp_pd_mask::<_CMP_EQ_OQ>(due_first, held, splat!(earliest));
            let k = at.trailing_zeros() as usize;
            *best = Event {
                time: _mm512_cvtsd_f64(_mm512_maskz_compress_pd(
                    at & at.wrapping_neg(),
                    contact_time,
                )),
                kind: Kind::pair_found(j[k] as u32),
            };
        }
    }
}
