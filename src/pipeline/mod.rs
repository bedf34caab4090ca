//! The node's logic without ROS or I/O: messages in, messages out. It checks each message
//! ([`input`]), pairs each tactile message with the joint state closest to it in time
//! ([`pairing`]), finds grasp boundaries from the sensors when asked ([`segmentation`]), drives
//! STORK-TC through grasps and keeps finished grasps for their labels ([`grasps`]), and counts
//! what it saw and refused ([`counters`]). `stork node` and `stork replay` are thin shells
//! around it.
//!
//! Every bad input is refused with an [`InputError`] naming what was wrong and counted in
//! [`Counters`]; nothing is half-applied. Labels are transactional: [`Pipeline::prepare_label`]
//! trains the expert aside, the caller saves it durably, then [`Pipeline::commit_label`] puts it
//! in place.

pub mod counters;
mod decisions;
pub mod grasps;
pub mod input;
mod labelling;
pub mod pairing;
pub mod segmentation;
pub mod sensors;
pub mod settings;
pub mod stamps;

pub use counters::{Counters, RejectReason, Rejections};
pub use grasps::{LabelError, PendingLabel};
pub use input::{Input, InputError};
pub use pairing::{EARLY_KEPT, HELD_KEPT, JOINT_HISTORY};
pub use segmentation::AutoGrasp;
pub use sensors::Sensors;
pub use settings::{Handling, Settings};
pub use stamps::StampRules;

use crate::classifier::{ClassifyError, Expert, GraspRecord, StorkTc};
use crate::interface::msg::{
    ClassPosterior, GraspDecision, GraspEvent, Header, JointState, LabelRequest,
    ListClassesResponse, TactileState,
};
use crate::tactile::{FeatureExtractor, RawSlice};
use decisions::{decision_msg, label_request};
use grasps::Grasps;
use input::{stamp_of, Encoders, InputChecks, Taxels};
use pairing::{Pairing, Released};
use segmentation::{Boundary, Segmenter};
use stamps::{check_future, stamp_seconds, Order, StampTrack};

/// Topic names in refusals.
const JOINTS: &str = crate::interface::JOINT_STATES.name;
const TACTILE: &str = crate::interface::TACTILE_STATES.name;
const EVENTS: &str = crate::interface::GRASP_EVENT.name;

/// A message to publish.
#[derive(Debug)]
pub enum Output {
    /// `/stork/posterior`.
    Posterior(ClassPosterior),
    /// `/stork/decision`.
    Decision(GraspDecision),
    /// `/stork/label_request`: at a grasp's END, after its decision, when that is passed or
    /// novel.
    LabelRequest(LabelRequest),
    /// A tactile message held for its joint state, kept for an early START, or ended with a
    /// grasp, then refused (counted like any refusal; the caller reports it as it reports the
    /// errors it is returned).
    Refused(InputError),
    /// A sensor topic's stamps jumped back and the topic now follows the new time base.
    Reanchored {
        /// The topic.
        topic: &'static str,
        /// The last stamp of the old time base.
        from: f64,
        /// The first of the new.
        to: f64,
        /// The grasp that began on the old time base and ended there (its decision came first).
        ended: Option<u64>,
    },
}

/// The node's state.
pub struct Pipeline {
    tc: StorkTc,
    features: FeatureExtractor,
    input: InputChecks,
    pairing: Pairing,
    segmenter: Segmenter,
    grasps: Grasps,
    counters: Counters,
    sensors: Sensors,
    rules: StampRules,
    /// The node's clock, seconds, when it has one.
    now: Option<f64>,
    joint_stamps: StampTrack,
    tactile_stamps: StampTrack,
}

impl Pipeline {
    /// A pipeline with these settings and the experts of `tc`.
    ///
    /// # Panics
    /// If an expert of `tc` without its training state predicts at another precision than the
    /// settings' (build the registry at that precision before such experts join it).
    pub fn new(settings: &Settings, mut tc: StorkTc) -> Self {
        let precision = settings.classifier().prediction_precision();
        if let Err(e) = tc.set_prediction_precision(precision) {
            panic!(
                "experts at another precision than {}: {e}",
                precision.name()
            );
        }
        let hand = settings.features().hand();
        Self {
            tc,
            features: settings.features().extractor(),
            input: InputChecks::new(hand),
            pairing: Pairing::new(settings.sync_tolerance(), !hand.joints().is_empty()),
            segmenter: Segmenter::new(settings.auto_grasp()),
            grasps: Grasps::new(settings.finished_grasps_kept()),
            counters: Counters::default(),
            sensors: Sensors::default(),
            rules: settings.stamp_rules(),
            now: None,
            joint_stamps: StampTrack::default(),
            tactile_stamps: StampTrack::default(),
        }
    }

    /// Sets the node's clock (seconds; `None`: no clock, as in a replay), against which stamps
    /// too far ahead are refused.
    pub fn set_clock(&mut self, now: Option<f64>) {
        self.now = now;
    }

    /// Makes the experts' predictions that the last observation classified left owed
    /// ([`StorkTc::observe_deferred`]): called once its outputs are published, so that a
    /// posterior goes out before the step's longest part. Any later input makes them first.
    pub fn predict_owed(&mut self) {
        self.tc.predict_owed();
    }

    /// Counts a message that could not be read at all (`reason` names its topic).
    pub fn count_unreadable(&mut self, reason: RejectReason) {
        self.counters.rejected.add(reason);
    }

    /// Applies the settings that may change while running: decision settings, the
    /// configuration of experts created from now on, the pairing tolerance, automatic grasp
    /// boundaries. Features, names, the precision of predictions and the experts already
    /// learned are left as they are.
    pub fn reconfigure(&mut self, settings: &Settings) {
        let c = settings.classifier();
        self.tc.set_params(c.decision());
        self.tc.set_expert_template(c.expert().clone());
        self.pairing.tolerance = settings.sync_tolerance();
        self.segmenter.auto = settings.auto_grasp();
        self.rules = settings.stamp_rules();
    }

    /// The classifier.
    pub fn classifier(&self) -> &StorkTc {
        &self.tc
    }

    /// The hand profile whose messages it takes.
    pub fn hand(&self) -> &crate::tactile::HandProfile {
        self.features.profile()
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The latest sensor values accepted, for a view of the hand.
    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }

    /// The grasp in progress, if any.
    pub fn active_grasp(&self) -> Option<u64> {
        self.grasps.active.as_ref().map(|a| a.id)
    }

    /// Abandons the grasp in progress, as a node that stops does: no decision, nothing kept for
    /// a label, its held messages dropped. Returns its id.
    pub fn abandon_grasp(&mut self) -> Option<u64> {
        let id = self.grasps.active.take()?.id;
        self.pairing.take_held_after(f64::NEG_INFINITY);
        self.pairing.clear_early();
        self.segmenter.ended();
        self.tc.abort_grasp();
        Some(id)
    }

    /// Counts a refusal and returns it.
    fn count(&mut self, e: InputError) -> InputError {
        self.counters.rejected.add(e.reason());
        e
    }

    fn reject<T>(&mut self, e: InputError) -> Result<T, InputError> {
        Err(self.count(e))
    }

    /// A stamp's seconds, if it is well formed and not too far ahead of the node's clock.
    fn checked_stamp(&self, topic: &'static str, h: &Header) -> Result<f64, InputError> {
        let t = stamp_seconds(topic, h)?;
        check_future(topic, t, self.now, &self.rules)?;
        Ok(t)
    }

    /// A joint state: the configured joints are kept for pairing, and tactile messages held
    /// for it are classified (their posteriors, and refusals, go to `out`).
    pub fn on_joint_state(
        &mut self,
        msg: &JointState,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        let checked = self
            .checked_stamp(JOINTS, &msg.header)
            .and_then(|t| Ok((t, self.input.joint_values(msg)?)))
            .and_then(|(t, values)| {
                let order = self.joint_stamps.order(JOINTS, t, false, &self.rules)?;
                Ok((t, values, order))
            });
        let (t, values, order) = match checked {
            Ok(x) => x,
            Err(e) => return self.reject(e),
        };
        if let Order::Reanchor { from } = order {
            self.counters.reanchored_joint_states += 1;
            self.reanchored(JOINTS, from, t, &msg.header, out);
        }
        self.joint_stamps.accept(t);
        self.sensors.joints_accepted(&values);
        self.pairing.push_joints(t, values);
        self.counters.joint_states += 1;
        self.release_held(false, out);
        Ok(())
    }

    /// After a topic moved to a new time base: what was kept of the old one cannot be paired or
    /// adopted (joint states and held tactile messages stamped beyond `to` and the tolerance are
    /// dropped, the held ones refused as unpaired; the early buffer is emptied), and a grasp that
    /// began on the old one (its START stamped after `to`) ends with what it has (decided, and
    /// kept for a label); one that began on the new one goes on.
    fn reanchored(
        &mut self,
        topic: &'static str,
        from: f64,
        to: f64,
        header: &Header,
        out: &mut Vec<Output>,
    ) {
        let horizon = to + self.pairing.tolerance;
        self.pairing.forget_joints_after(horizon);
        for h in self.pairing.take_held_after(horizon) {
            let e = self.unpaired(stamp_of(&h.header));
            out.push(Output::Refused(e));
        }
        self.pairing.clear_early();
        let old = self.grasps.active.as_ref().filter(|a| a.start > to);
        let mut ended = None;
        if let Some(id) = old.map(|a| a.id) {
            let end = GraspEvent {
                header: header.clone(),
                event: GraspEvent::END,
                grasp_id: id,
            };
            match self.on_grasp_event(&end, out) {
                Ok(()) => {
                    self.counters.grasps_ended_by_jump += 1;
                    ended = Some(id);
                }
                Err(e) => out.push(Output::Refused(e)),
            }
        }
        out.push(Output::Reanchored {
            topic,
            from,
            to,
            ended,
        });
    }

    /// A tactile message: inside a grasp, paired with the joint state closest in time and
    /// classified (a posterior, and an early decision when one is made, go to `out`); outside,
    /// counted.
    pub fn on_tactile(
        &mut self,
        msg: &TactileState,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        let checked = self
            .checked_stamp(TACTILE, &msg.header)
            .and_then(|t| Ok((t, self.input.taxels(msg)?)))
            .and_then(|(t, (taxels, ignored))| {
                let order = self.tactile_stamps.order(TACTILE, t, true, &self.rules)?;
                Ok((t, taxels, ignored, order))
            });
        let (t, taxels, ignored, order) = match checked {
            Ok(x) => x,
            Err(e) => return self.reject(e),
        };
        if let Order::Reanchor { from } = order {
            self.counters.reanchored_tactile_states += 1;
            self.reanchored(TACTILE, from, t, &msg.header, out);
        }
        self.tactile_stamps.accept(t);
        self.sensors
            .taxels_accepted(self.features.profile(), &taxels);
        self.counters.tactile += 1;
        self.counters.ignored_patches += ignored;
        let paired = self.pairing.pair(t);
        // An unpaired message cannot start or end a grasp (nothing is half-applied).
        if self.segmenter.enabled() && paired.is_some() && self.auto_boundary(msg, &taxels, out) {
            return Ok(());
        }
        if self.grasps.active.is_none() {
            self.counters.outside_grasp += 1;
            if let Some(encoders) = paired {
                self.pairing.keep_early(&msg.header, encoders, taxels);
            }
            return Ok(());
        }
        if self.pairing.must_hold(t, paired.is_some()) {
            if let Some(oldest) = self.pairing.hold(&msg.header, taxels) {
                let e = self.unpaired(stamp_of(&oldest.header));
                out.push(Output::Refused(e));
            }
            self.release_held(false, out);
            return Ok(());
        }
        let Some(encoders) = paired else {
            return Err(self.unpaired(t));
        };
        self.classify(&msg.header, encoders, taxels, out)
    }

    /// Counts and returns the refusal of a tactile message stamped `stamp` without a joint
    /// state within the tolerance.
    fn unpaired(&mut self, stamp: f64) -> InputError {
        let tolerance = self.pairing.tolerance;
        self.count(InputError::Unpaired { stamp, tolerance })
    }

    /// Classifies the held messages that found their joint state, oldest first, and refuses
    /// those that cannot find one any more (all that wait, when `settle`); stops at the first
    /// that may still find one.
    fn release_held(&mut self, settle: bool, out: &mut Vec<Output>) {
        while let Some(r) = self.pairing.release(settle) {
            let result = match r {
                Released::Paired(h, encoders) => self.classify(&h.header, encoders, h.taxels, out),
                Released::Unpaired(h) => Err(self.unpaired(stamp_of(&h.header))),
            };
            if let Err(e) = result {
                out.push(Output::Refused(e));
            }
        }
    }

    /// Classifies the kept messages stamped at or after `start` in the grasp just started
    /// (none when `start` is zero), and forgets all kept messages.
    fn adopt_early(&mut self, start: f64, out: &mut Vec<Output>) {
        let early = self.pairing.take_early();
        if start > 0.0 {
            for e in early.iter().filter(|e| stamp_of(&e.header) >= start) {
                // No longer outside a grasp: classified, or refused (and reported) as held
                // messages are.
                self.counters.outside_grasp -= 1;
                match self.classify(&e.header, e.encoders.clone(), e.taxels.clone(), out) {
                    Ok(()) => self.counters.adopted += 1,
                    Err(err) => out.push(Output::Refused(err)),
                }
            }
        }
        self.pairing.restore_early(early);
    }

    /// One observation of the active grasp: features, classifier step, posterior (and an early
    /// decision when one is made) to `out`.
    fn classify(
        &mut self,
        header: &Header,
        encoders: Encoders,
        taxels: Taxels,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        let o = match self.features.observe(&RawSlice { encoders, taxels }) {
            Ok(o) => o,
            Err(e) => return self.reject(e.into()),
        };
        let step = match self.tc.observe_deferred(&o) {
            Ok(s) => s,
            Err(e) => return self.reject(e.into()),
        };
        self.counters.observations += 1;
        let active = self.grasps.active.as_mut().expect("a grasp is active");
        let grasp_id = active.id;
        active.decided |= step.early_decision.is_some();
        let decided = active.decided;
        let (best_class, confidence) = match step.best {
            Some((c, p)) => (self.tc.classes().nth(c).unwrap_or("").to_string(), p),
            None => (String::new(), 0.0),
        };
        // The filter's last hypothesis, when weighed, is the new object: only the taught
        // classes' entries are published per class.
        let probabilities = self.tc.class_posterior().to_vec();
        let log_likelihoods = self.tc.class_log_likelihoods().to_vec();
        out.push(Output::Posterior(ClassPosterior {
            header: header.clone(),
            grasp_id,
            step: step.step,
            classes: self.tc.classes().map(str::to_string).collect(),
            probabilities,
            new_probability: step.new_probability,
            log_likelihoods,
            best_class,
            confidence,
            decided,
            novelty: self.tc.novelty().unwrap_or(0.0),
        }));
        if let Some(d) = step.early_decision {
            out.push(Output::Decision(decision_msg(header, grasp_id, &d)));
        }
        Ok(())
    }

    /// Automatic boundaries for one paired tactile message: starts a grasp on contact; ends an
    /// automatic grasp on release or when the encoders stayed still. Returns whether the
    /// message ended a grasp (and is not an observation of it).
    fn auto_boundary(
        &mut self,
        msg: &TactileState,
        taxels: &Taxels,
        out: &mut Vec<Output>,
    ) -> bool {
        let peak = self.features.peak_pressure(taxels);
        let active = self.grasps.active.as_ref().map(|a| (a.id, a.automatic));
        let header = &msg.header;
        match self
            .segmenter
            .boundary(stamp_of(header), peak, self.pairing.latest_joints(), active)
        {
            Boundary::None => false,
            Boundary::Start => {
                // Contact starts the grasp at this message: nothing earlier belongs to it.
                self.pairing.clear_early();
                let start = GraspEvent {
                    header: header.clone(),
                    event: GraspEvent::START,
                    grasp_id: 0,
                };
                if self.on_grasp_event(&start, out).is_ok() {
                    if let Some(a) = &mut self.grasps.active {
                        a.automatic = true;
                    }
                }
                false
            }
            Boundary::End(id) => {
                let end = GraspEvent {
                    header: header.clone(),
                    event: GraspEvent::END,
                    grasp_id: id,
                };
                let ended = self.on_grasp_event(&end, out).is_ok();
                self.segmenter.ended_automatically(peak);
                ended
            }
        }
    }

    /// A grasp event: START begins a grasp (id 0 = the next free id), END decides it (the
    /// decision goes to `out`, then a label request when the decision is passed or novel) and
    /// keeps it for a label.
    pub fn on_grasp_event(
        &mut self,
        msg: &GraspEvent,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        if let Err(e) = self.checked_stamp(EVENTS, &msg.header) {
            return self.reject(e);
        }
        match msg.event {
            GraspEvent::START => {
                let id = match self.grasps.start_id(msg.grasp_id) {
                    Ok(id) => id,
                    Err(e) => return self.reject(e),
                };
                if let Err(e) = self.tc.start_grasp() {
                    return self.reject(e.into());
                }
                self.grasps.begin(id, stamp_of(&msg.header));
                self.segmenter.started();
                self.features.start_grasp();
                self.adopt_early(stamp_of(&msg.header), out);
                Ok(())
            }
            GraspEvent::END => {
                let id = match self.grasps.end_id(msg.grasp_id) {
                    Ok(id) => id,
                    Err(e) => return self.reject(e),
                };
                // The grasp's held messages are settled before it is decided.
                self.release_held(true, out);
                self.grasps.active = None;
                self.segmenter.ended();
                let (decision, record) = match self.tc.end_grasp() {
                    Ok(r) => r,
                    Err(e) => return self.reject(e.into()),
                };
                self.counters.grasps += 1;
                out.push(Output::Decision(decision_msg(&msg.header, id, &decision)));
                if let Some(request) = label_request(&msg.header, id, &decision) {
                    out.push(Output::LabelRequest(request));
                }
                self.grasps.finish(id, record);
                Ok(())
            }
            other => self.reject(InputError::UnknownEvent(other)),
        }
    }

    /// Grasps finished since the pipeline was made (a count that never goes back).
    pub fn grasps_finished(&self) -> u64 {
        self.counters.grasps
    }

    /// The most recent finished grasp kept: its id and record.
    pub fn last_finished(&self) -> Option<(u64, &GraspRecord)> {
        self.grasps.last_finished().map(|f| (f.id, &f.record))
    }

    /// Keeps a finished grasp from before a restart, for a label (`label`: it was labelled
    /// already, so a repeated label is recognised); ids given from now on continue after it.
    /// Grasps are restored oldest first; beyond `node.finished_grasps_kept` the oldest go.
    pub fn restore_finished(&mut self, id: u64, record: GraspRecord, label: Option<String>) {
        self.grasps.restore(id, record, label);
    }

    /// The classes, grasps learned and basis vectors.
    pub fn list_classes(&self) -> ListClassesResponse {
        let experts = self.tc.registry().experts();
        ListClassesResponse {
            success: true,
            message: format!("{} classes", experts.len()),
            classes: experts.iter().map(|e| e.name().to_string()).collect(),
            grasps_learned: experts.iter().map(|e| e.grasps_learned()).collect(),
            basis_vectors: experts.iter().map(|e| e.model().n_basis() as u32).collect(),
        }
    }

    /// Whether a class exists.
    pub fn has_class(&self, label: &str) -> bool {
        self.tc.registry().index_of(label).is_some()
    }

    /// Forgets a class (not during a grasp).
    pub fn forget(&mut self, label: &str) -> Result<Expert, ClassifyError> {
        self.tc.forget(label)
    }
}
