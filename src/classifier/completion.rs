//! Grasp records made exact before a label is learned: the scores of classes skipped at a
//! grasp's end (bounds, docs/algorithm.md §6.6) replaced by their experts' exact ones, from
//! where the experts were skipped or by replaying the grasp.

use super::filter::OutputDensity;
use super::tempering::{checkpoint_slot, checkpoints_reached, CHECKPOINTS};
use super::{ClassScore, DecisionConfig, Expert, GraspRecord, StorkTc};
use crate::tactile::Observation;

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

impl StorkTc {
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
