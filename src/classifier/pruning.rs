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
//! experts take up where they were skipped, or replay the grasp, [`replay`]), and learning
//! aside a label whose own score is a bound replays its expert for it
//! ([`StorkTc::exact_score`]).

use super::filter::OutputDensity;
use super::tempering::{checkpoint_slot, checkpoints_reached, CHECKPOINTS};
use super::{ClassScore, DecisionConfig, Expert, GraspRecord, StorkTc};
use crate::tactile::Observation;

/// How far (in nats of tempered log posterior) below the best class evaluated a skipped
/// class's bound must stay, beyond the log of the number of hypotheses: the skipped classes
/// together then hold less than `e^-14` (about 8e-7) of its probability, so the published
/// posterior is within 1e-6 of every expert's at every step.
pub const PRUNE_MARGIN: f64 = 14.0;

/// How much further behind than the catch-up point a class must fall to be skipped, so that a
/// class near the margin is not skipped and caught up at every step.
pub const PRUNE_HYSTERESIS: f64 = 5.0;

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
        let prior = model.prior_variance();
        Self {
            floor: model.min_predictive_variance(),
            prior,
            // An observation equal to the mean: a zero error on every output.
            prior_peak: density.log_likelihood_bound(extra, extra, prior, extra),
            peak: density.log_likelihood_bound(
                extra,
                extra,
                model.min_predictive_variance(),
                extra,
            ),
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

/// What replaying an expert over a grasp gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Replayed {
    /// The cumulative log-likelihood over the steps applied.
    pub cumulative: f64,
    /// The steps applied.
    pub updates: u32,
    /// The variance of the prediction after the last observation.
    pub variance: f64,
}

/// Where [`replay`] writes: the prediction after the last observation, the squared errors
/// (added to), and the cumulative log-likelihood at each checkpoint slot reached.
pub struct ReplayInto<'a> {
    /// The mean of the last prediction.
    pub mean: &'a mut [f64],
    /// Per output, the squared errors of every step, added.
    pub squared_errors: &'a mut [f64],
    /// Per checkpoint slot, the cumulative log-likelihood when it was reached.
    pub checkpoints: &'a mut [f64],
}

/// Replays `expert` over `observations` from a reset window, as a grasp scores it: from the
/// second observation on, the log-likelihood of each under the prediction from those before
/// (with per-output `extra` variance), added to the cumulative one where `applied(t, ll)` says
/// the filter applied step `t`; the squared errors of every step added; the cumulative
/// log-likelihood written at each checkpoint slot reached (all into `into`). Leaves the
/// expert's window after the last observation and its prediction of the next one in
/// `into.mean`.
pub fn replay<'a>(
    expert: &mut Expert,
    observations: impl IntoIterator<Item = &'a [f64]>,
    density: &OutputDensity,
    extra: &[f64],
    mut applied: impl FnMut(usize, f64) -> bool,
    into: ReplayInto<'_>,
) -> Replayed {
    let ReplayInto {
        mean,
        squared_errors,
        checkpoints,
    } = into;
    let model = expert.model_mut();
    model.reset_window();
    let (mut cumulative, mut updates, mut variance) = (0.0, 0u32, 0.0);
    for (t, o) in observations.into_iter().enumerate() {
        if t > 0 {
            let ll = density.log_likelihood(o, mean, variance, extra);
            for ((s, v), y) in squared_errors.iter_mut().zip(o).zip(mean.iter()) {
                *s += (v - y) * (v - y);
            }
            if applied(t, ll) {
                cumulative += ll;
                updates += 1;
                if let Some(slot) = checkpoint_slot(updates) {
                    checkpoints[slot] = cumulative;
                }
            }
        }
        model.push(o);
        variance = model.predict(mean);
    }
    Replayed {
        cumulative,
        updates,
        variance,
    }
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
        let lp = self.filter.log_posterior();
        let n = self.registry.len();
        let margin = PRUNE_MARGIN + (lp.len() as f64).ln();
        let exact = (0..n).filter(|&c| self.pruning.active.get(c) != Some(&false));
        let best = exact.map(|c| lp[c]).fold(f64::NEG_INFINITY, f64::max);
        lp[..n].iter().filter(|&&l| best - l <= margin).count()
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
        p.applied.clear();
        // Flags are kept only while every observation is (for replays): no growth mid-grasp.
        p.applied.reserve(self.params.params().max_grasp_steps);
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
        let hypotheses = self.filter.log_posterior().len();
        let margin = PRUNE_MARGIN + (hypotheses as f64).ln();
        // The best class evaluated: the decision names the best class whatever the new-object
        // hypothesis's posterior, so classes are measured against it.
        let leader = |tc: &Self| {
            let lp = tc.filter.log_posterior();
            let exact = (0..n).filter(|&c| tc.pruning.active[c]);
            exact.map(|c| lp[c]).fold(f64::NEG_INFINITY, f64::max)
        };
        let mut best = leader(self);
        let near = |behind: f64| behind <= margin || behind.is_nan();
        let mut corrected = false;
        for c in 0..n {
            if self.pruning.active[c] {
                continue;
            }
            if kept_all && !self.pruning.screened[c] && near(best - self.filter.log_posterior()[c])
            {
                self.tighten(c, o);
                corrected = true;
            }
            if !kept_all || near(best - self.filter.log_posterior()[c]) {
                self.catch_up(c, Some(o));
                best = leader(self);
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

    /// Replaces idle class `c`'s peaks, counted since it went idle, with the tighter bounds of
    /// its expert's means ([`step_bound`]), predicted now for each kept observation from there
    /// (the last: `pending`, the observation being taken, scored and not pushed); it predicts
    /// its mean at each observation from then on. Leaves the filter to be normalised.
    fn tighten(&mut self, c: usize, pending: &[f64]) {
        let dim = self.dim;
        let p = &mut self.pruning;
        let (from, mut cumulative) = p.idle_at[c];
        let stored = self.observations.len() / dim;
        let (extra, limits) = (&self.extra_variance[c], &p.limits[c]);
        let mean = &mut self.means[c];
        let model = self.registry.experts_vec_mut()[c].model_mut();
        for j in from + 1..=stored {
            model.push(&self.observations[(j - 1) * dim..j * dim]);
            model.predict_mean(mean);
            let o = match j == stored {
                true => pending,
                false => &self.observations[j * dim..(j + 1) * dim],
            };
            if p.applied[j - 1] {
                cumulative += step_bound(&self.density, limits, o, mean, extra);
            }
        }
        p.counts.screened += (stored - from) as u64;
        p.screened[c] = true;
        self.filter
            .correct_unnormalised(c, cumulative, 1.0 / self.inverse_temperature);
    }

    /// Brings class `c`'s expert up to the grasp so far and puts its exact scores in place of
    /// its bounds; it predicts in full again from then on. Its window goes back to what it held
    /// when the class was skipped (the observations before the one it was skipped at), and it
    /// takes up from there: each kept observation pushed and the next one scored (the last:
    /// `pending`, the observation being taken, if any, scored and not pushed), added to the
    /// exact cumulative log-likelihood it had when skipped. The same operations in the same
    /// order as if it had never been skipped, so the same values, bit for bit.
    fn catch_up(&mut self, c: usize, pending: Option<&[f64]>) {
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

    /// The exact score of `expert` on `record`'s grasp, scored before learning it as the grasp
    /// scored its classes (a step counts where its log-likelihood is finite); `None` when the
    /// record does not keep all the grasp's scored steps.
    pub fn exact_score(&self, expert: &Expert, record: &GraspRecord) -> Option<ClassScore> {
        let mut expert = expert.clone();
        let (observations, steps) = (&record.observations, record.scored_steps);
        score_exactly(
            &mut expert,
            observations,
            steps,
            &self.density,
            &self.params,
        )
    }

    /// Replaces every score of `record` that is a bound (its class was skipped at the grasp's
    /// end) with its class's exact score, by replaying the class's expert over the grasp, so
    /// that learning it takes every class's exact margins into the temperature evidence, as
    /// without skipping; returns the scores replaced. Between grasps only (a grasp in progress
    /// leaves the record as it is); the experts' windows are left reset.
    pub fn complete_record(&mut self, record: &mut GraspRecord) -> usize {
        self.predict_owed();
        if self.grasp.is_some() || record.scores.iter().all(ClassScore::is_exact) {
            return 0;
        }
        // The record of the grasp that just ended: its skipped classes take up where they
        // stopped, at the cost of the predictions skipped.
        let dim = self.dim;
        let last = self.pruning.resumable
            && record.observations.len() * dim == self.observations.len()
            && record
                .observations
                .iter()
                .flatten()
                .eq(self.observations.iter());
        let mut replaced = 0;
        for score in record.scores.iter_mut().filter(|s| !s.is_exact()) {
            let Some(i) = self.registry.index_of(&score.class) else {
                continue;
            };
            if last && !self.pruning.active[i] {
                let before = self.pruning.counts.replayed;
                self.catch_up(i, None);
                let p = &mut self.pruning.counts;
                p.completing += p.replayed - before;
                p.replayed = before;
                let errors = self.squared_errors[i].clone();
                *score = self.score_of(i, self.registry.experts()[i].name(), errors);
                replaced += 1;
                continue;
            }
            let expert = &mut self.registry.experts_vec_mut()[i];
            let exact = score_exactly(
                expert,
                &record.observations,
                record.scored_steps,
                &self.density,
                &self.params,
            );
            expert.model_mut().reset_window();
            self.pruning.counts.completing += record.observations.len() as u64;
            if let Some(exact) = exact {
                *score = exact;
                replaced += 1;
            }
        }
        replaced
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

/// The exact score of `expert` on `record`'s grasp (see [`StorkTc::exact_score`]); leaves the
/// expert's window after the grasp.
fn score_exactly(
    expert: &mut Expert,
    observations: &[Observation],
    scored_steps: u32,
    density: &OutputDensity,
    params: &DecisionConfig,
) -> Option<ClassScore> {
    let steps = observations.len();
    if steps < 2 || scored_steps as usize > steps - 1 {
        return None;
    }
    let dim = observations[0].len();
    let mut extra = vec![0.0; dim];
    if params.params().calibrated_variance {
        let prior = params.params().calibration_prior_steps;
        expert.residuals().shrunk_mean_sq_into(prior, &mut extra);
    }
    let (mut mean, mut sq) = (vec![0.0; dim], vec![0.0; dim]);
    let mut slots = [0.0; CHECKPOINTS];
    let r = replay(
        expert,
        observations.iter().map(Vec::as_slice),
        density,
        &extra,
        |_, ll| ll.is_finite(),
        ReplayInto {
            mean: &mut mean,
            squared_errors: &mut sq,
            checkpoints: &mut slots,
        },
    );
    if r.updates != scored_steps || r.updates == 0 {
        return None;
    }
    let (reached, at_end) = checkpoints_reached(r.updates);
    let mut checkpoints = slots[..reached].to_vec();
    if at_end {
        checkpoints.push(r.cumulative);
    }
    Some(ClassScore {
        class: expert.name().to_string(),
        mean_log_likelihood: r.cumulative / f64::from(r.updates),
        squared_errors: sq,
        checkpoints,
    })
}

#[cfg(test)]
#[path = "pruning_tests.rs"]
mod tests;
