//! The event loop of `stork node`: one task owns the [`NodeCore`] and `select!`s over the
//! subscriptions, the service requests, a diagnostics timer, parameter changes and shutdown
//! signals. It only translates messages and calls the core.

use super::dds::{context, dds, publisher, qos, server, subscribe, subscribe_in_package, RosError};
use crate::clock::system_now;
use crate::config::{Config, RawConfig};
use crate::dashboard::{next_command, serve_command, Feed, Station};
use crate::interface::{
    node_namespace, CLOCK, DECISION, DIAGNOSTICS, FORGET_CLASS, GRASP_EVENT, JOINT_STATES, LABEL,
    LABEL_REQUEST, LIST_CLASSES, NODE_NAME, POSTERIOR, SAVE_MODELS, TACTILE_STATES,
};
use crate::node::diagnostics::Diagnostics;
use crate::node::params::{changed, declared, ParamValue};
use crate::node::ros_args::USE_SIM_TIME;
use crate::node::store::ModelStore;
use crate::node::{NodeCore, Observer};
use crate::pipeline::{Input, Output, RejectReason};
use futures::StreamExt;
use ros2_client::{Gid, Node, NodeName, NodeOptions, ParameterValue};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc::UnboundedSender;

/// Logs to stderr (the `log` crate) and to `/rosout`.
macro_rules! say {
    ($node:expr, $level:ident, $($arg:tt)+) => {{
        let msg = format!($($arg)+);
        match ros2_client::ros2::LogLevel::$level {
            ros2_client::ros2::LogLevel::Warn => log::warn!("{msg}"),
            _ => log::info!("{msg}"),
        }
        ros2_client::rosout!(*$node, ros2_client::ros2::LogLevel::$level, "{}", msg);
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
fn declare(options: NodeOptions, raw: &RawConfig, changes: UnboundedSender<Config>) -> NodeOptions {
    let mut options = options;
    for (key, value) in declared(raw) {
        options = options.declare_parameter(key, to_ros(value));
    }
    let current = Arc::new(Mutex::new(raw.clone()));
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

/// The node's subscriptions, publishers and servers.
struct Entities {
    joints: ros2_client::Subscription<crate::interface::msg::JointState>,
    tactile: ros2_client::Subscription<crate::interface::msg::TactileState>,
    events: ros2_client::Subscription<crate::interface::msg::GraspEvent>,
    clock: ros2_client::Subscription<crate::interface::msg::Clock>,
    posterior_pub: ros2_client::Publisher<crate::interface::msg::ClassPosterior>,
    decision_pub: ros2_client::Publisher<crate::interface::msg::GraspDecision>,
    label_request_pub: ros2_client::Publisher<crate::interface::msg::LabelRequest>,
    diag_pub: ros2_client::Publisher<crate::interface::msg::DiagnosticArray>,
    label_srv: ros2_client::Server<
        crate::interface::msg::LabelFeedbackRequest,
        crate::interface::msg::LabelFeedbackResponse,
    >,
    list_srv: ros2_client::Server<
        crate::interface::msg::ListClassesRequest,
        crate::interface::msg::ListClassesResponse,
    >,
    forget_srv: ros2_client::Server<
        crate::interface::msg::ForgetClassRequest,
        crate::interface::msg::ForgetClassResponse,
    >,
    save_srv: ros2_client::Server<
        crate::interface::msg::SaveModelsRequest,
        crate::interface::msg::SaveModelsResponse,
    >,
}

impl Entities {
    fn new(node: &mut Node, config: &Config) -> Result<Self, RosError> {
        let ns = config.node().namespace();
        let sensor = config.node().sensor_qos();
        Ok(Self {
            joints: subscribe(node, ns, &JOINT_STATES, &qos(JOINT_STATES.qos, sensor))?,
            tactile: subscribe_in_package(
                node,
                ns,
                &TACTILE_STATES,
                &qos(TACTILE_STATES.qos, sensor),
                config.node().tactile_type().package(),
            )?,
            events: subscribe(node, ns, &GRASP_EVENT, &qos(GRASP_EVENT.qos, sensor))?,
            clock: subscribe(node, ns, &CLOCK, &qos(CLOCK.qos, sensor))?,
            posterior_pub: publisher(node, ns, &POSTERIOR, &qos(POSTERIOR.qos, sensor))?,
            decision_pub: publisher(node, ns, &DECISION, &qos(DECISION.qos, sensor))?,
            label_request_pub: publisher(
                node,
                ns,
                &LABEL_REQUEST,
                &qos(LABEL_REQUEST.qos, sensor),
            )?,
            diag_pub: publisher(node, ns, &DIAGNOSTICS, &qos(DIAGNOSTICS.qos, sensor))?,
            label_srv: server(node, ns, &LABEL)?,
            list_srv: server(node, ns, &LIST_CLASSES)?,
            forget_srv: server(node, ns, &FORGET_CLASS)?,
            save_srv: server(node, ns, &SAVE_MODELS)?,
        })
    }
}

/// Runs the node until SIGINT or SIGTERM: `raw` and `config` are the configuration (as
/// written, for the parameters, and checked), `enclave` the DDS Security enclave, if any,
/// `use_sim_time` whether the node starts on simulated time (`/clock`), and `station` the
/// dashboard's feed and commands, if one is open.
pub async fn serve(
    raw: RawConfig,
    config: Config,
    mut core: NodeCore<ModelStore>,
    enclave: Option<PathBuf>,
    use_sim_time: bool,
    station: Option<Station>,
) -> Result<(), RosError> {
    let (context, domain) = context(enclave.as_deref())?;
    let (changes_tx, changes_rx) = tokio::sync::mpsc::unbounded_channel();
    let ns = config.node().namespace().to_string();
    let node_name = NodeName::new(node_namespace(&ns), NODE_NAME).map_err(|e| RosError::Name {
        name: ns.clone(),
        reason: e.to_string(),
    })?;
    let mut node = context
        .new_node(
            node_name,
            declare(NodeOptions::new().enable_rosout(true), &raw, changes_tx)
                .declare_parameter(USE_SIM_TIME, ParameterValue::Boolean(use_sim_time)),
        )
        .map_err(dds("create the node"))?;
    let spinner = tokio::spawn(node.spinner().map_err(dds("spin the node"))?.spin());
    let entities = Entities::new(&mut node, &config)?;
    log::info!(
        "node {} up (ROS domain {domain})",
        node.fully_qualified_name()
    );
    let secured = match &enclave {
        Some(dir) => format!(", DDS Security with the enclave {}", dir.display()),
        None => String::new(),
    };
    eprintln!(
        "stork node ready: {} (domain {domain}{secured})",
        node.fully_qualified_name()
    );
    let (feed, commands) = match station {
        Some(s) => (Some(s.feed), Some(s.commands)),
        None => (None, None),
    };
    let result = run_loop(
        &config,
        &mut core,
        &entities,
        changes_rx,
        &node,
        (feed.as_ref(), commands),
    )
    .await;
    // Clean shutdown: entities, then the node, then the spinner, the context last.
    drop(entities);
    drop(node);
    spinner.abort();
    let _ = spinner.await;
    drop(context);
    result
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

/// Publishes one input's outputs (and logs its refusals and re-anchorings), emptying `out`.
async fn publish(en: &Entities, node: &Node, out: &mut Vec<Output>) {
    for o in out.drain(..) {
        let sent = match o {
            Output::Posterior(m) => en
                .posterior_pub
                .async_publish(m)
                .await
                .map_err(|e| format!("{e:?}")),
            Output::Refused(e) => {
                say!(node, Warn, "tactile state refused: {e}");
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
                say!(node, Warn, "{topic} stamps jumped back from {from:.6} s to {to:.6} s: following the new time base{ended}");
                Ok(())
            }
            Output::Decision(d) => {
                say!(
                    node,
                    Info,
                    "grasp {}: {:?} ({:.3}{}{}{})",
                    d.grasp_id,
                    d.label,
                    d.confidence,
                    if d.early { ", early" } else { "" },
                    if d.passed { ", pass" } else { "" },
                    if d.novel { ", novel" } else { "" }
                );
                en.decision_pub
                    .async_publish(d)
                    .await
                    .map_err(|e| format!("{e:?}"))
            }
            Output::LabelRequest(r) => en
                .label_request_pub
                .async_publish(r)
                .await
                .map_err(|e| format!("{e:?}")),
        };
        if let Err(e) = sent {
            say!(node, Warn, "not published: {e}");
        }
    }
}

/// The station's feed as the core's observer.
fn observer(feed: Option<&Feed>) -> Option<&dyn Observer> {
    feed.map(|f| f as &dyn Observer)
}

/// Sensor messages the loop takes in a row before every other input that is ready gets its
/// turn: both topic queues' worth, so a grasp event or a service request waits for the sensor
/// messages queued before it, but not for a stream that never pauses (a node that falls behind
/// its publishers would otherwise never see a grasp's END).
pub const SENSOR_BURST: usize = 2 * crate::interface::TOPIC_QUEUE;

/// The state task: one `select!` over every input until a shutdown signal.
async fn run_loop(
    config: &Config,
    core: &mut NodeCore<ModelStore>,
    en: &Entities,
    mut changes: tokio::sync::mpsc::UnboundedReceiver<Config>,
    node: &Node,
    (feed, mut commands): (
        Option<&Feed>,
        Option<tokio::sync::mpsc::Receiver<crate::dashboard::Command>>,
    ),
) -> Result<(), RosError> {
    let mut joint_stream = std::pin::pin!(en.joints.async_stream());
    let mut tactile_stream = std::pin::pin!(en.tactile.async_stream());
    let mut event_stream = std::pin::pin!(en.events.async_stream());
    let mut clock_stream = std::pin::pin!(en.clock.async_stream());
    let mut label_stream = std::pin::pin!(en.label_srv.receive_request_stream());
    let mut list_stream = std::pin::pin!(en.list_srv.receive_request_stream());
    let mut forget_stream = std::pin::pin!(en.forget_srv.receive_request_stream());
    let mut save_stream = std::pin::pin!(en.save_srv.receive_request_stream());
    let mut tick =
        tokio::time::interval(Duration::from_secs_f64(config.node().diagnostics_period()));
    let signal =
        |kind| tokio::signal::unix::signal(kind).map_err(dds("listen for shutdown signals"));
    let mut term = signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut interrupt = signal(tokio::signal::unix::SignalKind::interrupt())?;
    let mut out = Vec::new();
    let mut diag = Diagnostics::<Gid>::new(config.node().sensor_timeout());
    // The diagnostics' monotonic clock: seconds since the loop started.
    let started = Instant::now();
    let mut clock = NodeClock::default();
    clock.refresh(node);
    let period = config.node().diagnostics_period();
    // Sensor messages taken in a row, and whether the other inputs have their turn.
    let (mut sensor_run, mut others_turn) = (0usize, false);

    loop {
        out.clear();
        // Biased: the clock first, then joint states before tactile states, and both before
        // grasp events, so a tactile message finds its joint state even when both were queued.
        // After SENSOR_BURST sensor messages in a row, every other ready input goes first.
        if sensor_run >= SENSOR_BURST {
            (sensor_run, others_turn) = (0, true);
        }
        let (mut report, mut took_sensor, mut fed) = (false, false, false);
        tokio::select! {
            biased;
            Some(r) = clock_stream.next() => match r {
                Ok((m, _)) => {
                    let t = m.clock.as_secs_f64();
                    clock.sim = Some(t);
                    // With simulated time, diagnostics follow it: one report per period of it.
                    if clock.refresh(node) {
                        let due = clock.sim_reported.is_none_or(|r| t >= r + period || t < r);
                        if due {
                            clock.sim_reported = Some(t);
                            report = true;
                        }
                    }
                }
                Err(e) => say!(node, Warn, "clock unreadable: {e:?}"),
            },
            Some(r) = joint_stream.next(), if !others_turn => match r {
                Ok((m, info)) => {
                    took_sensor = true;
                    diag.lost.joints.observe(info.publisher_gid(), info.sequence_number());
                    core.set_clock(clock.now());
                    if let Err(e) = core.take(Input::JointState(&m), &mut out) { say!(node, Warn, "joint state refused: {e}") }
                }
                Err(e) => {
                    core.count_unreadable(RejectReason::MalformedJointState);
                    say!(node, Warn, "joint state unreadable: {e:?}")
                }
            },
            Some(r) = tactile_stream.next(), if !others_turn => match r {
                Ok((m, info)) => {
                    took_sensor = true;
                    diag.lost.tactile.observe(info.publisher_gid(), info.sequence_number());
                    if let Some(t) = info.source_timestamp() { diag.latency.add_delay(t.to_nanos(), system_now()) }
                    let t0 = Instant::now();
                    core.set_clock(clock.now());
                    let taken = core.take(Input::Tactile(&m), &mut out);
                    // The dashboard's share of a step is timed with it.
                    if let Some(f) = feed { f.taken(core.pipeline().sensors(), &out) }
                    fed = true;
                    match taken {
                        Ok(()) => if !out.is_empty() { diag.latency.add(t0.elapsed().as_secs_f64()) },
                        Err(e) => say!(node, Warn, "tactile state refused: {e}"),
                    }
                }
                Err(e) => {
                    core.count_unreadable(RejectReason::MalformedTactile);
                    say!(node, Warn, "tactile state unreadable: {e:?}")
                }
            },
            Some(r) = event_stream.next() => match r {
                Ok((m, _)) => {
                    core.set_clock(clock.now());
                    if let Err(e) = core.take(Input::GraspEvent(&m), &mut out) { say!(node, Warn, "grasp event refused: {e}") }
                }
                Err(e) => {
                    core.count_unreadable(RejectReason::MalformedGraspEvent);
                    say!(node, Warn, "grasp event unreadable: {e:?}")
                }
            },
            Some(r) = label_stream.next() => match r {
                Ok((id, req)) => {
                    let (resp, _) = core.serve_label(req.grasp_id, &req.label, system_now(), observer(feed));
                    if resp.success { say!(node, Info, "{}", resp.message) } else { say!(node, Warn, "label refused: {}", resp.message) }
                    if let Err(e) = en.label_srv.async_send_response(id, resp).await { say!(node, Warn, "label response not sent: {e:?}") }
                }
                Err(e) => say!(node, Warn, "label request unreadable: {e:?}"),
            },
            Some(r) = list_stream.next() => match r {
                Ok((id, _)) => if let Err(e) = en.list_srv.async_send_response(id, core.list()).await { say!(node, Warn, "list response not sent: {e:?}") },
                Err(e) => say!(node, Warn, "list request unreadable: {e:?}"),
            },
            Some(r) = forget_stream.next() => match r {
                Ok((id, req)) => {
                    let resp = core.serve_forget(&req.label, observer(feed));
                    if let Err(e) = en.forget_srv.async_send_response(id, resp).await { say!(node, Warn, "forget response not sent: {e:?}") }
                }
                Err(e) => say!(node, Warn, "forget request unreadable: {e:?}"),
            },
            Some(r) = save_stream.next() => match r {
                Ok((id, _)) => if let Err(e) = en.save_srv.async_send_response(id, core.save_response()).await { say!(node, Warn, "save response not sent: {e:?}") },
                Err(e) => say!(node, Warn, "save request unreadable: {e:?}"),
            },
            _ = tick.tick() => report = !clock.refresh(node),
            Some(c) = changes.recv() => {
                core.reconfigure(&c);
                if let Some(f) = feed { f.threshold(c.decision().params().confidence_threshold) }
            }
            Some(c) = next_command(&mut commands) => if let Some(f) = feed { serve_command(core, f, c); },
            _ = interrupt.recv() => break,
            _ = term.recv() => break,
            // Last: nothing else is ready, so the sensors' turn again.
            _ = std::future::ready(()), if others_turn => others_turn = false,
        }
        sensor_run = if took_sensor { sensor_run + 1 } else { 0 };
        if took_sensor {
            diag.sensor_arrived(started.elapsed().as_secs_f64());
        }
        if report {
            // Stamped by the node's clock (simulated: the latest /clock, 0 before one).
            let r = diag.report(
                core,
                clock.now().unwrap_or(0.0),
                started.elapsed().as_secs_f64(),
            );
            if r.newly_lost > 0 {
                say!(node, Warn, "{} sensor messages lost in transport since the last report ({} in all): the node falls behind the publishers, or the network drops them", r.newly_lost, r.lost);
            }
            if let Err(e) = en.diag_pub.async_publish(r.message).await {
                say!(node, Warn, "diagnostics not published: {e:?}")
            }
        }
        // A grasp that just ended was journalled when its input was taken, before its decision
        // goes out: a client that saw the decision can label the grasp after a crash.
        if let (Some(f), false) = (feed, fed) {
            f.taken(core.pipeline().sensors(), &out);
        }
        publish(en, node, &mut out).await;
    }
    say!(node, Info, "shutting down");
    Ok(())
}
