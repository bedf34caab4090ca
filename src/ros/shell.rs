//! The state the event loop of `stork node` owns, and its handlers: inputs taken by the core,
//! outputs published (with the classify action's feedback and results and the markers), goal,
//! cancel and result requests, lifecycle transitions and the station's commands. The loop itself,
//! its `select!` over every input, is [`super::event_loop`].

use super::action::{ClassifyServer, GoalRequest};
use super::dds::{publisher, qos, subscribe, subscribe_as, RosError};
use super::event_loop::Opener;
use super::lifecycle::LifecycleEntities;
use crate::clock::system_now;
use crate::config::{Config, RawConfig};
use crate::dashboard::{serve_command, Command, Feed};
use crate::interface::lifecycle::ChangeStateResponse;
use crate::interface::msg::{
    ForgetClassResponse, GraspEvent, Header, LabelFeedbackResponse, ListClassesResponse, Time,
};
use crate::interface::{
    DECISION, GRASP_EVENT, JOINT_STATES, LABEL_REQUEST, MARKERS, POSTERIOR, TACTILE_STATES,
};
use crate::node::diagnostics::Diagnostics;
use crate::node::lifecycle::{Lifecycle, Outcome, State, Transition};
use crate::node::markers::{markers, PatchView};
use crate::node::ros_args::USE_SIM_TIME;
use crate::node::store::ModelStore;
use crate::node::{NodeCore, Observer};
use crate::pipeline::{Input, Output};
use ros2_client::{Gid, Node, ParameterValue, Publisher, Subscription};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Entities of an active node: the inputs, and the outputs.
pub(super) struct Active {
    pub(super) joints: Subscription<crate::interface::msg::JointState>,
    pub(super) tactile: Subscription<crate::interface::msg::TactileState>,
    pub(super) events: Subscription<crate::interface::msg::GraspEvent>,
    pub(super) posterior_pub: Publisher<crate::interface::msg::ClassPosterior>,
    pub(super) decision_pub: Publisher<crate::interface::msg::GraspDecision>,
    pub(super) label_request_pub: Publisher<crate::interface::msg::LabelRequest>,
    pub(super) markers_pub: Publisher<crate::interface::markers::MarkerArray>,
}

impl Active {
    pub(super) fn new(node: &mut Node, config: &Config) -> Result<Self, RosError> {
        let ns = config.node().namespace();
        let sensor = config.node().sensor_qos();
        let tactile = (config.node().tactile_type().package(), "TactileState");
        Ok(Self {
            joints: subscribe(node, ns, &JOINT_STATES, &qos(JOINT_STATES.qos, sensor))?,
            tactile: subscribe_as(
                node,
                ns,
                &TACTILE_STATES,
                &qos(TACTILE_STATES.qos, sensor),
                tactile,
            )?,
            events: subscribe(node, ns, &GRASP_EVENT, &qos(GRASP_EVENT.qos, sensor))?,
            posterior_pub: publisher(node, ns, &POSTERIOR, &qos(POSTERIOR.qos, sensor))?,
            decision_pub: publisher(node, ns, &DECISION, &qos(DECISION.qos, sensor))?,
            label_request_pub: publisher(
                node,
                ns,
                &LABEL_REQUEST,
                &qos(LABEL_REQUEST.qos, sensor),
            )?,
            markers_pub: publisher(node, ns, &MARKERS, &qos(MARKERS.qos, sensor))?,
        })
    }
}

/// The loop's state: the node, its core (once configured), its entities of the active state,
/// its lifecycle (when managed), the action's goals and what the loop keeps between turns.
pub(super) struct Shell<'a> {
    pub(super) node: &'a mut Node,
    pub(super) config: Config,
    pub(super) core: Option<NodeCore<ModelStore>>,
    pub(super) active: Option<Active>,
    pub(super) life: Option<Lifecycle>,
    pub(super) action: ClassifyServer,
    pub(super) feed: Option<&'a Feed>,
    pub(super) open: Opener,
    /// The configuration as written, with the parameters set since.
    pub(super) current: Arc<Mutex<RawConfig>>,
    pub(super) rosout: log::Level,
    pub(super) diag: Diagnostics<Gid>,
    /// The diagnostics' monotonic clock: seconds since the loop started.
    pub(super) started: Instant,
    pub(super) clock: NodeClock,
    pub(super) out: Vec<Output>,
}

/// Why the node's services refuse while it is not active.
pub(super) fn not_active(state: State) -> String {
    format!("the node is {state}: it serves this only while active (stork/change_state)")
}

impl Shell<'_> {
    /// The lifecycle state (active for a plain node).
    pub(super) fn state(&self) -> State {
        self.life.as_ref().map_or(State::Active, Lifecycle::state)
    }

    /// The core, while the node is active.
    pub(super) fn serving(&mut self) -> Result<&mut NodeCore<ModelStore>, String> {
        let state = self.state();
        match (&mut self.core, state) {
            (Some(core), State::Active) => Ok(core),
            _ => Err(not_active(state)),
        }
    }

    pub(super) fn now(&self) -> Option<f64> {
        self.clock.now()
    }

    /// A sensor or grasp-event input taken by the core (refusals logged as `what`); dropped
    /// while the node is not active.
    pub(super) fn take(&mut self, input: Input<'_>, what: &str) -> bool {
        let now = self.clock.now();
        if self.state() != State::Active {
            return false;
        }
        let Some(core) = self.core.as_mut() else {
            return false;
        };
        core.set_clock(now);
        match core.take(input, &mut self.out) {
            Ok(()) => true,
            Err(e) => {
                say!(self, Warn, "{what} refused: {e}");
                false
            }
        }
    }

    /// The markers of the posterior `p`.
    pub(super) fn markers_of(
        &self,
        p: &crate::interface::msg::ClassPosterior,
    ) -> Option<crate::interface::markers::MarkerArray> {
        let core = self.core.as_ref()?;
        let pressures = core.pipeline().sensors().pressures();
        let hand = self.config.features().hand();
        let views: Vec<PatchView<'_>> = hand
            .patches()
            .iter()
            .zip(pressures)
            .filter_map(|(patch, pressures)| {
                let positions = patch.positions.as_deref()?;
                // The configured range, else the message's lowest to highest pressure.
                let span = patch.pressure_range.unwrap_or_else(|| {
                    pressures
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &p| {
                            (lo.min(p), hi.max(p))
                        })
                });
                Some(PatchView {
                    name: &patch.name,
                    positions,
                    pressures,
                    span,
                })
            })
            .collect();
        Some(markers(self.config.node().marker_frame(), p, &views))
    }

    /// Publishes the outputs taken (and logs the refusals and re-anchorings among them), feeds
    /// the action its goal's posteriors and decision, and ends the goal's grasp at its step
    /// limit or a cancel.
    pub(super) async fn publish(&mut self) {
        loop {
            let mut end_grasp = None;
            let out = std::mem::take(&mut self.out);
            for o in &out {
                self.publish_one(o, &mut end_grasp).await;
            }
            self.out = out;
            self.out.clear();
            let Some(grasp) = end_grasp else { break };
            let end = GraspEvent {
                header: self.header(),
                event: GraspEvent::END,
                grasp_id: grasp,
            };
            self.take(Input::GraspEvent(&end), "the classify goal's END");
            if let (Some(f), Some(core)) = (self.feed, self.core.as_ref()) {
                f.taken(core.pipeline().sensors(), &self.out);
            }
        }
    }

    pub(super) async fn publish_one(&mut self, o: &Output, end_grasp: &mut Option<u64>) {
        let Some(active) = self.active.as_ref() else {
            return;
        };
        let sent = match o {
            Output::Posterior(m) => {
                if let Some(p) = self.action.goals.posterior(m) {
                    if let Err(e) = self.action.feedback(p.goal, m) {
                        say!(self, Warn, "{e}");
                    }
                    if p.limit_reached {
                        *end_grasp = Some(m.grasp_id);
                    }
                }
                if let Some(markers) = self.markers_of(m) {
                    if let Err(e) = active.markers_pub.async_publish(markers).await {
                        say!(self, Warn, "markers not published: {e:?}");
                    }
                }
                active
                    .posterior_pub
                    .async_publish(m.clone())
                    .await
                    .map_err(|e| format!("{e:?}"))
            }
            Output::Refused(e) => {
                say!(self, Warn, "tactile state refused: {e}");
                Ok(())
            }
            Output::Reanchored {
                topic,
                from,
                to,
                ended,
            } => {
                let ended = ended
                    .map(|g| format!("; grasp {g}, begun before, ended there"))
                    .unwrap_or_default();
                say!(self, Warn, "{topic} stamps jumped back from {from:.6} s to {to:.6} s: following the new time base{ended}");
                Ok(())
            }
            Output::Decision(d) => {
                say!(
                    self,
                    Info,
                    "grasp {}: {:?} ({:.3}{}{}{})",
                    d.grasp_id,
                    d.label,
                    d.confidence,
                    if d.early { ", early" } else { "" },
                    if d.passed { ", pass" } else { "" },
                    if d.novel { ", novel" } else { "" }
                );
                let replies = self.action.goals.decision(d);
                let sent = active
                    .decision_pub
                    .async_publish(d.clone())
                    .await
                    .map_err(|e| format!("{e:?}"));
                if let Some(replies) = replies {
                    let r = self
                        .action
                        .send(replies)
                        .and_then(|()| self.action.publish_statuses());
                    if let Err(e) = r {
                        say!(self, Warn, "{e}");
                    }
                }
                sent
            }
            Output::LabelRequest(r) => active
                .label_request_pub
                .async_publish(r.clone())
                .await
                .map_err(|e| format!("{e:?}")),
        };
        if let Err(e) = sent {
            say!(self, Warn, "not published: {e}");
        }
    }

    /// A header stamped by the node's clock (0 with simulated time before the first `/clock`).
    pub(super) fn header(&self) -> Header {
        Header {
            stamp: Time::from_secs_f64(self.now().unwrap_or(0.0)),
            frame_id: String::new(),
        }
    }

    /// A goal request: accepted and its grasp opened, or rejected with the reason logged.
    pub(super) fn offer(&mut self, g: &GoalRequest) {
        let in_progress = self.core.as_ref().and_then(|c| c.pipeline().active_grasp());
        let state = self.state();
        let checked = self
            .action
            .goals
            .check(
                state == State::Active && self.core.is_some(),
                state.label(),
                in_progress,
            )
            .and_then(|()| {
                let start = GraspEvent {
                    header: self.header(),
                    event: GraspEvent::START,
                    grasp_id: 0,
                };
                let core = self.core.as_mut().expect("active");
                core.set_clock(self.clock.now());
                core.take(Input::GraspEvent(&start), &mut self.out)
                    .map_err(|e| crate::node::classify::GoalRefused::Start(e.to_string()))?;
                Ok(core.pipeline().active_grasp().expect("a grasp started"))
            });
        let accepted_at = Time::from_secs_f64(self.now().unwrap_or_else(system_now));
        let hex = crate::node::classify::hex(&g.id);
        match checked {
            Ok(grasp) => {
                self.action
                    .goals
                    .open(g.id, grasp, g.goal.max_steps, accepted_at.clone());
                let r = self
                    .action
                    .answer_goal(g, true, &accepted_at)
                    .and_then(|()| self.action.publish_statuses());
                if let Err(e) = r {
                    say!(self, Warn, "{e}");
                }
                say!(self, Info, "classify goal {hex} accepted: grasp {grasp}");
            }
            Err(reason) => {
                // The action protocol's answer has no reason: it goes to the log and /rosout.
                say!(self, Info, "classify goal {hex} rejected: {reason}");
                if let Err(e) = self.action.answer_goal(g, false, &accepted_at) {
                    say!(self, Warn, "{e}");
                }
            }
        }
    }

    /// Aborts the open goal (its grasp was abandoned).
    pub(super) fn abort_goal(&mut self) {
        let replies = self.action.goals.abandoned();
        let r = self
            .action
            .send(replies)
            .and_then(|()| self.action.publish_statuses());
        if let Err(e) = r {
            log::warn!("{e}");
        }
    }

    /// Takes the action's goal, cancel and result requests that have arrived.
    pub(super) async fn serve_action(&mut self) {
        loop {
            match self.action.take_goal() {
                Ok(Some(g)) => self.offer(&g),
                Ok(None) => break,
                Err(e) => {
                    say!(self, Warn, "{e}");
                    break;
                }
            }
        }
        match self.action.serve_cancels() {
            Ok(true) => {
                if let Some(grasp) = self.action.goals.open_grasp() {
                    let end = GraspEvent {
                        header: self.header(),
                        event: GraspEvent::END,
                        grasp_id: grasp,
                    };
                    self.take(Input::GraspEvent(&end), "the canceled goal's END");
                }
            }
            Ok(false) => {}
            Err(e) => say!(self, Warn, "{e}"),
        }
        if let Err(e) = self.action.serve_results() {
            say!(self, Warn, "{e}");
        }
        if let (Some(f), Some(core)) = (self.feed, self.core.as_ref()) {
            if !self.out.is_empty() {
                f.taken(core.pipeline().sensors(), &self.out);
            }
        }
        self.publish().await;
    }

    /// Abandons the grasp in progress and its goal (input is dropped from now on, as the node
    /// is not active).
    pub(super) fn stop_taking_input(&mut self) {
        if let Some(id) = self.core.as_mut().and_then(NodeCore::abandon_grasp) {
            say!(
                self,
                Info,
                "grasp {id} abandoned: the node is no longer active"
            );
        }
        self.abort_goal();
    }

    /// The work of the transition `t` (the node is in its transition state).
    pub(super) fn work(&mut self, t: &Transition) -> Outcome {
        match (t.start, t.goal, self.state()) {
            (_, _, State::Configuring) => {
                let raw = match self.current.lock() {
                    Ok(r) => r.clone(),
                    Err(_) => return Outcome::Error,
                };
                let config = match raw.validate() {
                    Ok(c) => c,
                    Err(e) => {
                        say!(self, Warn, "configure failed: {e}");
                        return Outcome::Failure;
                    }
                };
                match (self.open)(&config) {
                    Ok(core) => {
                        if let Some(f) = self.feed {
                            f.classes(&core.list());
                        }
                        say!(
                            self,
                            Info,
                            "configured: {} classes in {}",
                            core.num_classes(),
                            core.store().dir().display()
                        );
                        self.core = Some(core);
                        self.config = config;
                        Outcome::Success
                    }
                    Err(e) => {
                        say!(self, Warn, "configure failed: {e}");
                        Outcome::Failure
                    }
                }
            }
            (_, _, State::Activating) if self.active.is_some() => {
                self.diag
                    .sensor_arrived(self.started.elapsed().as_secs_f64());
                Outcome::Success
            }
            (_, _, State::Activating) => match Active::new(self.node, &self.config) {
                Ok(a) => {
                    self.active = Some(a);
                    // Sensor silence counts from activation.
                    self.diag
                        .sensor_arrived(self.started.elapsed().as_secs_f64());
                    Outcome::Success
                }
                Err(e) => {
                    say!(self, Warn, "activate failed: {e}");
                    Outcome::Error
                }
            },
            (_, _, State::Deactivating) => {
                self.stop_taking_input();
                Outcome::Success
            }
            (_, _, State::CleaningUp | State::ShuttingDown | State::ErrorProcessing) => {
                self.stop_taking_input();
                self.core = None;
                if let Some(f) = self.feed {
                    f.classes(&ListClassesResponse::default());
                }
                Outcome::Success
            }
            _ => Outcome::Error,
        }
    }

    /// Serves a `change_state` request.
    pub(super) fn change_state(
        &mut self,
        id: u8,
        label: &str,
        events: &LifecycleEntities,
    ) -> ChangeStateResponse {
        let Some(life) = self.life.as_mut() else {
            return ChangeStateResponse { success: false };
        };
        let request = match life.find(id, label) {
            Ok(t) => t,
            Err(e) => {
                say!(self, Warn, "change_state refused: {e}");
                return ChangeStateResponse { success: false };
            }
        };
        let from = life.state();
        let mut state = life.begin(request);
        self.announce(events, request, from, state);
        let mut outcome = self.work(request);
        let mut success = outcome == Outcome::Success;
        loop {
            let life = self.life.as_mut().expect("managed");
            let edge = life.end(outcome);
            let next = life.state();
            self.announce(events, edge, state, next);
            state = next;
            if state != State::ErrorProcessing {
                break;
            }
            outcome = self.work(edge);
            success = false;
        }
        say!(
            self,
            Info,
            "lifecycle: {} -> {} ({})",
            from,
            state,
            request.label
        );
        if state == State::Finalized {
            say!(
                self,
                Info,
                "finalized: only the lifecycle services answer; stop the process to exit"
            );
        }
        ChangeStateResponse { success }
    }

    pub(super) fn announce(
        &self,
        events: &LifecycleEntities,
        via: &Transition,
        from: State,
        to: State,
    ) {
        let now = (self.now().unwrap_or_else(system_now) * 1e9) as u64;
        if let Err(e) = events.announce(via, from, to, now) {
            say!(self, Warn, "{e}");
        }
    }

    /// Answers a dashboard command, or refuses it while the node is not active.
    pub(super) fn command(&mut self, c: Command) {
        let Some(feed) = self.feed else { return };
        match self.serving() {
            Ok(core) => {
                serve_command(core, feed, c);
            }
            Err(why) => match c {
                Command::Label { reply, .. } => {
                    let _ = reply.send(label_refused(&why));
                }
                Command::Forget { reply, .. } => {
                    let _ = reply.send(forget_refused(&why));
                }
            },
        }
    }
}

pub(super) fn label_refused(why: &str) -> LabelFeedbackResponse {
    LabelFeedbackResponse {
        success: false,
        message: why.to_string(),
        reason: "inactive".into(),
        ..Default::default()
    }
}

pub(super) fn forget_refused(why: &str) -> ForgetClassResponse {
    ForgetClassResponse {
        success: false,
        message: why.to_string(),
        reason: "inactive".into(),
    }
}

/// The node's clock: the system clock, or with `use_sim_time` the latest `/clock` (none until
/// one arrives), as rclcpp and rclpy nodes keep it. `use_sim_time` is read at every `/clock`
/// message and every diagnostics period, so a change applies within one period.
#[derive(Default)]
pub(super) struct NodeClock {
    /// Whether the node runs on simulated time.
    pub(super) simulated: bool,
    /// The latest simulated time.
    pub(super) sim: Option<f64>,
    /// Simulated time of the latest diagnostics report.
    pub(super) sim_reported: Option<f64>,
}

impl NodeClock {
    /// Reads `use_sim_time`; returns it.
    pub(super) fn refresh(&mut self, node: &Node) -> bool {
        self.simulated = matches!(
            node.get_parameter(USE_SIM_TIME),
            Some(ParameterValue::Boolean(true))
        );
        self.simulated
    }

    pub(super) fn now(&self) -> Option<f64> {
        if self.simulated {
            self.sim
        } else {
            Some(system_now())
        }
    }
}
