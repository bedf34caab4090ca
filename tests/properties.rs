//! Property tests of STORK-GP invariants on random configurations and streams.

use proptest::prelude::*;
use stork::gp::{Precision, StorkGp, StorkParams};

fn params() -> impl Strategy<Value = StorkParams> {
    params_up_to(8)
}

/// Random parameters with a capacity of at most `capacity` basis vectors.
fn params_up_to(capacity: usize) -> impl Strategy<Value = StorkParams> {
    (1usize..=3, 1usize..=3, 1usize..=4, 1usize..=capacity)
        .prop_flat_map(|(d, p, tau, cap)| {
            (
                Just((d, p, tau, cap)),
                prop::collection::vec(0.1f64..5.0, d),
                any::<bool>(),
                0.5f64..2.0,
                0.1f64..3.0,
                -6.0f64..0.0,
                prop_oneof![Just(1e-4), 1e-9f64..0.1],
            )
        })
        .prop_map(
            |((d, p, tau, cap), l, shared, rho, sf2, log_ratio, eps)| StorkParams {
                input_dim: d,
                output_dim: p,
                tau,
                capacity: cap,
                length_scales: if shared { vec![l[0]] } else { l },
                rho,
                signal_variance: sf2,
                noise_variance: sf2 * 10f64.powf(log_ratio),
                novelty_eps: eps,
            },
        )
}

fn stream() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-2.0f64..2.0, 3 * 60)
}

/// Runs the one-step protocol over `values` (as rows of `d` values), checking invariants.
fn run_checked(model: &mut StorkGp, values: &[f64]) -> Result<Vec<(Vec<f64>, f64)>, TestCaseError> {
    let d = model.config().input_dim();
    let p = model.config().output_dim();
    let rows: Vec<&[f64]> = values.chunks_exact(d).collect();
    let mut out = Vec::new();
    for t in 0..rows.len() - 1 {
        model.push(rows[t]);
        let mut mean = vec![0.0; p];
        let var = model.predict(&mut mean);
        prop_assert!(var.is_finite() && var > 0.0, "variance {var} at step {t}");
        prop_assert!(
            mean.iter().all(|m| m.is_finite()),
            "mean {mean:?} at step {t}"
        );
        let target: Vec<f64> = (0..p).map(|i| rows[t + 1][i % d]).collect();
        model.train(&target);
        prop_assert!(model.n_basis() <= model.config().capacity());
        out.push((mean, var));
    }
    Ok(out)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn variance_positive_and_capacity_kept(p in params(), values in stream()) {
        let mut model = StorkGp::new(p.validate().unwrap());
        run_checked(&mut model, &values)?;
    }

    /// Predictions read a copy of `C` made from `S` and `Q` after training: a model that
    /// predicted before every training step and one that never predicted predict alike.
    #[test]
    fn predictions_depend_only_on_the_learned_state(p in params(), values in stream(), probe in stream()) {
        let mut a = StorkGp::new(p.clone().validate().unwrap());
        run_checked(&mut a, &values)?;
        let mut b = StorkGp::new(p.validate().unwrap());
        let (d, out) = (b.config().input_dim(), b.config().output_dim());
        let rows: Vec<&[f64]> = values.chunks_exact(d).collect();
        for t in 0..rows.len() - 1 {
            b.push(rows[t]);
            let target: Vec<f64> = (0..out).map(|i| rows[t + 1][i % d]).collect();
            b.train(&target);
        }
        for row in probe.chunks_exact(d) {
            a.push(row);
            b.push(row);
            let (mut ma, mut mb) = (vec![0.0; out], vec![0.0; out]);
            prop_assert_eq!(a.predict(&mut ma).to_bits(), b.predict(&mut mb).to_bits());
            prop_assert_eq!(ma, mb);
        }
    }

    /// Training that keeps the prediction's copy of `C` current writes the values a refresh
    /// computes: every prediction of the one-step protocol is bit-identical, and so is the
    /// learned state.
    #[test]
    fn training_that_keeps_the_predictor_predicts_bit_identically(p in params(), values in stream()) {
        let mut a = StorkGp::new(p.clone().validate().unwrap());
        let mut b = StorkGp::new(p.validate().unwrap());
        let (d, out) = (a.config().input_dim(), a.config().output_dim());
        let rows: Vec<&[f64]> = values.chunks_exact(d).collect();
        for t in 0..rows.len() - 1 {
            a.push(rows[t]);
            b.push(rows[t]);
            let (mut ma, mut mb) = (vec![0.0; out], vec![0.0; out]);
            prop_assert_eq!(a.predict(&mut ma).to_bits(), b.predict(&mut mb).to_bits(), "step {}", t);
            prop_assert_eq!(ma, mb, "step {}", t);
            let target: Vec<f64> = (0..out).map(|i| rows[t + 1][i % d]).collect();
            prop_assert_eq!(a.train(&target), b.train_keeping_predictor(&target));
            prop_assert_eq!(a.to_bytes(), b.to_bytes());
        }
    }

    /// Predicting from the single-precision copy changes no training step and no learned
    /// value, and each prediction stays within a small multiple of the rounding of single
    /// precision (2^-24) of the scales `prediction_scales` gives. Capacities up to 64, so that
    /// the blocked loops of the single-precision quadratic form run.
    #[test]
    fn single_precision_predictions_stay_close_and_leave_training_alone(p in params_up_to(64), values in stream()) {
        let mut a = StorkGp::new(p.clone().validate().unwrap());
        let mut b = StorkGp::new(p.validate().unwrap());
        b.set_prediction_precision(Precision::F32);
        prop_assert_eq!(b.prediction_precision(), Precision::F32);
        let (d, out) = (a.config().input_dim(), a.config().output_dim());
        let rows: Vec<&[f64]> = values.chunks_exact(d).collect();
        let u = f64::from(f32::EPSILON) / 2.0;
        for t in 0..rows.len() - 1 {
            a.push(rows[t]);
            b.push(rows[t]);
            let (mut ma, mut mb) = (vec![0.0; out], vec![0.0; out]);
            let (va, vb) = (a.predict(&mut ma), b.predict(&mut mb));
            let (mean_scale, var_scale) = a.prediction_scales();
            prop_assert!((va - vb).abs() <= 64.0 * u * var_scale, "step {}: {} vs {} (scale {})", t, va, vb, var_scale);
            for (x, y) in ma.iter().zip(&mb) {
                prop_assert!((x - y).abs() <= 64.0 * u * mean_scale, "step {}: mean {} vs {} (scale {})", t, x, y, mean_scale);
            }
            let target: Vec<f64> = (0..out).map(|i| rows[t + 1][i % d]).collect();
            prop_assert_eq!(a.train(&target), b.train(&target));
            // The learned state alike (the health counters also count predictions' repairs).
            let (ga, gb) = (a.gp(), b.gp());
            prop_assert_eq!(ga.s_matrix(), gb.s_matrix());
            prop_assert_eq!(ga.q_matrix(), gb.q_matrix());
            prop_assert_eq!(ga.alpha_matrix(), gb.alpha_matrix());
            prop_assert_eq!(ga.health().updates_refused, gb.health().updates_refused);
        }
        b.set_prediction_precision(Precision::F64);
        a.push(rows[0]);
        b.push(rows[0]);
        let (mut ma, mut mb) = (vec![0.0; out], vec![0.0; out]);
        prop_assert_eq!(a.predict(&mut ma).to_bits(), b.predict(&mut mb).to_bits());
        prop_assert_eq!(ma, mb);
    }

    #[test]
    fn save_load_round_trip_is_bit_identical(p in params(), first in stream(), second in stream()) {
        let mut model = StorkGp::new(p.validate().unwrap());
        run_checked(&mut model, &first)?;
        let bytes = model.to_bytes();
        let mut loaded = StorkGp::from_bytes(&bytes).unwrap();
        prop_assert_eq!(loaded.to_bytes(), bytes);
        let a = run_checked(&mut model, &second)?;
        let b = run_checked(&mut loaded, &second)?;
        for ((ma, va), (mb, vb)) in a.iter().zip(&b) {
            prop_assert_eq!(va.to_bits(), vb.to_bits());
            for (x, y) in ma.iter().zip(mb) {
                prop_assert_eq!(x.to_bits(), y.to_bits());
            }
        }
    }
}

/// A grasp of a random stream: its observations and the label taught after it (`None`: never
/// labelled).
type RandomGrasp = (Vec<Vec<f64>>, Option<usize>);

fn random_grasps(dim: usize) -> impl Strategy<Value = Vec<RandomGrasp>> {
    let grasp = (
        prop::collection::vec(prop::collection::vec(-50.0f64..50.0, dim), 2..7),
        prop::option::of(0usize..3),
    );
    prop::collection::vec(grasp, 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Over the taught classes and "an object not yet taught", the posterior is a distribution
    /// at every step; with nothing taught the new object is certain; the decision's novel flag
    /// and early decisions follow the rules of docs/algorithm.md §6.5.
    #[test]
    fn the_open_world_posterior_is_a_distribution_and_the_flags_follow_it(
        grasps in random_grasps(7),
    ) {
        let yaml = "hand: {joints: [a, b], patches: [p], taxels: [1]}\n\
                    expert: {capacity: 8, tau: 2}";
        let cfg = stork::config::Config::from_yaml(yaml).unwrap();
        let threshold = cfg.decision().params().confidence_threshold;
        let z_threshold = cfg.decision().params().novelty.threshold;
        let mut tc = stork::classifier::StorkTc::new(cfg.expert().clone(), cfg.decision());
        let labels = ["cup", "book", "ball"];
        for (observations, label) in &grasps {
            let taught = tc.registry().len();
            let prior = tc.new_object_prior();
            prop_assert!(prior > 0.0 && prior <= 1.0, "prior {prior}");
            prop_assert!(taught > 0 || prior == 1.0);
            tc.start_grasp().unwrap();
            let mut last = 0.0;
            for o in observations {
                let step = tc.observe(o).unwrap();
                let p_new = step.new_probability;
                let sum = tc.class_posterior().iter().sum::<f64>() + p_new;
                prop_assert!((sum - 1.0).abs() < 1e-9, "sum {sum}");
                prop_assert!((0.0..=1.0).contains(&p_new));
                prop_assert!(taught > 0 || p_new == 1.0, "nothing taught, P(new) {p_new}");
                if step.early_decision.is_some() {
                    prop_assert!(p_new < 1.0 - threshold, "early at P(new) {p_new}");
                }
                last = p_new;
            }
            let (d, record) = tc.end_grasp().unwrap();
            prop_assert_eq!(d.new_probability, last);
            let z_flags = d.novelty > z_threshold;
            prop_assert_eq!(d.novel, taught == 0 || d.new_probability >= d.confidence || z_flags);
            prop_assert!(!d.novel || d.passed);
            if let Some(l) = label {
                // A refused grasp (non-finite model) changes nothing; either way the stream goes on.
                let _ = tc.learn(labels[*l], &record);
            }
        }
    }
}
