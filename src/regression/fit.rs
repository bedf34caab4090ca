//! Hyper-parameter fitting, two ways (docs/algorithm.md §3):
//!
//! (a) ML-II: maximise the log marginal likelihood of a full GP with the model's kernel on the
//! first steps ([`log_marginal_likelihood`], gradients from eq. 15-16), by L-BFGS over the
//! log-parameters ([`fit_marginal_likelihood`]), with the noise variance kept at or above a
//! floor relative to the signal variance (on noise-free series the unconstrained optimum is
//! degenerate);
//!
//! (b) a compass search in log-parameter space scored by the online MNAE of the model run by
//! the protocol ([`pattern_search`], [`online_mnae`]).

use super::lbfgs::{minimize, LbfgsOptions};
use super::models::{run_online, ModelSpec};
use super::BenchError;
use crate::gp::{RecursiveArdKernel, StorkParams};
use crate::metrics::mnae;
use crate::protocol::targets;
use crate::table::Table;
use nalgebra::DMatrix;

/// The log marginal likelihood and its gradient with respect to the natural parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Lml {
    /// `log p(Y | X) = -1/2 tr(Y^T K^-1 Y) - P/2 log|K| - n P/2 log(2 pi)`.
    pub value: f64,
    /// `d/dl_i`, one per entry of `length_scales` (a shared scale gets the sum over inputs).
    pub d_length: Vec<f64>,
    /// `d/drho` (paper convention).
    pub d_rho: f64,
    /// `d/dsf2`.
    pub d_signal: f64,
    /// `d/dsigma^2`.
    pub d_noise: f64,
}

/// The log marginal likelihood of a full GP with the kernel of `params` on inputs `states`
/// (window states or other feature vectors, one per step) and targets `y` (`n x P`, row-major),
/// with its gradient: `dL/dtheta = 1/2 tr((A A^T - P K^-1) dK/dtheta)`, `A = K^-1 Y`.
pub fn log_marginal_likelihood(
    states: &[Vec<f64>],
    y: &[f64],
    params: &StorkParams,
) -> Result<Lml, BenchError> {
    let cfg = params.validate()?;
    let kernel = RecursiveArdKernel::new(&cfg);
    let n = states.len();
    let p = cfg.output_dim();
    if y.len() != n * p {
        return Err(BenchError::Shape {
            what: "targets",
            expected: n * p,
            got: y.len(),
        });
    }
    if let Some(s) = states.iter().find(|s| s.len() != kernel.state_len()) {
        return Err(BenchError::Shape {
            what: "state",
            expected: kernel.state_len(),
            got: s.len(),
        });
    }
    let noise = cfg.noise_variance();
    let k = DMatrix::from_fn(n, n, |i, j| {
        kernel.eval(&states[i], &states[j]) + if i == j { noise } else { 0.0 }
    });
    let chol = k.cholesky().ok_or(BenchError::NotPositiveDefinite { n })?;
    let ym = DMatrix::from_row_slice(n, p, y);
    let a = chol.solve(&ym);
    let log_det: f64 = 2.0
        * chol
            .l_dirty()
            .diagonal()
            .iter()
            .map(|v| v.ln())
            .sum::<f64>();
    let value = -0.5 * ym.dot(&a)
        - 0.5 * p as f64 * log_det
        - 0.5 * (n * p) as f64 * (2.0 * std::f64::consts::PI).ln();
    let mut w = chol.inverse();
    w *= -(p as f64);
    w += &a * a.transpose();
    let dim = cfg.input_dim();
    let mut dl = vec![0.0; dim];
    let mut d_length_all = vec![0.0; dim];
    let (mut d_rho, mut d_signal) = (0.0, 0.0);
    for j in 0..n {
        for i in j..n {
            let c = if i == j { 0.5 } else { 1.0 } * w[(i, j)];
            let (_, dr, ds) = kernel.eval_with_gradients(&states[i], &states[j], &mut dl);
            for (acc, g) in d_length_all.iter_mut().zip(&dl) {
                *acc += c * g;
            }
            d_rho += c * dr;
            d_signal += c * ds;
        }
    }
    let d_length = if params.length_scales.len() == 1 {
        vec![d_length_all.iter().sum()]
    } else {
        d_length_all
    };
    Ok(Lml {
        value,
        d_length,
        d_rho,
        d_signal,
        d_noise: 0.5 * w.trace(),
    })
}

/// Settings of the ML-II fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlSettings {
    /// Number of leading steps whose states and targets form the full GP (the paper: 500).
    pub steps: usize,
    /// Noise floor relative to the signal variance: `sigma^2 >= floor * sf2`.
    pub noise_floor: f64,
    /// Whether rho is fitted (it has no effect when tau = 1).
    pub fit_rho: bool,
    /// Optimiser settings.
    pub lbfgs: LbfgsOptions,
}

impl Default for MlSettings {
    fn default() -> Self {
        Self {
            steps: 500,
            noise_floor: 1e-3,
            fit_rho: true,
            lbfgs: LbfgsOptions {
                max_iter: 60,
                grad_tol: 1e-4,
                f_tol: 1e-9,
                ..Default::default()
            },
        }
    }
}

/// The outcome of a fit: the parameters and the objective before and after.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult<P> {
    /// The fitted parameters.
    pub params: P,
    /// Objective at the start (log marginal likelihood, or online MNAE).
    pub start_objective: f64,
    /// Objective at the fitted parameters.
    pub objective: f64,
    /// Objective evaluations.
    pub evaluations: usize,
}

/// The coordinates of the ML-II fit:
/// `[ln l_1..ln l_m, (ln rho if fitted), ln sf2, ln(sigma^2 / sf2 - floor)]`
/// (a noise ratio at or below the floor maps to just above it).
pub fn ml_coordinates(p: &StorkParams, s: &MlSettings) -> Vec<f64> {
    let mut x: Vec<f64> = p.length_scales.iter().map(|l| l.ln()).collect();
    if s.fit_rho {
        x.push(p.rho.ln());
    }
    x.push(p.signal_variance.ln());
    let excess = (p.noise_variance / p.signal_variance - s.noise_floor).max(1e-3 * s.noise_floor);
    x.push(excess.ln());
    x
}

/// The parameters at ML-II coordinates `x` (see [`ml_coordinates`]); the fields that are not
/// fitted come from `base`. The noise is `sf2 (floor + e^x_last)`, never below the floor.
pub fn ml_params(x: &[f64], base: &StorkParams, s: &MlSettings) -> StorkParams {
    let m = base.length_scales.len();
    let mut p = base.clone();
    p.length_scales = x[..m].iter().map(|v| v.exp()).collect();
    let mut i = m;
    if s.fit_rho {
        p.rho = x[i].exp();
        i += 1;
    }
    p.signal_variance = x[i].exp();
    p.noise_variance = p.signal_variance * (s.noise_floor + x[i + 1].exp());
    p
}

/// ML-II: maximises [`log_marginal_likelihood`] on `states` / `y` from `start`, over the log
/// length scales, log rho (if `fit_rho`), log sf2 and the log excess of the noise ratio over
/// its floor. The objective values reported are log marginal likelihoods.
pub fn fit_marginal_likelihood(
    states: &[Vec<f64>],
    y: &[f64],
    start: &StorkParams,
    settings: &MlSettings,
) -> Result<FitResult<StorkParams>, BenchError> {
    let x0 = ml_coordinates(start, settings);
    let start_value = log_marginal_likelihood(states, y, &ml_params(&x0, start, settings))?.value;
    let objective = |x: &[f64], g: &mut [f64]| ml_objective(states, y, start, settings, x, g);
    let r = minimize(objective, &x0, &settings.lbfgs);
    Ok(FitResult {
        params: ml_params(&r.x, start, settings),
        start_objective: start_value,
        objective: -r.f,
        evaluations: r.evaluations,
    })
}

/// The objective ML-II minimises: the negative log marginal likelihood at coordinates `x`
/// (see [`ml_coordinates`]), its gradient in those coordinates written into `grad` (chain
/// rule on [`Lml`]); NaN where the kernel matrix is not positive definite.
pub fn ml_objective(
    states: &[Vec<f64>],
    y: &[f64],
    base: &StorkParams,
    settings: &MlSettings,
    x: &[f64],
    grad: &mut [f64],
) -> f64 {
    let p = ml_params(x, base, settings);
    let Ok(lml) = log_marginal_likelihood(states, y, &p) else {
        return f64::NAN;
    };
    for ((gi, d), l) in grad.iter_mut().zip(&lml.d_length).zip(&p.length_scales) {
        *gi = -d * l;
    }
    let mut i = p.length_scales.len();
    if settings.fit_rho {
        grad[i] = -lml.d_rho * p.rho;
        i += 1;
    }
    // sigma^2 = sf2 (floor + e^eta) scales with sf2.
    grad[i] = -(lml.d_signal * p.signal_variance + lml.d_noise * p.noise_variance);
    let excess = p.noise_variance / p.signal_variance - settings.noise_floor;
    grad[i + 1] = -lml.d_noise * p.signal_variance * excess;
    -lml.value
}

/// A box in log-parameter space for [`pattern_search`], with a start and initial step.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpace {
    /// Start point.
    pub start: Vec<f64>,
    /// Initial step per coordinate.
    pub step: Vec<f64>,
    /// Lower bounds.
    pub lower: Vec<f64>,
    /// Upper bounds.
    pub upper: Vec<f64>,
}

/// Compass search: try `x +- step_i` per coordinate, keep any improvement (and keep going in
/// that direction while it improves); after a sweep without improvement halve every step.
/// Stops when each step is below 1/8 of its initial value or after `max_evals` evaluations.
/// A non-finite objective counts as +infinity. Returns the best point and its value.
pub fn pattern_search(
    space: &SearchSpace,
    max_evals: usize,
    mut objective: impl FnMut(&[f64]) -> f64,
) -> FitResult<Vec<f64>> {
    let mut eval = |x: &[f64]| {
        let v = objective(x);
        if v.is_finite() {
            v
        } else {
            f64::INFINITY
        }
    };
    let clamp = |x: &mut Vec<f64>| {
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(space.lower[i], space.upper[i]);
        }
    };
    let mut x = space.start.clone();
    clamp(&mut x);
    let mut best = eval(&x);
    let start_objective = best;
    let mut evals = 1;
    let mut step = space.step.clone();
    'outer: while evals < max_evals {
        let mut improved = false;
        for i in 0..x.len() {
            for dir in [1.0, -1.0] {
                let mut moved = false;
                loop {
                    let mut trial = x.clone();
                    trial[i] += dir * step[i];
                    clamp(&mut trial);
                    if trial[i] == x[i] || evals >= max_evals {
                        break;
                    }
                    let v = eval(&trial);
                    evals += 1;
                    if v < best {
                        (best, x, moved) = (v, trial, true);
                    } else {
                        break;
                    }
                }
                if moved {
                    improved = true;
                    break;
                }
            }
            if evals >= max_evals {
                break 'outer;
            }
        }
        if !improved {
            step.iter_mut().for_each(|s| *s *= 0.5);
            if step.iter().zip(&space.step).all(|(s, s0)| *s < s0 / 8.0) {
                break;
            }
        }
    }
    FitResult {
        params: x,
        start_objective,
        objective: best,
        evaluations: evals,
    }
}

/// Online MNAE of `spec` run by the protocol for `steps` steps, over steps `from..steps`;
/// +infinity if the model cannot be built or run.
pub fn online_mnae(spec: &ModelSpec, table: &Table, steps: usize, from: usize) -> f64 {
    let p = spec.output_dim();
    match run_online(spec, table, steps, |_| ()) {
        Ok(pred) => {
            let y = targets(table, p, steps);
            let v = mnae(&pred[from * p..], &y[from * p..], p);
            if v.is_finite() {
                v
            } else {
                f64::INFINITY
            }
        }
        Err(_) => f64::INFINITY,
    }
}
