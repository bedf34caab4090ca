//! `stork bench fleet`: what a fleet's records cost, without DDS. The dataset's grasps are
//! classified and learned online in a seeded order, as one node would, each labelled grasp
//! made a fleet record; then, per class of `--grasps-per-class` teachings: the bytes of a
//! record on the wire (CDR) and on disk, extending an expert by its last teaching, learning it
//! again from its first (what a record that arrives out of order costs), and a node taking
//! every record in a shuffled order (duplicates and out-of-order arrivals included) against
//! taking them in order.

use super::config::load_config;
use super::dataset::load_dataset;
use anyhow::{ensure, Result};
use std::path::PathBuf;
use std::time::Instant;
use stork::classifier::StorkTc;
use stork::fleet::{Change, FleetRecord, Replica, Stamp};
use stork::rng::SplitMix64;
use stork::tactile::Observation;

/// Arguments of `stork bench fleet`.
#[derive(Debug, clap::Args)]
pub struct FleetBenchArgs {
    /// Dataset directory.
    #[arg(long, default_value = "data/icub_grasp_dataset/iCubGraspDataset")]
    dataset: PathBuf,
    /// Configuration file [default: config/stork.yaml if present].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Teachings per class (at most the dataset's 20 trials).
    #[arg(long, default_value_t = 20)]
    grasps_per_class: u32,
    /// Seed of the teaching order and of the arrival order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// A node's taking of records: seconds, classes learned again, its experts' bytes by class.
type Taken = (f64, usize, Vec<(String, Vec<u8>)>);

fn quantile(xs: &mut [f64], q: f64) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[((xs.len() - 1) as f64 * q).round() as usize]
}

/// Runs `stork bench fleet`.
pub fn run(args: FleetBenchArgs) -> Result<()> {
    ensure!(
        (1..=20).contains(&args.grasps_per_class),
        "--grasps-per-class must be 1-20"
    );
    let config = load_config(args.config.as_deref())?;
    let hand = config.features().hand().layout();
    let ds = load_dataset(&args.dataset, config.features().hand())?
        .paper_selection(20)
        .filter(|g| g.trial <= args.grasps_per_class);
    let mut order: Vec<usize> = (0..ds.grasps().len()).collect();
    let mut rng = SplitMix64::new(args.seed);
    rng.shuffle(&mut order);
    let mut fx = config.features().extractor();
    let new_tc = || {
        let mut tc = StorkTc::new(config.expert().clone(), config.decision());
        tc.set_prediction_precision(config.prediction_precision())
            .expect("an empty classifier takes any precision");
        tc
    };
    let mut tc = new_tc();
    let mut records = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        let g = &ds.grasps()[i];
        fx.start_grasp();
        let obs: Vec<Observation> = g
            .slices
            .iter()
            .map(|s| fx.observe(s))
            .collect::<Result<_, _>>()?;
        tc.start_grasp()?;
        for o in &obs {
            tc.observe(o)?;
        }
        let (_, grasp) = tc.end_grasp()?;
        tc.learn(&g.class, &grasp)?;
        let mut id = [0u8; 16];
        id[..8].copy_from_slice(&rng.next_u64().to_le_bytes());
        id[8..].copy_from_slice(&rng.next_u64().to_le_bytes());
        records.push(FleetRecord {
            id,
            origin: format!("/robot_{}/stork", k % 3),
            origin_grasp: k as u64 + 1,
            stamp: Stamp {
                physical_ns: 1_800_000_000_000_000_000 + k as u64 * 1_000_000,
                counter: 0,
            },
            change: Change::Teach {
                label: g.class.clone(),
                grasp,
            },
        });
    }
    let wire: Vec<usize> = records
        .iter()
        .map(|r| {
            let m = stork::node::fleet::to_wire(r, &hand);
            stork::bag::encode_cdr("stork_msgs/msg/FleetRecord", &m).map(|b| b.len())
        })
        .collect::<Result<_, _>>()?;
    let file: Vec<usize> = records
        .iter()
        .map(|r| stork::fleet::file::encode(r, &hand).len())
        .collect();
    let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len() as f64;
    println!(
        "{} records of {} classes, {} teachings each (seed {})",
        records.len(),
        ds.classes().len(),
        args.grasps_per_class,
        args.seed
    );
    println!(
        "bytes per record: CDR on the wire mean {:.0}, max {}; file mean {:.0}, max {}",
        mean(&wire),
        wire.iter().max().unwrap_or(&0),
        mean(&file),
        file.iter().max().unwrap_or(&0)
    );
    // Per class: extend by the last teaching, or learn again from the first.
    let empty = new_tc();
    let (mut extend_ms, mut rebuild_ms) = (Vec::new(), Vec::new());
    for class in ds.classes() {
        let grasps: Vec<_> = records
            .iter()
            .filter_map(|r| match &r.change {
                Change::Teach { label, grasp } if *label == class => Some(grasp),
                _ => None,
            })
            .collect();
        let (before, _) =
            empty.learn_sequence(&class, None, grasps[..grasps.len() - 1].iter().copied());
        let t = Instant::now();
        let (extended, _) = empty.learn_sequence(&class, before, grasps.last().copied());
        extend_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let (rebuilt, _) = empty.learn_sequence(&class, None, grasps.iter().copied());
        rebuild_ms.push(t.elapsed().as_secs_f64() * 1e3);
        ensure!(
            extended.map(|e| e.to_bytes()) == rebuilt.map(|e| e.to_bytes()),
            "class {class}: extended and rebuilt experts differ"
        );
    }
    println!(
        "a class of {} teachings: extended by its last in {:.2} ms (median; max {:.2}), learned again from its first (a record out of order) in {:.1} ms (median; max {:.1})",
        args.grasps_per_class,
        quantile(&mut extend_ms, 0.5),
        quantile(&mut extend_ms, 1.0),
        quantile(&mut rebuild_ms, 0.5),
        quantile(&mut rebuild_ms, 1.0)
    );
    // A node taking every record: in order, and shuffled with a tenth repeated.
    let take = |arrivals: &[&FleetRecord]| -> Result<Taken> {
        let mut tc = new_tc();
        let mut replica = Replica::new();
        let mut rebuilt = 0;
        let t = Instant::now();
        for r in arrivals {
            replica.accept((*r).clone());
            for class in replica.dirty() {
                let s = replica.settle(&tc, &class);
                rebuilt += usize::from(s.rebuilt);
                if let Some(e) = s.expert.clone() {
                    tc.install(e)?;
                }
                replica.settled(&s);
            }
        }
        let secs = t.elapsed().as_secs_f64();
        let mut experts: Vec<_> = tc
            .registry()
            .experts()
            .iter()
            .map(|e| (e.name().to_string(), e.to_bytes()))
            .collect();
        experts.sort();
        Ok((secs, rebuilt, experts))
    };
    let in_order: Vec<&FleetRecord> = records.iter().collect();
    let mut shuffled = in_order.clone();
    rng.shuffle(&mut shuffled);
    for k in 0..shuffled.len() / 10 {
        let at = rng.below(shuffled.len());
        shuffled.insert(at, in_order[k * 10]);
    }
    let (t_order, _, a) = take(&in_order)?;
    let (t_shuffled, rebuilds, b) = take(&shuffled)?;
    ensure!(a == b, "the shuffled arrivals gave other experts");
    println!(
        "a node taking all {} records: in order {:.2} s; shuffled with {} repeats {:.2} s ({rebuilds} classes learned again); experts identical",
        records.len(),
        t_order,
        shuffled.len() - records.len(),
        t_shuffled
    );
    Ok(())
}
