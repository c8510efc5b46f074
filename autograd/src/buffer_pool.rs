//! A size-classed pool of large heap blocks, installed as the global allocator by the `panoster` binary
//! (and by the tests that check it): every tensor's storage of 1 MiB or more comes from here.
//!
//! Why: a training step allocates and frees the same few thousand large buffers every step. The system
//! allocator hands blocks above its mmap threshold back to the kernel on free, so the next step faults every
//! page in again and the kernel zero-fills it: on the paper-size step that was about a quarter of the time
//! (`docs/performance.md`). Here a freed block goes on the free list of its size class and the
//! next request of that class reuses it, already mapped: in steady state a step maps no new memory.
//!
//! - Size classes: eight per octave (`2^k * j / 8`, `j` in 8..16), so a block wastes at most 1/8 of its size.
//! - Fresh blocks come from `mmap` (zeroed by the kernel, so `alloc_zeroed` skips the memset on them) and are
//!   marked `MADV_HUGEPAGE` (transparent huge pages in `madvise` mode: fewer faults and TLB misses).
//! - Memory stays bounded: when a request misses and the mapped total would pass 5/4 of the highest live
//!   pooled total seen (at least 256 MiB), free blocks of other classes are unmapped first, largest first.
//! - Results cannot depend on it: it only decides where a buffer lives; `alloc_zeroed` still zeroes.
//!
//! Small blocks, blocks over `MAX_POOLED_BYTES`, over-aligned blocks and non-Unix targets go to the system
//! allocator unchanged.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Smallest request served by the pool; smaller ones go to the system allocator.
pub(crate) const MIN_POOLED_BYTES: usize = 1 << 20;
/// Largest request served by the pool. Larger ones are rare scratch reservations (faer's GEMM keeps one of
/// twice the L3 size per thread, 960 MiB on a host that reports 480 MiB of L3, almost all untouched): pooled,
/// they counted as live and loosened the budget by more than their size; the system allocator maps them.
pub(crate) const MAX_POOLED_BYTES: usize = 256 << 20;
const SUBCLASSES: usize = 8;
const CLASSES: usize = 64 * SUBCLASSES;
const PAGE: usize = 4096;
const MIN_BUDGET: usize = 256 << 20;

/// The global allocator: pooled large blocks, the system allocator for the rest.
pub struct PooledAlloc;

/// Counters of the pool since the process started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Requests served by a fresh mapping (each one faults its pages in).
    pub misses: u64,
    /// Requests served from a free list (already mapped).
    pub hits: u64,
    /// Bytes mapped now (live plus free blocks).
    pub mapped_bytes: usize,
    /// Bytes of blocks on the free lists now.
    pub(crate) free_bytes: usize,
    /// Highest live pooled total seen.
    pub peak_live_bytes: usize,
    /// Free blocks unmapped to keep the mapped total within budget.
    pub(crate) evictions: u64,
    /// Bytes of pooled blocks in use now (class sizes, so including the rounding).
    pub(crate) live_bytes: usize,
}

struct Pool {
    /// Head of each class's free list (0 = empty); a free block's first word holds the next block's address.
    heads: [usize; CLASSES],
    live: usize,
    stats: PoolStats,
}

static POOL: Mutex<Pool> = Mutex::new(Pool { heads: [0; CLASSES], live: 0, stats: empty_stats() });
static CACHING: AtomicBool = AtomicBool::new(true);

const fn empty_stats() -> PoolStats {
    PoolStats { misses: 0, hits: 0, mapped_bytes: 0, free_bytes: 0, peak_live_bytes: 0, evictions: 0, live_bytes: 0 }
}

/// The pool's counters now.
pub fn pool_stats() -> PoolStats {
    let p = lock();
    PoolStats { live_bytes: p.live, ..p.stats }
}

/// Turns the reuse of freed blocks on (the default) or off; off, every large block is mapped fresh and
/// unmapped on free (what the system allocator does above its mmap threshold), for side-by-side timings.
pub fn set_caching(on: bool) {
    CACHING.store(on, Ordering::Relaxed);
    if !on {
        let mut p = lock();
        for class in 0..CLASSES {
            while p.heads[class] != 0 {
                evict_one(&mut p, class);
            }
        }
    }
}

fn lock() -> std::sync::MutexGuard<'static, Pool> {
    POOL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The class index and block size of a request of `size` bytes (`size >= MIN_POOLED_BYTES`).
fn class_of(size: usize) -> (usize, usize) {
    let k = (usize::BITS - 1 - size.leading_zeros()) as usize;
    let step = 1usize << (k - 3);
    let j = size.div_ceil(step);
    (k * SUBCLASSES + j - SUBCLASSES, j * step)
}

fn pooled(layout: &Layout) -> bool {
    cfg!(unix) && (MIN_POOLED_BYTES..=MAX_POOLED_BYTES).contains(&layout.size()) && layout.align() <= PAGE
}

fn class_size(class: usize) -> usize {
    let (k, j) = (class / SUBCLASSES, class % SUBCLASSES + SUBCLASSES);
    j << (k - 3)
}

fn evict_one(p: &mut Pool, class: usize) {
    let block = p.heads[class];
    // SAFETY: a block on a free list is ours, mapped, and starts with the next block's address.
    p.heads[class] = unsafe { *(block as *const usize) };
    let size = class_size(class);
    sys::unmap(block as *mut u8, size);
    p.stats.free_bytes -= size;
    p.stats.mapped_bytes -= size;
    p.stats.evictions += 1;
}

/// A block of `class`: `(pointer, fresh)`, fresh meaning just mapped and so already zero.
fn take(class: usize, size: usize) -> (*mut u8, bool) {
    let mut p = lock();
    let head = p.heads[class];
    p.live += size;
    p.stats.peak_live_bytes = p.stats.peak_live_bytes.max(p.live);
    if head != 0 {
        // SAFETY: as in `evict_one`.
        p.heads[class] = unsafe { *(head as *const usize) };
        p.stats.free_bytes -= size;
        p.stats.hits += 1;
        return (head as *mut u8, false);
    }
    let budget = (p.stats.peak_live_bytes / 4 * 5).max(MIN_BUDGET);
    let mut top = CLASSES;
    while p.stats.mapped_bytes + size > budget && p.stats.free_bytes > 0 && top > 0 {
        top -= 1;
        while p.heads[top] != 0 && p.stats.mapped_bytes + size > budget {
            evict_one(&mut p, top);
        }
    }
    let block = sys::map(size);
    if block.is_null() {
        p.live -= size;
        return (block, true);
    }
    p.stats.mapped_bytes += size;
    p.stats.misses += 1;
    (block, true)
}

fn give_back(ptr: *mut u8, class: usize, size: usize) {
    let mut p = lock();
    p.live -= size;
    if CACHING.load(Ordering::Relaxed) {
        // SAFETY: the block is ours, mapped and at least a page long; its first word becomes the link.
        unsafe { *(ptr as *mut usize) = p.heads[class] };
        p.heads[class] = ptr as usize;
        p.stats.free_bytes += size;
    } else {
        sys::unmap(ptr, size);
        p.stats.mapped_bytes -= size;
    }
}

// SAFETY: every path either forwards to `System` with the caller's layout, or serves a page-aligned block
// of at least `layout.size()` bytes that no one else holds (fresh from mmap or popped from a free list).
unsafe impl GlobalAlloc for PooledAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !pooled(&layout) {
            return unsafe { System.alloc(layout) };
        }
        let (class, size) = class_of(layout.size());
        take(class, size).0
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !pooled(&layout) {
            return unsafe { System.alloc_zeroed(layout) };
        }
        let (class, size) = class_of(layout.size());
        let (ptr, fresh) = take(class, size);
        if !fresh && !ptr.is_null() {
            // A reused block holds old values; a fresh mapping is zero already (no memset, no extra faults).
            unsafe { std::ptr::write_bytes(ptr, 0, layout.size()) };
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if !pooled(&layout) {
            return unsafe { System.dealloc(ptr, layout) };
        }
        let (class, size) = class_of(layout.size());
        give_back(ptr, class, size);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `new_size` is non-zero and fits `isize` (the caller's contract) with the same alignment.
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        match (pooled(&layout), pooled(&new_layout)) {
            (false, false) => return unsafe { System.realloc(ptr, layout, new_size) },
            (true, true) if class_of(layout.size()).0 == class_of(new_size).0 => return ptr,
            _ => {}
        }
        let new = unsafe { self.alloc(new_layout) };
        if !new.is_null() {
            unsafe {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
        }
        new
    }
}

#[cfg(unix)]
mod sys {
    /// A fresh zeroed mapping of `size` bytes (a multiple of the page), or null.
    pub(super) fn map(size: usize) -> *mut u8 {
        // SAFETY: an anonymous private mapping touches no existing memory.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                size,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        #[cfg(target_os = "linux")]
        if size >= 2 << 20 {
            // Advice only: where transparent huge pages are off, this does nothing.
            unsafe { libc::madvise(p, size, libc::MADV_HUGEPAGE) };
        }
        p as *mut u8
    }

    /// Unmaps a block from [`map`].
    pub(super) fn unmap(p: *mut u8, size: usize) {
        // SAFETY: `p` came from `map(size)` and nothing refers to it any more.
        unsafe { libc::munmap(p as *mut libc::c_void, size) };
    }
}

#[cfg(not(unix))]
mod sys {
    pub(super) fn map(_size: usize) -> *mut u8 {
        unreachable!("the pool serves no request off Unix")
    }
    pub(super) fn unmap(_p: *mut u8, _size: usize) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_requests_up_to_the_largest_pooled_size_count_as_pooled() {
        // The only test of this binary that calls the pool, so the counters move by its requests alone.
        let sizes = [(2 << 20, true), (MAX_POOLED_BYTES, true), (MAX_POOLED_BYTES + 1, false), (960 << 20, false)];
        for (size, counted) in sizes {
            let layout = Layout::from_size_align(size, 64).unwrap();
            let before = pool_stats().live_bytes;
            // SAFETY: a non-zero layout; the block is written at both ends and freed with the same layout.
            unsafe {
                let p = PooledAlloc.alloc(layout);
                assert!(!p.is_null());
                *p = 1;
                *p.add(size - 1) = 2;
                let live = pool_stats().live_bytes - before;
                assert_eq!(live >= size, counted, "{size} bytes: {live} pooled bytes live");
                PooledAlloc.dealloc(p, layout);
            }
            assert_eq!(pool_stats().live_bytes, before);
        }
    }

    #[test]
    fn classes_cover_every_size_with_at_most_an_eighth_wasted() {
        let mut last = (0, 0);
        for size in (MIN_POOLED_BYTES..MIN_POOLED_BYTES * 9).step_by(4093).chain([1 << 30, (1 << 30) + 1]) {
            let (class, block) = class_of(size);
            assert!(block >= size && (block - size) * 8 <= block, "size {size} -> block {block}");
            assert_eq!(block % PAGE, 0, "blocks are whole pages");
            assert_eq!(class_size(class), block, "class {class} of size {size}");
            assert!(class >= last.0 && block >= last.1, "classes grow with the size");
            last = (class, block);
        }
        assert_eq!(class_of(2 << 20), class_of((1 << 20) * 2), "a power of two is its own class");
        assert_eq!(class_of((2 << 20) + 1).1, (2 << 20) + (1 << 18));
    }
}
