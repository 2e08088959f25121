//! The cell list: a regular grid of cells at least one largest diameter wide, so that any two
//! grains in contact sit in the same or adjacent cells. Grains are kept in intrusive doubly
//! linked lists (O(1) moves on a cell crossing), or, under neighbour lists, in a row of slots
//! per cell ([`Grid::file_in_slots`]).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::neighbours::{entry, image_code, period_step};
use crate::scene::{Scene, Side, Vertical};

pub const NONE: u32 = u32::MAX;

/// One axis of the grid.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Axis {
    pub origin: f64,
    pub width: f64,
    pub count: usize,
    pub periodic: bool,
    /// Period (only for periodic axes).
    pub length: f64,
}

impl Axis {
    fn new(lo: f64, hi: f64, cell_min: f64, periodic: bool) -> Axis {
        let length = hi - lo;
        let count = ((length / cell_min).floor() as usize).max(1);
        Axis {
            origin: lo,
            width: length / count as f64,
            count,
            periodic,
            length,
        }
    }

    pub fn index(&self, x: f64) -> usize {
        // Truncation is the floor from 0 up, without the library call `floor` is on baseline
        // x86-64.
        let k = (x - self.origin) / self.width;
        if k < 0.0 {
            0
        } else {
            (k as usize).min(self.count - 1)
        }
    }

    /// Lower boundary of cell k; −∞ for the first cell of a bounded axis.
    pub fn lower(&self, k: usize) -> f64 {
        if k == 0 && !self.periodic {
            f64::NEG_INFINITY
        } else {
            self.origin + k as f64 * self.width
        }
    }

    /// Upper boundary of cell k; +∞ for the last cell of a bounded axis.
    pub fn upper(&self, k: usize) -> f64 {
        if k + 1 == self.count && !self.periodic {
            f64::INFINITY
        } else {
            self.origin + (k + 1) as f64 * self.width
        }
    }
}

/// Geometry of the grid, and which grains each cell holds: in linked lists (`head`, `next`,
/// `prev`), or in rows of `room` slots (`count`, `slots`; `room` is 0 while linked), with the
/// grains of a full row's cell beyond its room in `overflow`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Grid {
    pub axes: [Axis; 3],
    head: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
    room: usize,
    count: Vec<u32>,
    slots: Vec<u32>,
    /// (cell, grain) of each grain beyond its cell's room: rare, as the room is set for the
    /// counts a fluid reaches, so a list scanned whole.
    overflow: Vec<(u32, u32)>,
    cell_of: Vec<u32>,
}

/// Slots past the last row, so that a row is always read eight entries at a time.
const SLOT_PADDING: usize = 8;

impl Grid {
    /// The grid for a scene's container, with cells at least `cell_min` wide.
    pub fn new(scene: &Scene, cell_min: f64) -> Grid {
        let c = &scene.container;
        let horizontal = |axis: usize, side: Side| {
            Axis::new(0.0, c.size[axis], cell_min, side == Side::Periodic)
        };
        let z = match c.z {
            Vertical::Periodic => Axis::new(0.0, c.size[2], cell_min, true),
            Vertical::Plate { lid } => {
                let reach = scene.highest_plate_reach();
                let bottom = -reach;
                let lid = lid.map(|l| if c.lid_shakes { l + reach } else { l });
                let top = lid.unwrap_or(c.size[2]).max(bottom + cell_min);
                Axis::new(bottom, top, cell_min, false)
            }
        };
        let mut axes = [horizontal(0, c.x), horizontal(1, c.y), z];
        // A dilute scene in a huge box needs no more cells than a few per grain: wider cells
        // stay correct, only slower.
        let limit = (16 * scene.n()).max(1 << 16) as f64;
        let mut widen = 1.0;
        while axes.iter().map(|a| a.count as f64).product::<f64>() > limit {
            widen *= 1.25;
            for axis in &mut axes {
                *axis = Axis::new(
                    axis.origin,
                    axis.origin + axis.length,
                    cell_min * widen,
                    axis.periodic,
                );
            }
        }
        let cells = axes.iter().map(|a| a.count).product();
        Grid {
            axes,
            head: vec![NONE; cells],
            next: Vec::new(),
            prev: Vec::new(),
            room: 0,
            count: Vec::new(),
            slots: Vec::new(),
            overflow: Vec::new(),
            cell_of: Vec::new(),
        }
    }

    pub fn cell_count(&self) -> usize {
        self.axes.iter().map(|a| a.count).product()
    }

    /// Bytes held by the cells (heads or slots) and the grains' links.
    pub fn bytes(&self) -> usize {
        let words = [
            &self.head,
            &self.next,
            &self.prev,
            &self.count,
            &self.slots,
            &self.cell_of,
        ];
        4 * words.iter().map(|v| v.len()).sum::<usize>() + 8 * self.overflow.len()
    }

    /// Whether the grains are filed in rows of slots ([`Grid::file_in_slots`]).
    pub fn slotted(&self) -> bool {
        self.room > 0
    }

    /// Files the grains in a row of slots per cell instead of linked lists, each row in its
    /// cell's order of grains, with room for `room` grains (rounded up to a multiple of four;
    /// the grains of a cell beyond it wait in the overflow). For walks that gather all 27
    /// cells around a grain (the rebuilds of neighbour lists, the four-wide pair tests):
    /// copying rows waits on nothing, where a linked list is a chain of loads from grain to
    /// grain, and its length, as good as random, is a branch mispredicted about once a cell.
    pub fn file_in_slots(&mut self, room: usize) {
        let cells = self.cell_count();
        let mut rows: Vec<Vec<u32>> = vec![Vec::new(); cells];
        for (c, row) in rows.iter_mut().enumerate() {
            self.for_each_in_cell(c, |j| row.push(j));
        }
        self.room = room.max(1).next_multiple_of(4);
        self.count = vec![0; cells];
        self.slots = vec![NONE; cells * self.room + SLOT_PADDING];
        self.overflow.clear();
        for (c, row) in rows.iter().enumerate() {
            for &j in row {
                self.insert(j, c as u32);
            }
        }
        self.head = Vec::new();
        self.next = Vec::new();
        self.prev = Vec::new();
    }

    /// Room per cell's row for a fluid at `packing_fraction` of grains of diameter `sigma` in
    /// cells as wide as this grid's: the mean count, three of its Poisson deviations and
    /// `spare` slots more (a dense fluid's counts stray less than an ideal gas's; a full row
    /// makes every row longer, so this is about memory, not safety).
    pub fn slot_room_for(&self, packing_fraction: f64, sigma: f64, spare: f64) -> usize {
        let volume: f64 = self.axes.iter().map(|a| a.width).product();
        let mean = 6.0 * packing_fraction / std::f64::consts::PI * volume / sigma.powi(3);
        (mean + 3.0 * mean.sqrt() + spare).ceil() as usize
    }

    /// The grains in cell c's row, when slotted (without those in the overflow).
    #[inline(always)]
    fn row(&self, c: usize) -> &[u32] {
        &self.slots[c * self.room..c * self.room + self.count[c] as usize]
    }

    /// Calls `f` for each grain of cell c of a slotted grid: its row's, then its overflow's.
    #[inline(always)]
    fn for_each_slotted_in(&self, c: usize, mut f: impl FnMut(u32)) {
        self.row(c).iter().for_each(|&j| f(j));
        if self.count[c] as usize == self.room {
            self.overflow_of(c).for_each(f);
        }
    }

    /// Calls `f` for each grain of cell c, linked or slotted (outside the hot walks, which
    /// are written out for each).
    #[inline]
    fn for_each_in_cell(&self, c: usize, mut f: impl FnMut(u32)) {
        if self.slotted() {
            return self.for_each_slotted_in(c, f);
        }
        let mut j = self.head[c];
        while j != NONE {
            f(j);
            j = self.next[j as usize];
        }
    }

    /// The grains of cell c in the overflow.
    #[inline]
    fn overflow_of(&self, c: usize) -> impl Iterator<Item = u32> + '_ {
        let c = c as u32;
        self.overflow
            .iter()
            .filter(move |&&(cell, _)| cell == c)
            .map(|&(_, j)| j)
    }

    pub fn coords(&self, cell: u32) -> [usize; 3] {
        let c = cell as usize;
        let nx = self.axes[0].count;
        let ny = self.axes[1].count;
        [c % nx, (c / nx) % ny, c / (nx * ny)]
    }

    /// The coordinates of the cell next to the one at `k` across its face on axis `a` (the
    /// upper one if `upper`), and whether that face is the box's periodic edge, across which a
    /// grain comes in at the far side.
    #[inline(always)]
    pub fn across(&self, mut k: [usize; 3], a: usize, upper: bool) -> ([usize; 3], bool) {
        let count = self.axes[a].count;
        let wraps = if upper { k[a] + 1 == count } else { k[a] == 0 };
        k[a] = match (upper, wraps) {
            (true, true) => 0,
            (true, false) => k[a] + 1,
            (false, true) => count - 1,
            (false, false) => k[a] - 1,
        };
        (k, wraps)
    }

    pub fn cell_at(&self, k: [usize; 3]) -> u32 {
        (k[0] + self.axes[0].count * (k[1] + self.axes[1].count * k[2])) as u32
    }

    pub fn locate(&self, p: DVec3) -> u32 {
        self.cell_at([
            self.axes[0].index(p.x),
            self.axes[1].index(p.y),
            self.axes[2].index(p.z),
        ])
    }

    /// Puts every grain in the cell of its position.
    pub fn fill(&mut self, positions: &[DVec3]) {
        self.fill_members(positions, |_| true);
    }

    pub fn cell_of(&self, i: usize) -> u32 {
        self.cell_of[i]
    }

    fn insert(&mut self, i: u32, c: u32) {
        self.cell_of[i as usize] = c;
        if self.slotted() {
            let c = c as usize;
            if self.count[c] as usize == self.room {
                self.overflow.push((c as u32, i));
            } else {
                self.slots[c * self.room + self.count[c] as usize] = i;
                self.count[c] += 1;
            }
            return;
        }
        let h = self.head[c as usize];
        self.next[i as usize] = h;
        self.prev[i as usize] = NONE;
        if h != NONE {
            self.prev[h as usize] = i;
        }
        self.head[c as usize] = i;
    }

    fn remove(&mut self, i: u32) {
        if self.slotted() {
            let c = self.cell_of[i as usize] as usize;
            let (start, len) = (c * self.room, self.count[c] as usize);
            let row = &mut self.slots[start..start + len];
            if let Some(m) = row.iter().position(|&j| j == i) {
                crate::rows::remove_at(row, &mut self.count[c], m);
                // A full row has room again: the cell's first grain waiting in the overflow
                // (only a full row's cell has any) takes it.
                let waiting = (len == self.room)
                    .then(|| {
                        self.overflow
                            .iter()
                            .position(|&(cell, _)| cell as usize == c)
                    })
                    .flatten();
                if let Some(w) = waiting {
                    let (_, j) = self.overflow.remove(w);
                    self.slots[start + len - 1] = j;
                    self.count[c] += 1;
                }
            } else {
                let w = self.overflow.iter().position(|&e| e == (c as u32, i));
                self.overflow.remove(w.expect("a grain is in its cell"));
            }
            return;
        }
        let (p, n) = (self.prev[i as usize], self.next[i as usize]);
        if p != NONE {
            self.next[p as usize] = n;
        } else {
            self.head[self.cell_of[i as usize] as usize] = n;
        }
        if n != NONE {
            self.prev[n as usize] = p;
        }
    }

    pub fn move_to(&mut self, i: usize, c: u32) {
        self.remove(i as u32);
        self.insert(i as u32, c);
    }

    /// Calls `f(j, shift)` for every grain j in the 27 cells around the cell with coordinates
    /// `k` of a slotted grid, in the order of [`Grid::gather_slots_around`].
    fn for_each_slotted_around(&self, k: [usize; 3], mut f: impl FnMut(usize, DVec3)) {
        let [x, y, z] = self.stencil(k);
        for iz in 0..z.len {
            for iy in 0..y.len {
                let row = z.offset[iz] + y.offset[iy];
                for ix in 0..x.len {
                    let s = DVec3::new(x.shift[ix], y.shift[iy], z.shift[iz]);
                    self.for_each_slotted_in(row + x.offset[ix], |j| f(j as usize, s));
                }
            }
        }
    }

    /// Writes into `near[..len]` the entry (the grain and the image it is seen at) of every
    /// grain in the 27 cells around the cell with coordinates `k` of a slotted grid, and
    /// returns `len`: each cell's row is copied whole, eight slots at a time with its image
    /// code added, and the next row written over what lies past its grains (a full row's
    /// overflow after it). `near` is only lengthened; what lies past `len` is left over.
    ///
    /// # Safety
    /// The processor must support AVX2, and the grid must be slotted.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub unsafe fn gather_slots_around(&self, k: [usize; 3], near: &mut Vec<u32>) -> usize {
        use std::arch::x86_64::*;
        let room = self.room;
        let chunks = room.div_ceil(8);
        let most = 27 * room + 8 * chunks + self.overflow.len();
        if near.len() < most {
            near.resize(most, 0);
        }
        // Read once: as far as the compiler knows, each store through `out` may change any
        // field of the grid, which it would then read again for every cell.
        let (count, overflowing) = (self.count.as_slice(), !self.overflow.is_empty());
        let (slots, out) = (self.slots.as_ptr(), near.as_mut_ptr());
        // Cell c's row written at `len` with image code `image` added, then a full row's
        // overflow; `len` moves past them. A macro, not a closure: called through a closure
        // the walk ran 85 more instructions an event.
        macro_rules! take {
            ($c:expr, $image:expr, $len:ident) => {{
                let (c, image) = ($c, $image);
                let from = slots.wrapping_add(c * room) as *const __m256i;
                let to = out.wrapping_add($len) as *mut __m256i;
                // SAFETY: the row and the padding past the last one hold `chunks`·8 slots
                // from the row's start; `near` has room for 27 full rows, a last row's
                // `chunks`·8 and the whole overflow.
                unsafe {
                    let copy = |k: usize| {
                        let grains = _mm256_loadu_si256(from.add(k));
                        _mm256_storeu_si256(to.add(k), _mm256_or_si256(grains, image));
                    };
                    // Written out for the usual one or two chunks: a plain loop over the
                    // chunks cost 60 more instructions an event on lists.
                    copy(0);
                    if chunks > 1 {
                        copy(1);
                        for k in 2..chunks {
                            copy(k);
                        }
                    }
                }
                let held = count[c] as usize;
                $len += held;
                if overflowing && held == room {
                    let code = _mm256_extract_epi32::<0>(image) as u32;
                    for j in self.overflow_of(c) {
                        near[$len] = j | code;
                        $len += 1;
                    }
                }
            }};
        }
        let shifted =
            |code: usize| _mm256_set1_epi32((code << crate::neighbours::PLACE_BITS) as i32);
        let mut len = 0;
        let [nx, ny, nz] = [self.axes[0].count, self.axes[1].count, self.axes[2].count];
        if k[0] > 0 && k[0] + 1 < nx && k[1] > 0 && k[1] + 1 < ny && k[2] > 0 && k[2] + 1 < nz {
            // Inside the grid, as nearly every cell is: nine rows of three cells, contiguous
            // in the cell array and all at their own image, in the order of the stencil's walk
            // below without its bookkeeping, which had the gathering cost more instructions
            // than the pair tests it feeds (B1 at φ = 0.30: 13% of all instructions less).
            let image = shifted(image_code([0, 0, 0]));
            let layer = nx * ny;
            let corner = (k[0] - 1) + nx * (k[1] - 1) + layer * (k[2] - 1);
            for dz in 0..3 {
                for dy in 0..3 {
                    let row = corner + dz * layer + dy * nx;
                    for c in row..row + 3 {
                        take!(c, image, len);
                    }
                }
            }
            return len;
        }
        let [x, y, z] = self.stencil(k);
        // An image code is the sum of its axes' parts; a step of −1 adds nothing.
        let x_image = [0, 1, 2].map(|c| shifted(image_code([period_step(x.shift[c]), -1, -1])));
        for iz in 0..z.len {
            for iy in 0..y.len {
                let row = z.offset[iz] + y.offset[iy];
                let (sy, sz) = (period_step(y.shift[iy]), period_step(z.shift[iz]));
                let row_image = shifted(image_code([-1, sy, sz]));
                // Indexed: iterating the offsets and images together ran 60 more instructions
                // an event.
                #[allow(clippy::needless_range_loop)]
                for ix in 0..x.len {
                    let image = _mm256_add_epi32(x_image[ix], row_image);
                    take!(row + x.offset[ix], image, len);
                }
            }
        }
        len
    }

    /// Calls `f(j, shift)` for every grain j in the 27 cells around `cell`; `shift` is the
    /// periodic image offset to add to j's position.
    #[inline]
    pub fn for_each_neighbour(&self, cell: u32, f: impl FnMut(usize, DVec3)) {
        self.for_each_neighbour_at(self.coords(cell), f);
    }

    /// [`Grid::for_each_neighbour`] of the cell with coordinates `k`.
    #[inline(always)]
    pub fn for_each_neighbour_at(&self, k: [usize; 3], mut f: impl FnMut(usize, DVec3)) {
        if self.slotted() {
            return self.for_each_slotted_around(k, f);
        }
        // The stencil written out rather than taken from `stencil`, which costs this walk, the
        // engine's hottest loop, 0.9% more instructions per event.
        let nx = self.axes[0].count;
        let (x, y, z) = (
            self.around(0, k[0], 1),
            self.around(1, k[1], nx),
            self.around(2, k[2], nx * self.axes[1].count),
        );
        let (head, next) = (self.head.as_slice(), self.next.as_slice());
        for iz in 0..z.len {
            for iy in 0..y.len {
                let row = z.offset[iz] + y.offset[iy];
                for ix in 0..x.len {
                    let c = row + x.offset[ix];
                    let s = DVec3::new(x.shift[ix], y.shift[iy], z.shift[iz]);
                    let mut j = head[c];
                    while j != NONE {
                        f(j as usize, s);
                        j = next[j as usize];
                    }
                }
            }
        }
    }

    /// Calls `f(j)` for every grain j in the 27 cells around the cell with coordinates `k` when
    /// none of them lies across a periodic boundary or beyond a bounded edge, and returns
    /// whether it did. Such a cell's nine rows of three are contiguous in the cell array and
    /// need no image shift: the engine's hottest loop, taken for nearly every cell.
    #[inline(always)]
    pub fn for_each_neighbour_inside(&self, k: [usize; 3], mut f: impl FnMut(usize)) -> bool {
        let [nx, ny, nz] = [self.axes[0].count, self.axes[1].count, self.axes[2].count];
        if !(k[0] > 0 && k[0] + 1 < nx && k[1] > 0 && k[1] + 1 < ny && k[2] > 0 && k[2] + 1 < nz) {
            return false;
        }
        let layer = nx * ny;
        let corner = (k[0] - 1) + nx * (k[1] - 1) + layer * (k[2] - 1);
        if self.slotted() {
            for dz in 0..3 {
                for dy in 0..3 {
                    let row = corner + dz * layer + dy * nx;
                    for c in row..row + 3 {
                        self.for_each_slotted_in(c, |j| f(j as usize));
                    }
                }
            }
            return true;
        }
        let (head, next) = (self.head.as_slice(), self.next.as_slice());
        for dz in 0..3 {
            for dy in 0..3 {
                let row = corner + dz * layer + dy * nx;
                for &first in &head[row..row + 3] {
                    let mut j = first;
                    while j != NONE {
                        f(j as usize);
                        j = next[j as usize];
                    }
                }
            }
        }
        true
    }

    /// Writes into `near[..len]` the entry (as on a neighbour list: the grain and the image it
    /// is seen at) of every grain in the 27 cells around the cell with coordinates `k`, in the
    /// order of [`Grid::for_each_neighbour_at`], and returns `len` and whether every entry is
    /// seen at its own image (no cell of the 27 lies across a periodic boundary). `near` is
    /// only lengthened; what lies past `len` is left over.
    ///
    /// The grain whose neighbourhood it is comes among them: a pair test finds a grain and
    /// itself, or its own periodic image, at zero relative velocity, not approaching, and
    /// rejects it at its first comparison, which costs less than leaving it out.
    ///
    /// Each cell's first three grains are read and written without branching on whether they
    /// are there (NONE after NONE), and only a cell with a fourth takes a branch: the number of
    /// grains in a cell is as good as random, and a walk that branches on it mispredicts
    /// about once in two cells. Rows of three cells are read two at a time with AVX2: each
    /// row's three heads by one load (or gather, where the row wraps or ends), then the six
    /// cells' successors, theirs and the fourth grains, each by one gather; a 4×4 transpose
    /// puts each cell's grains in list order.
    ///
    /// # Safety
    /// The processor must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub unsafe fn gather_around(&self, k: [usize; 3], near: &mut Vec<u32>) -> (usize, bool) {
        if near.len() < 128 {
            near.resize(128, 0);
        }
        loop {
            // SAFETY: as this function's.
            if let Some(gathered) = unsafe { self.try_gather_around(k, near) } {
                return gathered;
            }
            near.resize(2 * near.len(), 0);
        }
    }

    /// [`Grid::gather_around`] into `out`, or `None` if it has too little room.
    ///
    /// # Safety
    /// As [`Grid::gather_around`].
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn try_gather_around(&self, k: [usize; 3], out: &mut [u32]) -> Option<(usize, bool)> {
        use std::arch::x86_64::*;
        let [x, y, z] = self.stencil(k);
        let (head, next) = (self.head.as_slice(), self.next.as_slice());
        let none = _mm_set1_epi32(-1);
        // The row's cells in lanes 0..x.len, the rest empty; their image codes along x.
        let lanes = _mm_cmpgt_epi32(_mm_set1_epi32(x.len as i32), _mm_set_epi32(3, 2, 1, 0));
        let x_cells = _mm_set_epi32(
            0,
            x.offset[2] as i32,
            x.offset[1] as i32,
            x.offset[0] as i32,
        );
        // An image code is the sum of its axes' parts; a step of −1 adds nothing.
        let x_code = |c: usize| image_code([period_step(x.shift[c]), -1, -1]) as i32;
        let x_code = _mm_set_epi32(0, x_code(2), x_code(1), x_code(0));
        // Along x the cells are neighbours in the array unless the row wraps or ends.
        let contiguous = x.len == 3 && x.offset[2] == x.offset[0] + 2;
        let heads = head.as_ptr() as *const i32;
        let links = next.as_ptr() as *const i32;
        let mut own = x.shift.iter().all(|&s| s == 0.0);
        // The rows of three cells: where each starts, and its image code along y and z.
        let mut rows = [(0usize, 0i32); 9];
        let mut row_count = 0;
        for iz in 0..z.len {
            for iy in 0..y.len {
                let (sy, sz) = (period_step(y.shift[iy]), period_step(z.shift[iz]));
                own &= sy == 0 && sz == 0;
                rows[row_count] = (z.offset[iz] + y.offset[iy], image_code([-1, sy, sz]) as i32);
                row_count += 1;
            }
        }
        // A row's heads in lanes 0..x.len, NONE in the others.
        let heads_of = |row: usize| {
            // SAFETY: the lanes loaded are the row's cells, which are in the grid.
            unsafe {
                if contiguous {
                    _mm_or_si128(
                        _mm_maskload_epi32(heads.add(row + x.offset[0]), lanes),
                        _mm_andnot_si128(lanes, none),
                    )
                } else {
                    let cells = _mm_add_epi32(x_cells, _mm_set1_epi32(row as i32));
                    _mm_mask_i32gather_epi32::<4>(none, heads, cells, lanes)
                }
            }
        };
        let none8 = _mm256_set1_epi32(-1);
        let has8 = |x: __m256i| _mm256_xor_si256(_mm256_cmpeq_epi32(x, none8), none8);
        // Two rows at a time, in the two halves of each vector. Each lane's grains are h, then
        // a (h's successor), then b; NONE stays NONE. The three levels of every pair of rows are
        // read first, with nothing between them that waits on a load, so that the pairs' chains
        // of loads overlap instead of each waiting for the one before.
        let pairs = row_count.div_ceil(2);
        let mut levels = [(none8, none8, none8); 5];
        for (level, pair) in levels.iter_mut().zip(rows[..row_count].chunks(2)) {
            let (first, second) = (pair[0], pair.get(1).copied());
            let h = _mm256_set_m128i(second.map_or(none, |r| heads_of(r.0)), heads_of(first.0));
            // SAFETY: only lanes holding a grain (below next.len()) are loaded.
            let a = unsafe { _mm256_mask_i32gather_epi32::<4>(none8, links, h, has8(h)) };
            // SAFETY: as above.
            let b = unsafe { _mm256_mask_i32gather_epi32::<4>(none8, links, a, has8(a)) };
            *level = (h, a, b);
        }
        let mut len = 0;
        for (&(h, a, b), pair) in levels[..pairs].iter().zip(rows[..row_count].chunks(2)) {
            if len + 24 > out.len() {
                return None;
            }
            let (first, second) = (pair[0], pair.get(1).copied());
            let (h_in, a_in, b_in) = (has8(h), has8(a), has8(b));
            // The fourth grains, whose cells go on in a loop (rare below φ ≈ 0.5). Looked
            // for only where a cell has a third: at φ = 0.30 most pairs of rows have none, the
            // branch is predicted well and saves a gather (3–5% of the time).
            let d = if _mm256_movemask_ps(_mm256_castsi256_ps(b_in)) == 0 {
                none8
            } else {
                // SAFETY: as above.
                unsafe { _mm256_mask_i32gather_epi32::<4>(none8, links, b, b_in) }
            };
            let fourth = _mm256_movemask_ps(_mm256_castsi256_ps(has8(d)));
            // Grains per cell up to three: minus the sum of the all-ones masks.
            let count = _mm256_sub_epi32(
                _mm256_setzero_si256(),
                _mm256_add_epi32(_mm256_add_epi32(h_in, a_in), b_in),
            );
            let code = _mm256_add_epi32(
                _mm256_set_m128i(x_code, x_code),
                _mm256_set_m128i(
                    _mm_set1_epi32(second.map_or(0, |r| r.1)),
                    _mm_set1_epi32(first.1),
                ),
            );
            let image = _mm256_slli_epi32::<{ crate::neighbours::PLACE_BITS as i32 }>(code);
            let (h, a, b) = (
                _mm256_or_si256(h, image),
                _mm256_or_si256(a, image),
                _mm256_or_si256(b, image),
            );
            // Transposed within each half: cell c's lane holds (h, a, b, ·), its grains first.
            let (ha_lo, bn_lo) = (_mm256_unpacklo_epi32(h, a), _mm256_unpacklo_epi32(b, none8));
            let (ha_hi, bn_hi) = (_mm256_unpackhi_epi32(h, a), _mm256_unpackhi_epi32(b, none8));
            let cells = [
                _mm256_unpacklo_epi64(ha_lo, bn_lo),
                _mm256_unpackhi_epi64(ha_lo, bn_lo),
                _mm256_unpacklo_epi64(ha_hi, bn_hi),
            ];
            let counts: [u32; 8] = std::mem::transmute::<__m256i, _>(count);
            for half in 0..pair.len() {
                for (c, grains) in cells.iter().enumerate() {
                    let grains = if half == 0 {
                        _mm256_castsi256_si128(*grains)
                    } else {
                        _mm256_extracti128_si256::<1>(*grains)
                    };
                    let lane = 4 * half + c;
                    // SAFETY: len + 4 ≤ out.len(): the pair adds at most 18 before a fourth
                    // grain, and after one the room is checked again.
                    unsafe { _mm_storeu_si128(out.as_mut_ptr().add(len) as *mut __m128i, grains) };
                    len += counts[lane] as usize;
                    if fourth & (1 << lane) != 0 {
                        let fourths: [u32; 8] = std::mem::transmute::<__m256i, _>(d);
                        let codes: [u32; 8] = std::mem::transmute::<__m256i, _>(code);
                        let mut j = fourths[lane];
                        while j != NONE {
                            *out.get_mut(len)? = entry(j as usize, codes[lane] as usize);
                            len += 1;
                            j = next[j as usize];
                        }
                        if len + 24 > out.len() {
                            return None;
                        }
                    }
                }
            }
        }
        Some((len, own))
    }

    /// Calls `f` with the first grain of each of the 27 cells around the cell with
    /// coordinates `k`, and `empty` for each cell that holds none, having started to load the
    /// grain's link: for prefetching, so without a branch on what the cells hold (which is as
    /// good as random, and would be mispredicted about once every two cells).
    #[inline]
    pub fn for_each_first_around(&self, k: [usize; 3], empty: usize, mut f: impl FnMut(usize)) {
        debug_assert!(!self.slotted(), "slotted cells are not prefetched for");
        let [x, y, z] = self.stencil(k);
        for iz in 0..z.len {
            for iy in 0..y.len {
                let row = z.offset[iz] + y.offset[iy];
                for ix in 0..x.len {
                    let j = self.head[row + x.offset[ix]];
                    let j = if j == NONE { empty } else { j as usize };
                    crate::memory::prefetch_element(&self.next, j);
                    f(j);
                }
            }
        }
    }

    /// Starts loading the heads of the 27 cells around the cell with coordinates `k`.
    #[inline]
    pub fn prefetch_heads_around(&self, k: [usize; 3]) {
        debug_assert!(!self.slotted(), "slotted cells are not prefetched for");
        let [x, y, z] = self.stencil(k);
        for iz in 0..z.len {
            for iy in 0..y.len {
                let row = z.offset[iz] + y.offset[iy];
                // A row's three heads span at most two cache lines.
                crate::memory::prefetch(&self.head[row + x.offset[0]]);
                crate::memory::prefetch(&self.head[row + x.offset[x.len - 1]]);
            }
        }
    }

    /// Whether none of the 27 cells around the cell with coordinates `k` lies across a periodic
    /// face, so that every grain in them is seen at its own position.
    #[inline]
    pub fn sees_no_image_around(&self, k: [usize; 3]) -> bool {
        self.axes
            .iter()
            .zip(k)
            .all(|(axis, k)| !axis.periodic || (k > 0 && k + 1 < axis.count))
    }

    /// Starts loading grain `i`'s links in its cell, which moving it to another cell rewrites.
    #[inline]
    pub fn prefetch_links_of(&self, i: usize) {
        crate::memory::prefetch_element(&self.prev, i);
        crate::memory::prefetch_element(&self.next, i);
    }

    /// Starts loading which cell grain `i` is in.
    #[inline]
    pub fn prefetch_cell_of(&self, i: usize) {
        crate::memory::prefetch(&self.cell_of[i]);
    }

    /// The 27 cells around the cell with coordinates `k`, axis by axis, with offsets in the
    /// cell array (for the prefetches and the gathering; the neighbour walk writes it out).
    #[inline(always)]
    fn stencil(&self, k: [usize; 3]) -> [Around; 3] {
        let nx = self.axes[0].count;
        [
            self.around(0, k[0], 1),
            self.around(1, k[1], nx),
            self.around(2, k[2], nx * self.axes[1].count),
        ]
    }

    /// The cells next to coordinate `k` along axis `a`, and k's own, in increasing order.
    #[inline(always)]
    fn around(&self, a: usize, k: usize, stride: usize) -> Around {
        let axis = &self.axes[a];
        if k > 0 && k + 1 < axis.count {
            // Inside the grid, which is nearly every cell.
            return Around {
                offset: [(k - 1) * stride, k * stride, (k + 1) * stride],
                shift: [0.0; 3],
                len: 3,
            };
        }
        let mut around = Around {
            offset: [0; 3],
            shift: [0.0; 3],
            len: 0,
        };
        let mut seen = [usize::MAX; 3];
        for d in [-1i64, 0, 1] {
            let m = k as i64 + d;
            let (m, s) = if m < 0 {
                if !axis.periodic {
                    continue;
                }
                (m + axis.count as i64, -axis.length)
            } else if m >= axis.count as i64 {
                if !axis.periodic {
                    continue;
                }
                (m - axis.count as i64, axis.length)
            } else {
                (m, 0.0)
            };
            // A periodic axis with fewer than three cells would visit a cell twice.
            if seen[..around.len].contains(&(m as usize)) {
                continue;
            }
            seen[around.len] = m as usize;
            around.offset[around.len] = m as usize * stride;
            around.shift[around.len] = s;
            around.len += 1;
        }
        around
    }
}

/// ⌊x⌋ for |x| < 2⁶³, without the library call `f64::floor` is on baseline x86-64: the
/// truncation, one less where it rounded a negative x up.
#[inline(always)]
fn floor_to_i64(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

/// Up to three cells along one axis: their offsets in the cell array (index × stride) and the
/// periodic image shift of each.
struct Around {
    offset: [usize; 3],
    shift: [f64; 3],
    len: usize,
}

impl Grid {
    /// Calls `f(j, shift)` for every grain j in the cells that meet the box [lo, hi] (bounds
    /// may be infinite along bounded axes); `shift` is the periodic image offset to add to j's
    /// position. A periodic range longer than the period visits more than one image of a cell.
    pub fn for_each_in_region(&self, lo: [f64; 3], hi: [f64; 3], mut f: impl FnMut(usize, DVec3)) {
        let mut first = [0i64; 3];
        let mut last = [0i64; 3];
        for a in 0..3 {
            let axis = &self.axes[a];
            if axis.periodic {
                first[a] = floor_to_i64((lo[a] - axis.origin) / axis.width);
                last[a] = floor_to_i64((hi[a] - axis.origin) / axis.width);
            } else {
                first[a] = axis.index(lo[a]) as i64;
                last[a] = axis.index(hi[a]) as i64;
            }
        }
        // The region's first cell along each axis and the periods its image is shifted by;
        // the next cells follow by steps, without a division per cell.
        let start = |a: usize| -> (usize, i64) {
            let axis = &self.axes[a];
            if axis.periodic {
                let count = axis.count as i64;
                (
                    first[a].rem_euclid(count) as usize,
                    first[a].div_euclid(count),
                )
            } else {
                (first[a] as usize, 0)
            }
        };
        let step = |a: usize, (k, images): (usize, i64)| {
            if k + 1 == self.axes[a].count {
                (0, images + 1)
            } else {
                (k + 1, images)
            }
        };
        let shift = |a: usize, images: i64| images as f64 * self.axes[a].length;
        let (nx, ny) = (self.axes[0].count, self.axes[1].count);
        let mut at_z = start(2);
        for _ in first[2]..=last[2] {
            let mut at_y = start(1);
            for _ in first[1]..=last[1] {
                let row = nx * (at_y.0 + ny * at_z.0);
                let mut at_x = start(0);
                for _ in first[0]..=last[0] {
                    let c = row + at_x.0;
                    let s = DVec3::new(shift(0, at_x.1), shift(1, at_y.1), shift(2, at_z.1));
                    self.for_each_in_cell(c, |j| f(j as usize, s));
                    at_x = step(0, at_x);
                }
                at_y = step(1, at_y);
            }
            at_z = step(2, at_z);
        }
    }

    /// The box of cell `cell` (infinite at the ends of bounded axes).
    pub fn bounds(&self, cell: u32) -> ([f64; 3], [f64; 3]) {
        let k = self.coords(cell);
        let lo = [0, 1, 2].map(|a| self.axes[a].lower(k[a]));
        let hi = [0, 1, 2].map(|a| self.axes[a].upper(k[a]));
        (lo, hi)
    }

    /// Why this grid, as read back from a file, is not a grid whose cells hold exactly the
    /// grains among `n` for which `member` holds, each once, if it is not.
    pub(crate) fn check(
        &self,
        n: usize,
        member: impl Fn(usize) -> bool,
    ) -> std::result::Result<(), String> {
        let cells = self.axes.iter().try_fold(1usize, |product, axis| {
            (axis.count > 0)
                .then(|| product.checked_mul(axis.count))
                .flatten()
        });
        if self.slotted() {
            return self.check_slots(cells, n, member);
        }
        if cells != Some(self.head.len()) {
            return Err("the cell grid's size does not match its axes".into());
        }
        if self.next.len() != n || self.prev.len() != n || self.cell_of.len() != n {
            return Err(format!("the cell grid does not list {n} grains"));
        }
        let mut seen = vec![false; n];
        for (c, &head) in self.head.iter().enumerate() {
            let (mut before, mut j) = (NONE, head);
            while j != NONE {
                let i = j as usize;
                if i >= n || seen[i] || self.cell_of[i] as usize != c || self.prev[i] != before {
                    return Err(format!("the list of grains in cell {c} is broken"));
                }
                seen[i] = true;
                (before, j) = (j, self.next[i]);
            }
        }
        match (0..n).find(|&i| seen[i] != member(i)) {
            Some(i) => Err(format!("grain {i} is not in the cells it belongs to")),
            None => Ok(()),
        }
    }

    /// [`Grid::check`] of a slotted grid of `cells` cells.
    fn check_slots(
        &self,
        cells: Option<usize>,
        n: usize,
        member: impl Fn(usize) -> bool,
    ) -> std::result::Result<(), String> {
        let linked = self.head.len() + self.next.len() + self.prev.len();
        if cells != Some(self.count.len())
            || self.slots.len() != self.count.len() * self.room + SLOT_PADDING
            || linked != 0
            || !self.room.is_multiple_of(4)
        {
            return Err("the cell grid's size does not match its axes".into());
        }
        if self.cell_of.len() != n {
            return Err(format!("the cell grid does not list {n} grains"));
        }
        let mut seen = vec![false; n];
        for c in 0..self.count.len() {
            if self.count[c] as usize > self.room {
                return Err(format!("the list of grains in cell {c} is broken"));
            }
            for &j in self.row(c) {
                let i = j as usize;
                if i >= n || seen[i] || self.cell_of[i] as usize != c {
                    return Err(format!("the list of grains in cell {c} is broken"));
                }
                seen[i] = true;
            }
        }
        for &(c, j) in &self.overflow {
            let (c, i) = (c as usize, j as usize);
            let full = self
                .count
                .get(c)
                .is_some_and(|&len| len as usize == self.room);
            if !full || i >= n || seen[i] || self.cell_of[i] as usize != c {
                return Err(format!("the overflow of cell {c} is broken"));
            }
            seen[i] = true;
        }
        match (0..n).find(|&i| seen[i] != member(i)) {
            Some(i) => Err(format!("grain {i} is not in the cells it belongs to")),
            None => Ok(()),
        }
    }

    /// Follows the grains to new storage places (grain `old` is now `new_of_old[old]`), keeping
    /// every cell's list in the same order of grains.
    pub fn relabel(&mut self, new_of_old: &[u32]) {
        if self.slotted() {
            for (c, &len) in self.count.iter().enumerate() {
                for j in &mut self.slots[c * self.room..c * self.room + len as usize] {
                    *j = new_of_old[*j as usize];
                }
            }
            for (_, j) in &mut self.overflow {
                *j = new_of_old[*j as usize];
            }
            let mut cell_of = vec![NONE; new_of_old.len()];
            for (old, &new) in new_of_old.iter().enumerate() {
                cell_of[new as usize] = self.cell_of[old];
            }
            self.cell_of = cell_of;
            return;
        }
        let map = |j: u32| {
            if j == NONE {
                NONE
            } else {
                new_of_old[j as usize]
            }
        };
        for h in &mut self.head {
            *h = map(*h);
        }
        let n = new_of_old.len();
        let (mut next, mut prev, mut cell_of) = (vec![NONE; n], vec![NONE; n], vec![NONE; n]);
        for (old, &new) in new_of_old.iter().enumerate() {
            let new = new as usize;
            next[new] = map(self.next[old]);
            prev[new] = map(self.prev[old]);
            cell_of[new] = self.cell_of[old];
        }
        (self.next, self.prev, self.cell_of) = (next, prev, cell_of);
    }

    /// Puts only the grains for which `member` holds in their cells.
    pub fn fill_members(&mut self, positions: &[DVec3], member: impl Fn(usize) -> bool) {
        let n = positions.len();
        self.head.fill(NONE);
        self.next = vec![NONE; n];
        self.prev = vec![NONE; n];
        self.cell_of = vec![NONE; n];
        for (i, p) in positions.iter().enumerate() {
            if member(i) {
                let c = self.locate(*p);
                self.insert(i as u32, c);
            }
        }
    }
}

/// Largest overlap (in σ) among `positions` with radii `radii`, and the pair that has it.
pub fn largest_overlap(scene: &Scene, positions: &[DVec3], radii: &[f64]) -> (f64, usize, usize) {
    let mut grid = Grid::new(
        scene,
        2.0 * radii.iter().cloned().fold(0.0, f64::max).max(1e-300),
    );
    grid.fill(positions);
    let mut worst = (0.0, 0, 0);
    for i in 0..positions.len() {
        grid.for_each_neighbour(grid.cell_of(i), |j, shift| {
            if j > i {
                let d = (positions[j] + shift - positions[i]).length();
                let overlap = radii[i] + radii[j] - d;
                if overlap > worst.0 {
                    worst = (overlap, i, j);
                }
            }
        });
    }
    worst
}

/// Overlap allowed in an initial configuration: grains may be created exactly touching.
pub const INITIAL_OVERLAP_TOLERANCE: f64 = 1e-10;

pub fn check_overlaps(scene: &Scene) -> Result<()> {
    let g = &scene.grains;
    let positions: Vec<DVec3> = g.positions.iter().map(|p| DVec3::from_array(*p)).collect();
    let radii: Vec<f64> = g
        .species
        .iter()
        .map(|&s| scene.species[s as usize].radius())
        .collect();
    if positions.is_empty() {
        return Ok(());
    }
    let (overlap, first, second) = largest_overlap(scene, &positions, &radii);
    if overlap > INITIAL_OVERLAP_TOLERANCE {
        return Err(Error::Overlap {
            first,
            second,
            overlap,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::shift_code;

    /// The floor without `floor`, and a cell index without it, agree with `f64::floor` at
    /// integers, just off them on both sides, at zero of either sign, and at random values.
    #[test]
    fn floors_without_the_library_call_are_the_floor() {
        let mut rng = crate::rng::Rng::new(3);
        let mut values = vec![0.0, -0.0, 1e-300, -1e-300, 0.5, -0.5, 1e15, -1e15];
        for k in -50..50 {
            let x = k as f64;
            values.extend([x, x.next_up(), x.next_down()]);
        }
        values.extend((0..10_000).map(|_| (rng.uniform() - 0.5) * 1e4));
        let axis = Axis::new(-3.0, 37.0, 1.3, true);
        for x in values {
            assert_eq!(floor_to_i64(x), x.floor() as i64, "{x}");
            let by_floor = ((x - axis.origin) / axis.width).floor();
            let index = if by_floor < 0.0 {
                0
            } else {
                (by_floor as usize).min(axis.count - 1)
            };
            assert_eq!(axis.index(x), index, "{x}");
        }
        assert_eq!(axis.index(f64::NEG_INFINITY), 0);
        assert_eq!(axis.index(f64::INFINITY), axis.count - 1);
    }

    /// A grid of `counts` cells of width 1 (periodic where asked) holding `n` grains, crowded
    /// into a few cells so that some hold four and more.
    fn crowded_grid(counts: [usize; 3], periodic: [bool; 3], n: usize, seed: u64) -> Grid {
        let mut state = seed;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let axes = [0, 1, 2].map(|a| Axis::new(0.0, counts[a] as f64, 1.0, periodic[a]));
        let cells = counts.iter().product();
        let mut grid = Grid {
            axes,
            head: vec![NONE; cells],
            next: Vec::new(),
            prev: Vec::new(),
            room: 0,
            count: Vec::new(),
            slots: Vec::new(),
            overflow: Vec::new(),
            cell_of: Vec::new(),
        };
        let positions: Vec<DVec3> = (0..n)
            .map(|_| {
                // Half the grains in a corner of the grid, a quarter of its cells.
                let crowd = uniform() < 0.5;
                DVec3::from_array([0, 1, 2].map(|a| {
                    let x = uniform() * counts[a] as f64;
                    if crowd {
                        x * 0.5
                    } else {
                        x
                    }
                }))
            })
            .collect();
        grid.fill(&positions);
        grid
    }

    /// The four-wide pair tests take grains in the order gathered, so the gathering must keep
    /// the walk's order (it decides between contacts at exactly equal times).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn gathering_a_neighbourhood_lists_what_the_walk_visits_in_its_order() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let shapes = [
            ([6, 5, 7], [true, true, true]),
            ([6, 5, 7], [false, true, false]),
            ([4, 3, 5], [false, false, false]),
            ([2, 1, 5], [true, true, true]),
            ([9, 9, 3], [true, false, true]),
        ];
        let mut crowded_cells = 0;
        for (s, (counts, periodic)) in shapes.into_iter().enumerate() {
            for n in [1, 7, 40, 200] {
                let grid = crowded_grid(counts, periodic, n, 17 + s as u64 * 1000 + n as u64);
                crowded_cells += (0..grid.cell_count())
                    .filter(|&c| {
                        let mut count = 0;
                        let mut j = grid.head[c];
                        while j != NONE {
                            count += 1;
                            j = grid.next[j as usize];
                        }
                        count >= 4
                    })
                    .count();
                let mut near = Vec::new();
                for i in 0..n {
                    let k = grid.coords(grid.cell_of(i));
                    let mut walked = Vec::new();
                    let own = (0..3).all(|a| {
                        let around = grid.around(a, k[a], 1);
                        around.shift[..around.len].iter().all(|&s| s == 0.0)
                    });
                    grid.for_each_neighbour_at(k, |j, shift| {
                        walked.push(entry(j, shift_code(shift)))
                    });
                    // SAFETY: the processor has AVX2.
                    let (len, gathered_own) = unsafe { grid.gather_around(k, &mut near) };
                    assert_eq!(gathered_own, own, "grain {i} in cell {k:?} of {counts:?}");
                    assert_eq!(&near[..len], &walked[..], "grain {i} in cell {k:?}");
                }
            }
        }
        assert!(crowded_cells > 10, "{crowded_cells} cells hold four grains");
    }

    /// Slotting keeps each cell's grains in their order; after grains move (a crowd
    /// outgrowing its row into the overflow) and are stored in a new order, the grid still
    /// holds every grain once, in the cell it was moved to, the slotted walks visit the
    /// grains the linked ones do, and the eight-wide gathering lists what the slotted walk
    /// visits, in its order.
    #[test]
    fn slotted_cells_keep_their_grains_and_gather_what_the_walk_visits() {
        let shapes = [
            ([6, 5, 7], [true, true, true]),
            ([4, 3, 5], [false, false, false]),
            ([2, 1, 5], [true, true, true]),
        ];
        for (s, (counts, periodic)) in shapes.into_iter().enumerate() {
            for n in [1, 40, 200] {
                let mut grid = crowded_grid(counts, periodic, n, 5 + s as u64 * 100 + n as u64);
                let mut slotted = grid.clone();
                slotted.file_in_slots(4);
                assert!(slotted.slotted() && !grid.slotted());
                assert_eq!(slotted.check(n, |_| true), Ok(()));
                for i in 0..n {
                    let k = grid.coords(grid.cell_of(i));
                    let (mut linked, mut rows) = (Vec::new(), Vec::new());
                    grid.for_each_neighbour_at(k, |j, s| linked.push((j, s)));
                    slotted.for_each_slotted_around(k, |j, s| rows.push((j, s)));
                    assert_eq!(rows, linked, "grain {i}");
                }
                let room = slotted.room;
                let cells = grid.cell_count() as u64;
                let mut state = 99 + n as u64;
                let mut draw = |m: u64| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                    (state >> 33) % m
                };
                // Most moves go into cell 0 or into the cell at (1, 1, 1), inside the grid where
                // it has three cells or more along every axis (whose gathering takes another
                // path), so that their rows outgrow their room.
                let inner = grid.cell_at(counts.map(|c| 1.min(c - 1))) as u64;
                for _ in 0..4 * n {
                    let i = draw(n as u64) as usize;
                    let c = match draw(4) {
                        0 => 0,
                        1 => inner,
                        _ => draw(cells),
                    };
                    slotted.move_to(i, c as u32);
                    grid.move_to(i, c as u32);
                }
                assert_eq!(slotted.check(n, |_| true), Ok(()));
                assert_eq!(slotted.room, room);
                assert!(
                    n < 40 || !slotted.overflow.is_empty(),
                    "no overflow of {n} grains"
                );
                assert!((0..n).all(|i| slotted.cell_of(i) == grid.cell_of(i)));
                // Rows lose grains by swapping in their last one, linked cells take new ones
                // first: the same grains, in another order.
                for i in 0..n {
                    let k = grid.coords(grid.cell_of(i));
                    let (mut linked, mut rows) = (Vec::new(), Vec::new());
                    grid.for_each_neighbour_at(k, |j, s| linked.push((j, shift_code(s))));
                    slotted.for_each_neighbour_at(k, |j, s| rows.push((j, shift_code(s))));
                    let (mut linked_inside, mut rows_inside) = (Vec::new(), Vec::new());
                    let inside = grid.for_each_neighbour_inside(k, |j| linked_inside.push(j));
                    let rows_are_inside =
                        slotted.for_each_neighbour_inside(k, |j| rows_inside.push(j));
                    for list in [&mut linked, &mut rows] {
                        list.sort_unstable();
                    }
                    for list in [&mut linked_inside, &mut rows_inside] {
                        list.sort_unstable();
                    }
                    assert_eq!(rows, linked, "grain {i}");
                    assert_eq!((rows_are_inside, &rows_inside), (inside, &linked_inside));
                }
                let new_of_old: Vec<u32> = (0..n as u32).rev().collect();
                slotted.relabel(&new_of_old);
                assert_eq!(slotted.check(n, |_| true), Ok(()));
                assert!((0..n).all(|i| slotted.cell_of(n - 1 - i) == grid.cell_of(i)));
                // Slotting a slotted grid again, with more room, takes the overflow in.
                let mut roomier = slotted.clone();
                roomier.file_in_slots(4 * room);
                assert_eq!(roomier.check(n, |_| true), Ok(()));
                assert!(roomier.overflow.len() < slotted.overflow.len() || n < 40);
                assert!((0..n).all(|i| roomier.cell_of(i) == slotted.cell_of(i)));
                #[cfg(target_arch = "x86_64")]
                if is_x86_feature_detected!("avx2") {
                    let mut near = Vec::new();
                    for i in 0..n {
                        let k = slotted.coords(slotted.cell_of(i));
                        let mut walked = Vec::new();
                        slotted.for_each_slotted_around(k, |j, s| {
                            walked.push(entry(j, shift_code(s)))
                        });
                        // SAFETY: the processor has AVX2 and the grid is slotted.
                        let len = unsafe { slotted.gather_slots_around(k, &mut near) };
                        assert_eq!(&near[..len], &walked[..], "grain {i} in cell {k:?}");
                    }
                }
            }
        }
    }
}
