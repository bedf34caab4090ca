//! `stork predict`: the reference protocol on a CSV series, predictions to a CSV file.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use stork::gp::{StorkGp, StorkParams};
use stork::metrics::{mnae, rmse};
use stork::protocol::{run_one_step_ahead, targets};
use stork::table::Table;

/// Arguments of `stork predict`.
#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Input CSV: an optional header line, then one row of numbers per time step.
    #[arg(long)]
    input: PathBuf,
    /// Input dimension D: the first D columns of each row are pushed into the window [default: all].
    #[arg(long)]
    input_cols: Option<usize>,
    /// Output dimension P: targets are the first P columns of the next row.
    #[arg(long, default_value_t = 1)]
    output_cols: usize,
    /// Window length tau.
    #[arg(long)]
    tau: usize,
    /// Basis-vector capacity.
    #[arg(long)]
    capacity: usize,
    /// Length scale, shared (one value) or one per input column (comma-separated, ARD).
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    length_scale: Vec<f64>,
    /// Recursion parameter rho, the paper's convention ((K - 1) / rho^2). The reference C++
    /// implementation's parameter is rho^2.
    #[arg(long, allow_hyphen_values = true)]
    rho: f64,
    /// Signal variance (k(x, x)).
    #[arg(long, allow_hyphen_values = true)]
    signal_variance: f64,
    /// Noise variance sigma^2.
    #[arg(long, allow_hyphen_values = true)]
    noise_variance: f64,
    /// Relative novelty threshold eps (the paper's 1e-4).
    #[arg(long, default_value_t = 1e-4, allow_hyphen_values = true)]
    novelty_eps: f64,
    /// Number of steps [default: every row that has a next row].
    #[arg(long)]
    steps: Option<usize>,
    /// Output CSV of `t,mean0..mean{P-1},var,n_basis`.
    #[arg(long)]
    out: PathBuf,
}

/// The command-line flag of each parameter field, for error messages.
fn flag_of(field: &str) -> &'static str {
    match field {
        "input_dim" => "--input-cols",
        "output_dim" => "--output-cols",
        "tau" => "--tau",
        "capacity" => "--capacity",
        "length_scales" => "--length-scale",
        "rho" => "--rho",
        "signal_variance" => "--signal-variance",
        "noise_variance" => "--noise-variance",
        "novelty_eps" => "--novelty-eps",
        _ => "a parameter",
    }
}

/// Runs `stork predict`.
pub fn run(args: PredictArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.input)
        .with_context(|| format!("cannot read --input {}", args.input.display()))?;
    let table = Table::parse(&text).with_context(|| format!("--input {}", args.input.display()))?;
    let d = args.input_cols.unwrap_or(table.cols());
    if d == 0 || d > table.cols() {
        bail!(
            "--input-cols {d}: the input has {} columns (need 1 to {})",
            table.cols(),
            table.cols()
        );
    }
    if args.output_cols == 0 || args.output_cols > table.cols() {
        bail!(
            "--output-cols {}: the input has {} columns (need 1 to {})",
            args.output_cols,
            table.cols(),
            table.cols()
        );
    }
    let rows = table.rows();
    let steps = args.steps.unwrap_or(rows.saturating_sub(1));
    if steps == 0 || steps + 1 > rows {
        bail!(
            "--steps {steps}: the input has {rows} rows, so at most {} steps",
            rows.saturating_sub(1)
        );
    }
    let params = StorkParams {
        input_dim: d,
        output_dim: args.output_cols,
        tau: args.tau,
        capacity: args.capacity,
        length_scales: args.length_scale,
        rho: args.rho,
        signal_variance: args.signal_variance,
        noise_variance: args.noise_variance,
        novelty_eps: args.novelty_eps,
    };
    let cfg = params
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid {}: {e}", flag_of(e.field())))?;
    let mut model = StorkGp::new(cfg);
    let start = Instant::now();
    let run = run_one_step_ahead(&mut model, &table, Some(steps))?;
    let elapsed = start.elapsed();
    let (header, out) = run.to_table();
    std::fs::write(&args.out, out.to_csv(&header))
        .with_context(|| format!("cannot write --out {}", args.out.display()))?;

    let p = args.output_cols;
    let y = targets(&table, p, steps);
    let half = steps / 2;
    println!(
        "steps            {steps} (D = {d}, P = {p}, tau = {})",
        args.tau
    );
    println!("basis vectors    {} of {}", model.n_basis(), args.capacity);
    println!("MNAE  all        {:.6}", mnae(&run.means, &y, p));
    println!("RMSE  all        {:.6}", rmse(&run.means, &y, p));
    if half >= 2 {
        println!(
            "MNAE  last half  {:.6}",
            mnae(&run.means[half * p..], &y[half * p..], p)
        );
        println!(
            "RMSE  last half  {:.6}",
            rmse(&run.means[half * p..], &y[half * p..], p)
        );
    }
    println!(
        "time per step    {:.1} us",
        elapsed.as_secs_f64() * 1e6 / steps as f64
    );
    let health = model.health();
    if health.total() > 0 {
        println!("numerical repairs {health:?}");
    }
    println!("predictions      {}", args.out.display());
    Ok(())
}
