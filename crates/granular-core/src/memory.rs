//! Large arrays on huge pages.
//!
//! Past 10⁵ grains the engine's arrays outgrow what the processor's address cache (TLB) maps
//! with ordinary 4 KiB pages, and every neighbour looked up can cost a page-table walk. Linux
//! backs memory with 2 MiB pages where a program asks for them (`madvise(MADV_HUGEPAGE)`, the
//! default setting of transparent huge pages), so [`HugePages`] maps every allocation of at
//! least one huge page by itself and asks for huge pages before it is touched. Smaller
//! allocations, and every allocation on other systems, go to the system allocator.
//!
//! A library does not choose the allocator of the program it is linked into: each program
//! (the Python extension, the examples, the benchmarks) opts in with
//!
//! ```
//! #[global_allocator]
//! static ALLOCATOR: granular_core::memory::HugePages = granular_core::memory::HugePages;
//!
//! fn main() {
//!     let plenty = vec![0.0f64; 1 << 20];
//!     assert_eq!(plenty.iter().sum::<f64>(), 0.0);
//! }
//! ```
//!
//! It changes where memory comes from, never a number the engine computes.
//!
//! [`prefetch`] asks the processor to start loading a value it will need soon, so that the
//! wait for memory overlaps other work.

use std::alloc::{GlobalAlloc, Layout, System};

/// Starts loading the cache line that holds `value` into every cache level, without waiting
/// for it. A hint only: it never faults and changes no value.
#[inline(always)]
pub fn prefetch<T>(value: &T) {
    prefetch_address(value as *const T);
}

/// [`prefetch`] of element `i` of `slice`, without a bounds check: an index out of range
/// only starts loading a line that is never read.
#[inline(always)]
pub fn prefetch_element<T>(slice: &[T], i: usize) {
    // `wrapping_add` makes any address without undefined behaviour.
    prefetch_address(slice.as_ptr().wrapping_add(i));
}

#[inline(always)]
fn prefetch_address<T>(address: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing into the program and cannot fault, whatever the address.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(address.cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = address;
}

/// The global allocator that puts allocations of 2 MiB or more on transparent huge pages.
#[derive(Debug, Clone, Copy, Default)]
pub struct HugePages;

#[cfg(target_os = "linux")]
mod mapped {
    /// Size of a transparent huge page on x86-64 and of the smallest one on aarch64.
    pub const HUGE_PAGE: usize = 2 << 20;
    /// Alignments up to the base page size come free with a mapping.
    const PAGE: usize = 4096;

    /// Whether an allocation of this layout gets a mapping of its own.
    #[inline]
    pub fn takes(size: usize, align: usize) -> bool {
        size >= HUGE_PAGE && align <= PAGE
    }

    /// Mapped length: whole huge pages, so the last one is not shared with anything else.
    #[inline]
    fn length(size: usize) -> usize {
        size.div_ceil(HUGE_PAGE) * HUGE_PAGE
    }

    /// Asks for huge pages on [ptr, ptr + length). Advice that is refused (transparent huge
    /// pages switched off) leaves ordinary pages, which is still correct.
    unsafe fn advise(ptr: *mut u8, size: usize) {
        libc::madvise(ptr.cast(), length(size), libc::MADV_HUGEPAGE);
    }

    /// A fresh zeroed anonymous mapping of at least `size` bytes, or null.
    pub unsafe fn map(size: usize) -> *mut u8 {
        let ptr = libc::mmap(
            std::ptr::null_mut(),
            length(size),
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
            -1,
            0,
        );
        if ptr == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        advise(ptr.cast(), size);
        ptr.cast()
    }

    pub unsafe fn unmap(ptr: *mut u8, size: usize) {
        libc::munmap(ptr.cast(), length(size));
    }

    /// Grows or shrinks a mapping, moving it if it must; its contents come along.
    pub unsafe fn remap(ptr: *mut u8, old: usize, new: usize) -> *mut u8 {
        if length(old) == length(new) {
            return ptr;
        }
        let moved = libc::mremap(ptr.cast(), length(old), length(new), libc::MREMAP_MAYMOVE);
        if moved == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        advise(moved.cast(), new);
        moved.cast()
    }
}

#[cfg(target_os = "linux")]
// SAFETY: every allocation is either the system allocator's, freed and resized by it, or a
// mapping of its own of `length(size)` bytes, unmapped and remapped with that length; which one
// depends only on the layout, which the caller passes back unchanged.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if mapped::takes(layout.size(), layout.align()) {
            mapped::map(layout.size())
        } else {
            System.alloc(layout)
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if mapped::takes(layout.size(), layout.align()) {
            // Anonymous mappings come zeroed.
            mapped::map(layout.size())
        } else {
            System.alloc_zeroed(layout)
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if mapped::takes(layout.size(), layout.align()) {
            mapped::unmap(ptr, layout.size());
        } else {
            System.dealloc(ptr, layout);
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let align = layout.align();
        match (
            mapped::takes(layout.size(), align),
            mapped::takes(new_size, align),
        ) {
            (false, false) => System.realloc(ptr, layout, new_size),
            (true, true) => mapped::remap(ptr, layout.size(), new_size),
            _ => {
                let new_layout = Layout::from_size_align_unchecked(new_size, align);
                let new = self.alloc(new_layout);
                if !new.is_null() {
                    std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                    self.dealloc(ptr, layout);
                }
                new
            }
        }
    }
}

#[cfg(not(target_os = "linux"))]
// SAFETY: every call is passed to the system allocator unchanged.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        System.alloc_zeroed(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        System.realloc(ptr, layout, new_size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Allocations on both sides of the threshold keep their contents through growing,
    /// shrinking and crossing it, and zeroed ones read zero.
    #[test]
    fn contents_survive_resizing_across_the_huge_page_threshold() {
        let a = HugePages;
        let sizes = [1000, 3 << 20, 5 << 20, 1 << 20, 8 << 20, 64];
        unsafe {
            let first = Layout::from_size_align(sizes[0], 8).unwrap();
            let mut ptr = a.alloc_zeroed(first);
            assert!(!ptr.is_null());
            assert!((0..sizes[0]).all(|k| *ptr.add(k) == 0));
            for k in 0..sizes[0] {
                *ptr.add(k) = (k % 251) as u8;
            }
            let mut size = sizes[0];
            let mut filled = sizes[0];
            for &new in &sizes[1..] {
                ptr = a.realloc(ptr, Layout::from_size_align(size, 8).unwrap(), new);
                assert!(!ptr.is_null(), "resizing {size} → {new} bytes failed");
                filled = filled.min(new);
                assert!(
                    (0..filled).all(|k| *ptr.add(k) == (k % 251) as u8),
                    "contents lost resizing {size} → {new} bytes"
                );
                for k in filled..new {
                    *ptr.add(k) = (k % 251) as u8;
                }
                filled = new;
                size = new;
            }
            a.dealloc(ptr, Layout::from_size_align(size, 8).unwrap());

            let big = Layout::from_size_align(6 << 20, 64).unwrap();
            let z = a.alloc_zeroed(big);
            assert!(!z.is_null());
            assert!((0..big.size()).step_by(4093).all(|k| *z.add(k) == 0));
            a.dealloc(z, big);
        }
    }
}
