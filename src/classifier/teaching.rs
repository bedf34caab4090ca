//! Learning from labels: a labelled grasp trains its class's expert as a copy (created for a new
//! label), which is put in place once the caller has it saved; forgetting and inserting experts.

use super::tempering::Evidence;
use super::{
    validate_label, ClassifyError, Expert, ExpertRegistry, GraspRecord, LearnOutcome,
    RegistryError, StorkTc, NEW_OBJECT,
};
use crate::gp::TrainOutcome;
use crate::tactile::Observation;

/// Records how well an expert explained its own grasp (scored before learning it), then trains
/// it on the grasp. A score that is a bound (the class was skipped, see [`super::pruning`]) is
/// made exact first, by replaying the expert. On an error the expert is left part-changed: it
/// must be a copy.
fn train_copy(
    tc: &StorkTc,
    expert: &mut Expert,
    record: &GraspRecord,
) -> Result<Vec<TrainOutcome>, ClassifyError> {
    let own = record.scores.iter().find(|s| s.class == expert.name());
    let replayed = match own {
        Some(s) if !s.is_exact() => tc.exact_score(expert, record),
        _ => None,
    };
    let own = replayed.as_ref().or(own);
    let scores = record.scores.iter().map(|s| match own {
        Some(o) if o.class == s.class => (s.class.as_str(), o.checkpoints.as_slice()),
        _ => (s.class.as_str(), s.checkpoints.as_slice()),
    });
    if let Some(score) = own {
        expert.record_own_score(score.mean_log_likelihood);
        expert.record_own_errors(&score.squared_errors, u64::from(record.scored_steps));
        if let Some(evidence) = Evidence::of_grasp(scores, expert.name()) {
            expert.record_evidence(evidence);
        }
    } else if expert.grasps_learned() == 0 {
        // The grasp that creates the class: its truth was "not yet taught".
        if let Some(evidence) = Evidence::of_grasp(scores, NEW_OBJECT) {
            expert.record_creation_evidence(evidence);
        }
    }
    let (changes, steps) = one_step_changes(&record.observations);
    expert.record_changes(&changes, steps);
    Ok(expert.learn_grasp_unguarded(&record.observations)?)
}

/// The squared one-step changes `(o_t+1 - o_t)^2` of a grasp, summed per output, and the number
/// of steps.
pub fn one_step_changes(observations: &[Observation]) -> (Vec<f64>, u64) {
    let dim = observations.first().map_or(0, Vec::len);
    let mut sum = vec![0.0; dim];
    for w in observations.windows(2) {
        for ((s, a), b) in sum.iter_mut().zip(&w[1]).zip(&w[0]) {
            *s += (a - b) * (a - b);
        }
    }
    (sum, observations.len().saturating_sub(1) as u64)
}

impl GraspRecord {
    /// The record as a teaching of `label` reads it: the scores of `label` and of the new-object
    /// hypothesis, and of the other classes whose margins a grasp's evidence keeps against
    /// either ([`Evidence::of_grasp`]), in their order. Learning it gives the expert that
    /// learning the whole record gives, bit for bit; with many classes it is far smaller (what a
    /// fleet's records carry).
    pub fn for_teaching(&self, label: &str) -> GraspRecord {
        let scores = self
            .scores
            .iter()
            .map(|s| (s.class.as_str(), s.checkpoints.as_slice()));
        let kept: Vec<String> = [label, NEW_OBJECT]
            .into_iter()
            .filter_map(|truth| Evidence::of_grasp(scores.clone(), truth))
            .flat_map(|e| e.others.into_iter().map(|(c, _)| c))
            .collect();
        let keep = |c: &str| c == label || c == NEW_OBJECT || kept.iter().any(|k| k == c);
        GraspRecord {
            observations: self.observations.clone(),
            scored_steps: self.scored_steps,
            scores: self
                .scores
                .iter()
                .filter(|s| keep(&s.class))
                .cloned()
                .collect(),
        }
    }
}

impl StorkTc {
    /// Learns a labelled grasp: a new label creates an expert; the label's expert records how well
    /// it explained the grasp (for the novelty test) and trains on it. Other experts are untouched,
    /// and on an error nothing changes (the expert is trained as a copy, then put in place). A
    /// record with scores that are bounds is learned as [`complete_record`](Self::complete_record)
    /// completes it.
    pub fn learn(
        &mut self,
        label: &str,
        record: &GraspRecord,
    ) -> Result<LearnOutcome, ClassifyError> {
        let mut completed = None;
        if !record.scores.iter().all(super::ClassScore::is_exact) {
            let mut r = record.clone();
            self.complete_record(&mut r);
            completed = Some(r);
        }
        let record = completed.as_ref().unwrap_or(record);
        let (expert, outcome) = self.learn_aside(label, record)?;
        self.install(expert)?;
        Ok(outcome)
    }

    /// Learns a labelled grasp aside: the label's expert (a copy, or a new one) trained on the
    /// grasp, without changing the classifier (a score of the label's class that is a bound is
    /// made exact first; the other classes' scores are taken as they are, see
    /// [`complete_record`](Self::complete_record)). [`install`](Self::install) puts it in place, e.g.
    /// once it is durably saved.
    pub fn learn_aside(
        &self,
        label: &str,
        record: &GraspRecord,
    ) -> Result<(Expert, LearnOutcome), ClassifyError> {
        self.check_learnable(label, record)?;
        let (mut expert, class, created) = match self.registry.index_of(label) {
            Some(i) => (self.registry.experts()[i].clone(), i, false),
            None => (self.fresh_expert(label)?, self.registry.len(), true),
        };
        let outcomes = train_copy(self, &mut expert, record)?;
        let mut outcome = self.outcome(created, class, &outcomes, expert.model().n_basis());
        outcome.num_classes = self.registry.len() + usize::from(created);
        Ok((expert, outcome))
    }

    /// A new expert of `label` with the registry's settings, aside.
    fn fresh_expert(&self, label: &str) -> Result<Expert, ClassifyError> {
        let mut scratch = ExpertRegistry::new(self.registry.template().clone());
        scratch.set_prediction_precision(self.registry.prediction_precision())?;
        scratch.get_or_create(label)?;
        Ok(scratch.forget(label)?)
    }

    /// Learns labelled grasps of `label` one after another, aside: onto `base` (`None`: a new
    /// expert with the registry's settings), each grasp as [`learn_aside`](Self::learn_aside)
    /// learns it. A grasp that cannot be learned (too short, or it would make the expert
    /// non-finite) is skipped, the expert left as before it. Returns the expert (`None` if no
    /// grasp was learned onto no base) and, per grasp, its training steps or why it was
    /// skipped. The same base and grasps always give the same expert, bit for bit.
    pub fn learn_sequence<'a>(
        &self,
        label: &str,
        base: Option<Expert>,
        grasps: impl IntoIterator<Item = &'a GraspRecord>,
    ) -> (Option<Expert>, Vec<Result<usize, ClassifyError>>) {
        let mut expert = base;
        let mut outcomes = Vec::new();
        for record in grasps {
            let step = || -> Result<(Expert, usize), ClassifyError> {
                validate_label(label)?;
                if record.observations.len() < 2 {
                    return Err(RegistryError::GraspTooShort(record.observations.len()).into());
                }
                let mut next = match &expert {
                    Some(e) => e.clone(),
                    None => self.fresh_expert(label)?,
                };
                let steps = train_copy(self, &mut next, record)?.len();
                Ok((next, steps))
            };
            outcomes.push(step().map(|(next, steps)| {
                expert = Some(next);
                steps
            }));
        }
        (expert, outcomes)
    }

    /// Puts an expert in place: it replaces the expert of the same label, or adds a class.
    pub fn install(&mut self, expert: Expert) -> Result<usize, ClassifyError> {
        self.predict_owed();
        if let Some(g) = &self.grasp {
            return Err(ClassifyError::GraspInProgress { steps: g.steps });
        }
        self.learned_stale = true;
        self.pruning.resumable = false;
        match self.registry.index_of(expert.name()) {
            Some(i) => {
                self.registry.replace(i, expert);
                Ok(i)
            }
            None => Ok(self.registry.insert(expert)?),
        }
    }

    fn check_learnable(&self, label: &str, record: &GraspRecord) -> Result<(), ClassifyError> {
        if let Some(g) = &self.grasp {
            return Err(ClassifyError::GraspInProgress { steps: g.steps });
        }
        validate_label(label)?;
        if record.observations.len() < 2 {
            return Err(RegistryError::GraspTooShort(record.observations.len()).into());
        }
        Ok(())
    }

    fn outcome(
        &self,
        created: bool,
        class: usize,
        outcomes: &[TrainOutcome],
        basis_vectors: usize,
    ) -> LearnOutcome {
        LearnOutcome {
            created,
            class,
            steps: outcomes.len(),
            refused: outcomes
                .iter()
                .filter(|o| matches!(o, TrainOutcome::Refused(_)))
                .count(),
            basis_vectors,
            num_classes: self.registry.len(),
        }
    }

    /// Forgets a class and its expert.
    pub fn forget(&mut self, label: &str) -> Result<Expert, ClassifyError> {
        self.predict_owed();
        if let Some(g) = &self.grasp {
            return Err(ClassifyError::GraspInProgress { steps: g.steps });
        }
        self.learned_stale = true;
        self.pruning.resumable = false;
        Ok(self.registry.forget(label)?)
    }

    /// Adds a loaded expert (not during a grasp).
    pub fn insert_expert(&mut self, expert: Expert) -> Result<usize, ClassifyError> {
        self.predict_owed();
        if let Some(g) = &self.grasp {
            return Err(ClassifyError::GraspInProgress { steps: g.steps });
        }
        self.learned_stale = true;
        self.pruning.resumable = false;
        Ok(self.registry.insert(expert)?)
    }
}

#[cfg(test)]
mod tests {
    use super::super::expert::tests::{overflowing_config, overflowing_expert};
    use super::super::tempering::EVIDENCE_CLASSES;
    use super::super::ClassScore;
    use super::*;

    #[test]
    fn a_record_trimmed_for_its_teaching_teaches_the_same() {
        // 60 classes scored, the new-object hypothesis last; taught as one of them, and as a
        // class not yet known (its evidence against the new-object hypothesis).
        let score = |class: String, k: f64| ClassScore {
            class,
            mean_log_likelihood: -k,
            squared_errors: vec![k; 34],
            checkpoints: vec![-k, -2.0 * k - (k * 7.0).sin() * 30.0, -4.0 * k],
        };
        let mut scores: Vec<ClassScore> = (0..60)
            .map(|i| score(format!("c{i:02}"), f64::from(i)))
            .collect();
        scores.push(score(NEW_OBJECT.to_string(), 20.5));
        let record = GraspRecord {
            observations: (0..6).map(|t| vec![(t as f64 * 0.3).sin(); 34]).collect(),
            scored_steps: 5,
            scores,
        };
        let tc = StorkTc::new(overflowing_config(), Default::default());
        for label in ["c17", "never seen"] {
            let trimmed = record.for_teaching(label);
            assert!(trimmed.scores.len() <= 2 * EVIDENCE_CLASSES + 2 && trimmed.scores.len() > 30);
            let (whole, _) = tc.learn_aside(label, &record).unwrap();
            let (part, _) = tc.learn_aside(label, &trimmed).unwrap();
            assert_eq!(whole.to_bytes(), part.to_bytes(), "{label}");
        }
        // With few classes nothing goes.
        let few = GraspRecord {
            scores: record.scores[..10].to_vec(),
            ..record.clone()
        };
        assert_eq!(few.for_teaching("c03"), few);
    }

    #[test]
    fn a_refused_learn_changes_nothing() {
        let mut tc = StorkTc::new(overflowing_config(), Default::default());
        tc.install(overflowing_expert()).unwrap();
        let before = tc.registry().to_bytes();
        // Scores of the grasp, which a successful learn would add to book's history.
        let record = GraspRecord {
            observations: (0..4).map(|t| vec![t as f64; 34]).collect(),
            scored_steps: 3,
            scores: vec![ClassScore {
                class: "book".into(),
                mean_log_likelihood: -1.0,
                squared_errors: vec![1.0; 34],
                checkpoints: vec![-1.0, -3.0],
            }],
        };
        let e = tc.learn("book", &record).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
        assert!(tc.learn_aside("book", &record).is_err());
        assert_eq!(tc.registry().to_bytes(), before);
        assert_eq!(tc.registry().experts()[0].history().count(), 0);
    }
}
