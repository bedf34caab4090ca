//! Plots of `stork evaluate --plot-dir`: accuracy by block of trials with sd bars (the paper's
//! Fig. 7), the posterior over time of a few grasps (Fig. 1), and how far the confidences can be
//! trusted: the reliability diagram and accuracy against coverage.

use super::plot::{line_chart, ChartSpec, Series};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stork::evaluation::calibration::{reliability, risk_coverage, Scored, CALIBRATION_BINS};
use stork::evaluation::{mean_sd, Accuracies, RepeatResult, BLOCK_TRIALS};

/// Writes `reliability.png` (accuracy against mean confidence per bin, every repeat's grasps
/// pooled, beside the diagonal of perfect calibration) and `risk_coverage.png` (accuracy
/// against the fraction of grasps kept as the threshold moves).
fn calibration_plots(dir: &Path, results: &[RepeatResult], streams: &str) -> Result<Vec<PathBuf>> {
    let scored: Vec<Scored> = results.iter().flat_map(|r| r.scored.clone()).collect();
    let bins: Vec<(f64, f64)> = reliability(&scored, CALIBRATION_BINS)
        .iter()
        .filter(|b| b.count > 0)
        .map(|b| (b.confidence, b.accuracy))
        .collect();
    let reliability_path = dir.join("reliability.png");
    let spec = ChartSpec {
        y_range: Some((0.0, 1.0)),
        ..ChartSpec::new(
            &format!(
                "Reliability, {streams} streams, {} grasps of {} shuffles, {CALIBRATION_BINS} bins",
                scored.len(),
                results.len()
            ),
            "mean final confidence in the bin",
            "accuracy in the bin",
        )
    };
    let diagonal = Series {
        dashed: true,
        ..Series::line("perfect calibration", vec![(0.0, 0.0), (1.0, 1.0)])
    };
    line_chart(
        &reliability_path,
        &spec,
        &[Series::line("STORK-TC", bins), diagonal],
    )?;
    let coverage_path = dir.join("risk_coverage.png");
    let points: Vec<(f64, f64)> = risk_coverage(&scored)
        .into_iter()
        .map(|(_, coverage, accuracy)| (coverage, accuracy))
        .collect();
    let spec = ChartSpec::new(
        &format!("Accuracy against coverage as the confidence threshold moves, {streams} streams"),
        "coverage (fraction of grasps decided)",
        "accuracy of the decided grasps",
    );
    line_chart(&coverage_path, &spec, &[Series::line("STORK-TC", points)])?;
    Ok(vec![reliability_path, coverage_path])
}

/// Mean and sd per block over the repeats, as a series with error bars.
fn block_series(
    name: &str,
    results: &[RepeatResult],
    pick: fn(&RepeatResult) -> &Accuracies,
) -> Series {
    let blocks = results
        .iter()
        .map(|r| pick(r).blocks.len())
        .min()
        .unwrap_or(0);
    let (mut points, mut sds) = (Vec::new(), Vec::new());
    for b in 0..blocks {
        let (m, s) = mean_sd(
            &results
                .iter()
                .map(|r| pick(r).blocks[b])
                .collect::<Vec<_>>(),
        );
        points.push((((b + 1) * BLOCK_TRIALS) as f64, m));
        sds.push(s);
    }
    Series {
        error_bars: Some(sds),
        ..Series::line(name, points)
    }
}

/// Writes `accuracy_by_block.png`, `posterior_<class>_<trial>.png`, `reliability.png` and
/// `risk_coverage.png` into `dir`; returns the files written.
pub fn write(dir: &Path, results: &[RepeatResult], streams: &str) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create --plot-dir {}", dir.display()))?;
    let mut written = Vec::new();
    let path = dir.join("accuracy_by_block.png");
    let spec = ChartSpec::new(
        &format!("Online accuracy by block of {BLOCK_TRIALS} trials, {streams} streams, mean and sd over {} shuffles", results.len()),
        "phase-2 trial",
        "accuracy",
    );
    line_chart(
        &path,
        &spec,
        &[
            block_series("STORK-TC", results, |r| &r.stork),
            block_series("nearest class mean", results, |r| &r.baseline),
        ],
    )?;
    written.push(path);
    if let Some(first) = results.first() {
        for trace in &first.traces {
            let path = dir.join(format!("posterior_{}_{}.png", trace.class, trace.trial));
            let spec = ChartSpec::new(
                &format!(
                    "Posterior over classes while grasping {} (trial {})",
                    trace.class, trace.trial
                ),
                "observation",
                "posterior probability",
            );
            let series: Vec<Series> = trace
                .classes
                .iter()
                .enumerate()
                .map(|(c, name)| {
                    let points = trace
                        .posteriors
                        .iter()
                        .enumerate()
                        .map(|(t, p)| ((t + 1) as f64, p[c]))
                        .collect();
                    Series {
                        dashed: name != &trace.class,
                        ..Series::line(name, points)
                    }
                })
                .collect();
            line_chart(&path, &spec, &series)?;
            written.push(path);
        }
    }
    written.extend(calibration_plots(dir, results, streams)?);
    Ok(written)
}
