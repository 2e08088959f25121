//! Neighbour lists (Verlet lists with a skin), the alternative to testing a grain against the
//! 27 cells around it: each grain keeps the grains whose list centres are within σ_max + 2·skin
//! of its own, its centre being where it stood when its list was last built. Until it has
//! moved `skin` from that centre, no grain outside its list can touch it: two grains each
//! within `skin` of their centres are at least |c_i − c_j| − 2·skin apart. Leaving the skin is
//! an event of its own, at which the list is built again from the cells (which file grains by
//! centre and are at least one list reach wide). Only the rows of the neighbours that join or
//! leave the list change, and only those that join need a pair test: leaving the skin changes
//! no velocity, so the contact the grain already has stands against the rest.
//!
//! Used for periodic boxes of at least three cells along every axis. Each entry carries the
//! periodic image its neighbour is seen at, fixed when the entry is made: a grain is wrapped
//! back into the box only when its own list is built again, and then every entry naming it is
//! made anew.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// An entry's low bits name the neighbour's place, its top bits its periodic image.
pub(crate) const PLACE_BITS: u32 = 27;
const PLACE_MASK: u32 = (1 << PLACE_BITS) - 1;
const _: () = assert!(crate::scene::MAX_GRAINS <= PLACE_MASK as usize);

/// The image code of a neighbour seen at its own position.
pub const OWN_IMAGE: usize = 13;

/// One neighbour on a list: its place and the periodic image (a code 0..27 of the shift,
/// one of −L, 0, +L along each axis) its position is seen at, below 32.
#[inline(always)]
pub fn split(entry: u32) -> (usize, usize) {
    (
        (entry & PLACE_MASK) as usize,
        (entry >> PLACE_BITS) as usize,
    )
}

/// The entry of the grain at place j seen at image `code`.
#[inline(always)]
pub fn entry(j: usize, code: usize) -> u32 {
    j as u32 | (code as u32) << PLACE_BITS
}

/// The image code of a shift of `steps` periods (each −1, 0 or 1) along the three axes.
#[inline]
pub fn image_code(steps: [i32; 3]) -> usize {
    ((steps[0] + 1) + 3 * (steps[1] + 1) + 9 * (steps[2] + 1)) as usize
}

/// How many periods (−1, 0 or 1) a cell's periodic shift along one axis makes.
#[inline(always)]
pub fn period_step(shift: f64) -> i32 {
    (shift > 0.0) as i32 - (shift < 0.0) as i32
}

/// The image code of a cell's periodic shift, which is 0 or one period either way along each
/// axis.
#[inline(always)]
pub fn shift_code(shift: DVec3) -> usize {
    image_code([
        period_step(shift.x),
        period_step(shift.y),
        period_step(shift.z),
    ])
}

/// The shift of each image code in a periodic box of `size` (room for every 5-bit code, so
/// that looking one up needs no bounds check; codes above 26 are never made).
pub fn image_shifts(size: DVec3) -> [DVec3; 32] {
    let mut shift = [DVec3::ZERO; 32];
    for (code, s) in shift.iter_mut().take(27).enumerate() {
        let step = |k: usize| (k % 3) as f64 - 1.0;
        *s = DVec3::new(step(code), step(code / 3), step(code / 9)) * size;
    }
    shift
}

/// Every grain's neighbours, in rows of `capacity` entries (places in storage order, with
/// the image each is seen at), each row led by its length, so that reading a row and its
/// length fetches the same cache lines (two in most rows) instead of a line of lengths besides.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NeighbourLists {
    /// How far a grain may move from its centre before its list is built again, in σ.
    pub skin: f64,
    /// Centres closer than this are listed: the largest diameter and two skins.
    pub reach: f64,
    capacity: usize,
    /// Row i from `i·(capacity + 1)`: its length, then room for `capacity` entries.
    rows: Vec<u32>,
    /// Where each grain stood when its list was built.
    pub centre: Vec<DVec3>,
}

impl NeighbourLists {
    /// Empty lists for grains centred at `centres`, room for `capacity` neighbours each. An
    /// entry's image code reads as a shift through [`image_shifts`] of the box.
    pub fn new(skin: f64, reach: f64, centres: Vec<DVec3>, capacity: usize) -> NeighbourLists {
        let n = centres.len();
        let capacity = capacity.max(4);
        NeighbourLists {
            skin,
            reach,
            capacity,
            rows: vec![0; n * (capacity + 1)],
            centre: centres,
        }
    }

    /// Words from one row's start to the next's: its length and its room.
    #[inline(always)]
    fn stride(&self) -> usize {
        self.capacity + 1
    }

    /// How many neighbours the grain at place i has.
    #[inline(always)]
    fn row_len(&self, i: usize) -> usize {
        self.rows[i * self.stride()] as usize
    }

    /// The neighbours of the grain at place i, as entries for [`split`].
    #[inline(always)]
    pub fn of(&self, i: usize) -> &[u32] {
        let start = i * self.stride();
        &self.rows[start + 1..start + 1 + self.rows[start] as usize]
    }

    /// Lists j, seen at image `code`, among i's neighbours, making every row longer if i's is
    /// full.
    #[inline]
    pub fn push(&mut self, i: usize, j: usize, code: usize) {
        if self.row_len(i) == self.capacity {
            self.widen();
        }
        let start = i * self.stride();
        let n = self.rows[start] as usize;
        self.rows[start + 1 + n] = entry(j, code);
        self.rows[start] += 1;
    }

    /// Lists each entry of `near` on i's row, and i on each one's row at the opposite image.
    pub fn join(&mut self, i: usize, near: &[u32]) {
        for &e in near {
            let (j, code) = split(e);
            self.push(i, j, code);
            self.push(j, i, 26 - code);
        }
    }

    /// Makes `near` grain i's row, where i now stands at a new centre. An entry that leaves
    /// the row takes i off that neighbour's row (the row's last entry taking its slot), an
    /// entry that joins it lists i on that neighbour's row at the opposite image, and an entry
    /// on both stays as it is: a grain that has moved a skin keeps most of its neighbours, and
    /// their rows need not be read. On return `near` starts with the entries that joined, and
    /// their count is returned; `old` is room for the row as it was.
    pub fn replace(&mut self, i: usize, near: &mut [u32], old: &mut Vec<u32>) -> usize {
        self.write_row(i, near, old);
        let find = |row: &[u32]| row.iter().position(|&x| x & PLACE_MASK == i as u32);
        self.take_off_leavers(old, |e| near.contains(&e), find);
        self.list_joiners(i, near, |e| old.contains(&e))
    }

    /// Makes `row` grain i's row, widening every row if it does not fit, and `old` the row as
    /// it was.
    #[inline(always)]
    fn write_row(&mut self, i: usize, row: &[u32], old: &mut Vec<u32>) {
        old.clear();
        old.extend_from_slice(self.of(i));
        while row.len() > self.capacity {
            self.widen();
        }
        let start = i * self.stride();
        self.rows[start + 1..start + 1 + row.len()].copy_from_slice(row);
        self.rows[start] = row.len() as u32;
    }

    /// Takes a grain off the row of each entry of its old row `old` that is not on its new
    /// one (`on_new`), finding it there with `find`.
    #[inline(always)]
    fn take_off_leavers(
        &mut self,
        old: &[u32],
        on_new: impl Fn(u32) -> bool,
        find: impl Fn(&[u32]) -> Option<usize>,
    ) {
        for &e in old {
            if !on_new(e) {
                let j = (e & PLACE_MASK) as usize;
                let start = j * self.stride();
                let n = self.rows[start] as usize;
                let (len, row) = self.rows[start..start + 1 + n]
                    .split_first_mut()
                    .expect("a row starts with its length");
                if let Some(m) = find(row) {
                    crate::rows::remove_at(row, len, m);
                }
            }
        }
    }

    /// Lists i, at the opposite image, on the row of each entry of its new row `near` that
    /// was not on its old one (`on_old`), and moves those entries to the front of `near`;
    /// returns how many joined.
    #[inline(always)]
    fn list_joiners(&mut self, i: usize, near: &mut [u32], on_old: impl Fn(u32) -> bool) -> usize {
        let mut joined = 0;
        for k in 0..near.len() {
            let e = near[k];
            if !on_old(e) {
                let (j, code) = split(e);
                self.push(j, i, 26 - code);
                near[joined] = e;
                joined += 1;
            }
        }
        joined
    }

    /// [`replace`](Self::replace), with the old and new rows held in registers (up to 16
    /// entries each, beyond that [`replace`](Self::replace) itself) and every search without a
    /// branch on where it ends: the exits are as good as random, and a branch on them is
    /// mispredicted about once a search.
    ///
    /// # Safety
    /// The processor must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub unsafe fn replace_avx2(&mut self, i: usize, near: &mut [u32], old: &mut Vec<u32>) -> usize {
        use std::arch::x86_64::*;
        if near.len() > 16 || self.row_len(i) > 16 {
            return self.replace(i, near, old);
        }
        self.write_row(i, near, old);
        // Up to 16 entries in two vectors, the lanes past the end holding u32::MAX, which is
        // no entry (image codes stop at 26).
        let lane = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
        let held = |row: &[u32]| {
            let half = |from: usize| {
                let room = row.len().saturating_sub(from) as i32;
                let inside = _mm256_cmpgt_epi32(_mm256_set1_epi32(room), lane);
                // SAFETY: the mask loads only lanes below the row's end.
                let x =
                    unsafe { _mm256_maskload_epi32(row.as_ptr().add(from) as *const i32, inside) };
                _mm256_blendv_epi8(_mm256_set1_epi32(-1), x, inside)
            };
            (half(0), half(8))
        };
        let held_in = |e: u32, (a, b): (__m256i, __m256i)| {
            let x = _mm256_set1_epi32(e as i32);
            let hit = _mm256_or_si256(_mm256_cmpeq_epi32(x, a), _mm256_cmpeq_epi32(x, b));
            _mm256_testz_si256(hit, hit) == 0
        };
        let (new_row, old_row) = (held(near), held(old));
        // SAFETY: the processor supports AVX2.
        let find = |row: &[u32]| unsafe { position_avx2(row, i as u32, PLACE_MASK) };
        self.take_off_leavers(old, |e| held_in(e, new_row), find);
        self.list_joiners(i, near, |e| held_in(e, old_row))
    }

    /// A quarter again as much room in every row (at least four entries more): a row fills
    /// only where the counts stray far beyond what the room was set for, once or twice a run.
    #[cold]
    #[inline(never)]
    fn widen(&mut self) {
        let wider = self.capacity + (self.capacity / 4).max(4);
        // Each row's length and entries move together, as a row of length + 1 words.
        let words: Vec<u32> = (0..self.centre.len())
            .map(|i| 1 + self.row_len(i) as u32)
            .collect();
        self.rows = crate::rows::restride(&self.rows, &words, self.stride(), wider + 1, 0, 0);
        self.capacity = wider;
    }

    /// After grains are stored in a new order: row and centre of new place p come from old
    /// place `old_of_new[p]`, and every neighbour is renamed by `new_of_old`.
    pub fn relabel(&mut self, old_of_new: &[u32], new_of_old: &[u32]) {
        let stride = self.stride();
        let mut rows = vec![0; self.rows.len()];
        for (new, &old) in old_of_new.iter().enumerate() {
            let old = old as usize;
            let row = self.of(old);
            rows[new * stride] = row.len() as u32;
            for (slot, &e) in rows[new * stride + 1..].iter_mut().zip(row) {
                *slot = new_of_old[(e & PLACE_MASK) as usize] | (e & !PLACE_MASK);
            }
        }
        self.rows = rows;
        self.centre = old_of_new
            .iter()
            .map(|&old| self.centre[old as usize])
            .collect();
    }

    /// That the lists fit `n` grains: a row and a centre each, every neighbour another grain,
    /// each listed by the grains it lists (for a checkpoint read back).
    pub fn check(&self, n: usize) -> Result<(), String> {
        if self.centre.len() != n
            || self.rows.len() != n * self.stride()
            || (0..n).any(|i| self.row_len(i) > self.capacity)
        {
            return Err("neighbour lists do not fit the grains".into());
        }
        for i in 0..n {
            for &e in self.of(i) {
                let (j, code) = split(e);
                // j lists i at the opposite image.
                let back = (i as u32) | ((26 - code as u32) << PLACE_BITS);
                if j >= n || j == i || code >= 27 || !self.of(j).contains(&back) {
                    return Err(format!("grain {i}'s neighbour list is broken"));
                }
            }
        }
        Ok(())
    }

    /// Bytes held: the rows with their lengths, and the centres.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.rows.as_slice()) + std::mem::size_of_val(self.centre.as_slice())
    }

    /// Room per row, for a fluid at `packing_fraction` listing centres within `reach` (in σ
    /// of the grains' diameter): the mean count, one and a half of its Poisson deviations and
    /// two. A fluid's counts stray less than an ideal gas's: in B1 at φ = 0.45 and skin 0.25
    /// (mean 12.0, room 20) they spread by 1.2 and reach 17; at φ = 0.30 (mean 7.8, room 15)
    /// by 1.5 and reach 14. Rows grow when one fills, so this is about memory, not safety.
    pub fn capacity_for(packing_fraction: f64, reach: f64) -> usize {
        let density = 6.0 * packing_fraction / std::f64::consts::PI;
        let mean = density * 4.0 / 3.0 * std::f64::consts::PI * reach.powi(3);
        (mean + 1.5 * mean.sqrt() + 2.0).ceil() as usize
    }

    /// Whether the grain at place i lists every neighbour at its own position, as it does
    /// when its centre is more than a reach inside every face of the periodic box of `size`:
    /// every centre lies in the box, so a neighbour's image within reach of it would lie
    /// inside the box too, which no image of a grain in the box does. False says nothing:
    /// a grain nearer a face may still list no image.
    #[inline(always)]
    pub fn sees_no_image(&self, i: usize, size: DVec3) -> bool {
        let c = self.centre[i];
        let inner = size - self.reach;
        c.x > self.reach
            && c.y > self.reach
            && c.z > self.reach
            && c.x < inner.x
            && c.y < inner.y
            && c.z < inner.z
    }

    /// Starts loading the row of the grain at place i: its first and last cache lines, and
    /// the one between where a row spans three.
    #[inline]
    pub fn prefetch_row(&self, i: usize) {
        let start = i * self.stride();
        crate::memory::prefetch_element(&self.rows, start);
        crate::memory::prefetch_element(&self.rows, start + 16);
        crate::memory::prefetch_element(&self.rows, start + self.capacity);
    }
}

/// Time from now at which a grain at offset `from` from its centre, moving at `v`, is `skin`
/// away from it (+∞ at rest). A grain already at or past the skin (by round-off) leaves now.
#[inline]
pub fn leave_skin(from: DVec3, v: DVec3, skin: f64) -> f64 {
    let a = v.length_squared();
    if a == 0.0 {
        return f64::INFINITY;
    }
    let b = from.dot(v);
    let c = from.length_squared() - skin * skin;
    if c >= 0.0 {
        return 0.0;
    }
    // The positive root of a t² + 2b t + c, c < 0, in the form that does not cancel.
    let disc = (b * b - a * c).sqrt();
    if b <= 0.0 {
        (disc - b) / a
    } else {
        -c / (disc + b)
    }
}

/// Where the first entry x of `row` is whose bits under `mask` equal `value`, eight entries at
/// a time; rows longer than 64 entries, far beyond what a fluid needs, are searched one entry
/// at a time.
///
/// # Safety
/// The processor must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn position_avx2(row: &[u32], value: u32, mask: u32) -> Option<usize> {
    use std::arch::x86_64::*;
    let n = row.len();
    if n > 64 {
        return row.iter().position(|&y| y & mask == value);
    }
    let (mask, value) = (
        _mm256_set1_epi32(mask as i32),
        _mm256_set1_epi32(value as i32),
    );
    let lane = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    // Bit m of `found` is set where entry m matches (only the row's n entries are read).
    let mut found = 0u64;
    for chunk in 0..n.div_ceil(8) {
        let inside = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - 8 * chunk) as i32), lane);
        // SAFETY: the mask loads only lanes below n − 8·chunk, within the row.
        let x = unsafe { _mm256_maskload_epi32(row.as_ptr().add(8 * chunk) as *const i32, inside) };
        let hit = _mm256_and_si256(_mm256_cmpeq_epi32(_mm256_and_si256(x, mask), value), inside);
        found |= (_mm256_movemask_ps(_mm256_castsi256_ps(hit)) as u32 as u64) << (8 * chunk);
    }
    (found != 0).then(|| found.trailing_zeros() as usize)
}

/// Whether the centre of the grain at place j, seen at the image `shift`, lies within `reach`
/// of `c`: the test that decides what a rebuilt list holds. The four-wide filter
/// [`keep_within_reach`] does these operations in this order.
#[inline(always)]
pub fn within_reach(centre: &[DVec3], j: usize, shift: DVec3, c: DVec3, reach: f64) -> bool {
    (c - (centre[j] + shift)).length_squared() < reach * reach
}

/// The (x, y) and z of the three words at `p` (a `DVec3`), in the low lanes of two registers.
///
/// # Safety
/// `p` must point at three readable words.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn load_point(
    p: *const f64,
) -> (std::arch::x86_64::__m128d, std::arch::x86_64::__m128d) {
    use std::arch::x86_64::*;
    // SAFETY: as the caller's.
    unsafe { (_mm_loadu_pd(p), _mm_load_sd(p.add(2))) }
}

/// Four points as [`load_point`] gives them, one vector per axis, the points in its lanes in
/// their order: a gather of each axis costs more than the loads on every processor, and on
/// some (AMD's) several times more.
///
/// # Safety
/// The processor must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn transpose_points(
    points: [(std::arch::x86_64::__m128d, std::arch::x86_64::__m128d); 4],
) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    let [(xy0, z0), (xy1, z1), (xy2, z2), (xy3, z3)] = points;
    // Points 0 and 2 in one register, 1 and 3 in the other, so that unpacking them puts x and
    // y in the points' order.
    let even = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy0), xy2);
    let odd = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy1), xy3);
    [
        _mm256_unpacklo_pd(even, odd),
        _mm256_unpackhi_pd(even, odd),
        _mm256_insertf128_pd::<1>(
            _mm256_castpd128_pd256(_mm_unpacklo_pd(z0, z1)),
            _mm_unpacklo_pd(z2, z3),
        ),
    ]
}

/// Keeps, in their order, the entries of `near` (as on a list: a grain and the image it is
/// seen at) that do not name grain `i` and are [`within_reach`] of `c`, moving them to the
/// front; returns how many were kept. Four entries at a time, each lane doing the scalar
/// test's arithmetic in its order (no fused multiply-add), so the list is bit for bit the
/// scalar one's. Without `SHIFTED` every entry must be at its own image, and no shift is read:
/// adding a zero shift changes no square distance.
///
/// # Safety
/// The processor must support AVX2, and every entry must name a grain of `centre` with an
/// image code below 32.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn keep_within_reach<const SHIFTED: bool>(
    near: &mut [u32],
    centre: &[DVec3],
    shift: &[DVec3; 32],
    c: DVec3,
    reach: f64,
    i: usize,
) -> usize {
    use std::arch::x86_64::*;
    const _: () = assert!(std::mem::size_of::<DVec3>() == 24);
    // For each mask of kept lanes, the byte shuffle that moves them to the front in order.
    const COMPRESS: [[u8; 16]; 16] = {
        let mut table = [[0x80u8; 16]; 16];
        let mut mask = 0;
        while mask < 16 {
            let (mut lane, mut kept) = (0, 0);
            while lane < 4 {
                if mask & (1 << lane) != 0 {
                    let mut b = 0;
                    while b < 4 {
                        table[mask][4 * kept + b] = (4 * lane + b) as u8;
                        b += 1;
                    }
                    kept += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };
    let centres = centre.as_ptr() as *const f64;
    let shifts = shift.as_ptr() as *const f64;
    let (cx, cy, cz) = (
        _mm256_set1_pd(c.x),
        _mm256_set1_pd(c.y),
        _mm256_set1_pd(c.z),
    );
    let reach2 = _mm256_set1_pd(reach * reach);
    let (place_mask, self_entry) = (_mm_set1_epi32(PLACE_MASK as i32), _mm_set1_epi32(i as i32));
    let len = near.len();
    let out = near.as_mut_ptr();
    // Entry e's image of its grain's centre: the sums `centre[j] + shift` of the scalar test.
    let seen = |e: u32| {
        let (j, code) = (
            3 * (e & PLACE_MASK) as usize,
            3 * (e >> PLACE_BITS) as usize,
        );
        // SAFETY: the caller's entries name grains of `centre` and images of `shift`.
        unsafe {
            let (xy, z) = load_point(centres.add(j));
            if SHIFTED {
                let (sxy, sz) = load_point(shifts.add(code));
                (_mm_add_pd(xy, sxy), _mm_add_sd(z, sz))
            } else {
                (xy, z)
            }
        }
    };
    let mut kept = 0;
    let mut k = 0;
    while k + 4 <= len {
        // SAFETY: k + 4 ≤ len; entries kept so far are written at or before where they were read.
        unsafe {
            let entries = _mm_loadu_si128(out.add(k) as *const __m128i);
            let place = _mm_and_si128(entries, place_mask);
            let [x, y, z] = transpose_points([
                seen(*out.add(k)),
                seen(*out.add(k + 1)),
                seen(*out.add(k + 2)),
                seen(*out.add(k + 3)),
            ]);
            let (dx, dy, dz) = (
                _mm256_sub_pd(cx, x),
                _mm256_sub_pd(cy, y),
                _mm256_sub_pd(cz, z),
            );
            let d2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let near_mask = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d2, reach2));
            let own_mask = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(place, self_entry)));
            let mask = (near_mask & !own_mask) as usize;
            let order = _mm_loadu_si128(COMPRESS[mask].as_ptr() as *const __m128i);
            _mm_storeu_si128(
                out.add(kept) as *mut __m128i,
                _mm_shuffle_epi8(entries, order),
            );
            kept += mask.count_ones() as usize;
        }
        k += 4;
    }
    for k in k..len {
        let (j, code) = split(near[k]);
        if j != i && within_reach(centre, j, shift[code], c, reach) {
            near[kept] = near[k];
            kept += 1;
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grain_leaves_its_skin_where_the_line_meets_the_sphere() {
        let (from, v, skin) = (
            DVec3::new(0.03, -0.02, 0.01),
            DVec3::new(0.5, 1.0, -2.0),
            0.2,
        );
        for (from, v) in [(from, v), (from, -v), (DVec3::ZERO, v)] {
            let t = leave_skin(from, v, skin);
            assert!(t > 0.0);
            let reached = (from + v * t).length();
            assert!((reached - skin).abs() < 1e-15, "{reached}");
        }
        assert_eq!(leave_skin(from, DVec3::ZERO, skin), f64::INFINITY);
        assert_eq!(leave_skin(DVec3::new(0.2, 0.0, 0.0), v, skin), 0.0);
    }

    /// The four-wide filter keeps the entries the scalar test keeps, in their order, on random
    /// crowds at every image, one grain at the reach, the grain itself among them.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_wide_filter_keeps_what_the_scalar_test_keeps() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = crate::rng::Rng::new(9);
        let size = DVec3::new(6.0, 7.0, 8.0);
        let shift = image_shifts(size);
        let reach = 1.5;
        let mut kept_any = 0;
        for trial in 0..2000 {
            let n = 40;
            let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform();
            let c = DVec3::new(u(0.0, 6.0), u(0.0, 7.0), u(0.0, 8.0));
            let mut centre: Vec<DVec3> = (0..n)
                .map(|_| c + DVec3::new(u(-2.0, 2.0), u(-2.0, 2.0), u(-2.0, 2.0)))
                .collect();
            let i = trial % n;
            centre[i] = c;
            // One grain at the reach along x, to round-off, where the comparison decides.
            centre[(i + 1) % n] = c + DVec3::new(reach, 0.0, 0.0);
            let near: Vec<u32> = (0..1 + trial % 37)
                .map(|k| {
                    let j = (k * 7 + trial) % n;
                    let code = if k % 3 == 0 {
                        OWN_IMAGE
                    } else {
                        (k * 5 + trial) % 27
                    };
                    entry(j, code)
                })
                .collect();
            let scalar: Vec<u32> = near
                .iter()
                .copied()
                .filter(|&e| {
                    let (j, code) = split(e);
                    j != i && within_reach(&centre, j, shift[code], c, reach)
                })
                .collect();
            let mut wide = near.clone();
            // SAFETY: the processor has AVX2; entries name grains of `centre`, codes < 27.
            let kept =
                unsafe { keep_within_reach::<true>(&mut wide, &centre, &shift, c, reach, i) };
            assert_eq!(&wide[..kept], &scalar[..], "trial {trial}");
            kept_any += kept;
            // The same grains all at their own images, with no shift read.
            let own: Vec<u32> = near.iter().map(|&e| entry(split(e).0, OWN_IMAGE)).collect();
            let scalar: Vec<u32> = own
                .iter()
                .copied()
                .filter(|&e| {
                    split(e).0 != i && within_reach(&centre, split(e).0, DVec3::ZERO, c, reach)
                })
                .collect();
            let mut wide = own.clone();
            // SAFETY: as above, every entry at its own image.
            let kept =
                unsafe { keep_within_reach::<false>(&mut wide, &centre, &shift, c, reach, i) };
            assert_eq!(&wide[..kept], &scalar[..], "trial {trial}, own images");
        }
        assert!(kept_any > 1000);
    }

    /// Random symmetric lists of n grains whose rows run from empty to past the 64 entries a
    /// wide search covers (grains 0..4 list nearly everyone).
    fn random_lists(rng: &mut crate::rng::Rng, n: usize) -> NeighbourLists {
        let mut lists = NeighbourLists::new(0.1, 1.2, vec![DVec3::ZERO; n], 4);
        for i in 0..n {
            let share = if i < 4 { 0.9 } else { 0.04 };
            for j in i + 1..n {
                if rng.uniform() < share {
                    let code = (rng.next_u64() % 27) as usize;
                    lists.push(i, j, code);
                    lists.push(j, i, 26 - code);
                }
            }
        }
        assert!(lists.of(0).len() > 64);
        assert_eq!(lists.check(n), Ok(()));
        lists
    }

    /// A new row for grain i: some of its old entries (a tenth of them at another image), and
    /// a few new neighbours.
    fn new_row(rng: &mut crate::rng::Rng, lists: &NeighbourLists, i: usize, n: usize) -> Vec<u32> {
        let share = rng.uniform();
        let mut row = Vec::new();
        for &e in lists.of(i) {
            if rng.uniform() < share {
                row.push(match rng.uniform() < 0.1 {
                    true => entry(split(e).0, (rng.next_u64() % 27) as usize),
                    false => e,
                });
            }
        }
        for _ in 0..rng.next_u64() % 5 {
            let j = (rng.next_u64() % n as u64) as usize;
            if j != i && row.iter().all(|&e| split(e).0 != j) {
                row.push(entry(j, (rng.next_u64() % 27) as usize));
            }
        }
        row
    }

    /// Replacing a row keeps the lists symmetric, leaves the new row as given, and returns
    /// exactly the entries that were not on the old row.
    #[test]
    fn a_replaced_row_is_the_new_row_and_every_neighbour_agrees() {
        let mut rng = crate::rng::Rng::new(4);
        let n = 120;
        let mut lists = random_lists(&mut rng, n);
        let mut old = Vec::new();
        for _ in 0..200 {
            let i = (rng.next_u64() % n as u64) as usize;
            let before = lists.of(i).to_vec();
            let row = new_row(&mut rng, &lists, i, n);
            let mut near = row.clone();
            let joined = lists.replace(i, &mut near, &mut old);
            assert_eq!(lists.of(i), row.as_slice());
            let expected: Vec<u32> = row
                .iter()
                .copied()
                .filter(|e| !before.contains(e))
                .collect();
            assert_eq!(&near[..joined], expected.as_slice());
            assert_eq!(lists.check(n), Ok(()));
        }
    }

    /// The wide replacement leaves every row as the scalar one does, entry for entry and in
    /// the same order, for old and new rows of every length up to past 16 entries, where it
    /// hands over to the scalar one, and neighbours' rows past 64.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_wide_replacement_leaves_the_rows_the_scalar_one_leaves() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = crate::rng::Rng::new(5);
        let n = 200;
        let mut lists = random_lists(&mut rng, n);
        let mut wide = lists.clone();
        let (mut old, mut lengths) = (Vec::new(), [false; 19]);
        for _ in 0..600 {
            let i = (rng.next_u64() % n as u64) as usize;
            let row = new_row(&mut rng, &lists, i, n);
            lengths[row.len().min(18)] = true;
            let (mut a, mut b) = (row.clone(), row);
            let joined = lists.replace(i, &mut a, &mut old);
            // SAFETY: the processor has AVX2.
            let wide_joined = unsafe { wide.replace_avx2(i, &mut b, &mut old) };
            assert_eq!(wide_joined, joined);
            assert_eq!(a[..joined], b[..joined]);
            // Lengths and entries alike.
            assert_eq!(wide.rows, lists.rows);
        }
        assert!(lengths.iter().all(|&seen| seen), "row lengths {lengths:?}");
    }

    #[test]
    fn rows_grow_keep_their_neighbours_and_follow_a_relabelling() {
        let mut lists = NeighbourLists::new(0.1, 1.2, vec![DVec3::ZERO; 10], 4);
        let shift = image_shifts(DVec3::splat(10.0));
        let (own, right, left) = (OWN_IMAGE, image_code([1, 0, 0]), image_code([-1, 0, 0]));
        for j in 1..10 {
            lists.push(0, j, own);
            lists.push(j, 0, own);
        }
        lists.push(2, 7, right);
        lists.push(7, 2, left);
        assert_eq!(lists.check(10), Ok(()));
        assert_eq!(shift[right], DVec3::new(10.0, 0.0, 0.0));
        assert_eq!(shift[own], DVec3::ZERO);
        lists.replace(3, &mut [], &mut Vec::new());
        let mut row: Vec<usize> = lists.of(0).iter().map(|&e| split(e).0).collect();
        row.sort_unstable();
        assert_eq!(row, [1, 2, 4, 5, 6, 7, 8, 9]);
        assert_eq!(
            lists.of(2).iter().map(|&e| split(e)).collect::<Vec<_>>(),
            [(0, own), (7, right)]
        );
        assert!(lists.of(3).is_empty());
        // Places 0 and 2 swap.
        let swap: Vec<u32> = [2, 1, 0, 3, 4, 5, 6, 7, 8, 9].into();
        lists.relabel(&swap, &swap);
        assert_eq!(lists.check(10), Ok(()));
        assert_eq!(
            lists.of(0).iter().map(|&e| split(e)).collect::<Vec<_>>(),
            [(2, own), (7, right)]
        );
        assert_eq!(lists.of(2).len(), 8);
        lists.replace(2, &mut [], &mut Vec::new());
        assert!(lists.of(2).is_empty());
        assert_eq!(
            lists.of(0).iter().map(|&e| split(e)).collect::<Vec<_>>(),
            [(7, right)]
        );
        assert!((1..10).all(|k| lists.of(k).iter().all(|&e| split(e).0 != 2)));
        lists.push(7, 0, own);
        assert!(lists.check(10).is_err());
    }
}
