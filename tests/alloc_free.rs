//! Once warm, a STORK-GP predict or train step allocates nothing on the heap.
//!
//! Its own test binary, because the counting allocator is global.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use stork::gp::{Precision, TrainOutcome};

struct Counting;

thread_local! {
    /// Allocations made by this thread (tests run in parallel threads).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// Allocations made by all threads.
static ALL: AtomicUsize = AtomicUsize::new(0);

/// Tests that count allocations of all threads run one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn count() {
    ALL.fetch_add(1, Ordering::SeqCst);
    // `try_with`: the slot may be gone while a thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: every call is passed on unchanged to the system allocator, which meets
// `GlobalAlloc`'s contract; counting touches only a thread-local counter and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's `layout` meets `alloc`'s contract, passed on as it is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` (every allocation goes there) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: `ptr` was allocated by `System` with `layout`; `new_size` is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn warm_predict_and_train_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    for precision in [Precision::F64, Precision::F32] {
        warm_steps_do_not_allocate(precision);
    }
}

/// Predictions in `precision` (which rebuild their copy of the model after every training
/// step) and training, once warm.
fn warm_steps_do_not_allocate(precision: Precision) {
    let mut model = common::trained_model(common::tactile_params(40), 60, 7);
    assert_eq!(model.n_basis(), 40, "warm-up must reach capacity");
    model.set_prediction_precision(precision);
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
    assert_eq!(
        after - before,
        0,
        "heap allocations during warm steps, {precision:?}"
    );
    assert!(
        seen[0] && seen[1],
        "both full-with-deletion and sparse updates exercised: {seen:?}"
    );
}

fn grasp(s: &mut common::Stream) -> Vec<Vec<f64>> {
    (0..12)
        .map(|_| {
            let mut o = vec![0.0; 34];
            s.fill(&mut o);
            o
        })
        .collect()
}

/// A classifier of three classes, each taught three grasps.
fn trained_classifier(stream: &mut common::Stream) -> stork::classifier::StorkTc {
    use stork::classifier::{DecisionConfig, StorkTc};
    let cfg = common::tactile_params(40).validate().unwrap();
    let mut tc = StorkTc::new(cfg, DecisionConfig::default());
    for label in ["a", "b", "c"] {
        for _ in 0..3 {
            tc.start_grasp().unwrap();
            for o in &grasp(stream) {
                tc.observe(o).unwrap();
            }
            let (_, record) = tc.end_grasp().unwrap();
            tc.learn(label, &record).unwrap();
        }
    }
    tc
}

/// Allocations on this thread and on all threads during the observations of one grasp.
fn grasp_allocations(tc: &mut stork::classifier::StorkTc, probe: &[Vec<f64>]) -> (usize, usize) {
    tc.start_grasp().unwrap();
    let (before, before_all) = (allocations(), ALL.load(Ordering::SeqCst));
    let mut updates = 0;
    for o in probe {
        let step = tc.observe(o).unwrap();
        updates += usize::from(step.best.is_some());
    }
    let counts = (
        allocations() - before,
        ALL.load(Ordering::SeqCst) - before_all,
    );
    assert_eq!(updates, probe.len());
    assert_eq!(tc.filter().updates() as usize, probe.len() - 1);
    tc.abort_grasp();
    counts
}

#[test]
fn warm_classifier_steps_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut stream = common::Stream::new(5);
    let mut tc = trained_classifier(&mut stream);
    tc.set_parallel_min_work(usize::MAX);
    let probe = grasp(&mut stream);
    for precision in [Precision::F64, Precision::F32] {
        tc.set_prediction_precision(precision).unwrap();
        // One grasp to warm the new copies.
        grasp_allocations(&mut tc, &probe);
        assert_eq!(
            grasp_allocations(&mut tc, &probe).0,
            0,
            "heap allocations during classifier steps, {precision:?}"
        );
    }
}

#[test]
fn warm_pruned_classifier_steps_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (mut tc, probe) = pruned_classifier();
    tc.set_parallel_min_work(usize::MAX);
    grasp_allocations(&mut tc, &probe);
    let before = tc.prune_counts();
    assert_eq!(grasp_allocations(&mut tc, &probe).0, 0);
    let after = tc.prune_counts();
    assert!(
        after.skipped > before.skipped && after.screened > before.screened,
        "{before:?} {after:?}"
    );
}

/// Idle experts tightened on the workers too: once they run, no thread allocates (see
/// [`parallel_grasps_do_not_allocate`]).
#[test]
fn warm_parallel_pruned_classifier_steps_do_not_allocate_on_any_thread() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (mut tc, probe) = pruned_classifier();
    tc.set_parallel_min_work(0);
    let before = tc.prune_counts();
    parallel_grasps_do_not_allocate(&mut tc, &probe, Precision::F64);
    let after = tc.prune_counts();
    assert!(after.screened > before.screened, "{before:?} {after:?}");
}

/// A classifier of four classes taught one grasp each, and the grasp of the first:
/// presented again, it skips the others and tightens them.
fn pruned_classifier() -> (stork::classifier::StorkTc, Vec<Vec<f64>>) {
    use stork::classifier::{DecisionParams, Likelihood};
    let mut stream = common::Stream::new(7);
    // A grasp taught to "a" first, then presented again: "a" explains it far better than the
    // others, and untempered likelihoods skip them and catch them up within the grasp.
    let probe = grasp(&mut stream);
    // No early decision: its label is a new string.
    let params = DecisionParams {
        likelihood: Likelihood::Paper,
        early_decision_steps: 1000,
        ..DecisionParams::default()
    };
    let cfg = common::tactile_params(40).validate().unwrap();
    let mut tc = stork::classifier::StorkTc::new(cfg, params.validate().unwrap());
    tc.set_parallel_min_work(usize::MAX);
    for label in ["a", "b", "c", "d"] {
        let g = if label == "a" {
            probe.clone()
        } else {
            grasp(&mut stream)
        };
        tc.start_grasp().unwrap();
        for o in &g {
            tc.observe(o).unwrap();
        }
        let (_, record) = tc.end_grasp().unwrap();
        tc.learn(label, &record).unwrap();
    }
    (tc, probe)
}

/// The experts predicting on worker threads: once the workers run, no thread allocates. Counted
/// over all threads, so the tests of this binary run one at a time; the test harness's own
/// thread may still allocate when another test ends, so it suffices that one grasp of twenty
/// allocates on no thread; this thread must allocate in none.
#[test]
fn warm_parallel_classifier_steps_do_not_allocate_on_any_thread() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut stream = common::Stream::new(6);
    let mut tc = trained_classifier(&mut stream);
    tc.set_parallel_min_work(0);
    let probe = grasp(&mut stream);
    for precision in [Precision::F64, Precision::F32] {
        tc.set_prediction_precision(precision).unwrap();
        parallel_grasps_do_not_allocate(&mut tc, &probe, precision);
    }
}

/// Twenty grasps of `tc` after three to warm it; see the test above.
fn parallel_grasps_do_not_allocate(
    tc: &mut stork::classifier::StorkTc,
    probe: &[Vec<f64>],
    precision: Precision,
) {
    // Warm: the workers start and their buffers grow.
    for _ in 0..3 {
        grasp_allocations(tc, probe);
    }
    let counts: Vec<(usize, usize)> = (0..20).map(|_| grasp_allocations(tc, probe)).collect();
    assert!(
        counts.iter().all(|c| c.0 == 0),
        "this thread allocated, {precision:?}: {counts:?}"
    );
    assert!(
        counts.iter().any(|c| c.1 == 0),
        "heap allocations on some thread in every grasp, {precision:?}: {counts:?}"
    );
}
