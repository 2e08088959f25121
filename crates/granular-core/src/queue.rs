//! The event queue: one entry per grain (its earliest predicted event), ordered by (time, id).
//!
//! A calendar queue (Brown 1988, with the ordered near future of Paul 2007): time is cut into
//! buckets of equal width, each an unordered block of the grains whose next event falls in it.
//! Only the current bucket is kept ordered, in a short array sorted latest first, so that the
//! earliest event is the last entry; events beyond the last bucket wait in an unordered far
//! list until the calendar is rebuilt. (For prefetching, the next buckets may join the array
//! early, before the current one is used up: see [`EventQueue::upcoming`].) Re-scheduling a
//! grain is O(1) outside the current bucket, where nearly all new events land, instead of
//! O(log N) through a heap that outgrows the cache. The current bucket holds a handful of
//! events, and what leaves it is nearly always its earliest, taken off the end: a sorted array
//! does that with no sifting and no index of each grain's place in it. Bucket numbers grow with
//! time, so every grain in the current bucket comes before every grain in a block, and its
//! (time, id) order makes the queue pop in exactly the order of any other correct priority
//! queue: ties go by the grain's id, which keeps runs deterministic however the grains are laid
//! out in memory, and the bucket width (chosen from the pending times whenever the calendar is
//! rebuilt) never changes a trajectory.
//!
//! A bucket's block names its grains and nothing else: a grain's time is read when its bucket
//! opens. Adding a grain writes one line, the block, wherever the bucket lies in memory (a
//! list linked through the grains wrote two, the first grain's and the new one's). A grain
//! re-scheduled out of a bucket is not taken out: each grain records where its entry is, and
//! an entry that disagrees has gone stale and is skipped when its bucket opens. A grain leaves
//! a bucket early when a prediction finds it a contact before its own event: in B1, 21–31% of
//! the entries a bucket opens with are stale, and skipping them costs less than unlinking did.
//! In a large scene that one line comes from memory, so re-scheduling only asks for it and
//! records where the grain now is; the block is written at the next re-scheduling, or before
//! any bucket opens, which is the first time a block is read.

use serde::{Deserialize, Serialize};

const NONE: u32 = u32::MAX;

/// Where a grain's entry is when it is in the current bucket's array (otherwise its bucket's
/// index, or [`FAR`]).
const NEAR: u32 = u32::MAX - 1;

/// Where a grain's entry is when it is in the far list.
const FAR: u32 = u32::MAX - 2;

/// Events per bucket aimed for near the current time.
const PER_BUCKET: f64 = 4.0;

/// Grains whose times set the bucket width when the calendar is rebuilt.
const SAMPLE: usize = 1024;

/// The current bucket may grow to this before the calendar is rebuilt with finer buckets.
const NEAR_LIMIT: usize = 64;

/// Grains a block holds: a block is then 32 bytes, half a cache line.
const BLOCK_GRAINS: usize = 6;

/// What the queue keeps of a grain, in one record so that re-scheduling a grain, and opening
/// the bucket it is entered in, read one cache line of it instead of one for each field. The
/// owner's tag rides along: what the owner reads of a grain whenever it re-schedules it then
/// comes in the same line. Two records share a line and none straddles two.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Slot<T> {
    /// Its event time.
    time: f64,
    /// Its id, which breaks ties.
    id: u32,
    /// Where its entry is: [`NEAR`], [`FAR`] or its bucket's index. Any other entry that names
    /// the grain is stale.
    at: u32,
    /// The owner's record of the grain; the queue never reads it.
    tag: T,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    time: f64,
    id: u32,
    grain: u32,
}

impl Entry {
    #[inline]
    fn before(&self, other: &Entry) -> bool {
        self.time < other.time || (self.time == other.time && self.id < other.id)
    }
}

/// The order of the current bucket's array: [`Entry::before`]'s, latest first.
#[inline]
fn latest_first(a: &Entry, b: &Entry) -> std::cmp::Ordering {
    if b.before(a) {
        std::cmp::Ordering::Less
    } else if a.before(b) {
        std::cmp::Ordering::Greater
    } else {
        std::cmp::Ordering::Equal
    }
}

/// The grains of a bucket, or of the part of it that did not fit into the bucket's own block.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Block {
    len: u32,
    /// The spilled block that holds the bucket's earlier grains, or NONE.
    more: u32,
    grains: [u32; BLOCK_GRAINS],
}

const EMPTY: Block = Block {
    len: 0,
    more: NONE,
    grains: [NONE; BLOCK_GRAINS],
};

/// Where a grain's entry belongs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Holder {
    Near,
    Bucket(usize),
    Far,
}

/// A queue of the grains' next events, by where each grain is stored, each with a tag of type
/// `T` that the owner reads and writes and the queue only carries (and moves with the grain
/// in [`relabel`](Self::relabel)).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(into = "Pending<T>", try_from = "Pending<T>")]
#[serde(bound(
    serialize = "T: Copy + Serialize",
    deserialize = "T: Copy + Deserialize<'de>"
))]
pub struct EventQueue<T: Copy> {
    /// Each grain's time, id, entry and tag, by storage place.
    slots: Vec<Slot<T>>,
    /// Each bucket's block; a power of two of them, used round the calendar.
    buckets: Vec<Block>,
    /// Blocks that filled, chained from their bucket's block; `free` lists those unused.
    spilled: Vec<Block>,
    free: Vec<u32>,
    /// Grains beyond the last bucket (and stale entries, cleared when the calendar is rebuilt).
    far: Vec<u32>,
    /// The current bucket's entries, latest first: the earliest event is the last, and never a
    /// tombstone (an entry of grain `NONE`, left where a grain was taken off before its turn).
    near: Vec<Entry>,
    width: f64,
    /// 1 / width: a bucket number is then a multiplication, quicker than a division, on the
    /// path of every re-scheduling.
    per_width: f64,
    /// Bucket number (time / width, rounded down) of the current bucket.
    current: i64,
    /// First bucket number the far list holds.
    horizon: i64,
    /// Size of the current bucket that triggers a rebuild.
    near_limit: usize,
    /// A grain entered in a bucket whose block does not name it yet, and the bucket (or
    /// NONE): entering it only starts loading the block, a line as good as random, and the
    /// grain is written in at the next entry in a bucket or before any bucket is opened, so
    /// that the work between (in the engine, the next prediction or event) overlaps the wait.
    unfiled: (u32, u32),
}

/// What a queue is, stored: the event time, id and tag of each grain. The calendar is rebuilt
/// from them, so a stored queue never disagrees with itself.
#[derive(Serialize, Deserialize)]
struct Pending<T> {
    time: Vec<f64>,
    id: Vec<u32>,
    tag: Vec<T>,
}

impl<T: Copy> From<EventQueue<T>> for Pending<T> {
    fn from(q: EventQueue<T>) -> Pending<T> {
        Pending {
            time: q.slots.iter().map(|s| s.time).collect(),
            id: q.slots.iter().map(|s| s.id).collect(),
            tag: q.slots.iter().map(|s| s.tag).collect(),
        }
    }
}

/// A stored queue is laid out only if it can be: a time and an id for each grain, and no
/// time that is not a number (which no order holds), so that a damaged file is refused by
/// name instead of breaking the calendar as it is rebuilt.
impl<T: Copy> TryFrom<Pending<T>> for EventQueue<T> {
    type Error = String;

    fn try_from(p: Pending<T>) -> Result<EventQueue<T>, String> {
        if p.time.len() != p.id.len() || p.time.len() != p.tag.len() {
            return Err(format!(
                "the event queue holds {} times, {} ids and {} tags",
                p.time.len(),
                p.id.len(),
                p.tag.len()
            ));
        }
        if let Some(i) = p.time.iter().position(|t| t.is_nan()) {
            return Err(format!("the event queue's time {i} is not a number"));
        }
        Ok(EventQueue::with_times(p.time, p.id, p.tag))
    }
}

impl<T: Copy> EventQueue<T> {
    /// A queue of `n` grains with ids 0, 1, …, all scheduled at +∞, each tagged `tag`.
    pub fn new(n: usize, tag: T) -> EventQueue<T> {
        EventQueue::with_times(
            vec![f64::INFINITY; n],
            (0..n as u32).collect(),
            vec![tag; n],
        )
    }

    fn with_times(time: Vec<f64>, id: Vec<u32>, tag: Vec<T>) -> EventQueue<T> {
        let buckets = (time.len() / 4).max(16).next_power_of_two();
        let slots = time
            .into_iter()
            .zip(id)
            .zip(tag)
            .map(|((time, id), tag)| Slot {
                time,
                id,
                at: NONE,
                tag,
            })
            .collect();
        let mut q = EventQueue {
            slots,
            buckets: vec![EMPTY; buckets],
            spilled: Vec::new(),
            free: Vec::new(),
            far: Vec::new(),
            near: Vec::new(),
            width: 1.0,
            per_width: 1.0,
            current: 0,
            horizon: 0,
            near_limit: NEAR_LIMIT,
            unfiled: (NONE, NONE),
        };
        q.rebuild();
        q
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Bytes held by the calendar.
    pub fn bytes(&self) -> usize {
        use std::mem::{size_of, size_of_val};
        size_of_val(&self.slots[..])
            + size_of_val(&self.buckets[..])
            + self.spilled.capacity() * size_of::<Block>()
            + self.free.capacity() * size_of::<u32>()
            + self.far.capacity() * size_of::<u32>()
            + self.near.capacity() * size_of::<Entry>()
    }

    /// The grain with the earliest event, and its time (+∞ when no grain has an event).
    #[inline]
    pub fn peek(&mut self) -> Option<(usize, f64)> {
        if self.near.is_empty() && !self.open_next() {
            let far = self
                .far
                .iter()
                .rev()
                .find(|&&g| self.slots[g as usize].at == FAR);
            return far.map(|&g| (g as usize, f64::INFINITY));
        }
        let e = self.near[self.near.len() - 1];
        Some((e.grain as usize, e.time))
    }

    /// The grains whose events most likely come next after the earliest, in their order, for
    /// prefetching: the current bucket's next `K` after its earliest. So that there are `K`,
    /// the next buckets are opened early while the current one holds no more than `K`
    /// entries: every grain of the array still comes before every grain of a block, so the
    /// queue pops in the same order, and the guess is exact but for events entered later.
    /// The records of the next bucket's grains, which its opening reads, are asked for while
    /// the array holds up to two entries more.
    #[inline]
    pub fn upcoming<const K: usize>(&mut self) -> [Option<usize>; K] {
        while self.near.len() <= K && self.current + 1 < self.horizon {
            self.current += 1;
            self.open_current();
        }
        if self.near.len() <= K + 2 && self.current + 1 < self.horizon {
            self.for_each_named(self.index(self.current + 1), |g| {
                crate::memory::prefetch(&self.slots[g as usize])
            });
        }
        let mut grains = [None; K];
        let ahead = self.near.iter().rev().skip(1).filter(|e| e.grain != NONE);
        for (slot, e) in grains.iter_mut().zip(ahead) {
            *slot = Some(e.grain as usize);
        }
        grains
    }

    /// Calls `f` with each grain that bucket `b`'s blocks name, stale or not.
    #[inline]
    fn for_each_named(&self, b: usize, mut f: impl FnMut(u32)) {
        let mut block = &self.buckets[b];
        loop {
            block.grains[..block.len as usize]
                .iter()
                .for_each(|&g| f(g));
            if block.more == NONE {
                return;
            }
            block = &self.spilled[block.more as usize];
        }
    }

    /// Starts loading what re-scheduling grain `i` reads.
    #[inline]
    pub fn prefetch(&self, i: usize) {
        crate::memory::prefetch(&self.slots[i]);
    }

    /// Opens the next bucket that holds a grain, rebuilding the calendar when the last one is
    /// used up; false when no grain has a finite time. Rare (every few events), so kept out of
    /// line.
    #[inline(never)]
    fn open_next(&mut self) -> bool {
        while self.near.is_empty() {
            if self.current + 1 < self.horizon {
                self.current += 1;
                self.open_current();
            } else {
                self.rebuild();
                if self.near.is_empty() {
                    return false;
                }
            }
        }
        true
    }

    pub fn time(&self, i: usize) -> f64 {
        self.slots[i].time
    }

    /// Id of the grain at place i: the queue keeps it for its tie-breaks, and it is the only
    /// copy.
    #[inline]
    pub fn id(&self, i: usize) -> u32 {
        self.slots[i].id
    }

    /// Ids of the grains by place.
    pub fn ids(&self) -> impl ExactSizeIterator<Item = u32> + '_ {
        self.slots.iter().map(|s| s.id)
    }

    /// The tag of the grain at place i.
    #[inline(always)]
    pub fn tag(&self, i: usize) -> &T {
        &self.slots[i].tag
    }

    /// The tag of the grain at place i, to change.
    #[inline(always)]
    pub fn tag_mut(&mut self, i: usize) -> &mut T {
        &mut self.slots[i].tag
    }

    /// The tags by place, to change.
    pub fn tags_mut(&mut self) -> impl ExactSizeIterator<Item = &mut T> + '_ {
        self.slots.iter_mut().map(|s| &mut s.tag)
    }

    /// Re-schedules grain `i` at time `t`. Kept out of line: one copy serves every caller,
    /// and `benchmarks/callgrind_account.py` counts the queue by this function's name.
    #[inline(never)]
    pub fn schedule(&mut self, i: usize, t: f64) {
        let to = self.holder(t);
        let slot = &mut self.slots[i];
        let old = slot.time;
        slot.time = t;
        if slot.at == NEAR {
            self.take_from_near(i, old);
        }
        self.attach(i, to);
        if self.near.len() > self.near_limit {
            self.rebuild();
        }
    }

    /// Follows the grains to new storage places: grain `old` is now stored at `new_of_old[old]`.
    pub fn relabel(&mut self, new_of_old: &[u32]) {
        let mut slots = self.slots.clone();
        for (old, &new) in new_of_old.iter().enumerate() {
            slots[new as usize] = self.slots[old];
        }
        self.slots = slots;
        self.rebuild();
    }

    /// Subtracts `shift` from every time. Rounding is monotone, so the order holds.
    pub fn shift_times(&mut self, shift: f64) {
        for s in &mut self.slots {
            s.time -= shift;
        }
        self.rebuild();
    }

    /// Why this queue, as read back from a file, does not hold the grains with event times
    /// `times` (by storage place), if it does not. With `earlier_allowed` a grain may be
    /// queued before its event time (on neighbour lists, where it leaves its skin first).
    /// Its ids are checked against the places of the grains by their owner.
    pub(crate) fn check(&self, times: &[f64], earlier_allowed: bool) -> Result<(), String> {
        let n = times.len();
        if self.slots.len() != n {
            return Err(format!(
                "the event queue holds {} entries for {n} grains",
                self.slots.len()
            ));
        }
        for (i, (queued, &due)) in self.slots.iter().map(|s| s.time).zip(times).enumerate() {
            let fits = queued.to_bits() == due.to_bits() || (earlier_allowed && queued < due);
            if !fits {
                return Err(format!(
                    "queue entry {i} does not match the events of the grains"
                ));
            }
        }
        Ok(())
    }

    #[inline]
    fn bucket(&self, t: f64) -> i64 {
        // Rounds towards zero and saturates far beyond any horizon: monotone in t, which is
        // all the order needs (floor would be a library call on baseline x86-64).
        (t * self.per_width) as i64
    }

    /// Index of bucket number `b` in the calendar.
    #[inline]
    fn index(&self, b: i64) -> usize {
        b as usize & (self.buckets.len() - 1)
    }

    #[inline]
    fn holder(&self, t: f64) -> Holder {
        if t == f64::INFINITY {
            return Holder::Far;
        }
        let b = self.bucket(t);
        if b <= self.current {
            Holder::Near
        } else if b >= self.horizon {
            Holder::Far
        } else {
            Holder::Bucket(self.index(b))
        }
    }

    /// Grain `i`'s entry in the current bucket's array, at its queued time.
    #[inline]
    fn entry(&self, i: usize) -> Entry {
        let slot = &self.slots[i];
        Entry {
            time: slot.time,
            id: slot.id,
            grain: i as u32,
        }
    }

    /// Takes grain `i`, queued at time `old` in the current bucket, off its array.
    fn take_from_near(&mut self, i: usize, old: f64) {
        let last = self.near.len() - 1;
        if self.near[last].grain == i as u32 {
            // Nearly always: the earliest, popped off the end.
            self.near.pop();
        } else {
            // Found by its (time, id) in O(log k) and left in place as a tombstone, so that a
            // bucket of many equal times (a symmetric start) costs no more per event than a
            // small one. Only this grain's own tombstones share its (time, id), and an entry
            // goes in before those.
            let key = Entry {
                time: old,
                id: self.slots[i].id,
                grain: i as u32,
            };
            let k = self.near.partition_point(|e| key.before(e));
            debug_assert_eq!(self.near[k].grain, i as u32);
            self.near[k].grain = NONE;
        }
        while self.near.last().is_some_and(|e| e.grain == NONE) {
            self.near.pop();
        }
    }

    /// Puts grain `i` where its time belongs (in a bucket, by the next entry in one: see
    /// `unfiled`). A grain already entered in that bucket, or in the far list, stays entered
    /// there.
    fn attach(&mut self, i: usize, to: Holder) {
        match to {
            Holder::Near => {
                self.slots[i].at = NEAR;
                let item = self.entry(i);
                // Latest first: the entries that come after the new one stay in front of it.
                let k = self.near.partition_point(|e| item.before(e));
                self.near.insert(k, item);
            }
            Holder::Bucket(b) => {
                if self.slots[i].at != b as u32 {
                    self.slots[i].at = b as u32;
                    self.file_unfiled();
                    crate::memory::prefetch(&self.buckets[b]);
                    self.unfiled = (i as u32, b as u32);
                }
            }
            Holder::Far => {
                if self.slots[i].at != FAR {
                    self.slots[i].at = FAR;
                    self.far.push(i as u32);
                }
            }
        }
    }

    /// Names the grain left unfiled by the last entry in a bucket, if any, in that bucket's
    /// block.
    #[inline]
    fn file_unfiled(&mut self) {
        let (g, b) = self.unfiled;
        if g == NONE {
            return;
        }
        self.unfiled = (NONE, NONE);
        let b = b as usize;
        if self.buckets[b].len as usize == BLOCK_GRAINS {
            self.spill(b);
        }
        let block = &mut self.buckets[b];
        block.grains[block.len as usize] = g;
        block.len += 1;
    }

    /// Moves the full block of bucket `b` aside, chained from its emptied block.
    #[cold]
    #[inline(never)]
    fn spill(&mut self, b: usize) {
        let full = self.buckets[b];
        let k = match self.free.pop() {
            Some(k) => {
                self.spilled[k as usize] = full;
                k
            }
            None => {
                self.spilled.push(full);
                (self.spilled.len() - 1) as u32
            }
        };
        self.buckets[b] = Block { more: k, ..EMPTY };
    }

    /// Moves the grains of the bucket that has just become current into the ordered array,
    /// skipping stale entries, in front of the entries already there (of earlier buckets,
    /// opened early by [`EventQueue::upcoming`]), which all come before them. A bucket holds
    /// a handful of events, but one the width cannot split may hold thousands, so a sort in
    /// O(k log k) orders them, not insertion.
    fn open_current(&mut self) {
        self.file_unfiled();
        let earlier = self.near.len();
        let b = self.index(self.current);
        let mut block = std::mem::replace(&mut self.buckets[b], EMPTY);
        loop {
            for &g in &block.grains[..block.len as usize] {
                // A grain named twice (it left the bucket and came back) is taken once.
                let slot = &mut self.slots[g as usize];
                if slot.at == b as u32 {
                    slot.at = NEAR;
                    self.near.push(self.entry(g as usize));
                }
            }
            if block.more == NONE {
                break;
            }
            self.free.push(block.more);
            block = self.spilled[block.more as usize];
        }
        self.near[earlier..].sort_unstable_by(latest_first);
        let opened = self.near.len() - earlier;
        self.near.rotate_right(opened);
    }

    /// Lays the calendar out afresh: a bucket width giving a few events per bucket near the
    /// earliest event, the current bucket on the earliest event's, and every grain where its
    /// time belongs.
    fn rebuild(&mut self) {
        let n = self.slots.len();
        // The width comes from every `stride`-th grain's time (all of them up to SAMPLE
        // grains): a sample guesses how densely events crowd the near future as well as all
        // of them do, at a fraction of the selection's cost. Only speed rides on the width.
        let stride = n.div_ceil(SAMPLE).max(1);
        let mut finite: Vec<f64> = self
            .slots
            .iter()
            .step_by(stride)
            .map(|s| s.time)
            .filter(|t| t.is_finite())
            .collect();
        // Every grain is filed afresh below.
        self.unfiled = (NONE, NONE);
        self.buckets.fill(EMPTY);
        self.spilled.clear();
        self.free.clear();
        self.far.clear();
        self.near.clear();
        let mut earliest = f64::INFINITY;
        for s in &mut self.slots {
            s.at = NONE;
            earliest = earliest.min(s.time);
        }
        if earliest.is_finite() {
            // The width that puts PER_BUCKET events in each bucket up to the q-th sampled
            // event, which stands for q·stride of all.
            let q = (finite.len() / 16)
                .max(1)
                .min(finite.len().saturating_sub(1));
            let reach = if q == 0 {
                0.0
            } else {
                *finite.select_nth_unstable_by(q, |a, b| a.total_cmp(b)).1 - earliest
            };
            let floor = earliest.abs().max(1.0) * 1e-12;
            self.width = if reach > 0.0 {
                (reach * PER_BUCKET / (q * stride) as f64).max(floor)
            } else {
                floor.max(self.width)
            };
            self.per_width = 1.0 / self.width;
            self.current = self.bucket(earliest);
        }
        self.horizon = self.current.saturating_add(self.buckets.len() as i64);
        for i in 0..n {
            match self.holder(self.slots[i].time) {
                Holder::Near => {
                    self.slots[i].at = NEAR;
                    self.near.push(self.entry(i));
                }
                to => self.attach(i, to),
            }
        }
        // The far list grows with stale entries until the next rebuild: room for as many again
        // as it holds, not what it once held (every grain, at the start).
        self.far.shrink_to(2 * self.far.len());
        // Latest first; ids differ, so the order is unique.
        self.near.sort_unstable_by(latest_first);
        // A current bucket the width cannot split (many equal times) is kept, at most twice as
        // large.
        self.near_limit = NEAR_LIMIT.max(2 * self.near.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use std::collections::BTreeSet;

    /// A grain's record with a tag of up to 16 bytes is 32 bytes, two to a cache line, and
    /// none straddles two lines.
    #[test]
    fn a_record_with_its_tag_is_half_a_cache_line() {
        assert_eq!(std::mem::size_of::<Slot<[u32; 3]>>(), 32);
        assert_eq!(std::mem::align_of::<Slot<[u32; 3]>>(), 32);
        assert_eq!(std::mem::size_of::<Slot<[u32; 4]>>(), 32);
    }

    #[test]
    fn pops_in_time_order_with_ties_by_index() {
        let mut q = EventQueue::new(6, ());
        for (i, t) in [3.0, 1.0, 2.0, 1.0, 5.0, 0.5].iter().enumerate() {
            q.schedule(i, *t);
        }
        let mut order = Vec::new();
        while let Some((i, t)) = q.peek() {
            if t.is_infinite() {
                break;
            }
            order.push(i);
            q.schedule(i, f64::INFINITY);
        }
        assert_eq!(order, vec![5, 1, 3, 2, 0, 4]);
    }

    #[test]
    fn rescheduling_earlier_and_later_keeps_the_minimum() {
        let mut q = EventQueue::new(100, ());
        for i in 0..100 {
            q.schedule(i, ((i * 37) % 100) as f64);
        }
        q.schedule(50, -1.0);
        assert_eq!(q.peek(), Some((50, -1.0)));
        q.schedule(50, 1000.0);
        assert_eq!(q.peek().unwrap().1, 0.0);
    }

    /// The calendar against an ordered set of (time, id) under an event loop's pattern: pop the
    /// earliest, re-schedule it and a random partner later, now and then re-schedule at +∞,
    /// at the same instant (ties), far ahead, or relabel and shift every time.
    #[test]
    fn pops_exactly_as_an_ordered_set_does() {
        pop_against_an_ordered_set(false);
    }

    /// The same with the coming events guessed before every pop, as a prefetching engine
    /// does, which opens buckets early.
    #[test]
    fn pops_exactly_as_an_ordered_set_does_while_guessing_ahead() {
        pop_against_an_ordered_set(true);
    }

    fn pop_against_an_ordered_set(guessing: bool) {
        let n = 500;
        let mut rng = Rng::new(7);
        let mut q = EventQueue::new(n, ());
        let mut place_of: Vec<usize> = (0..n).collect();
        let mut time_of = vec![f64::INFINITY; n];
        let mut set: BTreeSet<(u64, usize)> = BTreeSet::new();
        let key = |t: f64| {
            assert!(t >= 0.0);
            t.to_bits()
        };
        let set_time = |set: &mut BTreeSet<(u64, usize)>,
                        time_of: &mut Vec<f64>,
                        q: &mut EventQueue<()>,
                        place_of: &[usize],
                        id: usize,
                        t: f64| {
            if time_of[id].is_finite() {
                set.remove(&(key(time_of[id]), id));
            }
            if t.is_finite() {
                set.insert((key(t), id));
            }
            time_of[id] = t;
            q.schedule(place_of[id], t);
        };
        for id in 0..n {
            let t = rng.uniform() * 10.0;
            set_time(&mut set, &mut time_of, &mut q, &place_of, id, t);
        }
        let mut now = 0.0;
        for step in 0..200_000 {
            let (place, t) = q.peek().unwrap();
            if guessing {
                let guess = q.upcoming::<4>();
                assert!(!guess.contains(&Some(place)), "step {step}");
            }
            let id = place_of.iter().position(|&p| p == place).unwrap();
            match set.first() {
                Some(&(bits, first)) => {
                    assert_eq!((t.to_bits(), id), (bits, first), "step {step}");
                }
                None => assert!(t.is_infinite()),
            }
            if t.is_infinite() {
                break;
            }
            now = t;
            let u = rng.uniform();
            let later = if u < 0.02 {
                f64::INFINITY
            } else if u < 0.05 {
                now
            } else if u < 0.07 {
                now + 1e3 * rng.uniform()
            } else {
                now + -rng.uniform().max(1e-300).ln()
            };
            set_time(&mut set, &mut time_of, &mut q, &place_of, id, later);
            let partner = (rng.uniform() * n as f64) as usize % n;
            if time_of[partner].is_finite() || u < 0.5 {
                let t = now + 0.5 * rng.uniform();
                set_time(&mut set, &mut time_of, &mut q, &place_of, partner, t);
            }
            if step % 20_000 == 19_999 {
                // A new layout in memory.
                let new_of_old: Vec<u32> = (0..n).map(|p| ((p * 7 + 3) % n) as u32).collect();
                q.relabel(&new_of_old);
                for p in place_of.iter_mut() {
                    *p = new_of_old[*p] as usize;
                }
            }
            if step % 50_000 == 49_999 {
                let shift = now.floor();
                q.shift_times(shift);
                now -= shift;
                let shifted: Vec<(usize, f64)> =
                    (0..n).map(|id| (id, time_of[id] - shift)).collect();
                set.clear();
                for (id, t) in shifted {
                    time_of[id] = t;
                    if t.is_finite() {
                        set.insert((key(t), id));
                    }
                }
            }
        }
        assert!(now > 0.0);
    }

    /// A symmetric start puts thousands of grains at one time, which no bucket width splits:
    /// grains taken off the middle of that bucket (partners of the earliest, now and then put
    /// back at the very same time) leave tombstones, and the pops stay an ordered set's.
    #[test]
    fn a_bucket_of_equal_times_pops_in_order_with_grains_taken_from_its_middle() {
        let n = 3000;
        let mut rng = Rng::new(5);
        let mut q = EventQueue::new(n, ());
        let mut set: BTreeSet<(u64, usize)> = BTreeSet::new();
        let mut time_of = vec![1.0f64; n];
        for i in 0..n {
            q.schedule(i, 1.0);
            set.insert((1.0f64.to_bits(), i));
        }
        let mut first = set.first().copied();
        let mut reschedule = |q: &mut EventQueue<()>, time_of: &mut [f64], i: usize, t: f64| {
            set.remove(&(time_of[i].to_bits(), i));
            set.insert((t.to_bits(), i));
            time_of[i] = t;
            q.schedule(i, t);
            set.first().copied()
        };
        for step in 0..2 * n {
            let (i, t) = q.peek().unwrap();
            assert_eq!(Some((t.to_bits(), i)), first, "step {step}");
            first = reschedule(&mut q, &mut time_of, i, t + 1.0 + rng.uniform());
            let partner = (rng.uniform() * n as f64) as usize % n;
            if partner != i {
                let later = if rng.uniform() < 0.2 {
                    time_of[partner]
                } else {
                    t + 1.0 + rng.uniform()
                };
                first = reschedule(&mut q, &mut time_of, partner, later);
            }
        }
    }

    /// Entries are not taken out of a bucket's block: a grain that leaves a bucket leaves a
    /// stale entry, one that comes back is named twice, and a bucket of more grains than a
    /// block holds spills into chained blocks. Each grain still pops once, in order.
    #[test]
    fn a_grain_that_leaves_a_bucket_and_comes_back_pops_once() {
        // Few enough that the opened bucket, stale entries and all, stays under the size that
        // rebuilds the calendar (which would clear them).
        let n = 40;
        let mut q = EventQueue::new(n, ());
        let mut rng = Rng::new(3);
        // Grain 0 at time 0 sets the current bucket; the rest share a bucket ahead, far more
        // of them than a block holds.
        q.schedule(0, 0.0);
        // Relabelling in place rebuilds the calendar, its current bucket now on grain 0's time.
        q.relabel(&(0..n as u32).collect::<Vec<_>>());
        let mut time: Vec<f64> = (0..n)
            .map(|i| {
                if i == 0 {
                    0.0
                } else {
                    5.0 + 1e-3 * rng.uniform()
                }
            })
            .collect();
        for (i, &t) in time.iter().enumerate().skip(1) {
            q.schedule(i, t);
        }
        let crowded = q.holder(5.0);
        assert!(matches!(crowded, Holder::Bucket(_)), "{crowded:?}");
        assert!(q.spilled.len() >= 5);
        // Some leave for later buckets, some of those come back, some move within it.
        for i in (1..n).step_by(3) {
            time[i] = 50.0 + rng.uniform();
            q.schedule(i, time[i]);
            if i % 2 == 0 {
                time[i] = 5.0 + 1e-3 * rng.uniform();
                q.schedule(i, time[i]);
            }
        }
        for i in (2..n).step_by(7) {
            time[i] = 5.0 + 1e-3 * rng.uniform();
            q.schedule(i, time[i]);
        }
        let mut expected: Vec<(f64, usize)> = time.iter().copied().zip(0..n).collect();
        expected.sort_by(|a, b| a.partial_cmp(b).unwrap());
        for &(t, i) in &expected {
            assert_eq!(q.peek(), Some((i, t)));
            q.schedule(i, f64::INFINITY);
        }
        assert_eq!(q.peek().map(|(_, t)| t), Some(f64::INFINITY));
    }

    #[test]
    fn a_stored_queue_reads_back_in_the_same_order() {
        let mut q = EventQueue::new(50, 0u32);
        for i in 0..50 {
            q.schedule(i, ((i * 13) % 17) as f64 * 0.25);
            *q.tag_mut(i) = 7 * i as u32;
        }
        let mut copy: EventQueue<u32> =
            serde_json::from_str(&serde_json::to_string(&q).unwrap()).unwrap();
        for _ in 0..50 {
            let (i, t) = q.peek().unwrap();
            assert_eq!(copy.peek(), Some((i, t)));
            assert_eq!(*copy.tag(i), 7 * i as u32);
            q.schedule(i, f64::INFINITY);
            copy.schedule(i, f64::INFINITY);
        }
    }

    /// A stored queue with a time but no id for a grain, or a time that is not a number, is
    /// refused as it is read, not laid out into a calendar that breaks.
    #[test]
    fn a_stored_queue_that_does_not_fit_together_is_refused() {
        let short = serde_json::from_str::<EventQueue<u32>>(
            r#"{"time": [1.0, 2.0], "id": [0], "tag": [5, 6]}"#,
        );
        let message = short.expect_err("refused").to_string();
        assert!(message.contains("2 times, 1 ids and 2 tags"), "{message}");
        let nan = EventQueue::try_from(Pending {
            time: vec![1.0, f64::NAN],
            id: vec![0, 1],
            tag: vec![(), ()],
        });
        assert_eq!(
            nan.err().as_deref(),
            Some("the event queue's time 1 is not a number")
        );
    }

    /// The guess of the coming events names the next `K` after the earliest, in time order,
    /// as every pending time says (buckets are opened early for it), up to the end of the
    /// calendar, and the queue then pops them in that order.
    #[test]
    fn the_upcoming_grains_are_the_next_earliest() {
        const K: usize = 4;
        let n = 2000;
        let mut rng = Rng::new(11);
        let mut q = EventQueue::new(n, ());
        for i in 0..n {
            q.schedule(i, 10.0 * rng.uniform());
        }
        let mut full = 0;
        for _ in 0..n - K - 1 {
            let (i, _) = q.peek().unwrap();
            let guess = q.upcoming::<K>();
            let mut order: Vec<(f64, usize)> = (0..n)
                .map(|g| (q.time(g), g))
                .filter(|(t, _)| t.is_finite())
                .collect();
            order.sort_by(|a, b| a.partial_cmp(b).unwrap());
            assert_eq!(order[0].1, i);
            let named = guess.iter().take_while(|g| g.is_some()).count();
            assert!(guess[named..].iter().all(Option::is_none));
            let expected: Vec<Option<usize>> =
                order[1..=named].iter().map(|&(_, g)| Some(g)).collect();
            assert_eq!(guess[..named].to_vec(), expected);
            full += (named == K) as usize;
            q.schedule(i, f64::INFINITY);
            if named > 0 {
                assert_eq!(q.peek().map(|(g, _)| g), guess[0]);
            }
        }
        assert!(full > 9 * (n - K - 1) / 10, "{full} full guesses");
    }
}
