//! A counting global allocator for zero-allocation tests.
//!
//! It wraps the system allocator and counts `alloc`, `alloc_zeroed` and `realloc` calls only
//! while a thread-local window is open on the calling thread, so the test harness's own
//! allocations (other test threads, output capture) are not counted. Install it in a test
//! binary with
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: alloc_counter::CountingAlloc = alloc_counter::CountingAlloc;
//! ```
//!
//! and measure with [`allocations_in`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The allocator; see the crate docs.
pub struct CountingAlloc;

thread_local! {
    /// Whether this thread is inside a counting window.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    /// Allocations seen on this thread inside windows.
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

fn note_allocation() {
    // `try_with`: the allocator may run while thread-locals are being torn down.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`; the counters are const-initialized
// thread-locals without destructors, whose access never allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Run `f` with counting on for this thread; returns the number of allocations it made.
/// Counts only if [`CountingAlloc`] is the global allocator of the binary.
pub fn allocations_in(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(0));
    COUNTING.with(|on| on.set(true));
    f();
    COUNTING.with(|on| on.set(false));
    COUNT.with(|c| c.get())
}
