//! A configuration that makes the reference implementation diverge stays usable here.
//!
//! Lorenz x with noise variance 1e-8 x signal variance: OTL's C and Q lose definiteness, the
//! variance goes negative and predictions reach NaN within about 10 steps (docs/algorithm.md §2,
//! docs/numerics.md).

mod common;

use stork::gp::{StorkGp, StorkParams};
use stork::protocol::run_one_step_ahead;

fn lorenz_run(noise_ratio: f64) -> (stork::protocol::ProtocolRun, StorkGp, stork::table::Table) {
    let input = common::reference_table("input_lorenz.csv");
    let sf2 = 0.00582;
    let params = StorkParams {
        input_dim: 1,
        output_dim: 1,
        tau: 5,
        capacity: 100,
        length_scales: vec![0.0735],
        rho: 2f64.sqrt(),
        signal_variance: sf2,
        noise_variance: sf2 * noise_ratio,
        novelty_eps: 1e-4,
    };
    let mut model = StorkGp::new(params.validate().unwrap());
    let run = run_one_step_ahead(&mut model, &input, Some(4000)).unwrap();
    (run, model, input)
}

#[test]
fn tiny_noise_gives_finite_positive_predictions_and_says_so() {
    for ratio in [1e-6, 1e-8, 1e-10] {
        let (run, model, input) = lorenz_run(ratio);
        for t in 0..run.steps() {
            let v = run.variances[t];
            assert!(
                v.is_finite() && v > 0.0,
                "ratio {ratio}: variance {v} at step {t}"
            );
            assert!(
                run.mean(t)[0].is_finite(),
                "ratio {ratio}: mean at step {t}"
            );
        }
        let health = model.health();
        assert_eq!(
            health.predictions_fallback, 0,
            "ratio {ratio}: the model broke: {health:?}"
        );
        // Still a useful predictor: last-half mean absolute error well under the series' spread.
        let ys: Vec<f64> = (2001..=4000).map(|t| input.row(t)[0]).collect();
        let mu = ys.iter().sum::<f64>() / ys.len() as f64;
        let sd = (ys.iter().map(|y| (y - mu).powi(2)).sum::<f64>() / ys.len() as f64).sqrt();
        let mae = (2000..4000)
            .map(|t| (run.mean(t)[0] - input.row(t + 1)[0]).abs())
            .sum::<f64>()
            / 2000.0;
        assert!(
            mae < 0.1 * sd,
            "ratio {ratio}: last-half MAE {mae} vs series sd {sd}"
        );
        eprintln!("noise {ratio:e} x sf2: last-half MAE {mae:.2e} (sd {sd:.3}), {health:?}");
    }
    // At 1e-8 the reference diverges; here the repairs are counted.
    assert!(lorenz_run(1e-8).1.health().total() > 0);
}

#[test]
fn healthy_noise_needs_no_repair() {
    let (_, model, _) = lorenz_run(1e-3);
    assert_eq!(model.health().total(), 0);
}
