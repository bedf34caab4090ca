//! The labelling station in the browser: what a person by the robot sees (the grasp in progress,
//! the decisions, the classes) and the teaching they send back.
//!
//! The task that owns the [`NodeCore`] (the node's event loop, or a live replay) keeps a
//! [`Feed`]: it writes the latest state into two `watch` channels ([`Live`]: the grasp in
//! progress, rewritten in place at every message; [`Board`]: the decision log and the classes,
//! at every decision and label) and never waits for a page. The HTTP server (`server`, with the `dashboard` feature) runs on
//! its own thread, reads the channels at most 100 ms apart per page, and sends
//! teaching to the owner as [`Command`]s, which [`serve_command`] carries out exactly as the
//! node's services do.

mod commands;
mod layout;
pub mod live;
#[cfg(feature = "dashboard")]
pub mod server;

use crate::interface::msg::ListClassesResponse;
use crate::node::{LabelRefused, Learned, Observer};
use crate::pipeline::{Output, Sensors};
use crate::tactile::HandProfile;
pub use commands::{log_label, next_command, serve_command, Command};
pub use layout::{project, PatchLayout};
use serde::Serialize;
use std::collections::VecDeque;
use tokio::sync::{mpsc, watch};

/// Decisions the board keeps, newest first.
pub const LOG_KEPT: usize = 100;
/// Labelled grasps of known classes in the accuracy chart.
pub const ACCURACY_KEPT: usize = 50;
/// Commands that may wait for the owner.
pub const COMMAND_QUEUE: usize = 16;

/// An early decision, as the page shows it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Early {
    /// The class.
    pub label: String,
    /// Its posterior probability.
    pub confidence: f64,
    /// Observations seen when it was made.
    pub steps: u32,
}

/// One fingertip's taxels in the latest tactile message.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PatchView {
    /// Patch name.
    pub name: String,
    /// Pressures by the patch's convention (0 = untouched).
    pub values: Vec<f32>,
    /// The pressures its heat map spans, `[low, high]`: the profile's pressure range, else the
    /// lowest to the highest pressure seen on the patch so far (so a fingertip at rest, whose
    /// taxels read a little above 0, is drawn cold and a press hot).
    pub scale: [f32; 2],
    /// Whether a message has set the running scale.
    #[serde(skip)]
    seen: bool,
}

/// One joint's latest position.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct JointView {
    /// Joint name.
    pub name: String,
    /// Position.
    pub position: f64,
}

/// The grasp in progress (or the last one), rewritten at every message.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Live {
    /// The grasp the posterior belongs to.
    pub grasp_id: Option<u64>,
    /// Whether it is in progress.
    pub active: bool,
    /// Its observations so far.
    pub step: u32,
    /// Taught classes, in posterior order.
    pub classes: Vec<String>,
    /// Posterior probability of each taught class.
    pub probabilities: Vec<f64>,
    /// Posterior probability of an object not yet taught (the page's "new object" bar).
    pub new_probability: f64,
    /// Most probable taught class.
    pub best_class: String,
    /// Its probability.
    pub confidence: f64,
    /// The running novelty z-score.
    pub novelty: f64,
    /// The confidence a decision needs.
    pub threshold: f64,
    /// The early decision of the grasp, once made.
    pub early: Option<Early>,
    /// The latest taxels, one entry per patch.
    pub patches: Vec<PatchView>,
    /// The latest joint positions.
    pub joints: Vec<JointView>,
    /// Sensor messages seen.
    pub sensor_messages: u64,
}

/// One grasp's decision in the log.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Entry {
    /// The grasp.
    pub grasp_id: u64,
    /// The class decided at its end ("" when no class is known).
    pub label: String,
    /// Its posterior probability.
    pub confidence: f64,
    /// Below the threshold, or novel: the classifier passes.
    pub passed: bool,
    /// Looks like an object never taught.
    pub novel: bool,
    /// Posterior probability of an object not yet taught at the grasp's end.
    pub new_probability: f64,
    /// Observations of the grasp.
    pub steps: u32,
    /// The early decision, if one was made.
    pub early: Option<Early>,
    /// The label taught.
    pub truth: Option<String>,
    /// Whether the decision was right (`None`: not labelled, or the label created the class).
    pub correct: Option<bool>,
    /// Whether its label created a class.
    pub created: bool,
    /// In a replay, the label the bag recorded.
    pub recorded: Option<String>,
    /// The grasp's label was requested (`stork/label_request`) and is not taught yet, and the
    /// grasp is still kept for a label.
    pub needs_label: bool,
    /// Why its label was requested, if it was.
    pub label_request: Option<String>,
    /// Still among the finished grasps the node keeps for a label.
    pub labellable: bool,
}

/// One class as the page lists it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ClassView {
    /// Class name.
    pub name: String,
    /// Grasps learned.
    pub grasps_learned: u32,
    /// Basis vectors of its expert.
    pub basis_vectors: u32,
    /// When it last learned a grasp while this process ran (Unix seconds).
    pub updated: Option<f64>,
}

/// A labelled grasp of a known class, for the accuracy chart.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ScoredGrasp {
    /// The grasp.
    pub grasp_id: u64,
    /// Whether its decision was right.
    pub correct: bool,
}

/// What changes at decisions and labels.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Board {
    /// `node` or `replay`.
    pub source: &'static str,
    /// The hand profile.
    pub hand: String,
    /// How each patch's taxels are laid out, in the profile's order.
    pub patches: Vec<PatchLayout>,
    /// The confidence a decision needs.
    pub threshold: f64,
    /// Where the experts are saved.
    pub model_dir: String,
    /// Decisions, newest first (at most [`LOG_KEPT`]).
    pub log: VecDeque<Entry>,
    /// The classes.
    pub classes: Vec<ClassView>,
    /// The last labelled grasps of known classes, oldest first (at most [`ACCURACY_KEPT`]).
    pub accuracy: VecDeque<ScoredGrasp>,
    /// A replay paused until this grasp is labelled.
    pub waiting_for_label: Option<u64>,
    /// A replay has played every grasp (the page keeps serving).
    pub finished: bool,
}

/// The reading ends of a [`Feed`], for the server.
#[derive(Clone, Debug)]
pub struct Watchers {
    /// The grasp in progress.
    pub live: watch::Receiver<Live>,
    /// The log and the classes.
    pub board: watch::Receiver<Board>,
}

/// Where a run's state is written for the pages, and the commands they send.
#[derive(Debug)]
pub struct Station {
    /// The state written for the pages.
    pub feed: Feed,
    /// Teaching from the pages.
    pub commands: mpsc::Receiver<Command>,
}

/// The owner's writing end: every method is cheap and never waits for a page.
#[derive(Debug)]
pub struct Feed {
    live: watch::Sender<Live>,
    board: watch::Sender<Board>,
    /// Finished grasps the node keeps for a label (`node.finished_grasps_kept`).
    kept: usize,
    /// The profile's joints, in order.
    joint_names: Vec<String>,
    /// The profile's patches, in order.
    patch_names: Vec<String>,
    /// Each patch's pressure range, if the profile gives one.
    pressure_ranges: Vec<Option<(f64, f64)>>,
}

impl Feed {
    /// A feed for a run of `source` (`node` or `replay`) on `hand`, keeping `kept` finished
    /// grasps for a label, with the decision threshold, the model directory and the classes
    /// known at start.
    pub fn new(
        source: &'static str,
        hand: &HandProfile,
        kept: usize,
        threshold: f64,
        model_dir: String,
        classes: &ListClassesResponse,
    ) -> (Self, Watchers) {
        let live = Live {
            threshold,
            ..Live::default()
        };
        let mut board = Board {
            source,
            hand: hand.layout().to_string(),
            patches: hand
                .patches()
                .iter()
                .map(|p| PatchLayout {
                    name: p.name.clone(),
                    positions: p.positions.as_deref().map(project),
                })
                .collect(),
            threshold,
            model_dir,
            ..Board::default()
        };
        board.classes = class_views(classes, &[], None);
        let (live_tx, live_rx) = watch::channel(live);
        let (board_tx, board_rx) = watch::channel(board);
        (
            Self {
                live: live_tx,
                board: board_tx,
                kept,
                joint_names: hand.joints().to_vec(),
                patch_names: hand.patches().iter().map(|p| p.name.clone()).collect(),
                pressure_ranges: hand.patches().iter().map(|p| p.pressure_range).collect(),
            },
            Watchers {
                live: live_rx,
                board: board_rx,
            },
        )
    }

    /// The latest state, as a page would read it now.
    pub fn snapshot(&self) -> (Live, Board) {
        (self.live.borrow().clone(), self.board.borrow().clone())
    }

    /// The latest accepted sensor values (checked by the pipeline, in the profile's order, each
    /// patch's pressures under its convention) become the latest (in place, no allocation once
    /// sized).
    pub fn sensors(&self, sensors: &Sensors) {
        self.show(sensors.messages(), sensors.joints(), sensors.pressures());
    }

    /// The sensor values after `messages` accepted messages become the latest.
    fn show(&self, messages: u64, joints: &[f64], pressures: &[Vec<f64>]) {
        self.live.send_if_modified(|l| {
            if l.sensor_messages == messages {
                return false;
            }
            l.sensor_messages = messages;
            l.joints.resize_with(joints.len(), JointView::default);
            for ((j, &position), name) in l.joints.iter_mut().zip(joints).zip(&self.joint_names) {
                if &j.name != name {
                    j.name.clone_from(name);
                }
                j.position = position;
            }
            l.patches.resize_with(pressures.len(), PatchView::default);
            for (((p, pressures), name), range) in l
                .patches
                .iter_mut()
                .zip(pressures)
                .zip(&self.patch_names)
                .zip(&self.pressure_ranges)
            {
                if &p.name != name {
                    p.name.clone_from(name);
                }
                p.values.clear();
                p.values.extend(pressures.iter().map(|&v| v as f32));
                p.scale = match *range {
                    Some((low, high)) => [low as f32, high as f32],
                    None if p.values.is_empty() => p.scale,
                    None => {
                        let [mut low, mut high] = p.scale;
                        if !p.seen {
                            (low, high) = (f32::INFINITY, f32::NEG_INFINITY);
                            p.seen = true;
                        }
                        for &v in &p.values {
                            (low, high) = (low.min(v), high.max(v));
                        }
                        [low, high]
                    }
                };
            }
            true
        });
    }

    /// The outputs of one input: posteriors update the grasp in progress, decisions the log,
    /// label requests mark their grasp's entry as needing a label.
    pub fn outputs(&self, out: &[Output]) {
        for o in out {
            match o {
                Output::Posterior(p) => self.live.send_modify(|l| {
                    if l.grasp_id != Some(p.grasp_id) {
                        l.early = None;
                    }
                    l.grasp_id = Some(p.grasp_id);
                    l.active = true;
                    l.step = p.step;
                    l.classes.clone_from(&p.classes);
                    l.probabilities.clone_from(&p.probabilities);
                    l.new_probability = p.new_probability;
                    l.best_class.clone_from(&p.best_class);
                    l.confidence = p.confidence;
                    l.novelty = p.novelty;
                }),
                Output::Decision(d) if d.early => {
                    let early = Early {
                        label: d.label.clone(),
                        confidence: d.confidence,
                        steps: d.steps,
                    };
                    self.live.send_modify(|l| {
                        if l.grasp_id == Some(d.grasp_id) {
                            l.early = Some(early.clone());
                        }
                    });
                    self.board.send_if_modified(|b| {
                        b.log
                            .iter_mut()
                            .find(|e| e.grasp_id == d.grasp_id)
                            .map(|e| e.early = Some(early))
                            .is_some()
                    });
                }
                Output::Decision(d) => {
                    let early = {
                        let l = self.live.borrow();
                        l.early.clone().filter(|_| l.grasp_id == Some(d.grasp_id))
                    };
                    self.live.send_modify(|l| {
                        if l.grasp_id == Some(d.grasp_id) {
                            l.active = false;
                            l.step = d.steps;
                        }
                    });
                    self.board.send_modify(|b| {
                        b.log.retain(|e| e.grasp_id != d.grasp_id);
                        b.log.push_front(Entry {
                            grasp_id: d.grasp_id,
                            label: d.label.clone(),
                            confidence: d.confidence,
                            passed: d.passed,
                            novel: d.novel,
                            new_probability: d.new_probability,
                            steps: d.steps,
                            early,
                            labellable: true,
                            ..Entry::default()
                        });
                        b.log.truncate(LOG_KEPT);
                        // Beyond the grasps the node keeps, a label would be refused.
                        for e in b.log.iter_mut().skip(self.kept) {
                            e.labellable = false;
                            e.needs_label = false;
                        }
                    });
                }
                Output::LabelRequest(r) => {
                    self.board.send_if_modified(|b| {
                        b.log
                            .iter_mut()
                            .find(|e| e.grasp_id == r.grasp_id)
                            .map(|e| {
                                e.label_request = Some(r.reason.clone());
                                e.needs_label = e.truth.is_none() && e.labellable;
                            })
                            .is_some()
                    });
                }
                Output::Refused(_) | Output::Reanchored { .. } => {}
            }
        }
    }

    /// A label learned (or refused, which changes nothing on the board) at `now` (seconds since
    /// the epoch); `classes` is the classifier's list afterwards.
    pub fn labelled(
        &self,
        result: &Result<Learned, LabelRefused>,
        classes: &ListClassesResponse,
        now: f64,
    ) {
        let Ok(l) = result else { return };
        self.board.send_modify(|b| {
            if let Some(e) = b.log.iter_mut().find(|e| e.grasp_id == l.grasp) {
                e.truth = Some(l.label.clone());
                e.created = l.created;
                e.needs_label = false;
                if !l.created {
                    let correct = e.label == l.label;
                    e.correct = Some(correct);
                    b.accuracy.push_back(ScoredGrasp {
                        grasp_id: l.grasp,
                        correct,
                    });
                    while b.accuracy.len() > ACCURACY_KEPT {
                        b.accuracy.pop_front();
                    }
                }
            }
            if b.waiting_for_label == Some(l.grasp) {
                b.waiting_for_label = None;
            }
            b.classes = class_views(classes, &b.classes, Some((&l.label, now)));
        });
    }

    /// The classes changed another way (a class forgotten).
    pub fn classes(&self, classes: &ListClassesResponse) {
        self.board
            .send_modify(|b| b.classes = class_views(classes, &b.classes, None));
    }

    /// In a replay, the label the bag recorded for a grasp.
    pub fn recorded(&self, grasp_id: u64, label: &str) {
        self.board.send_if_modified(|b| {
            b.log
                .iter_mut()
                .find(|e| e.grasp_id == grasp_id)
                .map(|e| e.recorded = Some(label.to_string()))
                .is_some()
        });
    }

    /// A replay waits for this grasp's label (or no longer waits).
    pub fn waiting_for_label(&self, grasp_id: Option<u64>) {
        self.board.send_modify(|b| b.waiting_for_label = grasp_id);
    }

    /// A replay has played every grasp.
    pub fn finished(&self) {
        self.board.send_modify(|b| b.finished = true);
    }

    /// The decision threshold changed.
    pub fn threshold(&self, threshold: f64) {
        self.live.send_if_modified(|l| {
            let changed = l.threshold != threshold;
            l.threshold = threshold;
            changed
        });
        self.board.send_if_modified(|b| {
            let changed = b.threshold != threshold;
            b.threshold = threshold;
            changed
        });
    }
}

/// The classes of `list`, each with the update time it had in `previous`, or `learned`'s
/// (class, time) for the class that has just learned.
fn class_views(
    list: &ListClassesResponse,
    previous: &[ClassView],
    learned: Option<(&str, f64)>,
) -> Vec<ClassView> {
    list.classes
        .iter()
        .enumerate()
        .map(|(i, name)| ClassView {
            name: name.clone(),
            grasps_learned: list.grasps_learned.get(i).copied().unwrap_or(0),
            basis_vectors: list.basis_vectors.get(i).copied().unwrap_or(0),
            updated: match learned {
                Some((n, t)) if n == name => Some(t),
                _ => previous
                    .iter()
                    .find(|c| &c.name == name)
                    .and_then(|c| c.updated),
            },
        })
        .collect()
}

impl Observer for Feed {
    fn taken(&self, sensors: &Sensors, out: &[Output]) {
        self.sensors(sensors);
        self.outputs(out);
    }

    fn labelled(
        &self,
        result: &Result<Learned, LabelRefused>,
        classes: &ListClassesResponse,
        now: f64,
    ) {
        Feed::labelled(self, result, classes, now);
    }

    fn forgot(&self, classes: &ListClassesResponse) {
        self.classes(classes);
    }
}

#[cfg(test)]
mod tests;
