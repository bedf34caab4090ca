//! Once warm, a STORK-GP predict or train step allocates nothing on the heap.
//!
//! Its own test binary, because the counting allocator is global.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use stork::gp::TrainOutcome;

struct Counting;

thread_local! {
    /// Allocations made by this thread (tests run in parallel threads).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot may be gone while a thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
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
    let before = allocations();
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
    let after = allocations();
    assert_eq!(after - before, 0, "heap allocations during warm steps");
    assert!(
        seen[0] && seen[1],
        "both full-with-deletion and sparse updates exercised: {seen:?}"
    );
}

#[test]
fn warm_classifier_steps_do_not_allocate() {
    use stork::classifier::{DecisionParams, StorkTc};
    let cfg = common::tactile_params(40).validate().unwrap();
    let mut tc = StorkTc::new(cfg, DecisionParams::default());
    let mut stream = common::Stream::new(5);
    let grasp = |s: &mut common::Stream| -> Vec<[f64; 34]> {
        (0..12)
            .map(|_| {
                let mut o = [0.0; 34];
                s.fill(&mut o);
                o
            })
            .collect()
    };
    for label in ["a", "b", "c"] {
        for _ in 0..3 {
            tc.start_grasp().unwrap();
            for o in &grasp(&mut stream) {
                tc.observe(o).unwrap();
            }
            let (_, record) = tc.end_grasp().unwrap();
            tc.learn(label, &record).unwrap();
        }
    }
    let probe = grasp(&mut stream);
    tc.start_grasp().unwrap();
    let before = allocations();
    let mut updates = 0;
    for o in &probe {
        let step = tc.observe(o).unwrap();
        updates += usize::from(step.best.is_some());
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "heap allocations during classifier steps"
    );
    assert_eq!(updates, probe.len());
    assert_eq!(tc.filter().updates() as usize, probe.len() - 1);
}
