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

use super::action::ClassifyServer;
use super::dds::{context, dds, publisher, qos, server, subscribe, RosError};
use super::fleet::FleetEntities;
use super::lifecycle::{all_states, graph, state_of, transitions_of, LifecycleEntities};
use super::params::declare;
use super::shell::{forget_refused, label_refused, Active, NodeClock, Shell};
use crate::clock::system_now;
use crate::config::{Config, RawConfig};
use crate::dashboard::{next_command, Command, Feed, Station};
use crate::interface::msg::{ListClassesResponse, SaveModelsResponse};
use crate::interface::{
    node_namespace, CLOCK, DIAGNOSTICS, FORGET_CLASS, LABEL, LIST_CLASSES, NODE_NAME, SAVE_MODELS,
};
use crate::node::diagnostics::Diagnostics;
use crate::node::lifecycle::{Lifecycle, State};
use crate::node::ros_args::USE_SIM_TIME;
use crate::node::store::ModelStore;
use crate::node::{NodeCore, Observer};
use crate::pipeline::{Input, RejectReason};
use ros2_client::{
    MessageInfo, Node, NodeName, NodeOptions, ParameterValue, Publisher, RmwRequestId, Server,
    Subscription,
};
use serde::de::DeserializeOwned;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
    let fleet = match config.fleet().enabled() {
        true => Some(FleetEntities::new(&mut node, config.fleet())?),
        false => None,
    };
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
        fleet.as_ref(),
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
    drop(fleet);
    drop(entities);
    drop(lifecycle);
    drop(node);
    spinner.abort();
    let _ = spinner.await;
    drop(context);
    result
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

/// Sends `resp` to the request `id` of `srv`; a failure is logged, naming the service `what`.
async fn respond<Q, P>(sh: &Shell<'_>, srv: &Server<Q, P>, id: RmwRequestId, resp: P, what: &str)
where
    Q: ros2_client::Message + 'static,
    P: ros2_client::Message + 'static,
{
    if let Err(e) = srv.async_send_response(id, resp).await {
        say!(sh, Warn, "{what} response not sent: {e:?}");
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
    fl: Option<&FleetEntities>,
    mut changes: tokio::sync::mpsc::UnboundedReceiver<Config>,
    mut commands: Option<tokio::sync::mpsc::Receiver<Command>>,
) -> Result<(), RosError> {
    let period = sh.config.node().diagnostics_period();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(period));
    let mut action_tick = tokio::time::interval(Duration::from_secs_f64(ACTION_PERIOD));
    action_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Summaries of the fleet's records held (none with fleet.summary_period 0).
    let summary_period = sh.config.fleet().summary_period();
    let summaries = fl.is_some() && summary_period > 0.0;
    let mut summary_tick = tokio::time::interval(Duration::from_secs_f64(summary_period.max(0.1)));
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
        let mut step_started: Option<Instant> = None;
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
                    // Timed once its predictions are made, after its outputs are published.
                    if taken && !sh.out.is_empty() { step_started = Some(t0) }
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
                    respond(sh, &lc.expect("managed").change, id, resp, "change_state").await;
                }
                Err(e) => say!(sh, Warn, "change_state request unreadable: {e:?}"),
            },
            r = request(managed.map(|l| &l.get_state)) => if let Ok((id, _)) = r {
                let resp = state_of(sh.life.as_ref().expect("managed"));
                respond(sh, &lc.expect("managed").get_state, id, resp, "get_state").await;
            },
            r = request(managed.map(|l| &l.states)) => if let Ok((id, _)) = r {
                respond(sh, &lc.expect("managed").states, id, all_states(), "get_available_states").await;
            },
            r = request(managed.map(|l| &l.transitions)) => if let Ok((id, _)) = r {
                let resp = transitions_of(sh.life.as_ref().expect("managed"));
                respond(sh, &lc.expect("managed").transitions, id, resp, "get_available_transitions").await;
            },
            r = request(managed.map(|l| &l.graph)) => if let Ok((id, _)) = r {
                respond(sh, &lc.expect("managed").graph, id, graph(), "get_transition_graph").await;
            },
            r = request(Some(&en.label_srv)) => match r {
                Ok((id, req)) => {
                    let feed = sh.feed;
                    let resp = match sh.serving() {
                        Ok(core) => core.serve_label(req.grasp_id, &req.label, system_now(), observer(feed)).0,
                        Err(why) => label_refused(&why),
                    };
                    if resp.success { say!(sh, Info, "{}", resp.message) } else { say!(sh, Warn, "label refused: {}", resp.message) }
                    respond(sh, &en.label_srv, id, resp, "label").await;
                }
                Err(e) => say!(sh, Warn, "label request unreadable: {e:?}"),
            },
            r = request(Some(&en.list_srv)) => match r {
                Ok((id, _)) => {
                    let resp = match sh.serving() {
                        Ok(core) => core.list(),
                        Err(why) => ListClassesResponse { success: false, message: why, ..Default::default() },
                    };
                    respond(sh, &en.list_srv, id, resp, "list").await;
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
                    respond(sh, &en.forget_srv, id, resp, "forget").await;
                }
                Err(e) => say!(sh, Warn, "forget request unreadable: {e:?}"),
            },
            r = request(Some(&en.save_srv)) => match r {
                Ok((id, _)) => {
                    let resp = match sh.serving() {
                        Ok(core) => core.save_response(),
                        Err(why) => SaveModelsResponse { success: false, message: why, ..Default::default() },
                    };
                    respond(sh, &en.save_srv, id, resp, "save").await;
                }
                Err(e) => say!(sh, Warn, "save request unreadable: {e:?}"),
            },
            r = take(fl.filter(|_| sh.core.is_some()).map(|f| &f.records_sub)) => match r {
                Ok((m, _)) => fl.expect("a fleet").take_record(sh, &m),
                Err(e) => say!(sh, Warn, "fleet record unreadable: {e:?}"),
            },
            r = take(fl.filter(|_| sh.core.is_some()).map(|f| &f.summaries_sub)) => match r {
                Ok((m, _)) => fl.expect("a fleet").answer(sh, &m),
                Err(e) => say!(sh, Warn, "fleet summary unreadable: {e:?}"),
            },
            _ = summary_tick.tick(), if summaries => fl.expect("a fleet").summarise(sh).await,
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
        // The experts predict the next observation once this one's posterior is out.
        if let Some(core) = sh.core.as_mut() {
            core.predict_owed();
        }
        if let Some(t0) = step_started.take() {
            sh.diag.latency.add(t0.elapsed().as_secs_f64());
        }
        if let Some(f) = fl {
            f.write_out(sh).await;
        }
    }
    say!(sh, Info, "shutting down");
    Ok(())
}
/// The station's feed as the core's observer.
fn observer(feed: Option<&Feed>) -> Option<&dyn Observer> {
    feed.map(|f| f as &dyn Observer)
}
