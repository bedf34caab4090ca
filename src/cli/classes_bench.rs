//! `stork bench classes`: classifying with many classes, every expert at every step against
//! only those that can still matter (`decision.prune`), on the same grasps in the same run.
//!
//! The classes are synthetic, made from the iCub dataset's 10 classes by a stated, seeded
//! generator: class `j` takes the grasps of dataset class `j mod 10`, each output `k` of each
//! observation scaled by a gain `1 + g_jk` and moved by an offset `s_k d_jk`, with `g_jk` uniform
//! in +-`--gain`, `d_jk` uniform in +-`--offset` and `s_k` the output's range over the dataset;
//! every value of every presentation gets white noise of `--noise` times its output's range, so
//! that no two presentations are the same. Each class's expert is trained on its class's 20
//! trials, presented again (with new noise) until it holds `--basis` basis vectors or 8
//! presentations are made. The grasps classified are fresh presentations of random classes and
//! trials. Speed and memory only: accuracy is measured on the real grasps (`stork evaluate`).

use super::config::load_config_with;
use super::dataset::load_dataset;
use anyhow::{ensure, Context, Result};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use stork::classifier::{Decision, Expert, ExpertRegistry, StorkTc};
use stork::rng::SplitMix64;
use stork::tactile::Observation;

/// Arguments of `stork bench classes`.
#[derive(Debug, clap::Args)]
pub struct ClassesBenchArgs {
    /// Synthetic classes (one expert each).
    #[arg(long, default_value_t = 1000)]
    classes: usize,
    /// Basis-vector capacity of every expert.
    #[arg(long, default_value_t = 500)]
    basis: usize,
    /// Grasps classified, each both ways.
    #[arg(long, default_value_t = 40)]
    grasps: usize,
    /// Largest relative gain of a class's outputs (uniform in +-this).
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    gain: f64,
    /// Largest offset of a class's outputs, in output ranges (uniform in +-this).
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    offset: f64,
    /// White noise on every value of every presentation, in output ranges.
    #[arg(long, default_value_t = 0.01, allow_hyphen_values = true)]
    noise: f64,
    /// Seed of the generator and of the grasps drawn.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Dataset directory.
    #[arg(long, default_value = "data/icub_grasp_dataset/iCubGraspDataset")]
    dataset: PathBuf,
    /// Configuration file [default: config/stork.yaml if present].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write the experts into this model directory (if it does not exist or is empty), then open
    /// it as the node does (every file read, its checksum checked, decoded, its predictor built
    /// and its training state released) and classify with the experts opened; a directory an
    /// earlier run with the same arguments wrote is opened without training.
    #[cfg(feature = "node")]
    #[arg(long)]
    model_dir: Option<PathBuf>,
}

/// Opens the model directory `dir` as the node does (every file read, its checksum checked,
/// decoded, its predictor built and its training state released), first writing `experts` into
/// it when given (it must then be empty). Returns the experts and the seconds the opening took.
#[cfg(feature = "node")]
fn open_as_node(
    dir: &std::path::Path,
    experts: Option<Vec<Expert>>,
    config: &stork::config::Config,
) -> Result<(Vec<Expert>, f64)> {
    use stork::node::store::{ExpertStore, ModelStore};
    let hand = config.features().hand().layout();
    let written = experts.as_ref().map(Vec::len);
    if let Some(experts) = experts {
        let empty = std::fs::read_dir(dir).map_or(true, |mut d| d.next().is_none());
        ensure!(empty, "--model-dir {} is not empty", dir.display());
        let opened = ModelStore::open(dir, &hand, stork::clock::system_now(), None)?;
        for e in &experts {
            opened.store.save(e)?;
        }
    }
    let start = Instant::now();
    let released = Some(config.prediction_precision());
    let opened = ModelStore::open(dir, &hand, stork::clock::system_now(), released)?;
    let seconds = start.elapsed().as_secs_f64();
    ensure!(
        opened.rejected.is_empty() && written.is_none_or(|n| n == opened.experts.len()),
        "{} experts loaded from {}, {} files refused",
        opened.experts.len(),
        dir.display(),
        opened.rejected.len()
    );
    Ok((opened.experts, seconds))
}

/// Whether `dir` holds files (a model directory written by an earlier run).
#[cfg(feature = "node")]
fn holds_files(dir: &std::path::Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some())
}

/// Resident set size of this process in MiB.
fn rss_mib() -> f64 {
    super::soak::rss_kib().map_or(f64::NAN, |k| k as f64 / 1024.0)
}

/// One synthetic class: its dataset class and its per-output gains and offsets.
struct Class {
    base: usize,
    gain: Vec<f64>,
    offset: Vec<f64>,
}

impl Class {
    /// A presentation of `grasp` as this class, with fresh noise.
    fn present(
        &self,
        grasp: &[Observation],
        noise: &[f64],
        rng: &mut SplitMix64,
    ) -> Vec<Observation> {
        grasp
            .iter()
            .map(|o| {
                let values = o.iter().zip(&self.gain).zip(&self.offset).zip(noise);
                values
                    .map(|(((v, g), d), s)| v * (1.0 + g) + d + s * rng.normal_unpaired())
                    .collect()
            })
            .collect()
    }
}

/// The figures of one way of classifying the grasps.
struct Run {
    /// Seconds per observation, every observation of every grasp.
    per_obs: Vec<f64>,
    /// Per step index, its observations' seconds.
    by_step: Vec<Vec<f64>>,
    /// Per step index, after each of its observations: the classes within the margin of the
    /// best ([`StorkTc::classes_within_margin`]) and those predicting in full.
    classes_by_step: Vec<Vec<(f64, f64)>>,
    decisions: Vec<Decision>,
    predictions: u64,
    /// Mean-only predictions of skipped experts.
    screened: u64,
    replayed: u64,
    caught_up: u64,
}

fn classify(tc: &mut StorkTc, grasps: &[Vec<Observation>]) -> Result<Run> {
    let before = tc.prune_counts();
    let mut run = Run {
        per_obs: Vec::new(),
        by_step: Vec::new(),
        classes_by_step: Vec::new(),
        decisions: Vec::new(),
        predictions: 0,
        screened: 0,
        replayed: 0,
        caught_up: 0,
    };
    for g in grasps {
        tc.start_grasp()?;
        for (t, o) in g.iter().enumerate() {
            let start = Instant::now();
            tc.observe(o)?;
            let dt = start.elapsed().as_secs_f64();
            run.per_obs.push(dt);
            if run.by_step.len() <= t {
                run.by_step.push(Vec::new());
                run.classes_by_step.push(Vec::new());
            }
            run.by_step[t].push(dt);
            let full = tc.evaluated().iter().filter(|&&on| on).count();
            let near = tc.classes_within_margin();
            run.classes_by_step[t].push((near as f64, full as f64));
        }
        run.decisions.push(tc.end_grasp()?.0);
    }
    let after = tc.prune_counts();
    run.predictions = after.predictions - before.predictions;
    run.screened = after.screened - before.screened;
    run.replayed = after.replayed - before.replayed;
    run.caught_up = after.caught_up - before.caught_up;
    Ok(run)
}

/// The `q` quantile of `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// The `q` quantile of `v` (seconds) in milliseconds.
fn quantile_ms(v: &[f64], q: f64) -> f64 {
    quantile(v, q) * 1e3
}

/// Trains the expert of every class (see the module docs), on every core.
fn train_all(
    args: &ClassesBenchArgs,
    config: &stork::config::Config,
    classes: &[Class],
    grasps: &[Vec<Vec<Observation>>],
    noise: &[f64],
) -> Result<Vec<Expert>> {
    let template = config.expert().clone();
    let train = |j: usize| -> Result<Expert> {
        let class = &classes[j];
        let mut rng = SplitMix64::new(args.seed ^ (0x9e37_79b9 * (j as u64 + 1)));
        let mut reg = ExpertRegistry::new(template.clone());
        reg.get_or_create(&format!("class{j:04}"))?;
        let mut e = reg.forget(&format!("class{j:04}"))?;
        for _ in 0..8 {
            for g in &grasps[class.base] {
                e.learn_grasp(&class.present(g, noise, &mut rng))?;
            }
            if e.model().n_basis() >= args.basis {
                break;
            }
        }
        Ok(e)
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..cores)
            .map(|w| {
                let train = &train;
                s.spawn(move || {
                    (w..args.classes)
                        .step_by(cores)
                        .map(|j| train(j).map(|e| (j, e)))
                        .collect::<Result<Vec<_>>>()
                })
            })
            .collect();
        let mut all = Vec::new();
        for h in handles {
            all.extend(h.join().expect("a training thread panicked")?);
        }
        all.sort_by_key(|(j, _)| *j);
        Ok(all.into_iter().map(|(_, e)| e).collect())
    })
}

/// Mean MiB per expert of what it predicts with (its model's prediction buffers and what it
/// knows of its own grasps) and of its training state.
fn memory_per_expert(experts: &[Expert]) -> (f64, f64) {
    let (mut hot, mut training) = (0usize, 0usize);
    for e in experts {
        let (p, t, own) = e.memory_bytes();
        hot += p + own;
        training += t;
    }
    let mib = |b: usize| b as f64 / experts.len().max(1) as f64 / (1024.0 * 1024.0);
    (mib(hot), mib(training))
}

/// The memory bandwidth of this machine's cores reading together: a 512 MiB buffer (far
/// beyond any last-level cache) summed in equal parts, one per core, the best of three passes,
/// in GB/s.
fn stream_gbps() -> f64 {
    const LEN: usize = 128 << 20;
    let data = vec![1.0f32; LEN];
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let part = LEN.div_ceil(cores);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let start = Instant::now();
        let total: f32 = std::thread::scope(|s| {
            let sums: Vec<_> = data
                .chunks(part)
                .map(|chunk| s.spawn(move || sum_lanes(chunk)))
                .collect();
            sums.into_iter().map(|h| h.join().unwrap_or(0.0)).sum()
        });
        std::hint::black_box(total);
        best = best.min(start.elapsed().as_secs_f64());
    }
    (LEN * 4) as f64 / best / 1e9
}

/// `sum(v)` on 16 independent partial sums, so that the loop is bound by the reads alone.
fn sum_lanes(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (chunks, rest) = v.as_chunks::<16>();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x;
        }
    }
    acc.iter().sum::<f32>() + rest.iter().sum::<f32>()
}

/// Runs `stork bench classes`.
pub fn run(args: ClassesBenchArgs) -> Result<()> {
    ensure!(
        args.classes >= 1 && args.basis >= 1 && args.grasps >= 1,
        "--classes, --basis and --grasps must be at least 1"
    );
    for (name, v) in [
        ("--gain", args.gain),
        ("--offset", args.offset),
        ("--noise", args.noise),
    ] {
        ensure!(
            v.is_finite() && v >= 0.0,
            "{name} must be finite and non-negative, got {v}"
        );
    }
    let config = load_config_with(args.config.as_deref(), "--basis", |raw| {
        raw.expert.params.capacity = args.basis;
    })?;
    let ds = load_dataset(&args.dataset, config.features().hand())?.paper_selection(20);
    let names = ds.classes();
    let mut fx = config.features().extractor();
    // Per dataset class, its grasps' observations.
    let mut grasps: Vec<Vec<Vec<Observation>>> = vec![Vec::new(); names.len()];
    for g in ds.grasps() {
        fx.start_grasp();
        let obs = g
            .slices
            .iter()
            .map(|s| fx.observe(s))
            .collect::<Result<_, _>>()?;
        let c = names
            .iter()
            .position(|n| *n == g.class)
            .context("a grasp's class")?;
        grasps[c].push(obs);
    }
    let dim = grasps[0][0][0].len();
    let (mut lo, mut hi) = (vec![f64::INFINITY; dim], vec![f64::NEG_INFINITY; dim]);
    for o in grasps.iter().flatten().flatten() {
        for k in 0..dim {
            lo[k] = lo[k].min(o[k]);
            hi[k] = hi[k].max(o[k]);
        }
    }
    let range: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| (b - a).max(1e-9)).collect();
    let noise: Vec<f64> = range.iter().map(|r| args.noise * r).collect();
    let mut rng = SplitMix64::new(args.seed);
    let classes: Vec<Class> = (0..args.classes)
        .map(|j| Class {
            base: j % names.len(),
            gain: (0..dim)
                .map(|_| rng.uniform_in(-args.gain, args.gain))
                .collect(),
            offset: (0..dim)
                .map(|k| range[k] * rng.uniform_in(-args.offset, args.offset))
                .collect(),
        })
        .collect();
    println!(
        "{} synthetic classes of {} dataset classes, experts of up to {} basis vectors",
        args.classes,
        names.len(),
        args.basis
    );
    #[cfg(feature = "node")]
    let reuse = args.model_dir.as_deref().filter(|d| holds_files(d));
    #[cfg(not(feature = "node"))]
    let reuse: Option<&std::path::Path> = None;
    let built = Instant::now();
    let experts = match reuse {
        Some(_) => Vec::new(),
        None => train_all(&args, &config, &classes, &grasps, &noise)?,
    };
    let build_s = built.elapsed().as_secs_f64();
    let trained_rss = rss_mib();
    #[cfg(feature = "node")]
    let (experts, open_s) = match &args.model_dir {
        Some(dir) => {
            let given = reuse.is_none().then_some(experts);
            let (experts, s) = open_as_node(dir, given, &config)?;
            (experts, Some(s))
        }
        None => (experts, None),
    };
    #[cfg(not(feature = "node"))]
    let open_s: Option<f64> = None;
    ensure!(
        experts.len() == args.classes,
        "{} experts for {} classes",
        experts.len(),
        args.classes
    );
    let bases: Vec<usize> = experts.iter().map(|e| e.model().n_basis()).collect();
    let mean_basis = bases.iter().sum::<usize>() as f64 / bases.len() as f64;
    let per_expert = memory_per_expert(&experts);
    let mut reg = ExpertRegistry::new(config.expert().clone());
    reg.set_prediction_precision(config.prediction_precision())?;
    for e in experts {
        reg.insert(e)?;
    }
    let mut tc = StorkTc::with_registry(reg, config.decision());
    match reuse {
        Some(_) => println!("experts of an earlier run, not trained"),
        None => println!("trained in {build_s:.1} s; RSS after training {trained_rss:.0} MiB"),
    }
    println!(
        "{mean_basis:.0} basis vectors per expert on average (min {}, max {}); per expert in \
         memory: {:.2} MiB to predict, {:.2} MiB of training state ({})",
        bases.iter().min().unwrap_or(&0),
        bases.iter().max().unwrap_or(&0),
        per_expert.0,
        per_expert.1,
        if per_expert.1 > 0.0 {
            "held"
        } else {
            "in its file"
        }
    );
    if let Some(s) = open_s {
        println!(
            "the {} experts' model directory opened as the node opens it in {s:.2} s",
            args.classes
        );
    }
    let mut draw = SplitMix64::new(args.seed ^ 0x7e57);
    let mut truth = Vec::new();
    let probes: Vec<Vec<Observation>> = (0..args.grasps)
        .map(|_| {
            let j = draw.below(args.classes);
            truth.push(j);
            let base = &grasps[classes[j].base];
            let g = &base[draw.below(base.len())];
            classes[j].present(g, &noise, &mut draw)
        })
        .collect();
    let mut params = *config.decision().params();
    params.prune = false;
    tc.set_params(params.validate()?);
    let exhaustive = classify(&mut tc, &probes)?;
    params.prune = true;
    tc.set_params(params.validate()?);
    let pruned = classify(&mut tc, &probes)?;
    let observations = exhaustive.per_obs.len();
    let correct = |r: &Run| {
        let right = r.decisions.iter().zip(&truth);
        right
            .filter(|(d, &j)| d.label == format!("class{j:04}"))
            .count()
    };
    let differ = exhaustive
        .decisions
        .iter()
        .zip(&pruned.decisions)
        .filter(|(a, b)| (&a.label, a.passed, a.novel) != (&b.label, b.passed, b.novel))
        .count();
    let confidence = exhaustive
        .decisions
        .iter()
        .zip(&pruned.decisions)
        .map(|(a, b)| (a.confidence - b.confidence).abs())
        .fold(0.0, f64::max);
    println!(
        "{:<34} {:>9} {:>9} {:>9} {:>13} {:>11} {:>9}",
        "per observation", "p50 ms", "p99 ms", "max ms", "experts/obs", "means/obs", "correct"
    );
    for (name, r) in [("every expert", &exhaustive), ("pruned", &pruned)] {
        println!(
            "{name:<34} {:>9.3} {:>9.3} {:>9.3} {:>13.1} {:>11.1} {:>5}/{}",
            quantile_ms(&r.per_obs, 0.5),
            quantile_ms(&r.per_obs, 0.99),
            quantile_ms(&r.per_obs, 1.0),
            (r.predictions + r.replayed) as f64 / observations as f64,
            r.screened as f64 / observations as f64,
            correct(r),
            args.grasps
        );
    }
    println!(
        "pruned: {} classes caught up ({} predictions replayed); decisions differing {differ} of \
         {}; largest confidence difference {confidence:.2e}",
        pruned.caught_up, pruned.replayed, args.grasps
    );
    println!(
        "median by step of the grasp: ms (every expert / pruned); classes within the margin of \
         the best (every expert), predicting in full next (pruned)"
    );
    let steps = exhaustive.by_step.len().min(pruned.by_step.len());
    let by_step: Vec<(f64, f64)> = (0..steps)
        .map(|t| {
            let m = |r: &Run| quantile_ms(&r.by_step[t], 0.5);
            (m(&exhaustive), m(&pruned))
        })
        .collect();
    let median = |v: Vec<f64>| quantile(&v, 0.5);
    let classes_by_step: Vec<(f64, f64)> = (0..steps)
        .map(|t| {
            let near = exhaustive.classes_by_step[t].iter().map(|c| c.0).collect();
            let full = pruned.classes_by_step[t].iter().map(|c| c.1).collect();
            (median(near), median(full))
        })
        .collect();
    for (t, ((a, b), (near, full))) in by_step.iter().zip(&classes_by_step).enumerate() {
        println!(
            "  step {:>2}: {a:>9.3} {b:>9.3} {near:>7.0} {full:>7.0}",
            t + 1
        );
    }
    let rss = rss_mib();
    println!("RSS {rss:.0} MiB");
    // After the RSS: the buffer read here is freed, and not counted.
    let gbps = stream_gbps();
    let held_mb = per_expert.0 * args.classes as f64 * 1.048_576;
    let floor_ms = held_mb / gbps;
    println!(
        "this machine reads {gbps:.1} GB/s from memory on all its cores; the experts' {held_mb:.0} \
         MB to predict read once at that rate: {floor_ms:.1} ms"
    );
    if let Some(path) = &args.json {
        let figures = |r: &Run| {
            json!({
                "p50_ms": quantile_ms(&r.per_obs, 0.5),
                "p99_ms": quantile_ms(&r.per_obs, 0.99),
                "max_ms": quantile_ms(&r.per_obs, 1.0),
                "experts_per_observation": (r.predictions + r.replayed) as f64 / observations as f64,
                "means_per_observation": r.screened as f64 / observations as f64,
                "correct": correct(r),
            })
        };
        let out = json!({
            "classes": args.classes,
            "mean_basis": mean_basis,
            "grasps": args.grasps,
            "build_s": reuse.is_none().then_some(build_s),
            "trained_rss_mib": reuse.is_none().then_some(trained_rss),
            "prediction_mib_per_expert": per_expert.0,
            "training_mib_per_expert": per_expert.1,
            "open_s": open_s,
            "rss_mib": rss,
            "exhaustive": figures(&exhaustive),
            "pruned": figures(&pruned),
            "caught_up": pruned.caught_up,
            "decisions_differing": differ,
            "largest_confidence_difference": confidence,
            "median_ms_by_step": by_step,
            "median_classes_by_step": classes_by_step,
            "stream_gbps": gbps,
            "prediction_read_ms": floor_ms,
        });
        std::fs::write(path, serde_json::to_string_pretty(&out)? + "\n")
            .with_context(|| format!("cannot write --json {}", path.display()))?;
    }
    Ok(())
}
