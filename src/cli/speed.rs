//! `stork bench speed`: the cost of one model's predict and train steps at 100 to 2000 basis
//! vectors (the shipped expert settings: D = P = 34, tau = 5), of classifying one observation
//! with 10, 50 and 100 experts of 500 basis vectors, and with 10 experts of 1000 and 2000; min /
//! median / max over repeats, on random observation-like inputs.

use anyhow::{Context, Result};
use serde_json::{json, Map, Value};
use std::path::PathBuf;
use std::time::Instant;
use stork::classifier::{DecisionConfig, Expert, ExpertRegistry, StorkTc};
use stork::gp::{Precision, StorkGp, StorkParams, TrainOutcome};
use stork::rng::SplitMix64;
use stork::tactile::ICUB_OBS_DIM as OBS_DIM;

/// Arguments of `stork bench speed`.
#[derive(Debug, clap::Args)]
pub struct SpeedArgs {
    /// Repeats per figure (each a batch of calls; min, median and max over the repeats).
    #[arg(long, default_value_t = 15)]
    repeats: usize,
    /// Write the medians as JSON (`predict_us`, `predict_after_train_us`, `train_full_us`,
    /// `train_sparse_us`, the same three in the one-step protocol, where training keeps the
    /// prediction's copy current: `one_step_predict_after_train_us`, `one_step_train_full_us`,
    /// `one_step_train_sparse_us`; `classify_us`, `classify_10_experts_us`; with --e2e also
    /// `e2e_p50_ms`, `e2e_p99_ms`).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also measure the node end to end: rclpy publishes tactile messages, rclpy receives the
    /// posteriors, with one expert per class of the dataset, inside a loopback-only network
    /// namespace (needs launch_scripts/setup_ros_env.sh).
    #[arg(long)]
    e2e: bool,
    /// Streaming time per rate for --e2e, in seconds.
    #[arg(long, default_value_t = 20.0)]
    e2e_seconds: f64,
    /// Message rates for --e2e, in Hz.
    #[arg(long, num_args = 1.., default_values_t = [10.0, 50.0])]
    e2e_rates: Vec<f64>,
    /// Basis-vector counts of the predict and train figures (comma-separated; none: skipped).
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 0..,
        default_value = "100,250,500,1000,2000"
    )]
    basis: Vec<usize>,
    /// Expert counts of the classification figures at 500 basis vectors (comma-separated;
    /// none: skipped).
    #[arg(long, value_delimiter = ',', num_args = 0.., default_value = "10,50,100")]
    experts: Vec<usize>,
    /// Basis-vector counts of the classification figures with 10 experts (comma-separated;
    /// none: skipped).
    #[arg(long, value_delimiter = ',', num_args = 0.., default_value = "1000,2000")]
    ten_experts_basis: Vec<usize>,
    /// Precision of the copy of each model that predictions read (`expert.prediction_precision`),
    /// for the predict and classify figures. Training is the same code in either precision, and
    /// its figures, the prediction right after training and the one-step protocol's are taken
    /// in double precision.
    #[arg(long, default_value = "f32")]
    precision: Precision,
}

/// Microseconds per observation classified by `experts` copies of `model` (min, median, max
/// over at most 5 grasps of 12 observations).
fn classify_us(
    model: &StorkGp,
    experts: usize,
    repeats: usize,
    precision: Precision,
    rng: &mut SplitMix64,
) -> Result<(f64, f64, f64)> {
    let mut reg = ExpertRegistry::new(model.config().clone());
    for c in 0..experts {
        reg.insert(Expert::new(&format!("class{c}"), model.clone())?)?;
    }
    reg.set_prediction_precision(precision)?;
    let mut tc = StorkTc::with_registry(reg, DecisionConfig::default());
    let steps = 12;
    let mut times = Vec::new();
    let mut o = [0.0; OBS_DIM];
    for _ in 0..repeats.min(5) {
        tc.start_grasp()?;
        let t = Instant::now();
        for _ in 0..steps {
            fill(rng, &mut o);
            tc.observe(&o)?;
        }
        times.push(t.elapsed().as_secs_f64() * 1e6 / steps as f64);
        tc.abort_grasp();
    }
    Ok(stats(times))
}

/// The shipped configuration's expert settings (D = P = 34) at a capacity.
fn params(capacity: usize) -> Result<StorkParams> {
    let mut p = stork::config::Config::from_yaml("")?
        .expert()
        .params()
        .clone();
    p.capacity = capacity;
    Ok(p)
}

/// Random observation-like values, 0 to 100 (the scale of encoders and pressures).
fn fill(rng: &mut SplitMix64, v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x = 100.0 * rng.uniform());
}

/// A model filled to its capacity with random inputs (every one novel).
fn full_model(capacity: usize, rng: &mut SplitMix64) -> Result<StorkGp> {
    let mut m = StorkGp::new(params(capacity)?.validate()?);
    let (mut u, mut y, mut mean) = ([0.0; OBS_DIM], [0.0; OBS_DIM], [0.0; OBS_DIM]);
    while m.n_basis() < capacity {
        fill(rng, &mut u);
        fill(rng, &mut y);
        m.push(&u);
        m.predict(&mut mean);
        m.train(&y);
    }
    Ok(m)
}

/// min, median, max.
fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

fn row(name: &str, unit: &str, s: (f64, f64, f64)) {
    println!(
        "{name:<44} {:>10.1} {:>10.1} {:>10.1} {unit}",
        s.0, s.1, s.2
    );
}

/// One batch of `batch` steps of the one-step pattern on `m` at capacity: push a novel input,
/// predict (timed: right after the previous step's training), train (a full update with
/// deletion, timed), train on the same state again (a sparse update, timed); `keep`: training
/// keeps the prediction's copy current, as the one-step protocol does. One untimed step comes
/// first, so that the first timed prediction too follows a training step of the batch's kind
/// (not the plain predictions or the other kind of training before the batch). Returns the
/// mean microseconds of the prediction, the full update and the sparse update.
fn train_batch(m: &mut StorkGp, rng: &mut SplitMix64, batch: usize, keep: bool) -> (f64, f64, f64) {
    let (mut u, mut y, mut mean) = ([0.0; OBS_DIM], [0.0; OBS_DIM], [0.0; OBS_DIM]);
    let (mut tf, mut nf, mut ts, mut ns, mut tp) = (0.0, 0, 0.0, 0, 0.0);
    let train = |m: &mut StorkGp, y: &[f64]| {
        if keep {
            m.train_keeping_predictor(y)
        } else {
            m.train(y)
        }
    };
    fill(rng, &mut u);
    fill(rng, &mut y);
    m.push(&u);
    m.predict(&mut mean);
    train(m, &y);
    train(m, &y);
    for _ in 0..batch {
        fill(rng, &mut u);
        fill(rng, &mut y);
        m.push(&u);
        let t = Instant::now();
        std::hint::black_box(m.predict(&mut mean));
        tp += t.elapsed().as_secs_f64();
        // Novel random inputs at capacity: full updates with deletion.
        let t = Instant::now();
        let o = train(m, &y);
        let dt = t.elapsed().as_secs_f64();
        if matches!(o, TrainOutcome::FullWithDeletion { .. }) {
            tf += dt;
            nf += 1;
        }
        // The same state again is no longer novel: a sparse update.
        let t = Instant::now();
        let o = train(m, &y);
        let dt = t.elapsed().as_secs_f64();
        if matches!(o, TrainOutcome::Sparse) {
            ts += dt;
            ns += 1;
        }
    }
    (
        tp * 1e6 / batch as f64,
        tf * 1e6 / nf.max(1) as f64,
        ts * 1e6 / ns.max(1) as f64,
    )
}

/// Runs `stork bench speed`.
pub fn run(args: SpeedArgs) -> Result<()> {
    anyhow::ensure!(args.repeats >= 1, "--repeats must be at least 1");
    let mut rng = SplitMix64::new(42);
    let mut out = Map::new();
    let (mut predict, mut full, mut sparse) = (Map::new(), Map::new(), Map::new());
    let mut after_train = Map::new();
    let (mut one_step_predict, mut one_step_full, mut one_step_sparse) =
        (Map::new(), Map::new(), Map::new());
    let mut one_step_plain = Map::new();
    println!(
        "{:<44} {:>10} {:>10} {:>10}",
        "figure (D = P = 34, tau = 5)", "min", "median", "max"
    );
    for &n in &args.basis {
        anyhow::ensure!(n >= 1, "--basis counts must be at least 1");
        let base = full_model(n, &mut rng)?;
        let batch = 50;
        let (mut p_us, mut f_us, mut s_us) = (Vec::new(), Vec::new(), Vec::new());
        let mut pt_us = Vec::new();
        let (mut kpt_us, mut kf_us, mut ks_us) = (Vec::new(), Vec::new(), Vec::new());
        let mut kp_us = Vec::new();
        // Push + predict, `batch` times: the mean microseconds of one, or with `alone` of the
        // prediction alone (each timed by itself, as `train_batch` times them).
        let predict_batch = |m: &mut StorkGp, rng: &mut SplitMix64, alone: bool| {
            let (mut u, mut mean) = ([0.0; OBS_DIM], [0.0; OBS_DIM]);
            let (all, mut predicting) = (Instant::now(), 0.0);
            for _ in 0..batch {
                fill(rng, &mut u);
                m.push(&u);
                let t = alone.then(Instant::now);
                std::hint::black_box(m.predict(&mut mean));
                predicting += t.map_or(0.0, |t| t.elapsed().as_secs_f64());
            }
            let total = if alone {
                predicting
            } else {
                all.elapsed().as_secs_f64()
            };
            total * 1e6 / batch as f64
        };
        for _ in 0..args.repeats {
            let mut m = base.clone();
            m.set_prediction_precision(args.precision);
            p_us.push(predict_batch(&mut m, &mut rng, false));
            m.set_prediction_precision(Precision::F64);
            for (keep, (pt, f, s)) in [
                (false, (&mut pt_us, &mut f_us, &mut s_us)),
                (true, (&mut kpt_us, &mut kf_us, &mut ks_us)),
            ] {
                let t = train_batch(&mut m, &mut rng, batch, keep);
                pt.push(t.0);
                f.push(t.1);
                s.push(t.2);
            }
            // Plain predictions on the model the one-step rows have trained: what the
            // prediction after training costs without the training step before it.
            kp_us.push(predict_batch(&mut m, &mut rng, true));
        }
        let (p, f, s) = (stats(p_us), stats(f_us), stats(s_us));
        let pt = stats(pt_us);
        let (kpt, kf, ks) = (stats(kpt_us), stats(kf_us), stats(ks_us));
        let kp = stats(kp_us);
        row(&format!("predict (push + predict), {n} BVs"), "us", p);
        row(&format!("predict right after training, {n} BVs"), "us", pt);
        row(
            &format!("train, full update with deletion, {n} BVs"),
            "us",
            f,
        );
        row(&format!("train, sparse update, {n} BVs"), "us", s);
        row(
            &format!("one-step: predict after training, {n} BVs"),
            "us",
            kpt,
        );
        row(
            &format!("one-step: train, full with deletion, {n} BVs"),
            "us",
            kf,
        );
        row(&format!("one-step: train, sparse, {n} BVs"), "us", ks);
        row(
            &format!("one-step: predict, no training between, {n} BVs"),
            "us",
            kp,
        );
        let key = n.to_string();
        predict.insert(key.clone(), json!(p.1));
        after_train.insert(key.clone(), json!(pt.1));
        full.insert(key.clone(), json!(f.1));
        sparse.insert(key.clone(), json!(s.1));
        one_step_predict.insert(key.clone(), json!(kpt.1));
        one_step_full.insert(key.clone(), json!(kf.1));
        one_step_sparse.insert(key.clone(), json!(ks.1));
        one_step_plain.insert(key, json!(kp.1));
    }
    let mut classify = Map::new();
    if !args.experts.is_empty() {
        let model = full_model(500, &mut rng)?;
        for &experts in &args.experts {
            let s = classify_us(&model, experts, args.repeats, args.precision, &mut rng)?;
            row(
                &format!("classify one observation, {experts} experts of 500 BVs"),
                "us",
                s,
            );
            classify.insert(experts.to_string(), json!(s.1));
        }
    }
    let mut classify_10 = Map::new();
    for &n in &args.ten_experts_basis {
        anyhow::ensure!(n >= 1, "--ten-experts-basis counts must be at least 1");
        let model = full_model(n, &mut rng)?;
        let s = classify_us(&model, 10, args.repeats, args.precision, &mut rng)?;
        row(
            &format!("classify one observation, 10 experts of {n} BVs"),
            "us",
            s,
        );
        classify_10.insert(n.to_string(), json!(s.1));
    }
    out.insert("prediction_precision".into(), json!(args.precision));
    out.insert("predict_us".into(), Value::Object(predict));
    out.insert("predict_after_train_us".into(), Value::Object(after_train));
    out.insert("train_full_us".into(), Value::Object(full));
    out.insert("train_sparse_us".into(), Value::Object(sparse));
    out.insert(
        "one_step_predict_after_train_us".into(),
        Value::Object(one_step_predict),
    );
    out.insert(
        "one_step_train_full_us".into(),
        Value::Object(one_step_full),
    );
    out.insert(
        "one_step_train_sparse_us".into(),
        Value::Object(one_step_sparse),
    );
    out.insert("one_step_predict_us".into(), Value::Object(one_step_plain));
    out.insert("classify_us".into(), Value::Object(classify));
    out.insert("classify_10_experts_us".into(), Value::Object(classify_10));
    if args.e2e {
        #[cfg(feature = "ros")]
        out.extend(super::e2e::run(args.e2e_seconds, &args.e2e_rates)?);
        #[cfg(not(feature = "ros"))]
        anyhow::bail!("--e2e runs the node over DDS: it needs a stork built with the ros feature");
    }
    if let Some(path) = &args.json {
        std::fs::write(
            path,
            serde_json::to_string_pretty(&Value::Object(out))? + "\n",
        )
        .with_context(|| format!("cannot write --json {}", path.display()))?;
    }
    Ok(())
}
