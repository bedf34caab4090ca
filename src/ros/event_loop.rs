//! The event loop of `stork node`: one task owns the [`NodeCore`] and `select!`s over the
//! subscriptions, the service requests, the lifecycle and action requests, a diagnostics timer,
//! parameter changes and shutdown signals. It only translates messages and calls the core.
//!
//! A plain node opens its model directory before the loop and is active from the start. A
//! managed node (`node.lifecycle`) starts unconfigured: configure opens the model directory,
//! activate subscribes to the sensor and grasp-event topics and creates the output publishers
//! (once: they stay), deactivate abandons a grasp in progress (as a node that stops does) and
//! from then on drops what the subscriptions receive until the next activate, cleanup closes
//! the model directory, shutdown does what is needed of these and finalizes. The node's services
//! and the classify action exist throughout and refuse, saying why, unless it is active.

use super::action::{ClassifyServer, GoalRequest};
use super::dds::{context, dds, publisher, qos, server, subscribe, subscribe_as, RosError};
use super::lifecycle::{all_states, graph, state_of, transitions_of, LifecycleEntities};
use crate::clock::system_now;
use crate::config::{Config, RawConfig};
use crate::dashboard::{next_command, serve_command, Command, Feed, Station};
use crate::interface::lifecycle::ChangeStateResponse;
use crate::interface::msg::{
    ForgetClassResponse, GraspEvent, Header, LabelFeedbackResponse, ListClassesResponse,
    SaveModelsResponse, Time,
};
use crate::interface::{
    node_namespace, CLOCK, DECISION, DIAGNOSTICS, FORGET_CLASS, GRASP_EVENT, JOINT_STATES, LABEL,
    LABEL_REQUEST, LIST_CLASSES, MARKERS, NODE_NAME, POSTERIOR, SAVE_MODELS, TACTILE_STATES,
};
use crate::node::diagnostics::Diagnostics;
use crate::node::lifecycle::{Lifecycle, Outcome, State, Transition};
use crate::node::markers::{markers, PatchView};
use crate::node::params::{changed, declared, ParamValue};
use crate::node::ros_args::USE_SIM_TIME;
use crate::node::store::ModelStore;
use crate::node::{NodeCore, Observer};
use crate::pipeline::{Input, Output, RejectReason};
use ros2_client::{
    Gid, MessageInfo, Node, NodeName, NodeOptions, ParameterValue, Publisher, RmwRequestId, Server,
    Subscription,
};
use serde::de::DeserializeOwned;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedSender;

/// Logs to stderr (the `log` crate) and, at or above the node's `/rosout` level, to `/rosout`.
macro_rules! say {
    ($shell:expr, $level:ident, $($arg:tt)+) => {{
        let level = ros2_client::ros2::LogLevel::$level;
        let rust = match level {
            ros2_client::ros2::LogLevel::Fatal | ros2_client::ros2::LogLevel::Error => log::Level::Error,
            ros2_client::ros2::LogLevel::Warn => log::Level::Warn,
            ros2_client::ros2::LogLevel::Info => log::Level::Info,
            ros2_client::ros2::LogLevel::Debug => log::Level::Debug,
        };
        let to_rosout = rust <= $shell.rosout;
        if to_rosout || log::log_enabled!(rust) {
            let msg = format!($($arg)+);
            log::log!(rust, "{msg}");
            if to_rosout {
                ros2_client::rosout!(*$shell.node, level, "{}", msg);
            }
        }
    }};
}

fn to_ros(v: ParamValue) -> ParameterValue {
    match v {
        ParamValue::NotSet => ParameterValue::NotSet,
        ParamValue::Bool(b) => ParameterValue::Boolean(b),
        ParamValue::Integer(i) => ParameterValue::Integer(i),
        ParamValue::Double(d) => ParameterValue::Double(d),
        ParamValue::String(s) => ParameterValue::String(s),
        ParamValue::ByteArray(a) => ParameterValue::ByteArray(a),
        ParamValue::BoolArray(a) => ParameterValue::BooleanArray(a),
        ParamValue::IntegerArray(a) => ParameterValue::IntegerArray(a),
        ParamValue::DoubleArray(a) => ParameterValue::DoubleArray(a),
        ParamValue::StringArray(a) => ParameterValue::StringArray(a),
    }
}

fn from_ros(v: &ParameterValue) -> ParamValue {
    match v.clone() {
        ParameterValue::NotSet => ParamValue::NotSet,
        ParameterValue::Boolean(b) => ParamValue::Bool(b),
        ParameterValue::Integer(i) => ParamValue::Integer(i),
        ParameterValue::Double(d) => ParamValue::Double(d),
        ParameterValue::String(s) => ParamValue::String(s),
        ParameterValue::ByteArray(a) => ParamValue::ByteArray(a),
        ParameterValue::BooleanArray(a) => ParamValue::BoolArray(a),
        ParameterValue::IntegerArray(a) => ParamValue::IntegerArray(a),
        ParameterValue::DoubleArray(a) => ParamValue::DoubleArray(a),
        ParameterValue::StringArray(a) => ParamValue::StringArray(a),
    }
}

/// Declares every parameter on `options`; accepted changes go to `changes`.
fn declare(
    options: NodeOptions,
    raw: &RawConfig,
    current: Arc<Mutex<RawConfig>>,
    changes: UnboundedSender<Config>,
) -> NodeOptions {
    let mut options = options;
    for (key, value) in declared(raw) {
        options = options.declare_parameter(key, to_ros(value));
    }
    let for_validator = Arc::clone(&current);
    // Every set reaches the validator (ros2-client's own type rule would refuse a wrong type
    // without naming the value), which refuses names that are not parameters of the node.
    options
        .allow_undeclared_parameters(true)
        .parameter_validator(Box::new(move |name, value| {
            let cur = for_validator
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            changed(&cur, name, &from_ros(value))
                .map(|_| ())
                .map_err(|e| e.to_string())
        }))
        .parameter_set_action(Box::new(move |name, value| {
            let mut cur = current
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            let (raw, config) = changed(&cur, name, &from_ros(value)).map_err(|e| e.to_string())?;
            *cur = raw;
            changes
                .send(config)
                .map_err(|_| "the node is shutting down".to_string())?;
            log::info!("parameter {name} set to {value:?}");
            Ok(())
        }))
}

/// Entities the node has whatever its state.
struct Entities {
    clock: Subscription<crate::interface::msg::Clock>,
    diag_pub: Publisher<crate::interface::msg::DiagnosticArray>,
    label_srv: Server<
        crate::interface::msg::LabelFeedbackRequest,
        crate::interface::msg::LabelFeedbackResponse,
    >,
    list_srv: Server<
        crate::interface::msg::ListClassesRequest,
        crate::interface::msg::ListClassesResponse,
    >,
    forget_srv: Server<
        crate::interface::msg::ForgetClassRequest,
        crate::interface::msg::ForgetClassResponse,
    >,
    save_srv:
        Server<crate::interface::msg::SaveModelsRequest, crate::interface::msg::SaveModelsResponse>,
}

impl Entities {
    fn new(node: &mut Node, config: &Config) -> Result<Self, RosError> {
        let ns = config.node().namespace();
        let sensor = config.node().sensor_qos();
        Ok(Self {
            clock: subscribe(node, ns, &CLOCK, &qos(CLOCK.qos, sensor))?,
            diag_pub: publisher(node, ns, &DIAGNOSTICS, &qos(DIAGNOSTICS.qos, sensor))?,
            label_srv: server(node, ns, &LABEL)?,
            list_srv: server(node, ns, &LIST_CLASSES)?,
            forget_srv: server(node, ns, &FORGET_CLASS)?,
            save_srv: server(node, ns, &SAVE_MODELS)?,
        })
    }
}

/// Entities of an active node: the inputs, and the outputs.
struct Active {
    joints: Subscription<crate::interface::msg::JointState>,
    tactile: Subscription<crate::interface::msg::TactileState>,
    events: Subscription<crate::interface::msg::GraspEvent>,
    posterior_pub: Publisher<crate::interface::msg::ClassPosterior>,
    decision_pub: Publisher<crate::interface::msg::GraspDecision>,
    label_request_pub: Publisher<crate::interface::msg::LabelRequest>,
    markers_pub: Publisher<crate::interface::markers::MarkerArray>,
}

impl Active {
    fn new(node: &mut Node, config: &Config) -> Result<Self, RosError> {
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

/// Opens the model directory for a configuration: the core, or why not.
pub type Opener = Box<dyn FnMut(&Config) -> Result<NodeCore<ModelStore>, String>>;

/// How `stork node` runs, besides its configuration.
pub struct ServeOptions {
    /// The DDS Security enclave, if any.
    pub enclave: Option<PathBuf>,
    /// Whether the node starts on simulated time (`/clock`).
    pub use_sim_time: bool,
    /// The dashboard's feed and commands, if one is open.
    pub station: Option<Station>,
    /// The lowest level logged to `/rosout` (info, as in rclcpp, unless `--log-level` says).
    pub rosout: log::Level,
}

/// Runs the node until SIGINT or SIGTERM: `raw` and `config` are the configuration (as
/// written, for the parameters, and checked); `core` the node's core, opened already unless the
/// node is managed (`node.lifecycle`), in which case `open` opens it at configure.
pub async fn serve(
    raw: RawConfig,
    config: Config,
    core: Option<NodeCore<ModelStore>>,
    open: Opener,
    options: ServeOptions,
) -> Result<(), RosError> {
    let (context, domain) = context(options.enclave.as_deref())?;
    let (changes_tx, changes_rx) = tokio::sync::mpsc::unbounded_channel();
    let ns = config.node().namespace().to_string();
    let node_name = NodeName::new(node_namespace(&ns), NODE_NAME).map_err(|e| RosError::Name {
        name: ns.clone(),
        reason: e.to_string(),
    })?;
    let current = Arc::new(Mutex::new(raw.clone()));
    let mut node = context
        .new_node(
            node_name,
            declare(
                NodeOptions::new().enable_rosout(true),
                &raw,
                Arc::clone(&current),
                changes_tx,
            )
            .declare_parameter(USE_SIM_TIME, ParameterValue::Boolean(options.use_sim_time)),
        )
        .map_err(dds("create the node"))?;
    let spinner = tokio::spawn(node.spinner().map_err(dds("spin the node"))?.spin());
    let entities = Entities::new(&mut node, &config)?;
    let managed = config.node().lifecycle();
    let lifecycle = match managed {
        true => Some(LifecycleEntities::new(&mut node, &ns)?),
        false => None,
    };
    let action = ClassifyServer::new(&mut node, &ns)?;
    let active = match managed {
        true => None,
        false => Some(Active::new(&mut node, &config)?),
    };
    log::info!(
        "node {} up (ROS domain {domain})",
        node.fully_qualified_name()
    );
    let secured = match &options.enclave {
        Some(dir) => format!(", DDS Security with the enclave {}", dir.display()),
        None => String::new(),
    };
    let managed_note = if managed {
        ", managed: unconfigured"
    } else {
        ""
    };
    eprintln!(
        "stork node ready: {} (domain {domain}{secured}{managed_note})",
        node.fully_qualified_name()
    );
    let (feed, commands) = match options.station {
        Some(s) => (Some(s.feed), Some(s.commands)),
        None => (None, None),
    };
    let shell_config_timeout = config.node().sensor_timeout();
    let mut shell = Shell {
        node: &mut node,
        config,
        core,
        active,
        life: managed.then(Lifecycle::new),
        action,
        feed: feed.as_ref(),
        open,
        current,
        rosout: options.rosout,
        diag: Diagnostics::new(shell_config_timeout),
        started: Instant::now(),
        clock: NodeClock::default(),
        out: Vec::new(),
    };
    let result = run_loop(
        &mut shell,
        &entities,
        lifecycle.as_ref(),
        changes_rx,
        commands,
    )
    .await;
    if let Some(id) = shell.core.as_mut().and_then(NodeCore::abandon_grasp) {
        log::info!("grasp {id} abandoned at shutdown");
    }
    shell.abort_goal();
    // Clean shutdown: entities, then the node, then the spinner, the context last.
    drop(shell);
    drop(entities);
    drop(lifecycle);
    drop(node);
    spinner.abort();
    let _ = spinner.await;
    drop(context);
    result
}

/// The loop's state: the node, its core (once configured), its entities of the active state,
/// its lifecycle (when managed), the action's goals and what the loop keeps between turns.
struct Shell<'a> {
    node: &'a mut Node,
    config: Config,
    core: Option<NodeCore<ModelStore>>,
    active: Option<Active>,
    life: Option<Lifecycle>,
    action: ClassifyServer,
    feed: Option<&'a Feed>,
    open: Opener,
    /// The configuration as written, with the parameters set since.
    current: Arc<Mutex<RawConfig>>,
    rosout: log::Level,
    diag: Diagnostics<Gid>,
    /// The diagnostics' monotonic clock: seconds since the loop started.
    started: Instant,
    clock: NodeClock,
    out: Vec<Output>,
}

/// Why the node's services refuse while it is not active.
fn not_active(state: State) -> String {
    format!("the node is {state}: it serves this only while active (stork/change_state)")
}

impl Shell<'_> {
    /// The lifecycle state (active for a plain node).
    fn state(&self) -> State {
        self.life.as_ref().map_or(State::Active, Lifecycle::state)
    }

    /// The core, while the node is active.
    fn serving(&mut self) -> Result<&mut NodeCore<ModelStore>, String> {
        let state = self.state();
        match (&mut self.core, state) {
            (Some(core), State::Active) => Ok(core),
            _ => Err(not_active(state)),
        }
    }

    fn now(&self) -> Option<f64> {
        self.clock.now()
    }

    /// A sensor or grasp-event input taken by the core (refusals logged as `what`); dropped
    /// while the node is not active.
    fn take(&mut self, input: Input<'_>, what: &str) -> bool {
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
    fn markers_of(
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
    async fn publish(&mut self) {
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

    async fn publish_one(&mut self, o: &Output, end_grasp: &mut Option<u64>) {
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
    fn header(&self) -> Header {
        Header {
            stamp: Time::from_secs_f64(self.now().unwrap_or(0.0)),
            frame_id: String::new(),
        }
    }

    /// A goal request: accepted and its grasp opened, or rejected with the reason logged.
    fn offer(&mut self, g: &GoalRequest) {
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
    fn abort_goal(&mut self) {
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
    async fn serve_action(&mut self) {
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
    fn stop_taking_input(&mut self) {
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
    fn work(&mut self, t: &Transition) -> Outcome {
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
    fn change_state(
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

    fn announce(&self, events: &LifecycleEntities, via: &Transition, from: State, to: State) {
        let now = (self.now().unwrap_or_else(system_now) * 1e9) as u64;
        if let Err(e) = events.announce(via, from, to, now) {
            say!(self, Warn, "{e}");
        }
    }

    /// Answers a dashboard command, or refuses it while the node is not active.
    fn command(&mut self, c: Command) {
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

fn label_refused(why: &str) -> LabelFeedbackResponse {
    LabelFeedbackResponse {
        success: false,
        message: why.to_string(),
        reason: "inactive".into(),
        ..Default::default()
    }
}

fn forget_refused(why: &str) -> ForgetClassResponse {
    ForgetClassResponse {
        success: false,
        message: why.to_string(),
        reason: "inactive".into(),
    }
}

/// The next message of `s`, or (without it) a future that never completes.
async fn take<M: 'static + DeserializeOwned>(
    s: Option<&Subscription<M>>,
) -> Result<(M, MessageInfo), ros2_client::ReadError> {
    match s {
        Some(s) => s.async_take().await,
        None => std::future::pending().await,
    }
}

/// The next request to `s`, or (without it) a future that never completes.
async fn request<Q, P>(
    s: Option<&Server<Q, P>>,
) -> Result<(RmwRequestId, Q), ros2_client::ReadError>
where
    Q: ros2_client::Message + 'static,
    P: ros2_client::Message + 'static,
{
    match s {
        Some(s) => s.async_receive_request().await,
        None => std::future::pending().await,
    }
}

/// Sensor messages the loop takes in a row before every other input that is ready gets its
/// turn: both topic queues' worth, so a grasp event or a service request waits for the sensor
/// messages queued before it, but not for a stream that never pauses (a node that falls behind
/// its publishers would otherwise never see a grasp's END).
pub const SENSOR_BURST: usize = 2 * crate::interface::TOPIC_QUEUE;

/// How often the action's requests are taken, seconds.
const ACTION_PERIOD: f64 = 0.01;

/// The state task: one `select!` over every input until a shutdown signal.
async fn run_loop(
    sh: &mut Shell<'_>,
    en: &Entities,
    lc: Option<&LifecycleEntities>,
    mut changes: tokio::sync::mpsc::UnboundedReceiver<Config>,
    mut commands: Option<tokio::sync::mpsc::Receiver<Command>>,
) -> Result<(), RosError> {
    let period = sh.config.node().diagnostics_period();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(period));
    let mut action_tick = tokio::time::interval(Duration::from_secs_f64(ACTION_PERIOD));
    action_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let signal =
        |kind| tokio::signal::unix::signal(kind).map_err(dds("listen for shutdown signals"));
    let mut term = signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut interrupt = signal(tokio::signal::unix::SignalKind::interrupt())?;
    sh.clock.refresh(sh.node);
    // Sensor messages taken in a row, and whether the other inputs have their turn.
    let (mut sensor_run, mut others_turn) = (0usize, false);

    loop {
        sh.out.clear();
        // Biased: the clock first, then joint states before tactile states, and both before
        // grasp events, so a tactile message finds its joint state even when both were queued.
        // After SENSOR_BURST sensor messages in a row, every other ready input goes first.
        if sensor_run >= SENSOR_BURST {
            (sensor_run, others_turn) = (0, true);
        }
        let (mut report, mut took_sensor, mut fed) = (false, false, false);
        let active = sh.active.as_ref();
        let managed = lc;
        tokio::select! {
            biased;
            r = take(Some(&en.clock)) => match r {
                Ok((m, _)) => {
                    let t = m.clock.as_secs_f64();
                    sh.clock.sim = Some(t);
                    // With simulated time, diagnostics follow it: one report per period of it.
                    if sh.clock.refresh(sh.node) {
                        let due = sh.clock.sim_reported.is_none_or(|r| t >= r + period || t < r);
                        if due {
                            sh.clock.sim_reported = Some(t);
                            report = true;
                        }
                    }
                }
                Err(e) => say!(sh, Warn, "clock unreadable: {e:?}"),
            },
            r = take(active.map(|a| &a.joints)), if !others_turn => match r {
                Ok((m, info)) => {
                    took_sensor = true;
                    sh.diag.lost.joints.observe(info.publisher_gid(), info.sequence_number());
                    sh.take(Input::JointState(&m), "joint state");
                }
                Err(e) => {
                    if let Some(c) = sh.core.as_mut() { c.count_unreadable(RejectReason::MalformedJointState) }
                    say!(sh, Warn, "joint state unreadable: {e:?}")
                }
            },
            r = take(active.map(|a| &a.tactile)), if !others_turn => match r {
                Ok((m, info)) => {
                    took_sensor = true;
                    sh.diag.lost.tactile.observe(info.publisher_gid(), info.sequence_number());
                    if let Some(t) = info.source_timestamp() { sh.diag.latency.add_delay(t.to_nanos(), system_now()) }
                    let t0 = Instant::now();
                    let taken = sh.take(Input::Tactile(&m), "tactile state");
                    // The dashboard's share of a step is timed with it.
                    if let (Some(f), Some(core)) = (sh.feed, sh.core.as_ref()) { f.taken(core.pipeline().sensors(), &sh.out) }
                    fed = true;
                    if taken && !sh.out.is_empty() { sh.diag.latency.add(t0.elapsed().as_secs_f64()) }
                }
                Err(e) => {
                    if let Some(c) = sh.core.as_mut() { c.count_unreadable(RejectReason::MalformedTactile) }
                    say!(sh, Warn, "tactile state unreadable: {e:?}")
                }
            },
            r = take(active.map(|a| &a.events)) => match r {
                Ok((m, _)) => {
                    sh.take(Input::GraspEvent(&m), "grasp event");
                }
                Err(e) => {
                    if let Some(c) = sh.core.as_mut() { c.count_unreadable(RejectReason::MalformedGraspEvent) }
                    say!(sh, Warn, "grasp event unreadable: {e:?}")
                }
            },
            r = request(managed.map(|l| &l.change)) => match r {
                Ok((id, req)) => {
                    let resp = sh.change_state(req.transition.id, &req.transition.label, lc.expect("managed"));
                    if let Err(e) = lc.expect("managed").change.async_send_response(id, resp).await { say!(sh, Warn, "change_state response not sent: {e:?}") }
                }
                Err(e) => say!(sh, Warn, "change_state request unreadable: {e:?}"),
            },
            r = request(managed.map(|l| &l.get_state)) => if let Ok((id, _)) = r {
                let resp = state_of(sh.life.as_ref().expect("managed"));
                if let Err(e) = lc.expect("managed").get_state.async_send_response(id, resp).await { say!(sh, Warn, "get_state response not sent: {e:?}") }
            },
            r = request(managed.map(|l| &l.states)) => if let Ok((id, _)) = r {
                if let Err(e) = lc.expect("managed").states.async_send_response(id, all_states()).await { say!(sh, Warn, "get_available_states response not sent: {e:?}") }
            },
            r = request(managed.map(|l| &l.transitions)) => if let Ok((id, _)) = r {
                let resp = transitions_of(sh.life.as_ref().expect("managed"));
                if let Err(e) = lc.expect("managed").transitions.async_send_response(id, resp).await { say!(sh, Warn, "get_available_transitions response not sent: {e:?}") }
            },
            r = request(managed.map(|l| &l.graph)) => if let Ok((id, _)) = r {
                if let Err(e) = lc.expect("managed").graph.async_send_response(id, graph()).await { say!(sh, Warn, "get_transition_graph response not sent: {e:?}") }
            },
            r = request(Some(&en.label_srv)) => match r {
                Ok((id, req)) => {
                    let feed = sh.feed;
                    let resp = match sh.serving() {
                        Ok(core) => core.serve_label(req.grasp_id, &req.label, system_now(), observer(feed)).0,
                        Err(why) => label_refused(&why),
                    };
                    if resp.success { say!(sh, Info, "{}", resp.message) } else { say!(sh, Warn, "label refused: {}", resp.message) }
                    if let Err(e) = en.label_srv.async_send_response(id, resp).await { say!(sh, Warn, "label response not sent: {e:?}") }
                }
                Err(e) => say!(sh, Warn, "label request unreadable: {e:?}"),
            },
            r = request(Some(&en.list_srv)) => match r {
                Ok((id, _)) => {
                    let resp = match sh.serving() {
                        Ok(core) => core.list(),
                        Err(why) => ListClassesResponse { success: false, message: why, ..Default::default() },
                    };
                    if let Err(e) = en.list_srv.async_send_response(id, resp).await { say!(sh, Warn, "list response not sent: {e:?}") }
                }
                Err(e) => say!(sh, Warn, "list request unreadable: {e:?}"),
            },
            r = request(Some(&en.forget_srv)) => match r {
                Ok((id, req)) => {
                    let feed = sh.feed;
                    let resp = match sh.serving() {
                        Ok(core) => core.serve_forget(&req.label, observer(feed)),
                        Err(why) => forget_refused(&why),
                    };
                    if let Err(e) = en.forget_srv.async_send_response(id, resp).await { say!(sh, Warn, "forget response not sent: {e:?}") }
                }
                Err(e) => say!(sh, Warn, "forget request unreadable: {e:?}"),
            },
            r = request(Some(&en.save_srv)) => match r {
                Ok((id, _)) => {
                    let resp = match sh.serving() {
                        Ok(core) => core.save_response(),
                        Err(why) => SaveModelsResponse { success: false, message: why, ..Default::default() },
                    };
                    if let Err(e) = en.save_srv.async_send_response(id, resp).await { say!(sh, Warn, "save response not sent: {e:?}") }
                }
                Err(e) => say!(sh, Warn, "save request unreadable: {e:?}"),
            },
            _ = action_tick.tick() => sh.serve_action().await,
            _ = tick.tick() => report = !sh.clock.refresh(sh.node),
            Some(c) = changes.recv() => {
                if let Some(core) = sh.core.as_mut() { core.reconfigure(&c) }
                if let Some(f) = sh.feed { f.threshold(c.decision().params().confidence_threshold) }
                sh.config = c;
            }
            Some(c) = next_command(&mut commands) => sh.command(c),
            _ = interrupt.recv() => break,
            _ = term.recv() => break,
            // Last: nothing else is ready, so the sensors' turn again.
            _ = std::future::ready(()), if others_turn => others_turn = false,
        }
        sensor_run = if took_sensor { sensor_run + 1 } else { 0 };
        if took_sensor {
            sh.diag.sensor_arrived(sh.started.elapsed().as_secs_f64());
        }
        // Reported while the node takes input (a managed node: while active).
        if report && sh.state() == State::Active {
            if let Some(core) = sh.core.as_ref() {
                // Stamped by the node's clock (simulated: the latest /clock, 0 before one).
                let elapsed = sh.started.elapsed().as_secs_f64();
                let r = sh.diag.report(core, sh.clock.now().unwrap_or(0.0), elapsed);
                if r.newly_lost > 0 {
                    say!(sh, Warn, "{} sensor messages lost in transport since the last report ({} in all): the node falls behind the publishers, or the network drops them", r.newly_lost, r.lost);
                }
                if let Err(e) = en.diag_pub.async_publish(r.message).await {
                    say!(sh, Warn, "diagnostics not published: {e:?}")
                }
            }
        }
        // A grasp that just ended was journalled when its input was taken, before its decision
        // goes out: a client that saw the decision can label the grasp after a crash.
        if let (Some(f), Some(core), false) = (sh.feed, sh.core.as_ref(), fed) {
            if !sh.out.is_empty() {
                f.taken(core.pipeline().sensors(), &sh.out);
            }
        }
        sh.publish().await;
    }
    say!(sh, Info, "shutting down");
    Ok(())
}
/// The node's clock: the system clock, or with `use_sim_time` the latest `/clock` (none until
/// one arrives), as rclcpp and rclpy nodes keep it. `use_sim_time` is read at every `/clock`
/// message and every diagnostics period, so a change applies within one period.
#[derive(Default)]
struct NodeClock {
    /// Whether the node runs on simulated time.
    simulated: bool,
    /// The latest simulated time.
    sim: Option<f64>,
    /// Simulated time of the latest diagnostics report.
    sim_reported: Option<f64>,
}

impl NodeClock {
    /// Reads `use_sim_time`; returns it.
    fn refresh(&mut self, node: &Node) -> bool {
        self.simulated = matches!(
            node.get_parameter(USE_SIM_TIME),
            Some(ParameterValue::Boolean(true))
        );
        self.simulated
    }

    fn now(&self) -> Option<f64> {
        if self.simulated {
            self.sim
        } else {
            Some(system_now())
        }
    }
}

/// The station's feed as the core's observer.
fn observer(feed: Option<&Feed>) -> Option<&dyn Observer> {
    feed.map(|f| f as &dyn Observer)
}
