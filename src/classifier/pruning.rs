//! Evaluating only the experts that can still matter (docs/algorithm.md §6.6).
//!
//! A class far behind the best class evaluated is *skipped*: it goes *idle* (its expert does
//! nothing, and each later step adds its peak, [`StepLimits::peak`], to the class's cumulative
//! log-likelihood) and, once that bound comes near, it is *tightened* (its expert predicts the
//! means it skipped, and each step counts at its [`step_bound`], the largest log-likelihood the
//! observation could have under that mean at any variance the model can return); a class still
//! far behind goes idle again, one nearer stays *screened* (its expert predicts its mean at each
//! step: the kernel vector and `alpha`, none of `C`, most of what a prediction reads). The
//! filter so carries an upper bound of each skipped class's log posterior. While those bounds
//! stay [`PRUNE_MARGIN`] nats (plus the log of the number of hypotheses) below the best class
//! evaluated (the class a decision names), the skipped classes together hold less than `e^-14`
//! of its probability; when a screened class's bound comes closer, the class is *caught up*:
//! its expert goes back to its window where it was skipped and takes up from there, the same
//! arithmetic in the same order as if it had never been skipped, and its exact cumulative
//! log-likelihood replaces the bound. A class is skipped, or goes idle again, only
//! [`PRUNE_HYSTERESIS`] nats further behind than where it is caught up. Where a decision's
//! comparison with the confidence threshold is not settled by the bounds, every skipped class
//! is caught up first (`StorkTc::settle_thresholds`).
//!
//! The best class is always evaluated, and so are the new-object hypothesis and the novelty
//! score. A grasp's record scores a class skipped at its end with its bounds and no squared
//! errors; [`StorkTc::complete_record`] makes them exact before a label is learned (the skipped
//! experts take up where they were skipped, or replay the grasp,
//! [`replay`](super::completion::replay)), and learning aside a label whose own score is a bound
//! replays its expert for it ([`StorkTc::exact_score`]).

use super::filter::OutputDensity;
use super::pool;
use super::tempering::{checkpoint_slot, checkpoints_reached, CHECKPOINTS};
use super::{ClassScore, Expert, StorkTc};

/// How far (in nats of tempered log posterior) below the best class evaluated a skipped
/// class's bound must stay, beyond the log of the number of hypotheses: the skipped classes
/// together then hold less than `e^-14` (about 8e-7) of its probability, so the published
/// posterior is within 1e-6 of every expert's at every step.
pub const PRUNE_MARGIN: f64 = 14.0;

/// How much further behind than the catch-up point a class must fall to be skipped, so that a
/// class near the margin is not skipped and caught up at every step.
pub const PRUNE_HYSTERESIS: f64 = 5.0;

/// Whether a class `behind` the best class evaluated (in nats of tempered log posterior, NaN
/// where unknown) is within `margin` of it.
fn within(behind: f64, margin: f64) -> bool {
    behind <= margin || behind.is_nan()
}

/// What bounds one step's log-likelihood under an expert, given its mean: the least variance
/// its model returns, and the prior it falls back to where a variance is not finite.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepLimits {
    /// The least predictive variance of the expert's model.
    pub floor: f64,
    /// The variance of a prediction that falls back to the prior (mean 0).
    pub prior: f64,
    /// The largest log-likelihood any observation has under the prior.
    pub prior_peak: f64,
    /// The largest log-likelihood any observation has under any prediction of the model: a
    /// zero error at the least variance.
    pub peak: f64,
}

impl StepLimits {
    /// The limits of `expert`'s steps, with per-output `extra` variance.
    pub fn of(density: &OutputDensity, expert: &Expert, extra: &[f64]) -> Self {
        let model = expert.model();
        let (floor, prior) = (model.min_predictive_variance(), model.prior_variance());
        Self {
            floor,
            prior,
            // An observation equal to the mean: a zero error on every output.
            prior_peak: density.log_likelihood_bound(extra, extra, prior, extra),
            peak: density.log_likelihood_bound(extra, extra, floor, extra),
        }
    }
}

/// The largest log-likelihood observation `o` can have under an expert whose prediction has
/// mean `mean` (as [`StorkGp::predict_mean`](crate::gp::StorkGp::predict_mean) gives it), with
/// per-output `extra` variance: the density's bound over every variance from the model's
/// floor up ([`OutputDensity::log_likelihood_bound`]), or, if higher, over the prior's (the
/// prediction the model falls back to when its variance is not finite).
pub fn step_bound(
    density: &OutputDensity,
    limits: &StepLimits,
    o: &[f64],
    mean: &[f64],
    extra: &[f64],
) -> f64 {
    let bound = density.log_likelihood_bound(o, mean, limits.floor, extra);
    if bound >= limits.prior_peak {
        return bound;
    }
    bound.max(density.log_likelihood_bound_at_zero_mean(o, limits.prior, extra))
}

/// Which experts predict during the grasp in progress, and the step bounds of those that do not.
#[derive(Clone, Debug, Default)]
pub(super) struct Pruning {
    /// Per class: whether its expert predicts (its scores are exact).
    pub active: Vec<bool>,
    /// Per class: what bounds its steps.
    pub limits: Vec<StepLimits>,
    /// Per observation of the grasp from the second: whether the filter applied its step.
    pub applied: Vec<bool>,
    /// Per class skipped: whether its expert predicts its mean at each observation (else it
    /// is idle, and each step counts at its peak).
    pub screened: Vec<bool>,
    /// Per class idle: the observation it went idle at (its expert holds those before in its
    /// window), and its cumulative log-likelihood (a bound) then.
    pub idle_at: Vec<(usize, f64)>,
    /// Per class skipped: the observation it was skipped at (its expert had those before in
    /// its window).
    pub skipped_at: Vec<usize>,
    /// Per class skipped: its exact cumulative log-likelihood when it was skipped.
    pub frozen: Vec<f64>,
    /// Per class skipped: the filter's updates when it was skipped.
    pub frozen_updates: Vec<u32>,
    /// Per class: whether it is tightened at this observation.
    pub tightened: Vec<bool>,
    /// Per class tightened: its cumulative bound.
    pub bounds: Vec<f64>,
    /// The grasp's observations and the one being taken, for tightening.
    pub grasp: Vec<f64>,
    /// Whether classes may be skipped in this grasp.
    pub enabled: bool,
    /// The last grasp ended and nothing changed since (no grasp started, no expert or setting
    /// changed): its skipped classes can still be caught up where they stopped.
    pub resumable: bool,
    /// Expert predictions made, and replayed, since the classifier was made.
    pub counts: PruneCounts,
}

/// How much work the experts did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PruneCounts {
    /// Expert predictions made at observations.
    pub predictions: u64,
    /// Predictions of the mean only, made by skipped experts at observations.
    pub screened: u64,
    /// Expert predictions made to catch skipped classes up.
    pub replayed: u64,
    /// Classes caught up.
    pub caught_up: u64,
    /// Classes skipped.
    pub skipped: u64,
    /// Expert predictions made to complete labelled grasps' records.
    pub completing: u64,
}

impl StorkTc {
    /// How much work the experts did since the classifier was made.
    pub fn prune_counts(&self) -> PruneCounts {
        self.pruning.counts
    }

    /// The classes whose experts predict in full at the next observation (all of them unless
    /// `decision.prune`; a skipped one is idle or predicts its mean alone), in the order of
    /// [`classes`](Self::classes).
    pub fn evaluated(&self) -> &[bool] {
        &self.pruning.active
    }

    /// How many classes are within [`PRUNE_MARGIN`] nats (plus the log of the number of
    /// hypotheses) of the best class evaluated: those that predict in full at the next
    /// observation whichever others are skipped.
    pub fn classes_within_margin(&self) -> usize {
        let (margin, best) = (self.prune_margin(), self.best_evaluated());
        let lp = &self.filter.log_posterior()[..self.registry.len()];
        lp.iter().filter(|&&l| within(best - l, margin)).count()
    }

    /// [`PRUNE_MARGIN`] plus the log of the number of hypotheses.
    fn prune_margin(&self) -> f64 {
        PRUNE_MARGIN + (self.filter.log_posterior().len() as f64).ln()
    }

    /// The log posterior of the best class evaluated: the decision names the best class
    /// whatever the new-object hypothesis's posterior, so classes are measured against it.
    fn best_evaluated(&self) -> f64 {
        let lp = self.filter.log_posterior();
        let evaluated =
            (0..self.registry.len()).filter(|&c| self.pruning.active.get(c) != Some(&false));
        evaluated.map(|c| lp[c]).fold(f64::NEG_INFINITY, f64::max)
    }

    /// Sets up the grasp's pruning: every class evaluated, step limits from the experts' extra
    /// variances.
    pub(super) fn start_pruning(&mut self) {
        let n = self.registry.len();
        let p = &mut self.pruning;
        p.enabled = self.params.params().prune;
        p.resumable = false;
        p.active.clear();
        p.active.resize(n, true);
        p.screened.clear();
        p.screened.resize(n, false);
        p.idle_at.resize(n, (0, 0.0));
        p.skipped_at.resize(n, 0);
        p.frozen.resize(n, 0.0);
        p.frozen_updates.resize(n, 0);
        p.tightened.resize(n, false);
        p.bounds.resize(n, 0.0);
        p.applied.clear();
        // Flags are kept only while every observation is (for replays): no growth mid-grasp.
        let steps = self.params.params().max_grasp_steps;
        p.applied.reserve(steps);
        p.grasp.reserve((steps + 1) * self.dim);
        p.limits.clear();
        let density = &self.density;
        let experts = self.registry.experts().iter().zip(&self.extra_variance);
        p.limits
            .extend(experts.map(|(e, extra)| StepLimits::of(density, e, extra)));
    }

    /// After the filter's update with observation `o` (`applied`: whether it applied the step):
    /// tightens every idle class whose bound came within the margin of the best class
    /// evaluated, catches up every class whose bound is still within it, and sends every class
    /// that fell far enough behind it idle. Once the grasp's observations are no longer all
    /// kept, every class is caught up and none is skipped again.
    pub(super) fn settle_pruning(&mut self, o: &[f64], applied: bool) {
        if !self.pruning.enabled {
            return;
        }
        self.pruning.applied.push(applied);
        let kept_all = self.observations.len() < self.params.params().max_grasp_steps * self.dim;
        let n = self.registry.len();
        let margin = self.prune_margin();
        let mut best = self.best_evaluated();
        let near = |behind: f64| within(behind, margin);
        let p = &mut self.pruning;
        let lp = self.filter.log_posterior();
        let idle = |c: usize| !p.active[c] && !p.screened[c];
        let tightened = (0..n).map(|c| kept_all && idle(c) && near(best - lp[c]));
        p.tightened.clear();
        p.tightened.extend(tightened);
        let corrected = p.tightened.contains(&true);
        if corrected {
            self.tighten(o);
        }
        for c in 0..n {
            if self.pruning.active[c] {
                continue;
            }
            if !kept_all || near(best - self.filter.log_posterior()[c]) {
                self.catch_up(c, Some(o));
                best = self.best_evaluated();
            }
        }
        if corrected {
            self.filter.normalise();
        }
        if !kept_all {
            self.pruning.enabled = false;
            return;
        }
        let at = self.observations.len() / self.dim;
        for c in 0..n {
            let behind = best - self.filter.log_posterior()[c];
            if behind <= margin + PRUNE_HYSTERESIS {
                continue;
            }
            let cumulative = self.filter.cumulative_log_likelihoods()[c];
            let p = &mut self.pruning;
            let newly = p.active[c];
            if newly {
                p.active[c] = false;
                p.skipped_at[c] = at;
                p.frozen[c] = cumulative;
                p.frozen_updates[c] = self.filter.updates();
                p.counts.skipped += 1;
            }
            if newly || p.screened[c] {
                p.screened[c] = false;
                p.idle_at[c] = (at, cumulative);
            }
        }
    }

    /// Replaces the peaks that each class marked in `tightened` counted since it went idle with
    /// the tighter bounds of its expert's means ([`step_bound`]), predicted now for each kept
    /// observation from there (the last: `pending`, the observation being taken, scored and not
    /// pushed), on the pool's workers where the work pays; each predicts its mean at each
    /// observation from then on. Leaves the filter to be normalised.
    fn tighten(&mut self, pending: &[f64]) {
        let p = &mut self.pruning;
        p.grasp.clear();
        p.grasp.extend_from_slice(&self.observations);
        p.grasp.extend_from_slice(pending);
        let part = pool::TightenPart {
            selected: &p.tightened,
            idle_at: &p.idle_at,
            limits: &p.limits,
            extra: &self.extra_variance,
        };
        let grasp = pool::TightenGrasp {
            observations: &p.grasp,
            applied: &p.applied,
            density: &self.density,
        };
        let experts = self.registry.experts_vec_mut();
        let out = (&mut self.means[..], &mut p.bounds[..]);
        pool::tighten_all(
            &mut self.pool,
            experts,
            part,
            grasp,
            out,
            self.parallel_min_work,
        );
        let stored = self.observations.len() / self.dim;
        let temperature = 1.0 / self.inverse_temperature;
        for c in (0..p.tightened.len()).filter(|&c| p.tightened[c]) {
            p.counts.screened += (stored - p.idle_at[c].0) as u64;
            p.screened[c] = true;
            self.filter
                .correct_unnormalised(c, p.bounds[c], temperature);
        }
    }

    /// Brings class `c`'s expert up to the grasp so far and puts its exact scores in place of
    /// its bounds; it predicts in full again from then on. Its window goes back to what it held
    /// when the class was skipped (the observations before the one it was skipped at), and it
    /// takes up from there: each kept observation pushed and the next one scored (the last:
    /// `pending`, the observation being taken, if any, scored and not pushed), added to the
    /// exact cumulative log-likelihood it had when skipped. The same operations in the same
    /// order as if it had never been skipped, so the same values, bit for bit.
    pub(super) fn catch_up(&mut self, c: usize, pending: Option<&[f64]>) {
        let dim = self.dim;
        let p = &mut self.pruning;
        let (from, mut cumulative) = (p.skipped_at[c], p.frozen[c]);
        let mut updates = p.frozen_updates[c];
        let stored = self.observations.len() / dim;
        // The index of the last observation to score.
        let last = match pending {
            Some(_) => stored,
            None => stored.saturating_sub(1),
        };
        let extra = &self.extra_variance[c];
        let (mean, sq) = (&mut self.means[c], &mut self.squared_errors[c]);
        let model = self.registry.experts_vec_mut()[c].model_mut();
        model.reset_window();
        let window = from.saturating_sub(model.config().tau())..from;
        for o in self.observations[window.start * dim..window.end * dim].chunks_exact(dim) {
            model.push(o);
        }
        let mut variance = self.variances[c];
        if last == from {
            // Nothing to score: the prediction it had when skipped, made again (its mean since
            // replaced by the means it predicted while skipped).
            variance = model.predict(mean);
        }
        for j in from + 1..=last {
            model.push(&self.observations[(j - 1) * dim..j * dim]);
            variance = model.predict(mean);
            let o = match (j == stored, pending) {
                (true, Some(o)) => o,
                _ => &self.observations[j * dim..(j + 1) * dim],
            };
            let ll = self.density.log_likelihood(o, mean, variance, extra);
            for ((s, v), y) in sq.iter_mut().zip(o).zip(mean.iter()) {
                *s += (v - y) * (v - y);
            }
            if p.applied[j - 1] {
                cumulative += ll;
                updates += 1;
                if let Some(slot) = checkpoint_slot(updates) {
                    self.checkpoints[c * CHECKPOINTS + slot] = cumulative;
                }
            }
        }
        self.variances[c] = variance;
        debug_assert_eq!(updates, self.filter.updates());
        p.counts.replayed += last.saturating_sub(from) as u64;
        p.counts.caught_up += 1;
        p.active[c] = true;
        p.screened[c] = false;
        self.filter
            .correct(c, cumulative, 1.0 / self.inverse_temperature);
    }

    /// Makes the comparisons of a decision with the confidence threshold as every expert at
    /// every step would make them: the skipped classes' bounds make the best class's and the
    /// new-object hypothesis's computed posteriors lower bounds, within the skipped classes'
    /// share of the true ones; when a threshold lies in that interval, every skipped class is
    /// caught up. `pending`: the observation being taken, if any (see `catch_up`).
    pub(super) fn settle_thresholds(&mut self, pending: Option<&[f64]>) {
        let n = self.registry.len();
        if self.pruning.active.iter().all(|&on| on) {
            return;
        }
        let posterior = self.filter.posterior();
        let skipped: f64 = (0..n)
            .filter(|&c| !self.pruning.active[c])
            .map(|c| posterior[c])
            .sum();
        let kept = 1.0 - skipped;
        let threshold = self.params.params().confidence_threshold;
        let best = self.best_class().map_or(0.0, |(_, p)| p);
        let new = self.new_probability();
        // The true value lies in [p, p / kept]: is `line` in it, past its lower end?
        let unsure = |p: f64, line: f64| p < line && (p / kept >= line || kept.is_nan());
        if unsure(best, threshold) || unsure(new, 1.0 - threshold) {
            for c in 0..n {
                if !self.pruning.active[c] {
                    self.catch_up(c, pending);
                }
            }
        }
    }

    /// Hypothesis `h`'s score of the grasp so far (at least one update), as the grasp's record
    /// gives it, under the name `class` and with `squared_errors`.
    pub(super) fn score_of(&self, h: usize, class: &str, squared_errors: Vec<f64>) -> ClassScore {
        let updates = self.filter.updates();
        let ll = self.filter.cumulative_log_likelihoods()[h];
        let (reached, at_end) = checkpoints_reached(updates);
        let mut checkpoints = self.checkpoints[h * CHECKPOINTS..][..reached].to_vec();
        if at_end {
            checkpoints.push(ll);
        }
        ClassScore {
            class: class.to_string(),
            mean_log_likelihood: ll / f64::from(updates),
            squared_errors,
            checkpoints,
        }
    }
}

#[cfg(test)]
#[path = "pruning_tests.rs"]
mod tests;
