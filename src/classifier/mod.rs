//! STORK-TC (docs/algorithm.md §5-6): one STORK-GP expert per class predicting the next
//! observation, a Bayes filter over classes updated at every step of a grasp, decisions (at grasp
//! end, early, with confidence thresholding) and a novelty flag; learning from the true label
//! after a grasp.
//!
//! Per grasp: [`StorkTc::start_grasp`], [`StorkTc::observe`] each observation (the posterior is
//! available after every step), [`StorkTc::end_grasp`] for the decision and a [`GraspRecord`],
//! then [`StorkTc::learn`] with the true label.
//!
//! The classifier's state and its steps through a grasp are here; what it returns, and its
//! decisions, in `outcome`, learning from labels in `teaching`, the Bayes filter in [`filter`],
//! the experts in [`registry`], skipping those that cannot matter in [`pruning`], the
//! temperature in [`tempering`], novelty in [`novelty`] and the hypothesis of an object not yet
//! taught in [`new_object`].

mod completion;
mod expert;
pub mod filter;
mod label;
pub mod new_object;
pub mod novelty;
mod outcome;
pub mod params;
mod pool;
pub mod pruning;
pub mod registry;
mod teaching;
pub mod tempering;

#[cfg(test)]
pub(crate) use expert::tests::small_config;
pub use expert::{Expert, Residuals, EXPERT_FORMAT_VERSION, OWN_SCORES_KEPT};
pub use filter::{
    gaussian_log_likelihood, gaussian_log_likelihood_per_output, ln_gamma, log_sum_exp,
    BayesFilter, OutputDensity,
};
pub use label::{validate_label, MAX_ESCAPED_BYTES, MAX_LABEL_BYTES};
pub use new_object::{new_object_prior, ChangeScale, NewObjectParams, NEW_OBJECT};
pub use novelty::{novelty_score, NoveltyParams, NoveltyReference, RunningStats};
pub use outcome::{ClassScore, ClassifyError, Decision, GraspRecord, LearnOutcome, StepReport};
pub use params::{ClassifierSettings, DecisionConfig, DecisionParams, Likelihood, MAX_GRASP_STEPS};
pub use pruning::PruneCounts;
pub use registry::{ExpertRegistry, RegistryError};
pub use teaching::one_step_changes;

use crate::gp::{Precision, StorkConfig};
use crate::tactile::Observation;
use tempering::{checkpoint_slot, fit_grasps_per_class, fit_inverse_temperature, CHECKPOINTS};

/// Below this total work (sum over experts of their predictions' work, about basis vectors
/// squared: `pool::prediction_work`) the experts predict on the
/// calling thread alone; above it, split over persistent worker threads (one fewer than the
/// cores). Handing work to a waiting worker and back costs some microseconds; 10 experts of 200
/// basis vectors take about 250 us on one thread.
pub const PARALLEL_MIN_WORK: usize = 400_000;

#[derive(Clone, Debug, Default)]
struct GraspState {
    steps: u32,
    streak: u32,
    streak_class: usize,
    early_made: bool,
}

/// The online tactile classifier.
#[derive(Clone, Debug)]
pub struct StorkTc {
    registry: ExpertRegistry,
    params: DecisionConfig,
    filter: BayesFilter,
    /// Values per observation (the experts' input and output dimension).
    dim: usize,
    means: Vec<Vec<f64>>,
    variances: Vec<f64>,
    step_ll: Vec<f64>,
    extra_variance: Vec<Vec<f64>>,
    squared_errors: Vec<Vec<f64>>,
    /// The grasp's observations so far, one after another.
    observations: Vec<f64>,
    grasp: Option<GraspState>,
    density: OutputDensity,
    checkpoints: Vec<f64>,
    inverse_temperature: f64,
    /// Per-output scales of the new-object hypothesis.
    new_scale: ChangeScale,
    /// Its prior probability at the next grasp's start.
    new_prior: f64,
    /// The grasp's previous observation (the new-object hypothesis's prediction).
    previous: Vec<f64>,
    /// The prior of each hypothesis at the grasp's start (classes, then new).
    log_prior: Vec<f64>,
    /// The inverse temperature and the novelty reference are out of date: the experts or the
    /// settings changed since they were computed.
    learned_stale: bool,
    novelty_reference: NoveltyReference,
    scratch: Vec<f64>,
    parallel_min_work: usize,
    pool: pool::Pool,
    pruning: pruning::Pruning,
    /// The experts have yet to take the grasp's last observation and predict the next
    /// ([`observe_deferred`](Self::observe_deferred)).
    owed: bool,
}

impl StorkTc {
    /// A classifier with no classes; new experts take `expert` as configuration.
    ///
    /// # Panics
    /// If `expert` is not a model of observations (input and output dimensions equal).
    pub fn new(expert: StorkConfig, params: DecisionConfig) -> Self {
        Self::with_registry(ExpertRegistry::new(expert), params)
    }

    /// A classifier around existing experts.
    ///
    /// # Panics
    /// If the registry's template is not a model of observations.
    pub fn with_registry(registry: ExpertRegistry, params: DecisionConfig) -> Self {
        let t = registry.template();
        let dim = t.input_dim();
        assert!(
            t.output_dim() == dim,
            "experts must map observations to observations: {} inputs, {} outputs",
            dim,
            t.output_dim()
        );
        Self {
            registry,
            params,
            dim,
            filter: BayesFilter::new(),
            means: Vec::new(),
            variances: Vec::new(),
            step_ll: Vec::new(),
            extra_variance: Vec::new(),
            squared_errors: Vec::new(),
            observations: Vec::with_capacity(params.params().max_grasp_steps * dim),
            grasp: None,
            density: params.output_density(),
            checkpoints: Vec::new(),
            inverse_temperature: 1.0,
            new_scale: ChangeScale::default(),
            new_prior: 1.0,
            previous: vec![0.0; dim],
            log_prior: Vec::new(),
            learned_stale: true,
            novelty_reference: NoveltyReference::default(),
            scratch: Vec::new(),
            parallel_min_work: PARALLEL_MIN_WORK,
            pool: pool::Pool::default(),
            pruning: pruning::Pruning::default(),
            owed: false,
        }
    }

    /// The experts.
    pub fn registry(&self) -> &ExpertRegistry {
        &self.registry
    }

    /// The decision settings.
    pub fn params(&self) -> &DecisionConfig {
        &self.params
    }

    /// The work (as [`PARALLEL_MIN_WORK`] counts it) from which experts predict on worker threads
    /// as well ([`PARALLEL_MIN_WORK`] by default; 0 always, `usize::MAX` never). Results are
    /// identical either way.
    pub fn set_parallel_min_work(&mut self, work: usize) {
        self.parallel_min_work = work;
    }

    /// Changes the decision settings (they apply from the next step on).
    pub fn set_params(&mut self, params: DecisionConfig) {
        self.predict_owed();
        self.observations.reserve(
            (params.params().max_grasp_steps * self.dim).saturating_sub(self.observations.len()),
        );
        self.params = params;
        self.density = params.output_density();
        self.learned_stale = true;
        self.pruning.resumable = false;
    }

    /// The inverse temperature the posterior applies to each step's log-likelihoods: 1 for
    /// `likelihood: paper`; for `fitted`, the fit to the grasps labelled before the grasp in
    /// progress (or the next one).
    pub fn inverse_temperature(&mut self) -> f64 {
        self.refresh_learned();
        self.inverse_temperature
    }

    /// Recomputes what the decisions take from the grasps learned (the inverse temperature, the
    /// novelty reference, the new-object hypothesis's prior and scales) if the experts or the
    /// settings changed.
    fn refresh_learned(&mut self) {
        if !self.learned_stale {
            return;
        }
        let reg = &self.registry;
        let pooled = reg.experts().iter().flat_map(|e| e.own_scores());
        self.novelty_reference = NoveltyReference::of_scores(pooled, &mut self.scratch);
        let new_object = self.params.params().new_object;
        let labels: u64 = reg
            .experts()
            .iter()
            .map(|e| u64::from(e.grasps_learned()))
            .sum();
        self.new_prior = new_object_prior(labels, reg.len());
        self.new_scale = ChangeScale::pooled(
            reg.experts().iter().map(Expert::changes),
            self.dim,
            new_object.spread,
            reg.template().noise_variance(),
        );
        self.inverse_temperature = match self.params.params().likelihood {
            Likelihood::Paper => 1.0,
            Likelihood::Fitted => {
                // Each expert's most recent grasps, about FIT_GRASPS in all.
                let per_class = fit_grasps_per_class(reg.len());
                let own = reg.experts().iter().flat_map(|e| {
                    let ev = e.evidence();
                    &ev[ev.len().saturating_sub(per_class)..]
                });
                let created = reg
                    .experts()
                    .iter()
                    .filter_map(|e| e.creation_evidence())
                    .filter(|_| new_object.enabled);
                let evidence = own.chain(created);
                let known = |c: &str| match c {
                    NEW_OBJECT => new_object.enabled,
                    c => reg.index_of(c).is_some(),
                };
                fit_inverse_temperature(evidence, known, self.dim)
            }
        };
        self.learned_stale = false;
    }

    /// The prior probability of an object not yet taught at the next grasp's start (0 with the
    /// hypothesis disabled and classes taught).
    pub fn new_object_prior(&mut self) -> f64 {
        self.refresh_learned();
        self.prior_of_new()
    }

    fn prior_of_new(&self) -> f64 {
        match (self.weighs_new(), self.registry.len()) {
            (true, _) => self.new_prior,
            (false, 0) => 1.0,
            (false, _) => 0.0,
        }
    }

    /// Whether the filter weighs the new-object hypothesis (the last of its hypotheses).
    fn weighs_new(&self) -> bool {
        self.params.params().new_object.enabled
    }

    /// The taught classes' entries of a per-hypothesis slice of the filter (the classes, then
    /// the new-object hypothesis when it is weighed).
    fn of_classes<'a>(&self, per_hypothesis: &'a [f64]) -> &'a [f64] {
        &per_hypothesis[..self.registry.len().min(per_hypothesis.len())]
    }

    /// The posterior of the taught classes, in the order of [`classes`](Self::classes).
    pub fn class_posterior(&self) -> &[f64] {
        self.of_classes(self.filter.posterior())
    }

    /// The cumulative log-likelihood of the grasp so far under each taught class's expert, in
    /// the order of [`classes`](Self::classes).
    pub fn class_log_likelihoods(&self) -> &[f64] {
        self.of_classes(self.filter.cumulative_log_likelihoods())
    }

    /// The posterior probability that the grasp in progress (or the last one) is of an object
    /// not yet taught: 1 with no class taught, 0 with the hypothesis disabled and classes taught.
    pub fn new_probability(&self) -> f64 {
        let k = self.registry.len();
        match self.weighs_new() {
            true => self.filter.posterior().get(k).copied().unwrap_or(1.0),
            false => self.prior_of_new(),
        }
    }

    /// The log posterior odds of an object not yet taught against the best taught class
    /// (`+inf` with no class taught); with the hypothesis disabled, the novelty z-score (0 without
    /// one). A score that ranks grasps by how new they look, never saturating as a probability
    /// does.
    pub fn new_log_odds(&self) -> f64 {
        let k = self.registry.len();
        if !self.weighs_new() {
            return self.novelty().unwrap_or(0.0);
        }
        let lp = self.filter.log_posterior();
        let best = self
            .of_classes(lp)
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        lp.get(k).map_or(f64::INFINITY, |l| l - best)
    }

    /// The best taught class of the posterior and its probability (`None` without classes).
    fn best_class(&self) -> Option<(usize, f64)> {
        filter::most_probable(self.class_posterior())
    }

    /// Changes the configuration of experts created from now on; existing experts keep theirs.
    ///
    /// # Panics
    /// If `expert` is not a model of this classifier's observations.
    pub fn set_expert_template(&mut self, expert: StorkConfig) {
        self.predict_owed();
        assert!(expert.input_dim() == self.dim && expert.output_dim() == self.dim);
        self.registry.set_template(expert);
    }

    /// The precision of the copy of each expert's model that predictions read.
    pub fn prediction_precision(&self) -> Precision {
        self.registry.prediction_precision()
    }

    /// Sets the precision of the copy of each expert's model that predictions read, for every
    /// expert now and later; training and the learned models stay in double precision.
    pub fn set_prediction_precision(&mut self, precision: Precision) -> Result<(), RegistryError> {
        self.predict_owed();
        self.registry.set_prediction_precision(precision)?;
        self.pruning.resumable = false;
        Ok(())
    }

    /// Frees the training state of the expert of `label`, once its bytes are saved: see
    /// [`Expert::release_training_state`]. It classifies as before; it learns again once
    /// [`restore_training_state`](Self::restore_training_state) gives it back.
    pub fn release_training_state(&mut self, label: &str) -> Result<(), RegistryError> {
        self.predict_owed();
        self.registry.release_training_state(label)
    }

    /// Gives an expert its training state back from `saved`, that expert as loaded from its
    /// saved bytes: see [`ExpertRegistry::restore_training_state`].
    pub fn restore_training_state(&mut self, saved: Expert) -> Result<(), RegistryError> {
        self.predict_owed();
        self.registry.restore_training_state(saved)
    }

    /// The class labels, in the order of the posterior.
    pub fn classes(&self) -> impl Iterator<Item = &str> {
        self.registry.classes()
    }

    /// The filter: posterior and cumulative log-likelihoods of the grasp so far.
    pub fn filter(&self) -> &BayesFilter {
        &self.filter
    }

    /// Whether a grasp is in progress.
    pub fn in_grasp(&self) -> bool {
        self.grasp.is_some()
    }

    /// Starts a grasp: every expert's window reset, uniform prior over the known classes.
    pub fn start_grasp(&mut self) -> Result<(), ClassifyError> {
        self.predict_owed();
        if let Some(g) = &self.grasp {
            return Err(ClassifyError::GraspInProgress { steps: g.steps });
        }
        let n = self.registry.len();
        for e in self.registry.experts_mut() {
            e.model_mut().reset_window();
        }
        self.refresh_learned();
        let hypotheses = n + usize::from(self.weighs_new());
        let p_new = self.prior_of_new();
        self.log_prior.clear();
        self.log_prior
            .resize(n, ((1.0 - p_new) / n.max(1) as f64).ln());
        if self.weighs_new() {
            self.log_prior.push(p_new.ln());
        }
        self.filter.reset_with_log_prior(&self.log_prior);
        let dim = self.dim;
        for rows in [
            &mut self.means,
            &mut self.extra_variance,
            &mut self.squared_errors,
        ] {
            rows.resize_with(n, || vec![0.0; dim]);
        }
        self.squared_errors.iter_mut().for_each(|s| s.fill(0.0));
        self.variances.resize(n, 0.0);
        self.step_ll.resize(hypotheses, 0.0);
        self.checkpoints.clear();
        self.checkpoints.resize(hypotheses * CHECKPOINTS, 0.0);
        let (calibrated, prior) = (
            self.params.params().calibrated_variance,
            self.params.params().calibration_prior_steps,
        );
        for (extra, e) in self.extra_variance.iter_mut().zip(self.registry.experts()) {
            match calibrated {
                true => e.residuals().shrunk_mean_sq_into(prior, extra),
                false => extra.fill(0.0),
            }
        }
        self.start_pruning();
        self.observations.clear();
        self.grasp = Some(GraspState::default());
        Ok(())
    }

    /// Abandons the grasp in progress, if any, without a decision.
    pub fn abort_grasp(&mut self) {
        self.owed = false;
        self.grasp = None;
    }

    /// Values per observation.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// One observation: the posterior is updated with how well each expert predicted it
    /// (from the second observation on), then each expert predicts the next one.
    pub fn observe(&mut self, o: &[f64]) -> Result<StepReport, ClassifyError> {
        let step = self.observe_deferred(o)?;
        self.predict_owed();
        Ok(step)
    }

    /// [`observe`](Self::observe) without the experts' predictions of the next observation,
    /// which are owed until [`predict_owed`](Self::predict_owed), the next observation or any
    /// other change: the step's posterior and decision are ready before the step's longest
    /// part, so a node can publish them first. The same values as `observe`, bit for bit.
    pub fn observe_deferred(&mut self, o: &[f64]) -> Result<StepReport, ClassifyError> {
        self.predict_owed();
        if o.len() != self.dim {
            return Err(ClassifyError::Dimension {
                expected: self.dim,
                found: o.len(),
            });
        }
        if let Some((index, &value)) = o.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ClassifyError::NonFinite { index, value });
        }
        let Some(grasp) = self.grasp.as_ref() else {
            return Err(ClassifyError::NoGrasp);
        };
        if grasp.steps > 0 {
            let applied = self.update_filter(o);
            self.settle_pruning(o, applied);
            self.settle_thresholds(Some(o));
        }
        // The experts take `o` (kept as `previous`) in `predict_owed`.
        self.owed = true;
        if self.observations.len() < self.params.params().max_grasp_steps * self.dim {
            self.observations.extend_from_slice(o);
        }
        self.previous.copy_from_slice(o);
        let grasp = self.grasp.as_mut().expect("in a grasp");
        grasp.steps += 1;
        let best = self.best_class();
        let new_probability = self.new_probability();
        let threshold = self.params.params().confidence_threshold;
        let grasp = self.grasp.as_mut().expect("in a grasp");
        let mut early_decision = None;
        if self.filter.updates() > 0 {
            match best {
                // A class is named early only while an object not yet taught is unlikely.
                Some((c, p)) if p >= threshold && new_probability < 1.0 - threshold => {
                    if grasp.streak > 0 && grasp.streak_class == c {
                        grasp.streak += 1;
                    } else {
                        grasp.streak = 1;
                        grasp.streak_class = c;
                    }
                }
                _ => grasp.streak = 0,
            }
            let sure = grasp.streak >= self.params.params().early_decision_steps.max(1);
            let class = grasp.streak_class;
            if !grasp.early_made && sure && !self.flags_novel(self.novelty_of(class)) {
                let grasp = self.grasp.as_mut().expect("in a grasp");
                grasp.early_made = true;
                let steps = grasp.steps;
                early_decision = Some(self.decide(true, steps));
            }
        }
        Ok(StepReport {
            step: self.grasp.as_ref().map_or(0, |g| g.steps),
            best,
            new_probability,
            early_decision,
        })
    }

    /// The filter's update with observation `o` (paper eq. 17-18): each evaluated expert's
    /// log-likelihood of it and its squared errors, each skipped one's bound (from its mean
    /// where it is screened, its peak where it is idle), the
    /// new-object hypothesis's; returns whether the filter applied the step. A step that no
    /// exactly scored hypothesis makes informative is not applied, as without skipped classes.
    fn update_filter(&mut self, o: &[f64]) -> bool {
        let experts = self
            .step_ll
            .iter_mut()
            .zip(&self.means)
            .zip(&self.variances);
        let scratch = self.extra_variance.iter().zip(&mut self.squared_errors);
        let p = &self.pruning;
        let pruning = p.active.iter().zip(&p.screened).zip(&p.limits);
        for ((((ll, mean), &var), (extra, sq)), ((&on, &screened), limits)) in
            experts.zip(scratch).zip(pruning)
        {
            if !on {
                *ll = match screened {
                    true => pruning::step_bound(&self.density, limits, o, mean, extra),
                    false => limits.peak,
                };
                continue;
            }
            *ll = self.density.log_likelihood(o, mean, var, extra);
            for ((s, v), y) in sq.iter_mut().zip(o).zip(mean) {
                *s += (v - y) * (v - y);
            }
        }
        let n = self.registry.len();
        if self.weighs_new() {
            self.step_ll[n] = self
                .new_scale
                .log_likelihood(&self.density, o, &self.previous);
        }
        let exact = |h: usize| h >= n || self.pruning.active[h];
        let exact_lls = (0..self.step_ll.len()).filter(|&h| exact(h));
        if !exact_lls.clone().any(|h| self.step_ll[h].is_finite()) {
            for (ll, &on) in self.step_ll.iter_mut().zip(&self.pruning.active) {
                if !on {
                    *ll = f64::NEG_INFINITY;
                }
            }
        }
        let applied = self
            .filter
            .update_tempered(&self.step_ll, 1.0 / self.inverse_temperature);
        if let Some(slot) = checkpoint_slot(self.filter.updates()).filter(|_| applied) {
            let cumulative = self.filter.cumulative_log_likelihoods();
            for (c, &l) in cumulative.iter().enumerate() {
                self.checkpoints[c * CHECKPOINTS + slot] = l;
            }
        }
        applied
    }

    /// Ends the grasp: the decision from the final posterior and the record to learn from.
    pub fn end_grasp(&mut self) -> Result<(Decision, GraspRecord), ClassifyError> {
        self.predict_owed();
        if self.grasp.is_none() {
            return Err(ClassifyError::NoGrasp);
        }
        self.settle_thresholds(None);
        self.pruning.resumable = true;
        let grasp = self.grasp.take().ok_or(ClassifyError::NoGrasp)?;
        let decision = self.decide(false, grasp.steps);
        let updates = self.filter.updates();
        let observations: Vec<Observation> = self
            .observations
            .chunks_exact(self.dim)
            .map(<[f64]>::to_vec)
            .collect();
        let scores = if updates == 0 {
            Vec::new()
        } else {
            let n = self.registry.len();
            let classes = (0..n).map(|c| {
                // A skipped class's errors are not known (its values are bounds).
                let errors = match self.pruning.active[c] {
                    true => self.squared_errors[c].clone(),
                    false => Vec::new(),
                };
                self.score_of(c, self.registry.experts()[c].name(), errors)
            });
            // The new-object hypothesis's errors are the grasp's one-step changes.
            let new = self
                .weighs_new()
                .then(|| self.score_of(n, NEW_OBJECT, one_step_changes(&observations).0));
            classes.chain(new).collect()
        };
        let record = GraspRecord {
            observations,
            scored_steps: updates,
            scores,
        };
        Ok((decision, record))
    }
}
