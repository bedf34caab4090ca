//! Hyper-parameter fitting: the log marginal likelihood's gradient (eq. 15-16) against finite
//! differences, and both fits improving the objective they optimise.

mod common;

use stork::gp::{StorkParams, Window};
use stork::protocol::targets;
use stork::regression::fit::{
    fit_marginal_likelihood, log_marginal_likelihood, ml_coordinates, ml_objective, ml_params,
    online_mnae, pattern_search, MlSettings, SearchSpace,
};
use stork::regression::models::ModelSpec;
use stork::table::Table;

/// Window states (tau slots of D columns) of the first `n` steps, and their targets.
fn states(table: &Table, d: usize, tau: usize, n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut w = Window::new(tau, d);
    let s = (0..n)
        .map(|t| {
            w.push(&table.row(t)[..d]);
            w.state().to_vec()
        })
        .collect();
    (s, targets(table, 1, n))
}

fn params(d: usize, tau: usize, l: Vec<f64>) -> StorkParams {
    StorkParams {
        input_dim: d,
        output_dim: 1,
        tau,
        capacity: 100,
        length_scales: l,
        rho: 1.3,
        signal_variance: 0.4,
        noise_variance: 0.01,
        novelty_eps: 1e-4,
    }
}

/// Central difference of the LML in one parameter, set by `set`.
fn fd(s: &[Vec<f64>], y: &[f64], p: &StorkParams, set: impl Fn(&mut StorkParams, f64)) -> f64 {
    let h = 1e-6;
    let at = |sign: f64| {
        let mut q = p.clone();
        set(&mut q, sign * h);
        log_marginal_likelihood(s, y, &q).unwrap().value
    };
    (at(1.0) - at(-1.0)) / (2.0 * h)
}

fn close(analytic: f64, numeric: f64, what: &str) {
    let tol = 1e-5 * numeric.abs().max(1.0);
    assert!(
        (analytic - numeric).abs() < tol,
        "{what}: analytic {analytic}, finite difference {numeric}"
    );
}

#[test]
fn lml_gradient_matches_finite_differences() {
    let table = common::reference_table("input_henon_ir.csv");
    let (s, y) = states(&table, 2, 3, 60);
    let p = params(2, 3, vec![0.5, 2.0]);
    let g = log_marginal_likelihood(&s, &y, &p).unwrap();
    assert!(g.value.is_finite());
    for i in 0..2 {
        let n = fd(&s, &y, &p, |q, h| q.length_scales[i] += h);
        close(g.d_length[i], n, &format!("dL/dl_{i}"));
    }
    close(g.d_rho, fd(&s, &y, &p, |q, h| q.rho += h), "dL/drho");
    close(
        g.d_signal,
        fd(&s, &y, &p, |q, h| q.signal_variance += h),
        "dL/dsf2",
    );
    close(
        g.d_noise,
        fd(&s, &y, &p, |q, h| q.noise_variance += h),
        "dL/dnoise",
    );
    // A shared length scale gets the sum over inputs.
    let shared = params(2, 3, vec![0.7]);
    let gs = log_marginal_likelihood(&s, &y, &shared).unwrap();
    close(
        gs.d_length[0],
        fd(&s, &y, &shared, |q, h| q.length_scales[0] += h),
        "dL/dl shared",
    );
}

#[test]
fn fit_objective_gradient_matches_finite_differences_in_log_coordinates() {
    let table = common::reference_table("input_henon_ir.csv");
    let (s, y) = states(&table, 2, 3, 50);
    let base = params(2, 3, vec![0.5, 2.0]);
    let settings = MlSettings {
        noise_floor: 1e-3,
        ..MlSettings::default()
    };
    let x = ml_coordinates(&base, &settings);
    assert_eq!(x.len(), 5);
    let back = ml_params(&x, &base, &settings);
    assert!((back.noise_variance - base.noise_variance).abs() < 1e-15);
    let mut g = vec![0.0; 5];
    let f = ml_objective(&s, &y, &base, &settings, &x, &mut g);
    assert!(f.is_finite());
    let mut scratch = vec![0.0; 5];
    for i in 0..5 {
        let h = 1e-6;
        let (mut up, mut down) = (x.clone(), x.clone());
        up[i] += h;
        down[i] -= h;
        let fd = (ml_objective(&s, &y, &base, &settings, &up, &mut scratch)
            - ml_objective(&s, &y, &base, &settings, &down, &mut scratch))
            / (2.0 * h);
        close(g[i], fd, &format!("coordinate {i}"));
    }
}

#[test]
fn marginal_likelihood_fit_improves_the_likelihood_and_keeps_the_noise_floor() {
    let table = common::reference_table("input_lorenz.csv");
    let (s, y) = states(&table, 1, 5, 120);
    let start = params(1, 5, vec![0.3]);
    let settings = MlSettings {
        steps: 120,
        noise_floor: 1e-3,
        ..MlSettings::default()
    };
    let r = fit_marginal_likelihood(&s, &y, &start, &settings).unwrap();
    let start_lml = log_marginal_likelihood(&s, &y, &start).unwrap().value;
    assert_eq!(r.start_objective, start_lml);
    let fitted_lml = log_marginal_likelihood(&s, &y, &r.params).unwrap().value;
    assert!((fitted_lml - r.objective).abs() < 1e-9 * fitted_lml.abs());
    assert!(fitted_lml > start_lml + 10.0, "{start_lml} -> {fitted_lml}");
    let p = &r.params;
    assert!(
        p.noise_variance >= 0.999 * 1e-3 * p.signal_variance,
        "{p:?}"
    );
}

#[test]
fn search_improves_the_online_error() {
    let table = common::reference_table("input_henon.csv");
    let build = |x: &[f64]| {
        let mut p = params(1, 5, vec![x[0].exp()]);
        p.capacity = 40;
        p.noise_variance = p.signal_variance * x[1].exp();
        ModelSpec::Stork(p)
    };
    let space = SearchSpace {
        start: vec![2.0f64.ln(), 0.1f64.ln()],
        step: vec![1.0, 1.5],
        lower: vec![-5.0, -15.0],
        upper: vec![3.0, 0.0],
    };
    let r = pattern_search(&space, 25, |x| online_mnae(&build(x), &table, 200, 50));
    assert!(r.evaluations <= 25);
    assert_eq!(r.objective, online_mnae(&build(&r.params), &table, 200, 50));
    assert!(
        r.objective < 0.5 * r.start_objective,
        "{} -> {}",
        r.start_objective,
        r.objective
    );
}
