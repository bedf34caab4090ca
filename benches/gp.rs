//! STORK-GP step costs at the tactile classifier's size (D = P = 34, tau = 5).
//!
//! `cargo bench --bench gp`. Each train step includes the kernel vector (as when training on a
//! grasp); `predict` includes pushing the input into the window.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use std::hint::black_box;
use stork::gp::{BasisSet, RecursiveArdKernel, StorkGp, TrainOutcome};

#[path = "../tests/common/mod.rs"]
mod common;

use common::{tactile_params as params, Stream};

const D: usize = 34;
const TAU: usize = 5;

/// A model filled to capacity with random (novel) points.
fn full_model(capacity: usize, rng: &mut Stream) -> StorkGp {
    let mut model = StorkGp::new(params(capacity).validate().unwrap());
    let (mut u, mut y) = (vec![0.0; D], vec![0.0; D]);
    while model.n_basis() < capacity {
        rng.fill(&mut u);
        rng.fill(&mut y);
        model.push(&u);
        model.train(&y);
    }
    model
}

fn bench_steps(c: &mut Criterion) {
    for n in [100usize, 500] {
        let mut rng = Stream::new(0x5EED_0000 + n as u64);
        let mut model = full_model(n, &mut rng);
        let (mut u, mut y, mut mean) = (vec![0.0; D], vec![0.0; D], vec![0.0; D]);

        c.bench_function(&format!("predict/{n}bv"), |b| {
            b.iter(|| {
                rng.fill(&mut u);
                model.push(&u);
                black_box(model.predict(&mut mean))
            })
        });

        c.bench_function(&format!("train_full_with_deletion/{n}bv"), |b| {
            b.iter_batched(
                || {
                    let (mut u, mut y) = (vec![0.0; D], vec![0.0; D]);
                    rng.fill(&mut u);
                    rng.fill(&mut y);
                    (u, y)
                },
                |(u, y)| {
                    model.push(&u);
                    let out = model.train(&y);
                    debug_assert!(matches!(out, TrainOutcome::FullWithDeletion { .. }));
                    black_box(out)
                },
                BatchSize::SmallInput,
            )
        });

        // Training on a state that is already a basis vector: no novelty, a sparse update.
        // (A new basis vector can be the one deleted at once: then try another state.)
        loop {
            rng.fill(&mut u);
            rng.fill(&mut y);
            model.push(&u);
            model.train(&y);
            if model.train(&y) == TrainOutcome::Sparse {
                break;
            }
        }
        c.bench_function(&format!("train_sparse/{n}bv"), |b| {
            b.iter(|| black_box(model.train(&y)))
        });

        let kernel = RecursiveArdKernel::new(&params(n).validate().unwrap());
        let mut basis = BasisSet::new(n + 1, D * TAU);
        let mut b = vec![0.0; D * TAU];
        for slot in 0..n {
            rng.fill(&mut b);
            basis.set(slot, &b);
        }
        let mut x = vec![0.0; D * TAU];
        rng.fill(&mut x);
        let mut out = vec![0.0; n + 1];
        c.bench_function(&format!("kernel_vector/{n}bv"), |b| {
            b.iter(|| {
                kernel.vector_into(black_box(&x), &basis, n, &mut out);
                black_box(out[0])
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench_steps
}
criterion_main!(benches);
