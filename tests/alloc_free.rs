//! Once warm, a STORK-GP predict or train step allocates nothing on the heap.
//!
//! Its own test binary, because the counting allocator is global.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use stork::gp::TrainOutcome;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn warm_predict_and_train_do_not_allocate() {
    let mut model = common::trained_model(common::tactile_params(40), 60, 7);
    assert_eq!(model.n_basis(), 40, "warm-up must reach capacity");
    let mut stream = common::Stream::new(99);
    let (mut u, mut y, mut mean) = (vec![0.0; 34], vec![0.0; 34], vec![0.0; 34]);
    let mut seen = [false; 3];
    // Warm the sparse path too.
    model.train(&y);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for step in 0..200 {
        stream.fill(&mut u);
        stream.fill(&mut y);
        model.push(&u);
        let var = model.predict(&mut mean);
        assert!(var > 0.0);
        // Training twice on one state: the second time it is no longer novel (sparse update).
        for _ in 0..1 + step % 2 {
            match model.train(&y) {
                TrainOutcome::FullWithDeletion { .. } => seen[0] = true,
                TrainOutcome::Sparse => seen[1] = true,
                TrainOutcome::Full => seen[2] = true,
                _ => {}
            }
        }
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "heap allocations during warm steps");
    assert!(
        seen[0] && seen[1],
        "both full-with-deletion and sparse updates exercised: {seen:?}"
    );
}
