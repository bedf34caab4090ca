//! `stork bench soak`: grasps of the dataset replayed at full speed through the classifier with
//! their labels, memory (RSS) reported at intervals. Once every class's expert has reached its
//! basis-vector capacity, memory must stay flat.

use super::config::load_config_with;
use super::dataset::load_dataset;
use anyhow::{ensure, Result};
use std::path::PathBuf;
use std::time::Instant;
use stork::classifier::StorkTc;
use stork::rng::SplitMix64;
use stork::tactile::Observation;

/// Arguments of `stork bench soak`.
#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// Grasps to replay (drawn at random from the dataset, with replacement).
    #[arg(long, default_value_t = 10_000)]
    grasps: usize,
    /// Dataset directory.
    #[arg(long, default_value = "data/icub_grasp_dataset/iCubGraspDataset")]
    dataset: PathBuf,
    /// Configuration file [default: config/stork.yaml if present].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Report every this many grasps.
    #[arg(long, default_value_t = 500)]
    every: usize,
    /// Seed of the grasp draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// White noise on every raw taxel (raw units), so that repeated grasps are new to the
    /// experts, as a robot's would be, and the experts fill up to their capacity.
    #[arg(long, default_value_t = 2.0)]
    taxel_noise: f64,
    /// Basis-vector capacity of the experts, overriding the configuration.
    #[arg(long)]
    capacity: Option<usize>,
}

/// Resident set size of this process in KiB (Linux `/proc/self/status`).
pub(crate) fn rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs `stork bench soak`.
pub fn run(args: SoakArgs) -> Result<()> {
    ensure!(
        args.grasps >= 1 && args.every >= 1,
        "--grasps and --every must be at least 1"
    );
    ensure!(
        args.taxel_noise.is_finite() && args.taxel_noise >= 0.0,
        "--taxel-noise must be finite and non-negative, got {}",
        args.taxel_noise
    );
    let config = load_config_with(args.config.as_deref(), "--capacity", |raw| {
        if let Some(cap) = args.capacity {
            raw.expert.params.capacity = cap;
        }
    })?;
    let ds = load_dataset(&args.dataset, config.features().hand())?.paper_selection(20);
    let mut fx = config.features().extractor();
    let mut noise = SplitMix64::new(args.seed ^ 0x5eed);
    let mut observe = |g: &stork::dataset::Grasp| -> Result<Vec<Observation>> {
        fx.start_grasp();
        g.slices
            .iter()
            .map(|s| {
                let mut s = s.clone();
                for v in s.taxels.iter_mut().flatten() {
                    *v += args.taxel_noise * noise.normal_unpaired();
                }
                Ok(fx.observe(&s)?)
            })
            .collect()
    };
    let mut tc = StorkTc::new(config.expert().clone(), config.decision());
    tc.set_prediction_precision(config.prediction_precision())?;
    let mut rng = SplitMix64::new(args.seed);
    let cap = config.expert().capacity();
    println!(
        "{:>8} {:>10} {:>12} {:>10} {:>14} {:>10}",
        "grasps", "RSS MiB", "min BVs", "max BVs", "ms per grasp", "accuracy"
    );
    let (mut hits, mut scored, mut t_block) = (0usize, 0usize, Instant::now());
    let mut flat_from: Option<(usize, u64)> = None;
    let mut max_after_full = 0u64;
    for k in 1..=args.grasps {
        let g = &ds.grasps()[rng.below(ds.grasps().len())];
        let label = &g.class;
        let obs = observe(g)?;
        tc.start_grasp()?;
        for o in &obs {
            tc.observe(o)?;
        }
        let (d, record) = tc.end_grasp()?;
        if tc.registry().index_of(label).is_some() {
            scored += 1;
            hits += usize::from(&d.label == label);
        }
        tc.learn(label, &record)?;
        if k % args.every == 0 || k == args.grasps {
            let bvs: Vec<usize> = tc
                .registry()
                .experts()
                .iter()
                .map(|e| e.model().n_basis())
                .collect();
            let (min, max) = (
                bvs.iter().min().copied().unwrap_or(0),
                bvs.iter().max().copied().unwrap_or(0),
            );
            let rss = rss_kib().unwrap_or(0);
            let ms = t_block.elapsed().as_secs_f64() * 1e3 / args.every.min(k) as f64;
            println!(
                "{k:>8} {:>10.1} {min:>12} {max:>10} {ms:>14.2} {:>10.3}",
                rss as f64 / 1024.0,
                hits as f64 / scored.max(1) as f64
            );
            if min == cap && flat_from.is_none() {
                flat_from = Some((k, rss));
            } else if flat_from.is_some() {
                max_after_full = max_after_full.max(rss);
            }
            t_block = Instant::now();
        }
    }
    match flat_from {
        Some((k, rss)) if max_after_full > 0 => println!(
            "every expert at capacity ({cap}) from grasp {k}: RSS {:.1} MiB then, at most {:.1} MiB after ({:+.1}%)",
            rss as f64 / 1024.0,
            max_after_full as f64 / 1024.0,
            (max_after_full as f64 / rss as f64 - 1.0) * 100.0
        ),
        Some((k, _)) => println!("every expert at capacity ({cap}) from grasp {k}"),
        None => println!("not every expert reached its capacity ({cap}): run more grasps to see the plateau"),
    }
    Ok(())
}
