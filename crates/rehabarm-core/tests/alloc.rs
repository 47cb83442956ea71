//! The field query is real-time safe: it never allocates (a counting global allocator).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic
#![allow(unsafe_code)] // the counting allocator of this test only

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use rehabarm_core::{repulsive, FieldParams, Polygon};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn field_queries_do_not_allocate() {
    let v = common::star(1000, |i| 0.3 + 0.05 * ((i * 7) as f64).sin());
    let poly = Polygon::new(&v, [0.0, 0.0]).expect("valid");
    let params = FieldParams::new(530.0, 0.1, 1.0).expect("params");
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut total = 0.0;
    for k in 0..10_000 {
        let a = k as f64 * 0.001;
        let r = 0.2 + 0.2 * ((k % 100) as f64 / 100.0);
        if let Ok(s) = repulsive(&poly, &params, [r * a.cos(), r * a.sin()]) {
            total += s.force_n[0];
        }
        let _ = repulsive(&poly, &params, [f64::NAN, 0.0]);
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "a field query allocated");
    assert!(total.is_finite());
}
