//! `stork bench`: benchmark commands. `stork bench regression` runs the paper's Table I.

use super::plot::{line_chart, ChartSpec, Series};
use super::progress;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use stork::regression::benchmark::{
    run_problem, BenchSettings, FitMethod, ModelRun, Problem, Progress,
};
use stork::regression::models::{ModelKind, ModelSpec};
use stork::regression::series::sample_sd;
use stork::table::Table;

/// Benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// The regression benchmarks of the paper's Table I: five models on six series.
    Regression(RegressionArgs),
    /// Grasps replayed at full speed through the classifier with labels; memory (RSS) reported
    /// at intervals (it must stay flat once every expert is at capacity).
    Soak(super::soak::SoakArgs),
    /// Predict and train per model at 100 to 2000 basis vectors, classification per
    /// observation with 10, 50 and 100 experts of 500 and 10 of 1000 and 2000; min, median and
    /// max.
    Speed(super::speed::SpeedArgs),
    /// What a fleet's records cost: bytes per record, extending an expert against learning it
    /// again from its first teaching, a node taking every record in order or shuffled.
    Fleet(super::fleet_bench::FleetBenchArgs),
    /// Classifying with many synthetic classes (1000 experts of 500 basis vectors by default),
    /// every expert at every step and pruned, on the same grasps: per-observation p50 and p99,
    /// experts evaluated, decisions compared, RSS, and the memory bandwidth of the machine against
    /// what the experts predict with (reading it once: the floor of an observation).
    Classes(super::classes_bench::ClassesBenchArgs),
}

/// How GP hyper-parameters are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FitArg {
    /// Compass search scored by online MNAE on steps 100-499.
    Search,
    /// Full-GP log marginal likelihood on the first 500 steps (L-BFGS, noise floor).
    Ml,
    /// ML-II, then the search started from its optimum.
    MlSearch,
}

/// Where the series come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SeriesArg {
    /// The canonical series shipped in data/reference/otl (6001 rows each).
    Shipped,
    /// Freshly generated (any length; Mackey-Glass and noise from --seed).
    Generated,
}

/// Arguments of `stork bench regression`.
#[derive(Debug, clap::Args)]
pub struct RegressionArgs {
    /// Protocol steps of the scored run.
    #[arg(long, default_value_t = 4000)]
    steps: usize,
    /// Write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write PNG plots (a convergence plot per problem, STORK-GP tracking Lorenz) here.
    #[arg(long)]
    plot_dir: Option<PathBuf>,
    /// Fitting of the GP models' hyper-parameters (RLS-ESN is always searched).
    #[arg(long, value_enum, default_value_t = FitArg::MlSearch)]
    fit: FitArg,
    /// Noise floor of both fits: sigma^2 >= floor * sf2.
    #[arg(long, default_value_t = BenchSettings::default().ml.noise_floor)]
    noise_floor: f64,
    /// Evaluation budget of each search.
    #[arg(long, default_value_t = BenchSettings::default().search_evals)]
    search_evals: usize,
    /// Basis-vector capacity of STORK-GP.
    #[arg(long, default_value_t = BenchSettings::default().stork_capacity)]
    stork_capacity: usize,
    /// Basis-vector capacity of the baseline SOGPs (SOGP, SOGP window, OESGP).
    #[arg(long, default_value_t = BenchSettings::default().sogp_capacity)]
    sogp_capacity: usize,
    /// Refit every model's hyper-parameters every N steps on the steps it has seen (0: fit on
    /// the first 500 steps only).
    #[arg(long, default_value_t = BenchSettings::default().refit_every)]
    refit_every: usize,
    /// Evaluation budget of each refit.
    #[arg(long, default_value_t = BenchSettings::default().refit_evals)]
    refit_evals: usize,
    /// Only these problems (comma-separated keys, e.g. henon,lorenz_ir) [default: all six].
    #[arg(long, value_delimiter = ',')]
    problems: Vec<String>,
    /// Series source.
    #[arg(long, value_enum, default_value_t = SeriesArg::Shipped)]
    series: SeriesArg,
    /// Seed of generated series.
    #[arg(long, default_value_t = 42)]
    seed: u64,
}

/// The shipped input series, compiled in so the command needs no files.
fn shipped(problem: Problem) -> &'static str {
    match problem {
        Problem::MackeyGlass => include_str!("../../data/reference/otl/input_mackeyglass.csv"),
        Problem::Henon => include_str!("../../data/reference/otl/input_henon.csv"),
        Problem::Lorenz => include_str!("../../data/reference/otl/input_lorenz.csv"),
        Problem::MackeyGlassIr => include_str!("../../data/reference/otl/input_mackeyglass_ir.csv"),
        Problem::HenonIr => include_str!("../../data/reference/otl/input_henon_ir.csv"),
        Problem::LorenzIr => include_str!("../../data/reference/otl/input_lorenz_ir.csv"),
    }
}

/// Runs a `stork bench` command.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Regression(args) => regression(args),
        BenchCommand::Soak(args) => super::soak::run(args),
        BenchCommand::Speed(args) => super::speed::run(args),
        BenchCommand::Fleet(args) => super::fleet_bench::run(args),
        BenchCommand::Classes(args) => super::classes_bench::run(args),
    }
}

fn selected_problems(keys: &[String]) -> Result<Vec<Problem>> {
    if keys.is_empty() {
        return Ok(Problem::ALL.to_vec());
    }
    keys.iter()
        .map(|k| {
            Problem::ALL
                .into_iter()
                .find(|p| p.key() == k)
                .with_context(|| {
                    let all: Vec<_> = Problem::ALL.iter().map(|p| p.key()).collect();
                    format!("--problems: `{k}` is not one of {}", all.join(", "))
                })
        })
        .collect()
}

fn regression(args: RegressionArgs) -> Result<()> {
    // The fits try fragile settings on purpose; their numerical-repair warnings would bury the
    // table. RUST_LOG=warn shows them.
    if std::env::var_os("RUST_LOG").is_none() {
        log::set_max_level(log::LevelFilter::Error);
    }
    let problems = selected_problems(&args.problems)?;
    let defaults = BenchSettings::default();
    if args.steps < 4 {
        bail!("--steps {}: need at least 4 steps", args.steps);
    }
    if !(args.noise_floor.is_finite() && args.noise_floor > 0.0) {
        bail!(
            "--noise-floor must be finite and > 0, got {}",
            args.noise_floor
        );
    }
    if args.search_evals == 0
        || args.refit_evals == 0
        || args.stork_capacity == 0
        || args.sogp_capacity == 0
    {
        bail!("--search-evals, --refit-evals, --stork-capacity and --sogp-capacity must be at least 1");
    }
    let mut settings = BenchSettings {
        steps: args.steps,
        fit: match args.fit {
            FitArg::Search => FitMethod::Search,
            FitArg::Ml => FitMethod::MarginalLikelihood,
            FitArg::MlSearch => FitMethod::MarginalLikelihoodThenSearch,
        },
        search_evals: args.search_evals,
        stork_capacity: args.stork_capacity,
        sogp_capacity: args.sogp_capacity,
        refit_every: args.refit_every,
        refit_evals: args.refit_evals,
        ..defaults
    };
    settings.ml.noise_floor = args.noise_floor;
    // Short runs fit on what they have.
    settings.fit_steps = settings.fit_steps.min(args.steps);
    settings.ml.steps = settings.ml.steps.min(args.steps);
    settings.score_from = settings.score_from.min(settings.fit_steps / 5);
    let rows = args.steps.max(settings.fit_steps) + 1;
    let tables: Vec<Table> = problems
        .iter()
        .map(|&p| load(p, args.series, rows, args.seed))
        .collect::<Result<_>>()?;

    // Before the long run, so that a bad path fails at once.
    if let Some(dir) = &args.plot_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create --plot-dir {}", dir.display()))?;
    }

    // Progress units per model: one per search or refit evaluation, one per 100 steps of the
    // run.
    let run_units = (args.steps / 100).max(1) as u64;
    let refits = settings
        .refits()
        .at(settings.fit_steps, settings.steps)
        .len();
    let per_model = (settings.search_evals + refits * settings.refit_evals) as u64 + run_units;
    let total = (problems.len() * ModelKind::ALL.len()) as u64 * per_model;
    let bar = progress::bar(total, "bench regression");
    let mut runs: Vec<ModelRun> = Vec::new();
    let mut model_start = 0;
    let mut step = 0;
    for (&problem, table) in problems.iter().zip(&tables) {
        let mut on_progress = |p: Progress| match p {
            Progress::Fitting(pr, m) => {
                bar.set_position(model_start);
                bar.set_message(format!("{}: fitting {}", pr.label(), m.label()));
            }
            Progress::RefitEvaluation(pr, m) => {
                bar.set_message(format!("{}: refitting {}", pr.label(), m.label()));
                bar.set_position((bar.position() + 1).min(model_start + per_model - run_units));
            }
            Progress::SearchEvaluation(..) => {
                bar.set_position((bar.position() + 1).min(model_start + per_model - run_units));
            }
            Progress::Step(pr, m) => {
                if step == 0 {
                    bar.set_position(model_start + per_model - run_units);
                    bar.set_message(format!("{}: running {}", pr.label(), m.label()));
                }
                step += 1;
                if step % 100 == 0 {
                    bar.inc(1);
                }
                if step == args.steps {
                    step = 0;
                    model_start += per_model;
                    bar.set_position(model_start);
                }
            }
        };
        let r = run_problem(problem, table, &settings, &mut on_progress)
            .with_context(|| format!("problem {}", problem.key()))?;
        runs.extend(r);
    }
    bar.finish_and_clear();

    print_table(&runs, args.steps);
    print_parameters(&runs);
    if let Some(path) = &args.json {
        write_json(path, &runs)?;
        println!("results          {}", path.display());
    }
    if let Some(dir) = &args.plot_dir {
        write_plots(dir, &problems, &runs)?;
        println!("plots            {}", dir.display());
    }
    Ok(())
}

fn load(problem: Problem, source: SeriesArg, rows: usize, seed: u64) -> Result<Table> {
    match source {
        SeriesArg::Generated => Ok(problem.generate(rows, seed)),
        SeriesArg::Shipped => {
            let table = Table::parse(shipped(problem))
                .with_context(|| format!("shipped series {}", problem.file_name()))?;
            if table.rows() < rows {
                bail!(
                    "--steps {}: the shipped {} has {} rows, so at most {} steps (use --series generated for longer runs)",
                    rows - 1,
                    problem.file_name(),
                    table.rows(),
                    table.rows() - 1
                );
            }
            Ok(table)
        }
    }
}

fn paper_cell(v: Option<(f64, f64)>) -> String {
    v.map_or("-".into(), |(m, r)| format!("{m:.4} / {r:.4}"))
}

fn print_table(runs: &[ModelRun], steps: usize) {
    println!(
        "Regression benchmarks, {steps} steps (MNAE / RMSE; last half = steps {}..{})",
        steps / 2,
        steps - 1
    );
    println!(
        "{:<16} {:<12} {:<7} {:>19} {:>19} {:>17} {:>9}",
        "problem", "model", "fit", "whole run", "last half", "paper Table I", "us/step"
    );
    for r in runs {
        println!(
            "{:<16} {:<12} {:<7} {:>9.4} / {:<7.4} {:>9.4} / {:<7.4} {:>17} {:>9.1}",
            r.problem.label(),
            r.model.label(),
            r.fit.label(),
            r.mnae_all,
            r.rmse_all,
            r.mnae_last_half,
            r.rmse_last_half,
            paper_cell(r.problem.paper(r.model)),
            r.seconds_per_step * 1e6
        );
    }
}

/// The fitted hyper-parameters of a model, in one line.
fn describe(spec: &ModelSpec) -> String {
    let gp = |p: &stork::gp::StorkParams| {
        let l: Vec<String> = p.length_scales.iter().map(|v| format!("{v:.3e}")).collect();
        let rho = if p.tau > 1 {
            format!(", rho = {:.3}", p.rho)
        } else {
            String::new()
        };
        format!(
            "l = [{}]{rho}, sf2 = {:.3e}, noise = {:.3e} (ratio {:.1e}), cap {}",
            l.join(", "),
            p.signal_variance,
            p.noise_variance,
            p.noise_variance / p.signal_variance,
            p.capacity
        )
    };
    match spec {
        ModelSpec::Stork(p) if p.tau == 1 => gp(p),
        ModelSpec::Stork(p) => format!("tau = {}, {}", p.tau, gp(p)),
        ModelSpec::StackedSe { tau, gp: p, .. } => format!("tau = {tau}, {}", gp(p)),
        ModelSpec::RlsEsn { reservoir, rls, .. } => format!(
            "input scaling {:.3e}, forgetting 1 - {:.1e}, delta {:.1e}",
            reservoir.input_scaling,
            1.0 - rls.forgetting,
            rls.delta
        ),
        ModelSpec::Oesgp {
            reservoir, gp: p, ..
        } => {
            format!("input scaling {:.3e}, {}", reservoir.input_scaling, gp(p))
        }
    }
}

fn print_parameters(runs: &[ModelRun]) {
    println!();
    println!(
        "Fitted hyper-parameters, first fit then each refit (length scales per input: x, then noise for IR)"
    );
    for r in runs {
        println!(
            "{:<16} {:<12} {}",
            r.problem.label(),
            r.model.label(),
            describe(&r.spec)
        );
        for (at, spec) in &r.refits {
            println!("{:<16} {:>12} {}", "", format!("from {at}"), describe(spec));
        }
    }
}

fn write_json(path: &Path, runs: &[ModelRun]) -> Result<()> {
    let rows: Vec<serde_json::Value> = runs
        .iter()
        .map(|r| {
            serde_json::json!({
                "problem": r.problem.key(),
                "model": r.model.key(),
                "mnae_all": r.mnae_all,
                "rmse_all": r.rmse_all,
                "mnae_last_half": r.mnae_last_half,
                "rmse_last_half": r.rmse_last_half,
                "seconds_per_step": r.seconds_per_step,
                "fit": r.fit.key(),
                "params": r.spec,
                "refits": r.refits.iter().map(|(at, spec)| serde_json::json!({
                    "step": at,
                    "params": spec,
                })).collect::<Vec<_>>(),
                "refit_seconds": r.refit_seconds,
            })
        })
        .collect();
    let text = serde_json::to_string_pretty(&rows).context("cannot encode the results")?;
    std::fs::write(path, text + "\n")
        .with_context(|| format!("cannot write --json {}", path.display()))
}

/// Exponential moving average (time constant `span` steps) of the normalised absolute error
/// `|e_t| / sd(y)`: the per-step term of MNAE, smoothed.
fn smoothed_error(r: &ModelRun, span: f64) -> Vec<f64> {
    let sd = sample_sd(&r.targets).max(f64::MIN_POSITIVE);
    let a = 1.0 / span;
    let mut ema = None;
    r.predictions
        .iter()
        .zip(&r.targets)
        .map(|(p, y)| {
            let e = (p - y).abs() / sd;
            let v = ema.map_or(e, |m: f64| m + a * (e - m));
            ema = Some(v);
            v
        })
        .collect()
}

/// About `n` indices spread evenly on a log scale over `0..len`.
fn log_indices(len: usize, n: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n)
        .map(|i| ((len as f64).powf(i as f64 / (n - 1) as f64) - 1.0).round() as usize)
        .filter(|&i| i < len)
        .collect();
    idx.dedup();
    idx
}

fn write_plots(dir: &Path, problems: &[Problem], runs: &[ModelRun]) -> Result<()> {
    for &problem in problems {
        let series: Vec<Series> = runs
            .iter()
            .filter(|r| r.problem == problem)
            .map(|r| {
                let err = smoothed_error(r, 50.0);
                let points = log_indices(err.len(), 400)
                    .into_iter()
                    .map(|t| ((t + 1) as f64, err[t]))
                    .collect();
                Series::line(r.model.label(), points)
            })
            .collect();
        let spec = ChartSpec::new(
            &format!("Convergence: {}", problem.label()),
            "iteration",
            "error |e| / sd(y), smoothed (EMA, 50 steps)",
        )
        .log_log(true);
        line_chart(
            &dir.join(format!("convergence_{}.png", problem.key())),
            &spec,
            &series,
        )?;
    }
    if let Some(r) = runs
        .iter()
        .find(|r| r.problem == Problem::Lorenz && r.model == ModelKind::StorkGp)
    {
        let n = r.targets.len().min(1000);
        let truth = (0..n).map(|t| ((t + 1) as f64, r.targets[t])).collect();
        let mut pred = Series::line(
            "STORK-GP prediction",
            (0..n).map(|t| ((t + 1) as f64, r.predictions[t])).collect(),
        );
        pred.dashed = true;
        let spec = ChartSpec::new(
            "STORK-GP tracking the Lorenz system (x / 100)",
            "iteration",
            "x(t + 1)",
        );
        line_chart(
            &dir.join("lorenz_tracking.png"),
            &spec,
            &[Series::line("true", truth), pred],
        )?;
    }
    Ok(())
}
