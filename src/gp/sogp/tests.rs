use super::*;
use crate::gp::params::StorkParams;

/// A checked configuration: inputs of `dim` values in windows of `tau`, two outputs, unit
/// signal variance, the paper's `rho` and novelty threshold.
fn config(dim: usize, tau: usize, capacity: usize, noise: f64) -> StorkConfig {
    StorkParams {
        input_dim: dim,
        output_dim: 2,
        tau,
        capacity,
        length_scales: vec![0.8],
        rho: 0.99,
        signal_variance: 1.0,
        noise_variance: noise,
        novelty_eps: 1e-4,
    }
    .validate()
    .unwrap()
}

/// Window states of a stream of inputs (`dim` values each, newest first), one per step from
/// step `start` on: consecutive windows share all inputs but one, as a model's basis vectors
/// do.
fn stream(dim: usize, tau: usize, start: usize, steps: usize) -> Vec<Vec<f64>> {
    let input = |t: usize| -> Vec<f64> {
        (0..dim)
            .map(|c| (t as f64 * (0.37 + 0.11 * c as f64) + c as f64).sin())
            .collect()
    };
    (start + tau..start + tau + steps)
        .map(|t| (0..tau).flat_map(|j| input(t - j)).collect())
        .collect()
}

/// The two targets of state `x`.
fn target(x: &[f64]) -> [f64; 2] {
    [x[0] + 0.5 * x[1], (x[0] * x[1]).cos()]
}

/// Mean and variance of `gp` at `x`.
fn predict(gp: &mut SparseOnlineGp, x: &[f64]) -> ([f64; 2], f64) {
    let mut mean = [0.0; 2];
    let var = gp.predict(x, &mut mean);
    (mean, var)
}

/// A model trained once on each state of `states`.
fn trained(cfg: &StorkConfig, states: &[Vec<f64>]) -> SparseOnlineGp {
    let mut gp = SparseOnlineGp::new(cfg);
    for x in states {
        gp.train(x, &target(x));
    }
    gp
}

#[test]
fn precision_names_parse_back_and_others_are_refused() {
    for p in [Precision::F64, Precision::F32] {
        assert_eq!(p.name().parse::<Precision>(), Ok(p));
        // The name is also what a configuration file holds.
        let from_yaml: Precision = serde_saphyr::from_str(p.name()).unwrap();
        assert_eq!(from_yaml, p);
    }
    assert_eq!(Precision::default(), Precision::F64);
    for bad in ["F32", "f16", "", "f64 "] {
        assert_eq!(
            bad.parse::<Precision>(),
            Err(format!("must be f64 or f32, got {bad:?}"))
        );
    }
}

#[test]
fn trained_points_are_predicted_back_with_little_variance() {
    let (noise, states) = (1e-4, stream(2, 2, 0, 12));
    let cfg = config(2, 2, 50, noise);
    let mut gp = trained(&cfg, &states);
    assert_eq!(gp.n_basis(), states.len(), "every state is novel");
    let prior = gp.kernel().self_value() + noise;
    for x in &states {
        let (mean, var) = predict(&mut gp, x);
        for (m, y) in mean.iter().zip(target(x)) {
            assert!((m - y).abs() < 1e-3, "mean {m} for target {y}");
        }
        // The latent variance plus the noise: one observation of noise variance `noise` leaves
        // a latent variance below `noise` at that point, a ten-thousandth of the prior.
        assert!(
            var > noise && var < 2.0 * noise,
            "variance {var}, prior {prior}"
        );
    }
    // Far from every basis vector, the prior.
    let (mean, var) = predict(&mut gp, &[9.0, -9.0, 9.0, -9.0]);
    assert!(mean.iter().all(|m| m.abs() < 1e-12), "mean {mean:?}");
    assert!((var - prior).abs() < 1e-12 * prior, "variance {var}");
}

#[test]
fn capacity_is_kept_by_deleting_basis_vectors() {
    let capacity = 6;
    let mut gp = SparseOnlineGp::new(&config(2, 2, capacity, 1e-4));
    let mut deletions = 0;
    for x in stream(2, 2, 0, 40) {
        let outcome = gp.train(&x, &target(&x));
        if let TrainOutcome::FullWithDeletion { deleted } = outcome {
            assert!(deleted <= capacity, "deleted {deleted}");
            deletions += 1;
        }
        assert!(gp.n_basis() <= capacity, "{} basis vectors", gp.n_basis());
        let (mean, var) = predict(&mut gp, &x);
        assert!(mean.iter().all(|m| m.is_finite()) && var.is_finite() && var > 0.0);
    }
    assert_eq!(gp.n_basis(), capacity);
    assert!(deletions >= 20, "{deletions} deletions");
    assert_eq!(gp.health().total(), 0, "{:?}", gp.health());
}

#[test]
fn refused_updates_and_fallback_predictions_are_counted() {
    let noise = 1e-4;
    let states = stream(2, 2, 0, 5);
    let mut gp = trained(&config(2, 2, 20, noise), &states);
    assert_eq!(*gp.health(), Health::default());
    let before: Vec<_> = states.iter().map(|x| predict(&mut gp, x)).collect();
    let n = gp.n_basis();

    let mut nan_input = states[0].clone();
    nan_input[1] = f64::NAN;
    let outcome = gp.train(&nan_input, &[0.0, 0.0]);
    assert_eq!(outcome, TrainOutcome::Refused(Refusal::NonFiniteInput));
    let outcome = gp.train(&states[1], &[f64::INFINITY, 0.0]);
    assert_eq!(outcome, TrainOutcome::Refused(Refusal::NonFiniteInput));
    // A finite target whose innovation `(y - m) / (s2 + noise)` overflows, at a basis
    // vector (where `s2 + noise` is below 1).
    let outcome = gp.train(&states[2], &[f64::MAX, 0.0]);
    assert_eq!(outcome, TrainOutcome::Refused(Refusal::NonFiniteUpdate));
    assert_eq!(gp.health().updates_refused, 3, "{:?}", gp.health());

    // A refused step leaves the model as it was.
    assert_eq!(gp.n_basis(), n);
    for (x, (mean, var)) in states.iter().zip(&before) {
        let (m, v) = predict(&mut gp, x);
        assert_eq!(
            (m.map(f64::to_bits), v.to_bits()),
            (mean.map(f64::to_bits), var.to_bits())
        );
    }

    // A non-finite state predicts the prior, counted.
    let (mean, var) = predict(&mut gp, &nan_input);
    assert_eq!((mean, var), ([0.0; 2], gp.kernel().self_value() + noise));
    let health = *gp.health();
    assert_eq!((health.predictions_fallback, health.total()), (1, 4));
}

#[test]
fn single_precision_predictions_are_within_the_documented_bound() {
    // Windows of no more slots than an input has values: the double-precision predictor
    // keeps the distinct inputs too.
    let (dim, tau) = (3, 2);
    let states = stream(dim, tau, 0, 120);
    let mut exact = trained(&config(dim, tau, 60, 1e-3), &states[..100]);
    let mut single = exact.clone();
    single.set_prediction_precision(Precision::F32);
    assert_eq!(single.prediction_precision(), Precision::F32);
    let n = exact.n_basis();
    assert!(n > 32, "{n} basis vectors: the grouped loops must run");
    // docs/numerics.md, "Predictions in single precision": to first order, the variance errs
    // by at most `(6 u32 + (n + 1) u) |k|^T (|S| + |Q|) |k|` and each mean by
    // `(6 u32 + n u) sum_i |alpha_ip| max(k_i, 2^-126)`, the kernel vector adds `1e-9` times
    // the same scales, underflow `n 2^-148`.
    let (u32, u) = (f64::from(f32::EPSILON) / 2.0, f64::EPSILON / 2.0);
    let underflow = n as f64 * 2f64.powi(-148);
    let mut differ = 0;
    for x in &states[90..] {
        let (m64, v64) = predict(&mut exact, x);
        let (m32, v32) = predict(&mut single, x);
        let (mean_scale, var_scale) = exact.prediction_scales(x);
        let var_bound = (6.0 * u32 + (n + 1) as f64 * u + 1e-9) * var_scale + underflow;
        let mean_bound = (6.0 * u32 + n as f64 * u + 1e-9) * mean_scale + underflow;
        assert!((v32 - v64).abs() <= var_bound, "variance {v32} vs {v64}");
        for (a, b) in m32.iter().zip(&m64) {
            assert!((a - b).abs() <= mean_bound, "mean {a} vs {b}");
        }
        differ += usize::from(m32 != m64 || v32 != v64);
    }
    // The single-precision copy is what the predictions read: its rounding shows.
    assert!(
        differ > 0,
        "single-precision predictions identical to the double ones"
    );
}

#[test]
fn keeping_the_predictor_current_predicts_the_same_bits() {
    let states = stream(3, 2, 0, 80);
    let cfg = config(3, 2, 24, 1e-3);
    let (mut plain, mut kept) = (SparseOnlineGp::new(&cfg), SparseOnlineGp::new(&cfg));
    for (s, x) in states.iter().enumerate() {
        let (a, b) = (
            plain.train(x, &target(x)),
            kept.train_keeping_predictor(x, &target(x)),
        );
        assert_eq!(a, b, "step {s}");
        let next = &states[(s + 1) % states.len()];
        let (pa, pb) = (predict(&mut plain, next), predict(&mut kept, next));
        assert_eq!(pa.0.map(f64::to_bits), pb.0.map(f64::to_bits), "step {s}");
        assert_eq!(pa.1.to_bits(), pb.1.to_bits(), "step {s}");
    }
    assert!(plain.n_basis() == 24 && plain.health().total() == 0);
}

#[test]
fn cleared_model_relearns_and_restored_model_predicts_the_same_bits() {
    let noise = 1e-3;
    let cfg = config(2, 2, 16, noise);
    let states = stream(2, 2, 0, 40);
    let queries = stream(2, 2, 30, 30);
    let mut gp = trained(&cfg, &states);
    let bits = |gp: &mut SparseOnlineGp| -> Vec<u64> {
        queries
            .iter()
            .flat_map(|x| {
                let (mean, var) = predict(gp, x);
                [mean[0].to_bits(), mean[1].to_bits(), var.to_bits()]
            })
            .collect()
    };
    let want = bits(&mut gp);
    let state = gp.export();

    // Cleared: the prior everywhere; retrained on the same points, what a new model learns.
    gp.clear();
    assert_eq!(gp.n_basis(), 0);
    let prior = gp.kernel().self_value() + noise;
    for x in &queries {
        assert_eq!(predict(&mut gp, x), ([0.0; 2], prior));
    }
    for x in &states[..7] {
        gp.train(x, &target(x));
    }
    let mut fresh = trained(&cfg, &states[..7]);
    assert_eq!(bits(&mut gp), bits(&mut fresh));

    // Restored into a new model and into one that learned other points.
    for mut to in [
        SparseOnlineGp::new(&cfg),
        trained(&cfg, &stream(2, 2, 500, 20)),
    ] {
        to.import(&state).unwrap();
        assert_eq!(to.n_basis(), 16);
        assert_eq!(bits(&mut to), want);
    }
}

#[test]
fn the_mean_alone_is_the_mean_of_a_prediction_bit_for_bit() {
    let cfg = config(3, 3, 20, 1e-3);
    let states = stream(3, 3, 0, 40);
    let mut gp = trained(&cfg, &states);
    assert_eq!(gp.n_basis(), 20, "the basis is full");
    for precision in [Precision::F64, Precision::F32] {
        gp.set_prediction_precision(precision);
        for x in stream(3, 3, 7, 30).iter().chain(&[vec![9.0; 9]]) {
            let (full, _) = predict(&mut gp, x);
            let mut alone = [f64::NAN; 2];
            gp.prepare_prediction(x);
            gp.predict_mean_prepared(&mut alone);
            assert_eq!(full.to_vec(), alone.to_vec(), "{precision:?} at {x:?}");
        }
    }
    let prior = gp.kernel().self_value() + 1e-3;
    assert_eq!(gp.prior_variance(), prior);
}
