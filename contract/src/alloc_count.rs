//! A counting global allocator for the loop processes. Every allocation bumps one relaxed atomic,
//! into one of two counters: allocations made while the thread is inside an iceoryx2 call (marked
//! with [`ipc_scope`]) and all others — our own. The tick loops must make none of their own;
//! iceoryx2's `loan_uninit` makes one per sample sent (an `Arc`), which the report shows apart.
//! Install with `#[global_allocator] static A: CountingAlloc = CountingAlloc;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

static OWN: AtomicU64 = AtomicU64::new(0);
static IPC: AtomicU64 = AtomicU64::new(0);
static AUX: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static IN_IPC: Cell<bool> = const { Cell::new(false) };
    /// This thread is not a tick loop (a bridge's bus threads): its allocations are counted apart.
    static AUX_THREAD: Cell<bool> = const { Cell::new(false) };
}

pub struct CountingAlloc;

#[inline]
fn count() {
    // try_with: during thread teardown the thread-local may be gone; count as our own then
    if AUX_THREAD.try_with(Cell::get).unwrap_or(false) {
        AUX.fetch_add(1, Ordering::Relaxed);
    } else if IN_IPC.try_with(Cell::get).unwrap_or(false) {
        IPC.fetch_add(1, Ordering::Relaxed);
    } else {
        OWN.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; counting has no effect on memory.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` (an iceoryx2 call) with its allocations counted as iceoryx2's.
#[inline]
pub fn ipc_scope<R>(f: impl FnOnce() -> R) -> R {
    let was = IN_IPC.with(|c| c.replace(true));
    let r = f();
    IN_IPC.with(|c| c.set(was));
    r
}

/// Marks the calling thread as an auxiliary thread (I/O next to the tick loop, such as a drive
/// bridge's CAN receive and send threads): its allocations go to [`aux_allocations`], not to
/// the tick loop's count.
pub fn mark_aux_thread() {
    AUX_THREAD.with(|c| c.set(true));
}

/// Allocations made by auxiliary threads so far.
pub fn aux_allocations() -> u64 {
    AUX.load(Ordering::Relaxed)
}

/// (our own, iceoryx2's) allocations so far in this process, auxiliary threads left out.
pub fn allocations() -> (u64, u64) {
    (OWN.load(Ordering::Relaxed), IPC.load(Ordering::Relaxed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scope_nests_and_restores() {
        IN_IPC.with(|c| assert!(!c.get()));
        ipc_scope(|| {
            IN_IPC.with(|c| assert!(c.get()));
            ipc_scope(|| ());
            IN_IPC.with(|c| assert!(c.get()));
        });
        IN_IPC.with(|c| assert!(!c.get()));
    }
}
