//! Plots of `stork evaluate --plot-dir`: accuracy by block of trials with sd bars (the paper's
//! Fig. 7), the posterior over time of a few grasps (Fig. 1), and how far the confidences can be
//! trusted: the reliability diagram and accuracy against coverage.

use super::plot::{bar_chart, line_chart, Bar, ChartSpec, Series};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stork::evaluation::calibration::{reliability, risk_coverage, Scored, CALIBRATION_BINS};
use stork::evaluation::{mean_sd, Accuracies, RepeatResult, BLOCK_TRIALS};

/// The bars of the reliability diagram: one per confidence bin that holds a grasp (of
/// [`CALIBRATION_BINS`] equal-width bins over [0, 1]), spanning the bin, as high as the
/// accuracy of its grasps, labelled with how many they are; empty bins have none.
pub fn reliability_bars(scored: &[Scored]) -> Vec<Bar> {
    reliability(scored, CALIBRATION_BINS)
        .iter()
        .filter(|b| b.count > 0)
        .map(|b| Bar {
            lo: b.lo,
            hi: b.hi,
            value: b.accuracy,
            label: b.count.to_string(),
        })
        .collect()
}

/// Writes `reliability.png` (a bar per confidence bin holding grasps, as high as their
/// accuracy and labelled with their count, every repeat's grasps pooled, beside the diagonal
/// of perfect calibration) and `risk_coverage.png` (accuracy against the fraction of grasps
/// kept as the threshold moves).
fn calibration_plots(dir: &Path, results: &[RepeatResult], streams: &str) -> Result<Vec<PathBuf>> {
    let scored: Vec<Scored> = results.iter().flat_map(|r| r.scored.clone()).collect();
    let reliability_path = dir.join("reliability.png");
    let spec = ChartSpec {
        // Room above a bar at 1 for its count.
        y_range: Some((0.0, 1.08)),
        ..ChartSpec::new(
            &format!(
                "Reliability, {streams} streams, {} grasps of {} shuffles, {CALIBRATION_BINS} bins",
                scored.len(),
                results.len()
            ),
            "final confidence (bins; the number above a bar: its grasps)",
            "accuracy in the bin",
        )
    };
    let diagonal = Series {
        dashed: true,
        ..Series::line("perfect calibration", vec![(0.0, 0.0), (1.0, 1.0)])
    };
    bar_chart(
        &reliability_path,
        &spec,
        "STORK-TC: accuracy per bin",
        &reliability_bars(&scored),
        &[diagonal],
        (0.0, 1.0),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reliability_bars_are_the_bins_holding_grasps_with_their_counts() {
        let w = 1.0 / CALIBRATION_BINS as f64;
        // Three grasps in the first bin (one right), two in the bin of 0.5, four at 1 (in the
        // last bin, three right); every other bin empty.
        let grasps: Vec<Scored> = [(0.01, true), (0.02, false), (0.03, false)]
            .into_iter()
            .chain([(0.5, true), (0.5 + w / 4.0, true)])
            .chain([(1.0, true), (1.0, true), (0.999, true), (1.0, false)])
            .map(|(c, r)| Scored::of_decision(c, r))
            .collect();
        let bars = reliability_bars(&grasps);
        let middle = (0.5 * CALIBRATION_BINS as f64) as usize;
        let last = CALIBRATION_BINS - 1;
        let expected: Vec<(f64, f64, f64, &str)> =
            [(0, 1.0 / 3.0, "3"), (middle, 1.0, "2"), (last, 0.75, "4")]
                .into_iter()
                .map(|(b, acc, n)| (b as f64 * w, (b + 1) as f64 * w, acc, n))
                .collect();
        let got: Vec<(f64, f64, f64, &str)> = bars
            .iter()
            .map(|b| (b.lo, b.hi, b.value, b.label.as_str()))
            .collect();
        assert_eq!(got.len(), expected.len(), "{got:?}");
        for (g, e) in got.iter().zip(&expected) {
            assert!(
                (g.0 - e.0).abs() < 1e-12
                    && (g.1 - e.1).abs() < 1e-12
                    && (g.2 - e.2).abs() < 1e-12
                    && g.3 == e.3,
                "{got:?} is not {expected:?}"
            );
        }
        assert!(reliability_bars(&[]).is_empty());
        // The chart draws from them.
        let dir = std::env::temp_dir().join(format!("stork-reliability-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("reliability.png");
        bar_chart(
            &path,
            &ChartSpec::new("r", "x", "y"),
            "bars",
            &bars,
            &[],
            (0.0, 1.0),
        )
        .unwrap();
        assert_eq!(&std::fs::read(&path).unwrap()[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
