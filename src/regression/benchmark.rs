//! The regression benchmark of Table I: six problems, five models, each fitted on the first
//! 500 steps, refitted at intervals on what it has seen, run by the one-step-ahead protocol and
//! scored by MNAE and RMSE (docs/algorithm.md §3-§4).

use super::esn::{ReservoirParams, RlsParams};
use super::fit::{fit_marginal_likelihood, online_mnae, pattern_search, MlSettings, SearchSpace};
use super::models::{run_online, ModelKind, ModelSpec};
pub use super::problem::Problem;
use super::series::sample_sd;
use super::BenchError;
use crate::gp::StorkParams;
use crate::metrics::{mnae, rmse};
use crate::protocol::targets;
use crate::table::Table;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How a model's hyper-parameters were chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitMethod {
    /// (b) compass search scored by online MNAE on steps 100-499.
    Search,
    /// (a) full-GP log marginal likelihood on the first 500 steps (L-BFGS), noise floor.
    MarginalLikelihood,
    /// (a) then (b): the search started from the ML-II optimum.
    MarginalLikelihoodThenSearch,
}

impl FitMethod {
    /// A short name for tables.
    pub fn label(self) -> &'static str {
        match self {
            Self::Search => "search",
            Self::MarginalLikelihood => "ML-II",
            Self::MarginalLikelihoodThenSearch => "ML+srch",
        }
    }

    /// The name used in JSON output.
    pub fn key(self) -> &'static str {
        match self {
            Self::Search => "search",
            Self::MarginalLikelihood => "marginal_likelihood",
            Self::MarginalLikelihoodThenSearch => "marginal_likelihood_then_search",
        }
    }
}

/// Settings of a benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSettings {
    /// Protocol steps of the scored run.
    pub steps: usize,
    /// Fitting method for the GP models (RLS-ESN always uses the search).
    pub fit: FitMethod,
    /// Steps used for fitting (the paper: 500).
    pub fit_steps: usize,
    /// First step scored by the search (100: the first steps are a transient).
    pub score_from: usize,
    /// Evaluation budget of each search.
    pub search_evals: usize,
    /// ML-II settings.
    pub ml: MlSettings,
    /// Basis-vector capacity of STORK-GP.
    pub stork_capacity: usize,
    /// Basis-vector capacity of the baseline SOGPs.
    pub sogp_capacity: usize,
    /// Steps between refits (0: never refit); see [`Refits`].
    pub refit_every: usize,
    /// Evaluation budget of each refit's search.
    pub refit_evals: usize,
}

/// The refit schedule: at each step `t = k * every` past the first fit (`t > fit_steps`,
/// `t < steps`), the model's search coordinates are refined by a compass search started at the
/// current point with steps of [`REFIT_STEP`] times the first search's, scored by the online
/// MNAE over steps `t/2..t` of a run on steps `0..t` (only what the model has seen); the model
/// then continues as rebuilt from those steps with the new parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refits {
    /// Steps between refits.
    pub every: usize,
    /// Evaluation budget of each refit.
    pub evals: usize,
}

/// A refit's initial steps, as a fraction of the first search's (a refit moves near where the
/// model already is).
pub const REFIT_STEP: f64 = 0.3;

impl Refits {
    /// The refit steps of a run of `steps` steps whose first fit used `fit_steps` steps.
    pub fn at(self, fit_steps: usize, steps: usize) -> Vec<usize> {
        if self.every == 0 {
            return Vec::new();
        }
        (1..)
            .map(|k| k * self.every)
            .skip_while(|&t| t <= fit_steps)
            .take_while(|&t| t < steps)
            .collect()
    }
}

impl Default for BenchSettings {
    fn default() -> Self {
        Self {
            steps: 4000,
            fit: FitMethod::MarginalLikelihoodThenSearch,
            fit_steps: 500,
            score_from: 100,
            search_evals: 40,
            ml: MlSettings {
                noise_floor: 1e-4,
                ..MlSettings::default()
            },
            stork_capacity: 600,
            sogp_capacity: 200,
            refit_every: 1000,
            refit_evals: 30,
        }
    }
}

impl BenchSettings {
    /// The refit schedule.
    pub fn refits(&self) -> Refits {
        Refits {
            every: self.refit_every,
            evals: self.refit_evals,
        }
    }
}

/// Progress of a run, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// A fit of (problem, model) started.
    Fitting(Problem, ModelKind),
    /// One evaluation of the search's objective (a 500-step run) is done.
    SearchEvaluation(Problem, ModelKind),
    /// One evaluation of a refit's objective (a run on the steps seen) is done.
    RefitEvaluation(Problem, ModelKind),
    /// One protocol step of the scored run of (problem, model) is done.
    Step(Problem, ModelKind),
}

/// The result of one model on one problem.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRun {
    /// The problem.
    pub problem: Problem,
    /// The model.
    pub model: ModelKind,
    /// How its hyper-parameters were chosen.
    pub fit: FitMethod,
    /// The model of the first fit, used from step 0.
    pub spec: ModelSpec,
    /// The refits: from each step on, the model it chose.
    pub refits: Vec<(usize, ModelSpec)>,
    /// Predictions of the scored run, `steps x P`.
    pub predictions: Vec<f64>,
    /// Targets of the scored run, `steps x P`.
    pub targets: Vec<f64>,
    /// MNAE over the whole run.
    pub mnae_all: f64,
    /// RMSE over the whole run.
    pub rmse_all: f64,
    /// MNAE over the last half.
    pub mnae_last_half: f64,
    /// RMSE over the last half.
    pub rmse_last_half: f64,
    /// Wall time per step of a run with the last parameters (fitting and refits excluded).
    pub seconds_per_step: f64,
    /// Wall time of the refits' searches.
    pub refit_seconds: f64,
}

impl ModelRun {
    /// The parameters in use at the end of the run.
    pub fn last_spec(&self) -> &ModelSpec {
        self.refits.last().map_or(&self.spec, |(_, s)| s)
    }
}

/// The problem's statistics that the start points are scaled by.
struct Scales {
    /// Standard deviation of each input column over the fit steps.
    sd: Vec<f64>,
    /// Variance of the target over the fit steps.
    var_y: f64,
}

fn scales(table: &Table, d: usize, steps: usize) -> Scales {
    let col = |c: usize| (0..steps).map(|t| table.row(t)[c]).collect::<Vec<f64>>();
    let sd = (0..d).map(|c| sample_sd(&col(c))).collect();
    let y: Vec<f64> = (1..=steps).map(|t| table.row(t)[0]).collect();
    Scales {
        sd,
        var_y: sample_sd(&y).powi(2),
    }
}

/// GP base parameters: rho 1.5, signal variance `var_y`, noise 1e-3 of it, eps 1e-4 (the
/// search coordinates then set the length scales, rho and the noise).
fn gp_start(input_dim: usize, tau: usize, length: Vec<f64>, cap: usize, var_y: f64) -> StorkParams {
    StorkParams {
        input_dim,
        output_dim: 1,
        tau,
        capacity: cap,
        length_scales: length,
        rho: 1.5,
        signal_variance: var_y,
        noise_variance: 1e-3 * var_y,
        novelty_eps: 1e-4,
    }
}

/// Builds a model from a point of its search space.
type Builder = Box<dyn Fn(&[f64]) -> ModelSpec>;

/// The search coordinates of one model: a start, steps and bounds in log space, and the map
/// from a point to the model.
struct Tunable {
    space: SearchSpace,
    build: Builder,
}

/// Log-space search coordinates: (start, step, lower, upper) per coordinate.
fn space(coords: &[(f64, f64, f64, f64)]) -> SearchSpace {
    SearchSpace {
        start: coords.iter().map(|c| c.0).collect(),
        step: coords.iter().map(|c| c.1).collect(),
        lower: coords.iter().map(|c| c.2).collect(),
        upper: coords.iter().map(|c| c.3).collect(),
    }
}

/// Coordinates of a length scale started at `0.7 sd`, allowed from `1e-3 sd` to `1e5 sd`
/// (far enough to switch an input off).
fn length_coord(sd: f64) -> (f64, f64, f64, f64) {
    let sd = if sd > 0.0 { sd } else { 1.0 };
    ((0.7 * sd).ln(), 1.0, (1e-3 * sd).ln(), (1e5 * sd).ln())
}

/// Coordinates of the noise ratio sigma^2 / sf2, from the noise floor to 1, started at 10
/// times the floor.
fn noise_coord(floor: f64) -> (f64, f64, f64, f64) {
    ((10.0 * floor).min(1.0).ln(), 1.5, floor.ln(), 0.0)
}

/// Sets the GP's noise from a log noise ratio.
fn with_noise(mut p: StorkParams, log_ratio: f64) -> StorkParams {
    p.noise_variance = p.signal_variance * log_ratio.exp();
    p
}

/// The search space of a model; the GP's signal variance is `signal` if given, else the
/// target variance.
fn tunable(
    problem: Problem,
    model: ModelKind,
    table: &Table,
    s: &BenchSettings,
    signal: Option<f64>,
) -> Tunable {
    let d = problem.input_dim();
    let tau = problem.tau();
    let sc = scales(table, d, s.fit_steps);
    let var_y = signal.unwrap_or(sc.var_y);
    let lengths: Vec<_> = sc.sd.iter().map(|&v| length_coord(v)).collect();
    let mean_sd = sc.sd.iter().sum::<f64>() / d as f64;
    match model {
        ModelKind::StorkGp | ModelKind::Sogp => {
            let (t, cap) = if model == ModelKind::StorkGp {
                (tau, s.stork_capacity)
            } else {
                (1, s.sogp_capacity)
            };
            // STORK-GP has one length scale per input (ARD); the SOGP baseline one shared
            // scale (the plain SE kernel), as in the paper.
            let n_l = if model == ModelKind::StorkGp { d } else { 1 };
            let mut coords = if n_l == d {
                lengths.clone()
            } else {
                vec![length_coord(mean_sd)]
            };
            if t > 1 {
                coords.push((1.5f64.ln(), 0.5, 0.3f64.ln(), 10f64.ln()));
            }
            coords.push(noise_coord(s.ml.noise_floor));
            let base = gp_start(d, t, vec![1.0; n_l], cap, var_y);
            Tunable {
                space: space(&coords),
                build: Box::new(move |x| {
                    let mut p = base.clone();
                    p.length_scales = x[..n_l].iter().map(|v| v.exp()).collect();
                    if t > 1 {
                        p.rho = x[n_l].exp();
                    }
                    ModelSpec::Stork(with_noise(p, x[x.len() - 1]))
                }),
            }
        }
        ModelKind::SogpWindow => {
            let base = gp_start(d * tau, 1, vec![1.0], s.sogp_capacity, var_y);
            let (l0, st, lo, hi) = length_coord(mean_sd);
            // The stacked vector has tau * D entries: start the shared scale sqrt(tau) wider.
            let l0 = l0 + 0.5 * (tau as f64).ln();
            Tunable {
                space: space(&[(l0, st, lo, hi), noise_coord(s.ml.noise_floor)]),
                build: Box::new(move |x| {
                    let mut gp = base.clone();
                    gp.length_scales = vec![x[0].exp()];
                    ModelSpec::StackedSe {
                        tau,
                        input_dim: d,
                        gp: with_noise(gp, x[1]),
                    }
                }),
            }
        }
        ModelKind::RlsEsn => {
            let in0 = (0.5 / mean_sd.max(1e-12)).ln();
            Tunable {
                space: space(&[
                    (in0, 1.0, in0 - 7.0, in0 + 4.0),
                    (1e-5f64.ln(), 2.0, 1e-8f64.ln(), 1e-3f64.ln()),
                    (1e-2f64.ln(), 2.0, 1e-8f64.ln(), 1e2f64.ln()),
                ]),
                build: Box::new(move |x| ModelSpec::RlsEsn {
                    reservoir: ReservoirParams::paper(x[0].exp()),
                    rls: RlsParams {
                        forgetting: 1.0 - x[1].exp(),
                        delta: x[2].exp(),
                    },
                    input_dim: d,
                    output_dim: 1,
                }),
            }
        }
        ModelKind::Oesgp => {
            let in0 = (0.5 / mean_sd.max(1e-12)).ln();
            let neurons = ReservoirParams::paper(1.0).neurons;
            let base = gp_start(neurons, 1, vec![1.0], s.sogp_capacity, var_y);
            Tunable {
                space: space(&[
                    (in0, 1.0, in0 - 7.0, in0 + 4.0),
                    (3f64.ln(), 1.0, 1e-3f64.ln(), 1e3f64.ln()),
                    noise_coord(s.ml.noise_floor),
                ]),
                build: Box::new(move |x| {
                    let mut gp = base.clone();
                    gp.length_scales = vec![x[1].exp()];
                    ModelSpec::Oesgp {
                        reservoir: ReservoirParams::paper(x[0].exp()),
                        input_dim: d,
                        gp: with_noise(gp, x[2]),
                    }
                }),
            }
        }
    }
}

/// Fits one model on the first `fit_steps` steps of `table`; returns the spec and the method
/// used (RLS-ESN has no likelihood, so it is always searched).
pub fn fit_model(
    problem: Problem,
    model: ModelKind,
    table: &Table,
    s: &BenchSettings,
    progress: &mut dyn FnMut(Progress),
) -> Result<(ModelSpec, FitMethod), BenchError> {
    let (tun, point, method) = fit_point(problem, model, table, s, progress)?;
    Ok(((tun.build)(&point.start), method))
}

/// The first fit in search coordinates: the model's search space (its map from a point to a
/// model) and that space with `start` at the fitted point.
fn fit_point(
    problem: Problem,
    model: ModelKind,
    table: &Table,
    s: &BenchSettings,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Tunable, SearchSpace, FitMethod), BenchError> {
    let mut tun = tunable(problem, model, table, s, None);
    let start = (tun.build)(&tun.space.start);
    let gp = match (s.fit, start.gp_params()) {
        (FitMethod::Search, _) | (_, None) => None,
        (_, Some(gp)) => Some(gp.clone()),
    };
    let mut space = tun.space.clone();
    let method = if gp.is_some() {
        FitMethod::MarginalLikelihoodThenSearch
    } else {
        FitMethod::Search
    };
    if let Some(gp) = gp {
        let states = start
            .gp_inputs(table, s.ml.steps)?
            .expect("GP-based model has GP inputs");
        let y = targets(table, 1, s.ml.steps);
        let ml = MlSettings {
            fit_rho: gp.tau > 1,
            ..s.ml
        };
        let fitted = fit_marginal_likelihood(&states, &y, &gp, &ml)?.params;
        // The search keeps the fitted signal variance and refines the rest.
        tun = tunable(problem, model, table, s, Some(fitted.signal_variance));
        let tail = gp_coordinates(&fitted);
        let head = space.start.len() - tail.len();
        space.start.truncate(head);
        space.start.extend(tail);
        if s.fit == FitMethod::MarginalLikelihood {
            return Ok((tun, space, FitMethod::MarginalLikelihood));
        }
    }
    let r = pattern_search(&space, s.search_evals, |x| {
        let v = online_mnae(&(tun.build)(x), table, s.fit_steps, s.score_from);
        progress(Progress::SearchEvaluation(problem, model));
        v
    });
    space.start = r.params;
    Ok((tun, space, method))
}

/// The GP coordinates that close every GP search space: `ln l_i`, (`ln rho` when tau > 1),
/// `ln(sigma^2 / sf2)`.
fn gp_coordinates(p: &StorkParams) -> Vec<f64> {
    let mut x: Vec<f64> = p.length_scales.iter().map(|l| l.ln()).collect();
    if p.tau > 1 {
        x.push(p.rho.ln());
    }
    x.push((p.noise_variance / p.signal_variance).ln());
    x
}

/// One refit at step `at` (see [`Refits`]): the compass search from `point.start`, scored on
/// the steps seen; returns the new point.
fn refit_point(
    tun: &Tunable,
    point: &SearchSpace,
    at: usize,
    evals: usize,
    table: &Table,
    on_eval: &mut dyn FnMut(),
) -> Vec<f64> {
    let mut space = point.clone();
    space.step.iter_mut().for_each(|v| *v *= REFIT_STEP);
    pattern_search(&space, evals, |x| {
        let v = online_mnae(&(tun.build)(x), table, at, at / 2);
        on_eval();
        v
    })
    .params
}

/// Fits, refits and runs every model on one problem. The scored predictions of steps
/// `t_k..t_(k+1)` are those of a run with the parameters chosen at refit `t_k` (the first fit
/// for `t_0 = 0`): a model rebuilt from the steps it has seen.
pub fn run_problem(
    problem: Problem,
    table: &Table,
    s: &BenchSettings,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<ModelRun>, BenchError> {
    ModelKind::ALL
        .iter()
        .map(|&model| {
            progress(Progress::Fitting(problem, model));
            let (tun, mut point, fit) = fit_point(problem, model, table, s, progress)?;
            let spec = (tun.build)(&point.start);
            let refit_start = Instant::now();
            let mut refits = Vec::new();
            for at in s.refits().at(s.fit_steps, s.steps) {
                let mut on_eval = || progress(Progress::RefitEvaluation(problem, model));
                point.start = refit_point(&tun, &point, at, s.refit_evals, table, &mut on_eval);
                refits.push((at, (tun.build)(&point.start)));
            }
            let refit_seconds = refit_start.elapsed().as_secs_f64();
            let mut predictions = vec![0.0; s.steps];
            let mut segments = vec![(0, &spec)];
            segments.extend(refits.iter().map(|(t, sp)| (*t, sp)));
            let mut seconds_per_step = 0.0;
            for (k, &(from, sp)) in segments.iter().enumerate() {
                let last = k + 1 == segments.len();
                let to = segments.get(k + 1).map_or(s.steps, |n| n.0);
                let start = Instant::now();
                let p = run_online(sp, table, to, |_| {
                    if last {
                        progress(Progress::Step(problem, model))
                    }
                })?;
                if last {
                    seconds_per_step = start.elapsed().as_secs_f64() / to as f64;
                }
                predictions[from..to].copy_from_slice(&p[from..to]);
            }
            let y = targets(table, 1, s.steps);
            let h = s.steps / 2;
            Ok(ModelRun {
                problem,
                model,
                fit,
                mnae_all: mnae(&predictions, &y, 1),
                rmse_all: rmse(&predictions, &y, 1),
                mnae_last_half: mnae(&predictions[h..], &y[h..], 1),
                rmse_last_half: rmse(&predictions[h..], &y[h..], 1),
                spec,
                refits,
                predictions,
                targets: y,
                seconds_per_step,
                refit_seconds,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests;
