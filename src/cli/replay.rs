//! `stork dataset-to-bag` (the iCub dataset as a rosbag2 MCAP file) and `stork replay` (a bag
//! through the node's pipeline, without DDS).

use super::config::load_config;
use super::dataset::load_dataset;
use super::plot::{line_chart, ChartSpec, Series};
use anyhow::{ensure, Context, Result};
use std::path::PathBuf;
use stork::bag::{read_bag, write_grasp_bag, BagTopic, BagWriter};
use stork::evaluation::calibration::{expected_calibration_error, Scored};
use stork::evaluation::claims_a_class;
use stork::replay::{order, replay, split_grasps, GraspResult};

/// Arguments of `stork dataset-to-bag`.
#[derive(Debug, clap::Args)]
pub struct DatasetToBagArgs {
    /// Dataset directory of `<class>_<trial>.txt` files.
    #[arg(long)]
    dataset: PathBuf,
    /// Output MCAP file.
    #[arg(long)]
    out: PathBuf,
    /// Trials per class (the paper's 20; `full_coke` is always left out).
    #[arg(long, default_value_t = 20)]
    max_trial: u32,
    /// Only these classes (comma-separated) [default: all 10].
    #[arg(long, value_delimiter = ',')]
    classes: Vec<String>,
    /// Order of the grasps: interleaved rounds (trial 1 of every class, then trial 2, ...) or
    /// sorted by class.
    #[arg(long, default_value = "rounds")]
    layout: Layout,
    /// Configuration YAML whose hand profile the bag is written for (its joints and patches,
    /// all iCub ones, picked out of the recordings) [default: the iCub right hand].
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Grasp order in a written bag.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Layout {
    /// Trial 1 of every class, then trial 2, ...
    Rounds,
    /// Every trial of one class, then the next class.
    ByClass,
}

/// Runs `stork dataset-to-bag`.
pub fn dataset_to_bag(args: DatasetToBagArgs) -> Result<()> {
    let hand = load_config(args.config.as_deref())?
        .features()
        .hand()
        .clone();
    let ds = load_dataset(&args.dataset, &hand)?.paper_selection(args.max_trial);
    let ds = if args.classes.is_empty() {
        ds
    } else {
        for c in &args.classes {
            ensure!(
                ds.classes().contains(c),
                "--classes: the dataset has no class {c:?}"
            );
        }
        ds.filter(|g| args.classes.contains(&g.class))
    };
    let mut grasps: Vec<_> = ds.grasps().iter().collect();
    if let Layout::Rounds = args.layout {
        grasps.sort_by(|a, b| (a.trial, &a.class).cmp(&(b.trial, &b.class)));
    }
    let bytes = write_grasp_bag(&grasps, &hand)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.out, &bytes)
        .with_context(|| format!("cannot write --out {}", args.out.display()))?;
    let slices: usize = grasps.iter().map(|g| g.slices.len()).sum();
    println!(
        "wrote {}: {} grasps of {} classes, {} time slices, {:.2} MB",
        args.out.display(),
        grasps.len(),
        ds.classes().len(),
        slices,
        bytes.len() as f64 / 1e6
    );
    Ok(())
}

/// Replay order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Order {
    /// The grasps shuffled with `--seed`.
    Shuffled,
    /// The grasps in the bag's order.
    AsRecorded,
}

/// Arguments of `stork replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// rosbag2 MCAP file of grasps (e.g. bags/icub_grasps.mcap).
    bag: PathBuf,
    /// Configuration file [default: config/stork.yaml if present, else built-in defaults].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Grasp order.
    #[arg(long, value_enum, default_value = "as-recorded")]
    order: Order,
    /// Seed of the shuffled order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write PNG plots here.
    #[arg(long)]
    plot_dir: Option<PathBuf>,
    /// Write the decisions grasp by grasp as JSON (`[{"grasp", "truth", "label", "confidence",
    /// "passed", "novel", "early_label", "early_steps", "steps"}]`).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Record the replay as a rosbag2 MCAP file: the re-timed inputs and every posterior,
    /// decision and label request, with complete `ros2msg` schemas (for Foxglove, Lichtblick, PlotJuggler; a
    /// layout is in foxglove/).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Print one line per grasp (decision, confidence, running accuracy).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    verbose: bool,
    #[cfg(feature = "dashboard")]
    #[command(flatten)]
    live: super::live_replay::LiveArgs,
}

/// Runs `stork replay`.
pub fn run(args: ReplayArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let bytes =
        std::fs::read(&args.bag).with_context(|| format!("cannot read {}", args.bag.display()))?;
    let messages = read_bag(&bytes).with_context(|| format!("in {}", args.bag.display()))?;
    let grasps = split_grasps(&messages).with_context(|| format!("in {}", args.bag.display()))?;
    ensure!(!grasps.is_empty(), "{} holds no grasp", args.bag.display());
    let idx = order(
        grasps.len(),
        (args.order == Order::Shuffled).then_some(args.seed),
    );
    let ordered: Vec<_> = idx.iter().map(|&i| &grasps[i]).collect();
    #[cfg(feature = "dashboard")]
    if args.live.dashboard.dashboard.is_some() {
        return super::live_replay::live(&args.live, &config, &ordered);
    }
    let bar = super::progress::bar(ordered.len() as u64, "replay");
    let (mut known, mut hits) = (0usize, 0usize);
    let mut recording = match &args.record {
        Some(path) => {
            // Fails now, not after the replay, if the file cannot be written.
            std::fs::File::create(path)
                .with_context(|| format!("cannot write --record {}", path.display()))?;
            Some(BagWriter::new(&BagTopic::ALL)?)
        }
        None => None,
    };
    let (results, tc) = replay(
        &config,
        &ordered,
        recording.as_mut(),
        |k, r: &GraspResult| {
            if !r.created {
                known += 1;
                hits += usize::from(r.correct());
            }
            if args.verbose {
                let early = r.early.as_ref().map_or(String::new(), |e| {
                    format!(", early {:?} after {} steps", e.label, e.steps)
                });
                let mark = if r.created {
                    "new class".to_string()
                } else if r.correct() {
                    "right".to_string()
                } else {
                    "WRONG".to_string()
                };
                let line = format!(
                    "grasp {:>3} {:<20} -> {:<20} {:.3}, new {:.3}{}{}{} [{mark}]  accuracy {}",
                    k + 1,
                    r.truth,
                    format!("{:?}", r.decision.label),
                    r.decision.confidence,
                    r.decision.new_probability,
                    if r.decision.passed { " pass" } else { "" },
                    if r.decision.novel { " novel" } else { "" },
                    early,
                    if known == 0 {
                        "-".to_string()
                    } else {
                        format!("{:.3} ({hits}/{known})", hits as f64 / known as f64)
                    }
                );
                // Above the bar on a terminal; plain lines on stdout otherwise.
                if bar.is_hidden() {
                    println!("{line}");
                } else {
                    bar.println(line);
                }
            }
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    print_summary(
        &results,
        tc.classes().map(str::to_string).collect(),
        config.decision().params().confidence_threshold,
    );
    if let (Some(path), Some(w)) = (&args.record, recording) {
        let bytes = w.finish()?;
        std::fs::write(path, bytes)
            .with_context(|| format!("cannot write --record {}", path.display()))?;
        println!("recording        {}", path.display());
    }
    if let Some(path) = &args.json {
        let rows: Vec<serde_json::Value> = results
            .iter()
            .enumerate()
            .map(|(k, r)| {
                serde_json::json!({
                    "grasp": k + 1,
                    "truth": r.truth,
                    "label": r.decision.label,
                    "confidence": r.decision.confidence,
                    "new_probability": r.decision.new_probability,
                    "new_class": r.created,
                    "passed": r.decision.passed,
                    "novel": r.decision.novel,
                    "steps": r.decision.steps,
                    "early_label": r.early.as_ref().map(|e| e.label.clone()),
                    "early_steps": r.early.as_ref().map(|e| e.steps),
                })
            })
            .collect();
        std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
            .with_context(|| format!("cannot write --json {}", path.display()))?;
    }
    if let Some(dir) = &args.plot_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create --plot-dir {}", dir.display()))?;
        let path = dir.join("replay_accuracy.png");
        let (mut n, mut h, mut pts) = (0, 0, Vec::new());
        for (k, r) in results.iter().enumerate() {
            if !r.created {
                n += 1;
                h += usize::from(r.correct());
                pts.push(((k + 1) as f64, h as f64 / n as f64));
            }
        }
        line_chart(
            &path,
            &ChartSpec::new(
                "Running accuracy of stork replay",
                "grasp",
                "accuracy so far",
            ),
            &[Series::line("STORK-TC", pts)],
        )?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn print_summary(results: &[GraspResult], classes: Vec<String>, threshold: f64) {
    let scored: Vec<&GraspResult> = results.iter().filter(|r| !r.created).collect();
    let hits = scored.iter().filter(|r| r.correct()).count();
    let early: Vec<&GraspResult> = scored
        .iter()
        .copied()
        .filter(|r| r.early.is_some())
        .collect();
    let early_hits = early
        .iter()
        .filter(|r| r.early.as_ref().is_some_and(|e| e.label == r.truth))
        .count();
    let passed = scored.iter().filter(|r| r.decision.passed).count();
    let refused: usize = results.iter().map(|r| r.refused).sum();
    let frac = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    println!(
        "\nsummary: {} grasps, {} classes ({} grasps taught a new class)",
        results.len(),
        classes.len(),
        results.len() - scored.len()
    );
    println!(
        "{:<40} {:>8}",
        "accuracy (grasps of known classes)",
        format!("{:.3}", frac(hits, scored.len()))
    );
    println!(
        "{:<40} {:>8}",
        "early decisions made",
        format!("{:.3}", frac(early.len(), scored.len()))
    );
    println!(
        "{:<40} {:>8}",
        "accuracy of early decisions",
        format!("{:.3}", frac(early_hits, early.len()))
    );
    println!(
        "{:<40} {:>8}",
        "passed (below the threshold or novel)",
        format!("{:.3}", frac(passed, scored.len()))
    );
    let kept: Vec<&&GraspResult> = scored.iter().filter(|r| !r.decision.passed).collect();
    println!(
        "{:<40} {:>8}",
        "coverage at the threshold",
        format!("{:.3}", frac(kept.len(), scored.len()))
    );
    println!(
        "{:<40} {:>8}",
        "accuracy at the threshold",
        format!(
            "{:.3}",
            frac(kept.iter().filter(|r| r.correct()).count(), kept.len())
        )
    );
    let calibration: Vec<Scored> = scored
        .iter()
        .map(|r| Scored::of_decision(r.decision.confidence, r.correct()))
        .collect();
    println!(
        "{:<40} {:>8}",
        "expected calibration error (15 bins)",
        format!("{:.3}", expected_calibration_error(&calibration))
    );
    // Grasps of a class not taught yet, once some class is known: new objects.
    let untaught: Vec<&GraspResult> = results
        .iter()
        .filter(|r| r.created && !r.decision.label.is_empty())
        .collect();
    let flagged = |rs: &[&GraspResult]| rs.iter().filter(|r| r.decision.novel).count();
    let claimed = untaught
        .iter()
        .filter(|r| {
            let d = &r.decision;
            claims_a_class(d.novel, d.confidence, r.early.is_some(), threshold)
        })
        .count();
    let count = |n: usize, of: usize| format!("{:.3} ({n}/{of})", frac(n, of));
    println!(
        "{:<40} {:>8}",
        "new objects flagged new (recall)",
        count(flagged(&untaught), untaught.len())
    );
    println!(
        "{:<40} {:>8}",
        "new objects claimed as known",
        count(claimed, untaught.len())
    );
    println!(
        "{:<40} {:>8}",
        "known grasps flagged new",
        count(flagged(&scored), scored.len())
    );
    // Over the taught classes and "not yet taught": the decision's top outcome, right when it
    // names the truth (a class, or new for a class not taught yet).
    let open: Vec<Scored> = results
        .iter()
        .filter(|r| !(r.created && r.decision.label.is_empty()))
        .map(|r| {
            let d = &r.decision;
            let says_new = d.new_probability >= d.confidence;
            let right = if says_new { r.created } else { r.correct() };
            Scored::of_decision(d.confidence.max(d.new_probability), right)
        })
        .collect();
    println!(
        "{:<40} {:>8}",
        "ECE over K+1 outcomes (15 bins)",
        format!("{:.3}", expected_calibration_error(&open))
    );
    println!("{:<40} {:>8}", "sensor messages refused (skipped)", refused);
    println!("\nconfusion (rows: true class, columns: decided)");
    print!("{:<22}", "");
    for i in 0..classes.len() {
        print!("{i:>5}");
    }
    println!();
    for (i, c) in classes.iter().enumerate() {
        print!("{:<22}", format!("{i} {c}"));
        for d in &classes {
            let n = scored
                .iter()
                .filter(|r| &r.truth == c && &r.decision.label == d)
                .count();
            print!("{n:>5}");
        }
        println!();
    }
}
