//! Golden tests: every trajectory of the authors' C++ implementation (OTL) in
//! `data/reference/otl` (a copy of `shared/reference/otl`) reproduced step by step.
//!
//! How close two correct double-precision implementations can agree depends on the problem's
//! conditioning: the predictive variance `k* + k^T C k + noise` cancels `k*` down to about the
//! noise (a factor 10^2 to 10^3), and `C` and `Q` are built by hundreds of rank-one updates of
//! matrices whose condition number reaches about `n / eps`. So besides the reference, each case
//! is also run on inputs perturbed by one unit in the last place: that run's distance from the
//! unperturbed one is what rounding alone produces, and the reference must lie within a small
//! multiple of it (or within 1e-9 relative, whichever is larger). Both are measured over the
//! steps before the perturbed run first deletes a different basis vector (where two deletion
//! scores are within rounding of each other, as on lorenz_ir at step 360): after that, the
//! perturbed run follows another trajectory and no longer measures rounding.

use std::path::PathBuf;
use stork::gp::{StorkGp, StorkParams};
use stork::protocol::{run_one_step_ahead, ProtocolRun};
use stork::table::Table;

fn data(name: &str) -> Table {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/reference/otl")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Table::parse(&text).unwrap()
}

struct Case {
    expected: &'static str,
    input: &'static str,
    d: usize,
    p: usize,
    tau: usize,
    cap: usize,
    l: &'static [f64],
    /// OTL's rho (which divides by it directly): rho_paper = sqrt(rho_otl).
    rho_otl: f64,
    sf2: f64,
    noise: f64,
}

#[rustfmt::skip]
const CASES: &[Case] = &[
    Case { expected: "expected_henon_storkgp.csv", input: "input_henon.csv", d: 1, p: 1, tau: 5, cap: 40, l: &[0.359], rho_otl: 5.0, sf2: 0.582, noise: 0.000582 },
    Case { expected: "expected_mackeyglass_storkgp.csv", input: "input_mackeyglass.csv", d: 1, p: 1, tau: 25, cap: 60, l: &[0.152], rho_otl: 2.0, sf2: 0.0526, noise: 5.26e-5 },
    Case { expected: "expected_lorenz_ir_storkgp_ard.csv", input: "input_lorenz_ir.csv", d: 2, p: 1, tau: 5, cap: 60, l: &[0.0735, 73.5], rho_otl: 2.0, sf2: 0.00582, noise: 5.82e-6 },
    Case { expected: "expected_henon_sogp_memoryless.csv", input: "input_henon.csv", d: 1, p: 1, tau: 1, cap: 40, l: &[0.0717], rho_otl: 1.0, sf2: 0.582, noise: 0.00175 },
    Case { expected: "expected_lorenz_xyz_storkgp_multi.csv", input: "input_lorenz_xyz.csv", d: 3, p: 3, tau: 3, cap: 50, l: &[0.221, 0.254, 0.254], rho_otl: 2.0, sf2: 0.00582, noise: 5.82e-6 },
    Case { expected: "expected_icub_book_storkgp.csv", input: "input_icub_book_features.csv", d: 34, p: 34, tau: 5, cap: 30, l: &[100.0], rho_otl: 0.99, sf2: 1.0, noise: 1e-4 },
];

fn run(case: &Case, input: &Table, steps: usize) -> ProtocolRun {
    let params = StorkParams {
        input_dim: case.d,
        output_dim: case.p,
        tau: case.tau,
        capacity: case.cap,
        length_scales: case.l.to_vec(),
        rho: 0.0,
        signal_variance: case.sf2,
        noise_variance: case.noise,
        novelty_eps: 1e-4,
    }
    .with_otl_rho(case.rho_otl);
    let mut model = StorkGp::new(params.validate().unwrap());
    let run = run_one_step_ahead(&mut model, input, Some(steps)).unwrap();
    assert_eq!(
        model.health().total(),
        0,
        "{}: repairs on a stable case",
        case.expected
    );
    run
}

/// The input with every value moved by one unit in the last place (alternating direction).
fn perturbed(t: &Table) -> Table {
    let rows: Vec<Vec<f64>> = (0..t.rows())
        .map(|i| {
            t.row(i)
                .iter()
                .enumerate()
                .map(|(c, v)| v * (1.0 + f64::EPSILON * if (i + c) % 2 == 0 { 1.0 } else { -1.0 }))
                .collect()
        })
        .collect();
    Table::from_rows(&rows)
}

/// Distance between two trajectories over the steps before `upto` and before their basis counts
/// first differ.
struct Distance {
    mean: f64,
    var: f64,
    /// First step whose basis-vector count differs, if any.
    n_basis_split: Option<usize>,
}

/// Relative distance per quantity; means are relative to the larger of the value and the
/// target's scale (a mean that crosses zero has no relative error of its own).
fn distance(
    a: &ProtocolRun,
    means: &dyn Fn(usize) -> Vec<f64>,
    var: &dyn Fn(usize) -> f64,
    nb: &dyn Fn(usize) -> usize,
    scale: f64,
    upto: usize,
) -> Distance {
    let mut d = Distance {
        mean: 0.0,
        var: 0.0,
        n_basis_split: None,
    };
    for t in 0..a.steps().min(upto) {
        if a.n_basis[t] != nb(t) {
            d.n_basis_split = Some(t);
            break;
        }
        for (m, e) in a.mean(t).iter().zip(means(t)) {
            d.mean = d.mean.max((m - e).abs() / e.abs().max(scale));
        }
        d.var = d.var.max((a.variances[t] - var(t)).abs() / var(t));
    }
    d
}

#[test]
fn every_reference_trajectory_is_reproduced() {
    let mut failures = Vec::new();
    for case in CASES {
        let expected = data(case.expected);
        let input = data(case.input);
        assert_eq!(expected.cols(), case.p + 3);
        let steps = expected.rows();
        for t in 0..steps {
            assert_eq!(expected.row(t)[0], t as f64);
        }
        let ours = run(case, &input, steps);
        let rounding = run(case, &perturbed(&input), steps);
        let scale = (1..=steps)
            .flat_map(|t| input.row(t)[..case.p].iter().map(|v| v.abs()))
            .fold(0.0, f64::max);
        let p = case.p;
        let deletion_split = (0..steps).find(|&t| ours.deleted[t] != rounding.deleted[t]);
        let upto = deletion_split.unwrap_or(steps);
        let (ref_means, ref_var, ref_nb) = (
            |t: usize| expected.row(t)[1..=p].to_vec(),
            |t: usize| expected.row(t)[p + 1],
            |t: usize| expected.row(t)[p + 2] as usize,
        );
        let reference = distance(&ours, &ref_means, &ref_var, &ref_nb, scale, upto);
        let whole = distance(&ours, &ref_means, &ref_var, &ref_nb, scale, steps);
        let own_within = |upto| {
            distance(
                &ours,
                &|t| rounding.mean(t).to_vec(),
                &|t| rounding.variances[t],
                &|t| rounding.n_basis[t],
                scale,
                upto,
            )
        };
        let (own, own_whole) = (own_within(upto), own_within(steps));
        eprintln!(
            "{:38} vs reference: mean {:.1e}, var {:.1e}, n_basis split {:?} | rounding alone: mean {:.1e}, var {:.1e}, split {:?}, deletion split {:?}",
            case.expected, reference.mean, reference.var, whole.n_basis_split, own.mean, own.var, own_whole.n_basis_split, deletion_split
        );
        // Basis counts must agree at every step, unless rounding alone splits them too.
        let split_ok = match (whole.n_basis_split, own_whole.n_basis_split) {
            (None, _) => true,
            (Some(r), Some(o)) => r >= o / 2,
            (Some(_), None) => false,
        };
        const FACTOR: f64 = 20.0;
        let within = |r: &Distance, o: &Distance| {
            r.mean <= (FACTOR * o.mean).max(1e-9) && r.var <= (FACTOR * o.var).max(1e-9)
        };
        // Tight before the deletion split; after it, within what the perturbed run strays.
        let ok = split_ok && within(&reference, &own) && within(&whole, &own_whole);
        if !ok {
            failures.push(case.expected);
        }
    }
    assert!(failures.is_empty(), "not reproduced: {failures:?}");
}
