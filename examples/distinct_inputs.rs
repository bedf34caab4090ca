//! How many distinct inputs the experts of the iCub dataset hold (docs/benchmarks.md, "Distinct
//! inputs"): `cargo run --release --example distinct_inputs [DATASET_DIR]`.
//!
//! Teaches a classifier with the shipped configuration every grasp of the dataset (all classes
//! but the unreliable one, in file order, each with its true label), then prints for each
//! expert its basis vectors `n`, the slots they hold (`tau n`) and the distinct inputs among
//! them, which a single-precision prediction reads instead of the basis.

use stork::classifier::StorkTc;
use stork::config::Config;
use stork::dataset::{read_dir, UNRELIABLE_CLASSES};
use stork::gp::Precision;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "data/icub_grasp_dataset/iCubGraspDataset".into());
    let data = read_dir(std::path::Path::new(&dir))?
        .filter(|g| !UNRELIABLE_CLASSES.contains(&g.class.as_str()));
    let cfg = Config::from_yaml("")?;
    let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    tc.set_prediction_precision(Precision::F32)
        .expect("experts that hold their training state take any precision");
    for grasp in data.grasps() {
        let mut fx = cfg.features().extractor();
        fx.start_grasp();
        tc.start_grasp()?;
        for slice in &grasp.slices {
            tc.observe(&fx.observe(slice)?)?;
        }
        let (_, record) = tc.end_grasp()?;
        tc.learn(&grasp.class, &record)?;
    }
    let tau = cfg.expert().tau();
    println!(
        "{:<20} {:>6} {:>8} {:>9} {:>7}",
        "expert", "n", "tau n", "distinct", "ratio"
    );
    let (mut slots, mut distinct) = (0, 0);
    for e in tc.registry().experts() {
        let n = e.model().n_basis();
        let d = e
            .model()
            .distinct_inputs()
            .ok_or("not in single precision")?;
        println!(
            "{:<20} {:>6} {:>8} {:>9} {:>7.3}",
            e.name(),
            n,
            tau * n,
            d,
            d as f64 / (tau * n) as f64
        );
        slots += tau * n;
        distinct += d;
    }
    println!(
        "all: {distinct} distinct inputs in {slots} slots ({:.3})",
        distinct as f64 / slots as f64
    );
    Ok(())
}
