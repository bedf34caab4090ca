//! `stork evaluate`: the online protocol of docs/algorithm.md §5 on the iCub dataset, STORK-TC beside the
//! nearest-class-mean baseline, figures as mean (sd) over repeats.

use super::config::load_config_with;
use super::dataset::load_dataset;
use anyhow::{ensure, Context, Result};
use serde_json::{json, Value};
use std::path::PathBuf;
use stork::evaluation::{
    mean_sd, run_repeat, Accuracies, EvalSettings, Perturbation, RepeatResult, TrialSplit,
};
use stork::gp::Precision;

/// Arguments of `stork evaluate`.
#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// Dataset directory of `<class>_<trial>.txt` files (the iCub grasp dataset).
    #[arg(long)]
    dataset: PathBuf,
    /// Configuration file [default: config/stork.yaml if present, else built-in defaults].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Differenced streams (o_t - o_first), overriding the configuration.
    #[arg(long)]
    differenced: bool,
    /// Repeats (shuffles of the presentation order).
    #[arg(long, default_value_t = 30)]
    repeats: usize,
    /// Seed of the first shuffle.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Confidence threshold, overriding the configuration.
    #[arg(long, allow_hyphen_values = true)]
    threshold: Option<f64>,
    /// Trials per class used (the paper: 20; the extra files are left out).
    #[arg(long, default_value_t = 20)]
    max_trial: u32,
    /// First trial per class used (with --max-trial: a split of the trials, e.g. 1-10 to choose
    /// a setting and 11-20 to report it).
    #[arg(long, default_value_t = 1)]
    min_trial: u32,
    /// Classes never taught in each repeat (chosen at random per repeat): their grasps are
    /// presented among phase 2's and never labelled, to measure the novelty flag.
    #[arg(long, default_value_t = 0)]
    unknown_classes: usize,
    /// Teach early, test late: teach only the grasps of these trials (`A-B`, e.g. 1-6) by the
    /// protocol, then present those of --test-trials, never labelled.
    #[arg(long, value_parser = trial_range, requires = "test_trials")]
    teach_trials: Option<(u32, u32)>,
    /// The trials presented after --teach-trials, never labelled (`A-B`, e.g. 11-20).
    #[arg(long, value_parser = trial_range, requires = "teach_trials")]
    test_trials: Option<(u32, u32)>,
    /// White noise added to every raw taxel reading, standard deviation in raw units.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    taxel_noise: f64,
    /// Raw taxel baseline drift over the whole session, raw units (negative: readings sink).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    taxel_drift: f64,
    /// Write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write every grasp's decision as JSON lines, one per grasp of each repeat in presentation
    /// order (`repeat`, `class`, `trial`, `phase2`, `unknown`, `label`, `confidence`, `passed`,
    /// `novel`, `novelty`, `early`, `posterior`, `classes`), for comparing runs decision by
    /// decision (`scripts/compare_decisions.py`).
    #[arg(long)]
    decisions: Option<PathBuf>,
    /// Precision of the copy of each expert's model that predictions read (`f64` or `f32`),
    /// overriding the configuration's `expert.prediction_precision`.
    #[arg(long)]
    prediction_precision: Option<Precision>,
    /// Every expert predicts at every step (`decision.prune: false`), overriding the
    /// configuration: the reference the pruned evaluation's decisions are compared with.
    #[arg(long)]
    exhaustive: bool,
    /// Write PNG plots (accuracy by block, posterior over time) into this directory.
    #[arg(long)]
    plot_dir: Option<PathBuf>,
    /// Also run the offline baselines of the paper (Table III features; 5-fold CV of a
    /// decision tree and an RBF SVM, by scikit-learn: run `bash scripts/setup_python.sh` once).
    #[arg(long)]
    offline_baselines: bool,
    /// Python interpreter with scikit-learn for --offline-baselines [default: $STORK_PYTHON,
    /// else .venv/bin/python].
    #[arg(long)]
    python: Option<PathBuf>,
    /// Repeats of the offline baselines' 5-fold cross-validation.
    #[arg(long, default_value_t = 6)]
    cv_repeats: u32,
}

/// Runs `stork evaluate`.
pub fn run(args: EvaluateArgs) -> Result<()> {
    ensure!(args.repeats >= 1, "--repeats must be at least 1, got 0");
    ensure!(
        args.cv_repeats >= 1,
        "--cv-repeats must be at least 1, got 0"
    );
    ensure!(
        args.taxel_noise.is_finite() && args.taxel_noise >= 0.0,
        "--taxel-noise must be finite and non-negative, got {}",
        args.taxel_noise
    );
    ensure!(
        args.taxel_drift.is_finite(),
        "--taxel-drift must be finite, got {}",
        args.taxel_drift
    );
    let overrides = [
        (
            args.prediction_precision.is_some(),
            "--prediction-precision",
        ),
        (args.differenced, "--differenced"),
        (args.threshold.is_some(), "--threshold"),
        (args.exhaustive, "--exhaustive"),
    ];
    let named: Vec<&str> = overrides.iter().filter(|o| o.0).map(|o| o.1).collect();
    let config = load_config_with(args.config.as_deref(), &named.join(", "), |raw| {
        if let Some(p) = args.prediction_precision {
            raw.expert.prediction_precision = p;
        }
        if args.differenced {
            raw.features.differenced = true;
        }
        if let Some(t) = args.threshold {
            raw.decision.confidence_threshold = t;
        }
        if args.exhaustive {
            raw.decision.prune = false;
        }
    })?;
    ensure!(
        args.min_trial <= args.max_trial,
        "--min-trial ({}) must not exceed --max-trial ({})",
        args.min_trial,
        args.max_trial
    );
    let dataset = load_dataset(&args.dataset, config.features().hand())?
        .paper_selection(args.max_trial)
        .filter(|g| g.trial >= args.min_trial);
    let split = args
        .teach_trials
        .zip(args.test_trials)
        .map(|(teach, test)| TrialSplit { teach, test });
    if let Some(s) = split {
        ensure!(
            s.teach.1 < s.test.0 || s.test.1 < s.teach.0,
            "--teach-trials {}-{} and --test-trials {}-{} must not overlap",
            s.teach.0,
            s.teach.1,
            s.test.0,
            s.test.1
        );
        for (name, (lo, hi)) in [("--teach-trials", s.teach), ("--test-trials", s.test)] {
            ensure!(
                dataset
                    .grasps()
                    .iter()
                    .any(|g| (lo..=hi).contains(&g.trial)),
                "{name} {lo}-{hi} selects no grasp of trials {}-{} (--min-trial, --max-trial)",
                args.min_trial,
                args.max_trial
            );
        }
    }
    let classes = dataset.classes();
    let settings = EvalSettings {
        repeats: args.repeats,
        seed: args.seed,
        features: config.features().clone(),
        expert: config.expert().clone(),
        prediction_precision: config.prediction_precision(),
        decision: config.decision(),
        perturbation: Perturbation {
            taxel_noise_sd: args.taxel_noise,
            taxel_drift: args.taxel_drift,
        },
        traces: 4,
        unknown_classes: args.unknown_classes,
        split,
    };
    eprintln!(
        "evaluating {} grasps of {} classes ({} never taught), {} streams, {} repeats, \
         predictions in {}",
        dataset.grasps().len(),
        classes.len(),
        args.unknown_classes,
        if settings.features.differenced() {
            "differenced"
        } else {
            "normal"
        },
        args.repeats,
        settings.prediction_precision.name()
    );
    let mut results = Vec::with_capacity(args.repeats);
    let per_repeat = dataset.grasps().len() as u64;
    let bar = super::progress::bar(per_repeat * args.repeats as u64, "evaluate");
    for r in 0..args.repeats {
        let res = run_repeat(&dataset, &settings, r, |_, _| bar.inc(1))
            .with_context(|| format!("repeat {}", r + 1))?;
        bar.set_message(format!(
            "repeat {}: accuracy {:.3}, baseline {:.3}",
            r + 1,
            res.stork.all,
            res.baseline.all
        ));
        results.push(res);
    }
    bar.finish_and_clear();
    let mut report = Report::new(&results, &classes);
    // Which hand profile made the observations, so a `--config` is seen to have taken effect.
    report.json["hand"] = json!(settings.features.hand().name());
    report.json["observation_size"] = json!(settings.features.hand().obs_dim());
    report.print(settings.features.differenced(), &settings);
    if args.offline_baselines {
        let offline = super::offline::run(
            &dataset,
            &settings.features,
            &args.python,
            args.seed,
            args.cv_repeats,
        )?;
        super::offline::print(&offline);
        report.json["offline_baselines"] = offline;
    }
    if let Some(dir) = &args.plot_dir {
        let streams = if settings.features.differenced() {
            "differenced"
        } else {
            "normal"
        };
        for path in super::evaluate_plots::write(dir, &results, streams)? {
            eprintln!("wrote {}", path.display());
        }
    }
    if let Some(path) = &args.decisions {
        let mut text = String::new();
        for (r, res) in results.iter().enumerate() {
            for g in &res.grasps {
                let mut line = serde_json::to_value(g)?;
                line["repeat"] = json!(r);
                text += &(serde_json::to_string(&line)? + "\n");
            }
        }
        std::fs::write(path, text)
            .with_context(|| format!("cannot write --decisions {}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.json)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write --json {}", path.display()))?;
    }
    Ok(())
}

/// Parses a range of trials `A-B` (`A <= B`, both at least 1).
fn trial_range(text: &str) -> Result<(u32, u32), String> {
    let rule = || format!("{text:?} is not a range of trials A-B with 1 <= A <= B, e.g. 1-6");
    let (a, b) = text.split_once('-').ok_or_else(rule)?;
    let (a, b): (u32, u32) = (
        a.trim().parse().map_err(|_| rule())?,
        b.trim().parse().map_err(|_| rule())?,
    );
    (a >= 1 && a <= b).then_some((a, b)).ok_or_else(rule)
}

/// A mean and a standard deviation.
type MeanSd = (f64, f64);

/// Figures over the repeats, as printed and as JSON.
struct Report {
    /// Name, STORK-TC figure, baseline figure where it has one.
    rows: Vec<(&'static str, MeanSd, Option<MeanSd>)>,
    confusion: Vec<Vec<u32>>,
    classes: Vec<String>,
    /// The 10th, 50th and 90th percentiles of the fraction of the grasp at early decisions.
    early_quantiles: [f64; 3],
    json: Value,
}

fn stat(results: &[RepeatResult], f: impl Fn(&RepeatResult) -> f64) -> (f64, f64) {
    mean_sd(&results.iter().map(f).collect::<Vec<_>>())
}

fn ms(v: (f64, f64)) -> Value {
    json!({"mean": v.0, "sd": v.1})
}

impl Report {
    fn new(results: &[RepeatResult], classes: &[String]) -> Self {
        type Pick = fn(&Accuracies) -> f64;
        let both = |pick: Pick| {
            (
                stat(results, |r| pick(&r.stork)),
                stat(results, |r| pick(&r.baseline)),
            )
        };
        let (all, b_all) = both(|a| a.all);
        let (final20, b_final20) = both(|a| a.final20);
        let (first20, b_first20) = both(|a| a.first[0]);
        let (first30, b_first30) = both(|a| a.first[1]);
        let (first50, b_first50) = both(|a| a.first[2]);
        let thr = stat(results, |r| r.accuracy_thresholded);
        let cov = stat(results, |r| r.coverage_thresholded);
        let early = stat(results, |r| r.early_accuracy);
        let early_cov = stat(results, |r| r.early_coverage);
        let early_frac = stat(results, |r| r.early_fraction);
        let novel = stat(results, |r| r.novel_flag_rate);
        let ece = stat(results, |r| r.expected_calibration_error);
        let brier = stat(results, |r| r.brier);
        let log_loss = stat(results, |r| r.log_loss);
        let own_ll = stat(results, |r| r.own_log_likelihood);
        let new_recall = stat(results, |r| r.new_object_recall);
        let new_claimed = stat(results, |r| r.new_object_claimed);
        let new_n = stat(results, |r| r.new_objects as f64);
        let open_ece = stat(results, |r| r.open_expected_calibration_error);
        let open_brier = stat(results, |r| r.open_brier);
        let open_ll = stat(results, |r| r.open_log_loss);
        let beta = stat(results, |r| r.inverse_temperature);
        let mut fractions: Vec<f64> = results
            .iter()
            .flat_map(|r| r.early_fractions.iter().copied())
            .collect();
        fractions.sort_unstable_by(f64::total_cmp);
        let quantile = |q: f64| match fractions.len() {
            0 => f64::NAN,
            n => fractions[((q * (n - 1) as f64).round() as usize).min(n - 1)],
        };
        let obs = stat(results, |r| r.seconds_per_observation);
        let evaluated = stat(results, |r| r.experts_per_observation);
        let replayed = stat(results, |r| r.label_replays_per_observation);
        let screened = stat(results, |r| r.means_per_observation);
        let train = stat(results, |r| r.seconds_per_train_step);
        let mut confusion = vec![vec![0u32; classes.len()]; classes.len()];
        for r in results {
            for (row, rrow) in confusion.iter_mut().zip(&r.confusion) {
                row.iter_mut().zip(rrow).for_each(|(c, v)| *c += v);
            }
        }
        let mut json = json!({
            "accuracy_all": ms(all),
            "accuracy_final20": ms(final20),
            "accuracy_thresholded": ms(thr),
            "coverage_thresholded": ms(cov),
            "accuracy_first20": ms(first20),
            "accuracy_first30": ms(first30),
            "accuracy_first50": ms(first50),
            "accuracy_early": ms(early),
            "coverage_early": ms(early_cov),
            "early_decision_fraction": ms(early_frac),
            "early_decision_fraction_quantiles": {
                "p10": quantile(0.1), "p25": quantile(0.25), "p50": quantile(0.5),
                "p75": quantile(0.75), "p90": quantile(0.9),
            },
            "own_log_likelihood": ms(own_ll),
            "inverse_temperature": ms(beta),
            "novel_flag_rate": ms(novel),
            "known_flagged": ms(novel),
            "new_objects": ms(new_n),
            "new_object_recall": ms(new_recall),
            "new_object_claimed": ms(new_claimed),
            "open_world_calibration": {
                "expected_calibration_error": ms(open_ece),
                "brier": ms(open_brier),
                "log_loss": ms(open_ll),
            },
            "expected_calibration_error": ms(ece),
            "brier": ms(brier),
            "log_loss": ms(log_loss),
            "seconds_per_observation": ms(obs),
            "experts_per_observation": ms(evaluated),
            "means_per_observation": ms(screened),
            "label_replays_per_observation": ms(replayed),
            "seconds_per_train_step": ms(train),
            "baseline_nearest_class_mean": {
                "accuracy_all": ms(b_all),
                "accuracy_final20": ms(b_final20),
                "accuracy_first20": ms(b_first20),
                "accuracy_first30": ms(b_first30),
                "accuracy_first50": ms(b_first50),
            },
            "confusion": {"classes": classes, "counts": confusion},
            "repeats": results.len(),
        });
        let unknown = results.first().map_or(0, |r| r.unknown.len());
        let recall = stat(results, |r| r.novelty_recall);
        let auroc = stat(results, |r| r.novelty_auroc);
        json["unknown_classes"] = json!(unknown);
        if unknown > 0 {
            json["novelty_auroc"] = ms(auroc);
            json["novelty_recall"] = ms(recall);
            json["novelty_false_alarm"] = ms(novel);
        }
        let mut rows = vec![
            ("accuracy, all of phase 2", all, Some(b_all)),
            ("accuracy, final 20% of phase 2", final20, Some(b_final20)),
            (
                "accuracy, first 20% of each grasp",
                first20,
                Some(b_first20),
            ),
            (
                "accuracy, first 30% of each grasp",
                first30,
                Some(b_first30),
            ),
            (
                "accuracy, first 50% of each grasp",
                first50,
                Some(b_first50),
            ),
            ("accuracy with threshold", thr, None),
            ("coverage with threshold", cov, None),
            ("accuracy of early decisions", early, None),
            ("grasps with an early decision", early_cov, None),
            ("fraction of grasp at early decision", early_frac, None),
            ("known grasps flagged new (known_flagged)", novel, None),
            ("new objects per repeat", new_n, None),
            ("new objects flagged new (recall)", new_recall, None),
            ("new objects claimed as known", new_claimed, None),
            ("ECE over K+1 outcomes, every grasp", open_ece, None),
            ("Brier over K+1 outcomes", open_brier, None),
            ("log loss over K+1 outcomes", open_ll, None),
            ("expected calibration error (15 bins)", ece, None),
            ("Brier score", brier, None),
            ("log loss of the true class", log_loss, None),
        ];
        if unknown > 0 {
            rows.push(("never-taught objects flagged new", recall, None));
            rows.push(("AUROC of the new-object odds", auroc, None));
        }
        rows.push(("own-class log-likelihood per step", own_ll, None));
        rows.push(("inverse temperature at the end", beta, None));
        rows.push((
            "ms per observation (all experts)",
            (obs.0 * 1e3, obs.1 * 1e3),
            None,
        ));
        rows.push(("experts predicting per observation", evaluated, None));
        rows.push(("  and their means only", screened, None));
        rows.push(("  and replayed for its label", replayed, None));
        rows.push(("ms per training step", (train.0 * 1e3, train.1 * 1e3), None));
        Self {
            rows,
            confusion,
            classes: classes.to_vec(),
            early_quantiles: [quantile(0.1), quantile(0.5), quantile(0.9)],
            json,
        }
    }

    fn print(&self, differenced: bool, settings: &EvalSettings) {
        let paper = if differenced {
            "paper: 0.923 (0.013) all, 0.971 (0.033) final 20%"
        } else {
            "paper: 0.993 (0.002) all, 1.000 (0.000) final 20%"
        };
        println!(
            "STORK-TC on {} streams, threshold {}, {} repeats ({paper})",
            if differenced { "differenced" } else { "normal" },
            settings.decision.params().confidence_threshold,
            settings.repeats
        );
        println!(
            "{:<38} {:>16} {:>20}",
            "figure", "STORK-TC", "nearest class mean"
        );
        for (name, (m, s), base) in &self.rows {
            let base = base.map_or(String::new(), |(bm, bs)| format!("{bm:.3} ({bs:.3})"));
            println!("{name:<38} {:>16} {base:>20}", format!("{m:.3} ({s:.3})"));
        }
        let [p10, p50, p90] = self.early_quantiles;
        println!(
            "early decisions, fraction of the grasp seen: 10% of them by {p10:.3}, half by {p50:.3}, 90% by {p90:.3}"
        );
        println!("\nconfusion (rows: true class, columns: decided), summed over repeats");
        let w = 6;
        print!("{:<22}", "");
        for i in 0..self.classes.len() {
            print!("{:>w$}", i);
        }
        println!();
        for (i, (name, row)) in self.classes.iter().zip(&self.confusion).enumerate() {
            print!("{:<22}", format!("{i} {name}"));
            for c in row {
                print!("{c:>w$}");
            }
            println!();
        }
    }
}
