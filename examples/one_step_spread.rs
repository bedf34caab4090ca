//! How the cost of the one-step protocol's predictions spreads from one step to the next
//! (docs/benchmarks.md, "One model: predict and train", its long streams):
//! `cargo run --release --example one_step_spread [BASIS_VECTORS [STEPS]]`.
//!
//! Fills a model of the shipped expert settings (D = P = 34, tau = 5) to its capacity with
//! random observation-like inputs, as `stork bench speed` does, then runs the one-step pattern
//! in double precision (push a novel input, predict, train a full update with deletion, train
//! the same state again) and times each prediction; then as many plain predictions on the
//! model it has trained. Prints percentiles and the mean of each: the mean of `bench speed`'s
//! batches includes the rare predictions that pay for keeping the table of distinct inputs,
//! which a percentile of single predictions shows apart.

use std::time::Instant;
use stork::config::Config;
use stork::gp::{Precision, StorkGp};
use stork::rng::SplitMix64;

/// Random observation-like values, 0 to 100.
fn fill(rng: &mut SplitMix64, v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x = 100.0 * rng.uniform());
}

/// `p10 p50 p90 p99 max mean` of microseconds.
fn spread(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q) as usize];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    format!(
        "p10 {:.1}  p50 {:.1}  p90 {:.1}  p99 {:.1}  max {:.1}  mean {mean:.2} us",
        at(0.1),
        at(0.5),
        at(0.9),
        at(0.99),
        at(1.0)
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(250), |s| s.parse())?;
    let steps: usize = args.next().map_or(Ok(2000), |s| s.parse())?;
    let mut params = Config::from_yaml("")?.expert().params().clone();
    params.capacity = n;
    let mut model = StorkGp::new(params.validate()?);
    let mut rng = SplitMix64::new(42);
    let (mut u, mut y, mut mean) = ([0.0; 34], [0.0; 34], [0.0; 34]);
    while model.n_basis() < n {
        fill(&mut rng, &mut u);
        fill(&mut rng, &mut y);
        model.push(&u);
        model.predict(&mut mean);
        model.train(&y);
    }
    model.set_prediction_precision(Precision::F64);
    let (mut after, mut plain) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        fill(&mut rng, &mut u);
        fill(&mut rng, &mut y);
        model.push(&u);
        let t = Instant::now();
        std::hint::black_box(model.predict(&mut mean));
        after.push(t.elapsed().as_secs_f64() * 1e6);
        model.train_keeping_predictor(&y);
        model.train_keeping_predictor(&y);
    }
    for _ in 0..steps {
        fill(&mut rng, &mut u);
        model.push(&u);
        let t = Instant::now();
        std::hint::black_box(model.predict(&mut mean));
        plain.push(t.elapsed().as_secs_f64() * 1e6);
    }
    println!("{n} basis vectors, {steps} steps, double precision");
    println!("one-step: predict after training  {}", spread(after));
    println!("plain predictions, same model     {}", spread(plain));
    Ok(())
}
