//! The memory figures of docs/benchmarks.md ("How cost grows", its memory bandwidth):
//! `cargo run --release --example memory_bound [BVS] [EXPERTS]`.
//!
//! 1. The streaming floor: one core summing a buffer of what one prediction of a 500-BV model
//!    reads (1.8 MB: `C`, the basis and `alpha`; about one core's L2 where that is 2 MiB) and of
//!    what ten such predictions read (18 MB), p10 / median / p90.
//! 2. One model of BVS basis vectors predicting again and again (its data as warm as the caches
//!    keep it), p10 / median / p90.
//! 3. One observation classified by EXPERTS experts of BVS basis vectors (default 10 of 500), on
//!    one thread and split over the cores, alternating, p10 / median / p90 of each: how much the
//!    figures swing from one observation to the next.

use std::hint::black_box;
use std::time::Instant;
use stork::classifier::{DecisionConfig, Expert, ExpertRegistry, StorkTc};
use stork::gp::StorkGp;
use stork::rng::SplitMix64;
use stork::tactile::ICUB_OBS_DIM as OBS_DIM;

fn fill(rng: &mut SplitMix64, v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x = 100.0 * rng.uniform());
}

/// p10, median, p90.
fn spread(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q) as usize];
    (at(0.1), at(0.5), at(0.9))
}

/// Sum with 16 independent accumulators (so the loop is not bound by the additions).
fn sum(a: &[f64]) -> f64 {
    let mut acc = [0.0; 16];
    let (chunks, _) = a.as_chunks::<16>();
    for c in chunks {
        for (s, x) in acc.iter_mut().zip(c) {
            *s += x;
        }
    }
    acc.iter().sum()
}

fn main() {
    let mut args = std::env::args()
        .skip(1)
        .map(|s| s.parse::<usize>().expect("a count"));
    let bvs = args.next().unwrap_or(500);
    let experts = args.next().unwrap_or(10);
    for mb in [1.8, 18.0] {
        let a = vec![1.0; (mb * 1e6 / 8.0) as usize];
        let times: Vec<f64> = (0..(400.0 / mb) as usize)
            .map(|_| {
                let t = Instant::now();
                black_box(sum(black_box(&a)));
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        let (p10, med, p90) = spread(times);
        println!(
            "sum over {mb} MB, one core: p10 {p10:.0} us, median {med:.0} us, p90 {p90:.0} us \
             ({:.1} GB/s at the median)",
            mb * 1e3 / med
        );
    }
    let mut p = stork::config::Config::from_yaml("")
        .expect("the shipped defaults")
        .expert()
        .params()
        .clone();
    p.capacity = bvs;
    let cfg = p.validate().expect("valid settings");
    let mut rng = SplitMix64::new(7);
    let mut model = StorkGp::new(cfg.clone());
    let (mut u, mut y, mut mean) = ([0.0; OBS_DIM], [0.0; OBS_DIM], [0.0; OBS_DIM]);
    while model.n_basis() < bvs {
        fill(&mut rng, &mut u);
        fill(&mut rng, &mut y);
        model.push(&u);
        model.predict(&mut mean);
        model.train(&y);
    }
    let times: Vec<f64> = (0..2000)
        .map(|_| {
            fill(&mut rng, &mut u);
            model.push(&u);
            let t = Instant::now();
            black_box(model.predict(&mut mean));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    let (p10, med, p90) = spread(times[100..].to_vec());
    println!("predict, one model of {bvs} BVs, warm: p10 {p10:.0} us, median {med:.0} us, p90 {p90:.0} us");
    let mut reg = ExpertRegistry::new(cfg);
    for c in 0..experts {
        reg.insert(Expert::new(&format!("class{c}"), model.clone()).expect("a name"))
            .expect("a new class");
    }
    let mut tc = StorkTc::with_registry(reg, DecisionConfig::default());
    let (mut one, mut split) = (Vec::new(), Vec::new());
    for round in 0..40 {
        for (min_work, times) in [(usize::MAX, &mut one), (0, &mut split)] {
            tc.set_parallel_min_work(min_work);
            tc.start_grasp().expect("no grasp in progress");
            for _ in 0..10 {
                let mut o = [0.0; OBS_DIM];
                fill(&mut rng, &mut o);
                let t = Instant::now();
                tc.observe(&o).expect("an observation");
                if round > 0 {
                    times.push(t.elapsed().as_secs_f64() * 1e6);
                }
            }
            tc.abort_grasp();
        }
    }
    for (name, times) in [("one thread", one), ("split over the cores", split)] {
        let (p10, med, p90) = spread(times);
        println!(
            "classify one observation, {experts} experts of {bvs} BVs, {name}: p10 {p10:.0} us, \
             median {med:.0} us, p90 {p90:.0} us"
        );
    }
}
