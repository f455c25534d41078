//! An opt-in global allocator: the system allocator, asking the kernel for transparent huge
//! pages on every block of 2 MiB or more.
//!
//! A design's large arrays ($\kappa$ and the deformation, $M^2$ values; the render grid)
//! are written once, fresh: every 4 KiB page of them is a page fault, and on this project's
//! virtual machines a fault costs microseconds and faults serialise on the address space.
//! At D = 128 a design took ~8 800 faults; at D = 1024 the faults were a third of the wall
//! time. With `madvise(MADV_HUGEPAGE)` on the block (where the kernel's transparent huge
//! pages are in `madvise` or `always` mode) a 2 MiB page replaces 512 faults: measured on
//! the step channel at D = 128, 65 → 51 ms per design and 185 k → 13 k faults over 21
//! designs; `eoshape design` of a 1536² image at D = 1024, 1.40 → 0.85 s wall.
//!
//! The library never installs it; the `eoshape` binary and the benchmarks do:
//!
//! ```
//! #[global_allocator]
//! static ALLOC: eoshape::HugePages = eoshape::HugePages;
//! ```
//!
//! Blocks of 2 MiB or more are aligned to 2 MiB (so that whole huge pages fit) and, zeroed
//! or not, advised before their first touch; smaller blocks and every other platform go to
//! the system allocator unchanged.

use std::alloc::{GlobalAlloc, Layout, System};

/// The system allocator with transparent huge pages for large blocks (Linux).
#[derive(Clone, Copy, Debug, Default)]
pub struct HugePages;

/// 2 MiB, the x86-64 and aarch64 transparent huge page.
const HUGE: usize = 2 << 20;

/// The layout actually asked of the system: large blocks aligned to a huge page. A pure
/// function of the caller's layout, so `dealloc` always sees what `alloc` used.
fn adjusted(layout: Layout) -> Layout {
    if cfg!(target_os = "linux") && layout.size() >= HUGE && layout.align() < HUGE {
        Layout::from_size_align(layout.size(), HUGE).unwrap_or(layout)
    } else {
        layout
    }
}

#[cfg(target_os = "linux")]
fn advise(ptr: *mut u8, size: usize) {
    let len = size & !(HUGE - 1);
    if len > 0 {
        // SAFETY: `ptr..ptr + len` lies inside the block just allocated (huge-page aligned,
        // `len <= size`); the advice changes no contents and its failure is harmless.
        unsafe {
            libc::madvise(ptr.cast(), len, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_ptr: *mut u8, _size: usize) {}

// SAFETY: every method forwards to `System` with the layout from `adjusted`, which is a
// valid layout (a power-of-two alignment no smaller than the caller's, the same size) and
// the same for a block's allocation and deallocation; `realloc` is the trait's default
// (allocate, copy, deallocate), which goes through these methods.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let l = adjusted(layout);
        // SAFETY: `l` has the caller's non-zero size and a valid alignment.
        let p = unsafe { System.alloc(l) };
        if !p.is_null() && l.size() >= HUGE {
            advise(p, l.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let l = adjusted(layout);
        if l.size() < HUGE {
            // SAFETY: as in `alloc`.
            return unsafe { System.alloc_zeroed(l) };
        }
        // advise first, then zero: the zeroing is the first touch
        // SAFETY: as in `alloc`.
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            advise(p, l.size());
            // SAFETY: `p` points to `l.size()` writable bytes just allocated.
            unsafe { std::ptr::write_bytes(p, 0, l.size()) };
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc`/`alloc_zeroed` with `adjusted(layout)`.
        unsafe { System.dealloc(ptr, adjusted(layout)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_blocks_are_aligned_zeroed_and_usable() {
        let a = HugePages;
        for (size, align) in [
            (16usize, 8usize),
            (HUGE, 8),
            (3 * HUGE + 17, 64),
            (HUGE - 1, 8),
        ] {
            let layout = Layout::from_size_align(size, align).expect("layout");
            // SAFETY: a non-zero layout; the block is freed with the same layout.
            unsafe {
                let p = a.alloc_zeroed(layout);
                assert!(!p.is_null());
                assert_eq!(p as usize % align, 0);
                if size >= HUGE && cfg!(target_os = "linux") {
                    assert_eq!(p as usize % HUGE, 0);
                }
                let s = std::slice::from_raw_parts_mut(p, size);
                assert!(s.iter().all(|b| *b == 0));
                s.fill(7);
                a.dealloc(p, layout);
            }
        }
    }
}
