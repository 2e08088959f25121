//! The event queue: one entry per grain (its earliest predicted event), kept in an indexed
//! four-ary heap so that re-scheduling a grain is O(log N). Four children share a cache line
//! or two and the heap is half as deep as a binary one, which matters once it outgrows the
//! cache (10⁶ grains). (time, id) orders the entries totally, so any correct heap pops them in
//! the same order. Ties are broken by the grain's id,
//! which keeps runs deterministic however the grains are laid out in memory.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Entry {
    time: f64,
    /// Where the grain's state is stored.
    grain: u32,
    /// The grain's id, which breaks ties (it fills what would be padding).
    id: u32,
}

impl Entry {
    #[inline]
    fn before(&self, other: &Entry) -> bool {
        self.time < other.time || (self.time == other.time && self.id < other.id)
    }
}

const ARITY: usize = 4;

/// Times are kept inside the heap entries, so a sift compares neighbouring memory only.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EventQueue {
    heap: Vec<Entry>,
    slot: Vec<u32>,
}

impl EventQueue {
    /// A queue of `n` grains, all scheduled at +∞.
    pub fn new(n: usize) -> EventQueue {
        EventQueue {
            heap: (0..n as u32)
                .map(|grain| Entry {
                    time: f64::INFINITY,
                    grain,
                    id: grain,
                })
                .collect(),
            slot: (0..n as u32).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Bytes held by the heap and its index.
    pub fn bytes(&self) -> usize {
        self.heap.len() * std::mem::size_of::<Entry>() + 4 * self.slot.len()
    }

    /// The grain with the earliest event, and its time.
    #[inline]
    pub fn peek(&self) -> Option<(usize, f64)> {
        self.heap.first().map(|e| (e.grain as usize, e.time))
    }

    pub fn time(&self, i: usize) -> f64 {
        self.heap[self.slot[i] as usize].time
    }

    /// Re-schedules grain `i` at time `t`.
    #[inline]
    pub fn schedule(&mut self, i: usize, t: f64) {
        let k = self.slot[i] as usize;
        let old = self.heap[k].time;
        self.heap[k].time = t;
        if t < old {
            self.sift_up(k);
        } else {
            self.sift_down(k);
        }
    }

    /// Follows the grains to new storage places: grain `old` is now stored at `new_of_old[old]`.
    /// The heap keeps its shape, since ties go by id.
    pub fn relabel(&mut self, new_of_old: &[u32]) {
        let mut slot = vec![0u32; self.slot.len()];
        for (old, &k) in self.slot.iter().enumerate() {
            slot[new_of_old[old] as usize] = k;
        }
        for e in &mut self.heap {
            e.grain = new_of_old[e.grain as usize];
        }
        self.slot = slot;
    }

    /// Subtracts `shift` from every time. Rounding is monotone, so the heap order holds.
    pub fn shift_times(&mut self, shift: f64) {
        for e in &mut self.heap {
            e.time -= shift;
        }
    }

    /// Why this queue, as read back from a file, is not a heap over the grains with event
    /// times `times` and ids `ids` (by storage place), if it is not.
    pub(crate) fn check(&self, times: &[f64], ids: &[u32]) -> Result<(), String> {
        let n = times.len();
        if self.heap.len() != n || self.slot.len() != n {
            return Err(format!(
                "the event queue holds {} entries for {n} grains",
                self.heap.len()
            ));
        }
        for (k, e) in self.heap.iter().enumerate() {
            let i = e.grain as usize;
            if i >= n
                || self.slot[i] as usize != k
                || e.time.to_bits() != times[i].to_bits()
                || e.id != ids[i]
            {
                return Err(format!(
                    "queue entry {k} does not match the events of the grains"
                ));
            }
            if k > 0 && e.before(&self.heap[(k - 1) / ARITY]) {
                return Err(format!("queue entry {k} is out of heap order"));
            }
        }
        Ok(())
    }

    fn sift_up(&mut self, mut k: usize) {
        let item = self.heap[k];
        while k > 0 {
            let parent = (k - 1) / ARITY;
            let p = self.heap[parent];
            if !item.before(&p) {
                break;
            }
            self.heap[k] = p;
            self.slot[p.grain as usize] = k as u32;
            k = parent;
        }
        self.heap[k] = item;
        self.slot[item.grain as usize] = k as u32;
    }

    fn sift_down(&mut self, mut k: usize) {
        let n = self.heap.len();
        let item = self.heap[k];
        loop {
            let first = ARITY * k + 1;
            if first >= n {
                break;
            }
            let mut child = first;
            for c in first + 1..(first + ARITY).min(n) {
                if self.heap[c].before(&self.heap[child]) {
                    child = c;
                }
            }
            let c = self.heap[child];
            if !c.before(&item) {
                break;
            }
            self.heap[k] = c;
            self.slot[c.grain as usize] = k as u32;
            k = child;
        }
        self.heap[k] = item;
        self.slot[item.grain as usize] = k as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_time_order_with_ties_by_index() {
        let mut q = EventQueue::new(6);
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
        let mut q = EventQueue::new(100);
        for i in 0..100 {
            q.schedule(i, ((i * 37) % 100) as f64);
        }
        q.schedule(50, -1.0);
        assert_eq!(q.peek(), Some((50, -1.0)));
        q.schedule(50, 1000.0);
        assert_eq!(q.peek().unwrap().1, 0.0);
    }
}
