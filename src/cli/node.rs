//! `stork node`: the ROS 2 node, a thin shell around [`stork::pipeline::Pipeline`]. One task
//! owns the state and `select!`s over the subscriptions, the service requests, a diagnostics
//! timer and shutdown signals.
//!
//! Topics (under the configured namespace): `joint_states`, `tactile_states`,
//! `stork/grasp_event` in; `stork/posterior`, `stork/decision`, `diagnostics` out. Services:
//! `stork/label`, `stork/list_classes`, `stork/forget_class`, `stork/save_models`. A label is
//! acknowledged only once its expert is durably saved.

use super::config::load_config;
use super::ros::{publisher, qos_reliable, qos_sensor, server, subscribe, SecurityArgs};
use super::store::{default_dir, ModelStore};
use anyhow::{bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::{Gid, Node, NodeName, NodeOptions};
use serde_json::Value;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use stork::classifier::{ExpertRegistry, StorkTc};
use stork::config::{Config, RawConfig};
use stork::interfaces::*;
use stork::pipeline::{Output, Pipeline, SequenceGaps};

/// Arguments of `stork node`.
#[derive(Debug, clap::Args)]
pub struct NodeArgs {
    /// Configuration file [default: config/stork.yaml if present, else built-in defaults].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Model directory, overriding node.model_dir.
    #[arg(long)]
    model_dir: Option<PathBuf>,
    #[command(flatten)]
    security: SecurityArgs,
    /// ROS arguments: `--ros-args [-p KEY:=VALUE]... [--params-file FILE] [-r __ns:=/NS]`.
    /// Keys are the configuration's dotted keys, e.g. `decision.confidence_threshold`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    ros_args: Vec<String>,
}

/// Sets a dotted key of a JSON value (objects created as needed).
pub(crate) fn set_key(root: &mut Value, key: &str, value: Value) -> Result<()> {
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, p) in parts.iter().enumerate() {
        let Value::Object(map) = node else {
            bail!("parameter {key}: {} is not a section", parts[..i].join("."));
        };
        if i + 1 == parts.len() {
            map.insert(p.to_string(), value);
            return Ok(());
        }
        node = map
            .entry(p.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    Ok(())
}

/// Nested maps as dotted keys: `{decision: {confidence_threshold: 0.9}}` becomes
/// `decision.confidence_threshold: 0.9` (so a nested params file changes only what it names).
fn flatten(prefix: &str, map: &serde_json::Map<String, Value>) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for (k, v) in map {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Object(m) => out.extend(flatten(&key, m)),
            other => out.push((key, other.clone())),
        }
    }
    out
}

/// A ROS parameter value as YAML text parses (so `0.9`, `true`, `[a, b]`, `text`).
fn parse_value(text: &str) -> Value {
    match serde_saphyr::from_str::<Value>(text) {
        Ok(Value::Null) | Err(_) => Value::String(text.to_string()),
        Ok(v) => v,
    }
}

/// What the ROS arguments (`--ros-args ...`) give: the configuration with their parameters and
/// namespace applied, and the `--enclave NAME`, if any.
#[derive(Debug)]
struct RosArgs {
    raw: RawConfig,
    enclave: Option<String>,
}

/// Applies `--ros-args` (`-p`, `--params-file`, `-r __ns:=`) to the raw configuration and
/// checks `--enclave NAME`.
fn apply_ros_args(raw: &RawConfig, args: &[String]) -> Result<RosArgs> {
    let mut v = serde_json::to_value(raw)?;
    let mut enclave = None;
    let mut it = args.iter().skip_while(|a| *a != "--ros-args").skip(1);
    if !args.is_empty() && args.first().map(String::as_str) != Some("--ros-args") {
        bail!("unexpected arguments {args:?}: ROS arguments follow --ros-args");
    }
    while let Some(a) = it.next() {
        match a.as_str() {
            "-p" | "--param" => {
                let kv = it.next().context("-p needs KEY:=VALUE")?;
                let (k, val) = kv
                    .split_once(":=")
                    .with_context(|| format!("-p {kv}: expected KEY:=VALUE"))?;
                set_key(&mut v, k, parse_value(val))?;
            }
            "--params-file" => {
                let path = it.next().context("--params-file needs a file")?;
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read --params-file {path}"))?;
                let doc: Value = serde_saphyr::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("--params-file {path}: {e}"))?;
                for (node, section) in doc.as_object().into_iter().flatten() {
                    if !(node == "stork" || node == "/**" || node.ends_with("/stork")) {
                        continue;
                    }
                    let params = section
                        .get("ros__parameters")
                        .and_then(Value::as_object)
                        .with_context(|| {
                            format!("--params-file {path}: {node} has no ros__parameters")
                        })?;
                    for (k, val) in flatten("", params) {
                        set_key(&mut v, &k, val)?;
                    }
                }
            }
            "-e" | "--enclave" => {
                let e = it.next().context("--enclave needs a name")?;
                if !e.starts_with('/') {
                    bail!("--enclave {e}: an enclave name is absolute, e.g. /stork");
                }
                enclave = Some(e.clone());
            }
            "-r" | "--remap" => {
                let r = it.next().context("-r needs FROM:=TO")?;
                match r.split_once(":=") {
                    Some(("__ns", ns)) => {
                        set_key(&mut v, "node.namespace", Value::String(ns.into()))?
                    }
                    _ => bail!("-r {r}: only __ns:=/NAMESPACE is supported"),
                }
            }
            other => bail!(
                "unsupported ROS argument {other:?} (supported: -p, --params-file, -r __ns:=, --enclave)"
            ),
        }
    }
    let raw = serde_json::from_value(v).context("ROS parameters do not fit the configuration")?;
    Ok(RosArgs { raw, enclave })
}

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

/// Steps whose figures the diagnostics' percentiles cover.
const RECENT_STEPS: usize = 1024;

/// The last [`RECENT_STEPS`] values of a figure, in seconds, and its 99th percentile; sized
/// once, so the hot path does not allocate.
struct Recent {
    values: Vec<f64>,
    next: usize,
    scratch: Vec<f64>,
}

impl Default for Recent {
    fn default() -> Self {
        Recent {
            values: Vec::with_capacity(RECENT_STEPS),
            next: 0,
            scratch: Vec::with_capacity(RECENT_STEPS),
        }
    }
}

impl Recent {
    fn add(&mut self, s: f64) {
        if self.values.len() < RECENT_STEPS {
            self.values.push(s);
        } else {
            self.values[self.next] = s;
        }
        self.next = (self.next + 1) % RECENT_STEPS;
    }

    /// The 99th percentile (nearest rank), 0 when empty.
    fn p99(&mut self) -> f64 {
        if self.values.is_empty() {
            return 0.0;
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.values);
        let rank = (self.scratch.len() * 99).div_ceil(100) - 1;
        *self.scratch.select_nth_unstable_by(rank, f64::total_cmp).1
    }
}

/// Per-step latency figures for the diagnostics: the tactile handler's time (since the start,
/// and its recent p99), and the delay from the publisher's DDS source timestamp to the handler's
/// start (recent p99; meaningful when the clocks agree, as on one machine).
#[derive(Default)]
struct Latency {
    count: u64,
    sum: f64,
    max: f64,
    recent: Recent,
    delay: Recent,
}

impl Latency {
    fn add(&mut self, s: f64) {
        self.count += 1;
        self.sum += s;
        self.max = self.max.max(s);
        self.recent.add(s);
    }

    /// Records how long ago (by the system clock) a message stamped `source_ns` was sent.
    fn add_delay(&mut self, source_ns: i64) {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        self.delay.add((now - source_ns).max(0) as f64 * 1e-9);
    }
}

/// `/diagnostics`: WARN when input was refused since the previous report (`rejected_before`).
/// Sensor messages never delivered, from the publishers' sequence numbers.
#[derive(Default)]
struct Lost {
    joints: SequenceGaps<Gid>,
    tactile: SequenceGaps<Gid>,
}

impl Lost {
    fn total(&self) -> u64 {
        self.joints.lost() + self.tactile.lost()
    }
}

fn diagnostics(
    p: &Pipeline,
    lat: &mut Latency,
    store: &ModelStore,
    rejected_before: u64,
    lost: &Lost,
) -> DiagnosticArray {
    let c = p.counters();
    let tc = p.classifier();
    let bvs: usize = tc
        .registry()
        .experts()
        .iter()
        .map(|e| e.model().n_basis())
        .sum();
    let mut values = vec![
        ("classes", tc.registry().len().to_string()),
        ("basis_vectors", bvs.to_string()),
        ("observations", c.observations.to_string()),
        ("grasps", c.grasps.to_string()),
        ("labels", c.labels.to_string()),
        ("outside_grasp", c.outside_grasp.to_string()),
        ("adopted_early", c.adopted.to_string()),
        ("lost_joint_states", lost.joints.lost().to_string()),
        ("lost_tactile", lost.tactile.lost().to_string()),
        (
            "dropped_unpaired",
            c.rejected.get("unpaired").copied().unwrap_or(0).to_string(),
        ),
        ("rejected", c.rejected_total().to_string()),
        (
            "step_latency_mean_ms",
            format!(
                "{:.3}",
                if lat.count == 0 {
                    0.0
                } else {
                    lat.sum / lat.count as f64 * 1e3
                }
            ),
        ),
        ("step_latency_max_ms", format!("{:.3}", lat.max * 1e3)),
        (
            "step_latency_p99_ms",
            format!("{:.3}", lat.recent.p99() * 1e3),
        ),
        (
            "input_delay_p99_ms",
            format!("{:.3}", lat.delay.p99() * 1e3),
        ),
        ("model_dir", store.dir().display().to_string()),
    ];
    let rejected: Vec<(String, String)> = c
        .rejected
        .iter()
        .map(|(k, n)| (format!("rejected_{k}"), n.to_string()))
        .collect();
    let mut kv: Vec<KeyValue> = values
        .drain(..)
        .map(|(k, v)| KeyValue {
            key: k.to_string(),
            value: v,
        })
        .collect();
    kv.extend(
        rejected
            .into_iter()
            .map(|(key, value)| KeyValue { key, value }),
    );
    DiagnosticArray {
        header: Header {
            stamp: Time::from_secs_f64(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64()),
            ),
            frame_id: String::new(),
        },
        status: vec![DiagnosticStatus {
            level: if c.rejected_total() > rejected_before {
                1
            } else {
                0
            },
            name: "stork: classifier".into(),
            message: format!(
                "{} classes, {} observations, {} rejected",
                tc.registry().len(),
                c.observations,
                c.rejected_total()
            ),
            hardware_id: String::new(),
            values: kv,
        }],
    }
}

/// Handles a label request: train aside, save durably, then commit.
fn label(
    p: &mut Pipeline,
    store: &ModelStore,
    req: &LabelFeedbackRequest,
) -> LabelFeedbackResponse {
    let fail = |message: String, p: &Pipeline| LabelFeedbackResponse {
        success: false,
        message,
        created_class: false,
        num_classes: p.classifier().registry().len() as u32,
    };
    let pending = match p.prepare_label(req.grasp_id, &req.label) {
        Ok(x) => x,
        Err(e) => return fail(e.to_string(), p),
    };
    if let Err(e) = store.save(pending.expert()) {
        return fail(
            format!("not learned: the expert could not be saved: {e:#}"),
            p,
        );
    }
    let grasp = pending.grasp();
    match p.commit_label(pending) {
        Ok(o) => LabelFeedbackResponse {
            success: true,
            message: format!(
                "grasp {grasp} learned as {:?} ({} steps, {} basis vectors){}",
                req.label,
                o.steps,
                o.basis_vectors,
                if o.created { ", new class" } else { "" }
            ),
            created_class: o.created,
            num_classes: o.num_classes as u32,
        },
        Err(e) => fail(e.to_string(), p),
    }
}

/// Runs `stork node`.
pub fn run(args: NodeArgs) -> Result<()> {
    let base = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read the configuration {}", p.display()))?;
            RawConfig::from_yaml(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => {
            let _ = load_config(None)?; // checks the default file, if any
            let p = super::config::default_path();
            match std::fs::read_to_string(&p) {
                Ok(text) => {
                    RawConfig::from_yaml(&text).with_context(|| format!("in {}", p.display()))?
                }
                Err(_) => RawConfig::default(),
            }
        }
    };
    let RosArgs {
        raw,
        enclave: enclave_name,
    } = apply_ros_args(&base, &args.ros_args)?;
    // As with rcl: ROS_SECURITY_ENCLAVE_OVERRIDE wins over `--ros-args --enclave`.
    let enclave = super::ros::resolve_enclave(&args.security, |k| {
        let v = std::env::var(k).ok();
        if k == "ROS_SECURITY_ENCLAVE_OVERRIDE" {
            v.or_else(|| enclave_name.clone())
        } else {
            v
        }
    })?;
    let config: Config = raw
        .validate()
        .context("configuration with ROS parameters")?;
    let dir = args
        .model_dir
        .clone()
        .or_else(|| {
            (!config.node.model_dir.is_empty()).then(|| PathBuf::from(&config.node.model_dir))
        })
        .unwrap_or_else(default_dir);
    let (store, experts, rejected) = ModelStore::open(&dir)?;
    for r in &rejected {
        log::error!(
            "model file {} does not load ({}); moved to {}",
            r.path.display(),
            r.reason,
            r.moved_to.display()
        );
    }
    let mut registry = ExpertRegistry::new(config.expert.clone());
    for e in experts {
        let label = e.name().to_string();
        if let Err(e) = registry.insert(e) {
            log::error!("model of class {label:?} left out: {e}");
        }
    }
    log::info!(
        "{} classes loaded from {}",
        registry.len(),
        store.dir().display()
    );
    let pipeline = Pipeline::new(&config, StorkTc::with_registry(registry, config.decision));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(serve(raw, config, pipeline, store, enclave))
}

async fn serve(
    raw: RawConfig,
    config: Config,
    mut p: Pipeline,
    store: ModelStore,
    enclave: Option<PathBuf>,
) -> Result<()> {
    let (context, domain) = super::ros::context(enclave.as_deref())?;
    let (changes_tx, changes_rx) = tokio::sync::mpsc::unbounded_channel();
    let ns = config.node.namespace.clone();
    let mut node = context.new_node(
        NodeName::new(super::ros::node_namespace(&ns), "stork")
            .context("invalid node namespace")?,
        super::node_params::declare(NodeOptions::new().enable_rosout(true), &raw, changes_tx),
    )?;
    let spinner = tokio::spawn(node.spinner()?.spin());
    let sensor = qos_sensor(config.node.sensor_qos);
    let joints = subscribe::<JointState>(
        &mut node,
        &ns,
        "joint_states",
        ("sensor_msgs", "JointState"),
        &sensor,
    )?;
    let tactile = subscribe::<TactileState>(
        &mut node,
        &ns,
        "tactile_states",
        ("stork_msgs", "TactileState"),
        &sensor,
    )?;
    let events = subscribe::<GraspEvent>(
        &mut node,
        &ns,
        "stork/grasp_event",
        ("stork_msgs", "GraspEvent"),
        &qos_reliable(),
    )?;
    let posterior_pub = publisher::<ClassPosterior>(
        &mut node,
        &ns,
        "stork/posterior",
        ("stork_msgs", "ClassPosterior"),
        &qos_reliable(),
    )?;
    let decision_pub = publisher::<GraspDecision>(
        &mut node,
        &ns,
        "stork/decision",
        ("stork_msgs", "GraspDecision"),
        &qos_reliable(),
    )?;
    let diag_pub = publisher::<DiagnosticArray>(
        &mut node,
        &ns,
        "diagnostics",
        ("diagnostic_msgs", "DiagnosticArray"),
        &qos_reliable(),
    )?;
    let label_srv = server::<LabelFeedbackRequest, LabelFeedbackResponse>(
        &mut node,
        &ns,
        "stork/label",
        "LabelFeedback",
    )?;
    let list_srv = server::<ListClassesRequest, ListClassesResponse>(
        &mut node,
        &ns,
        "stork/list_classes",
        "ListClasses",
    )?;
    let forget_srv = server::<ForgetClassRequest, ForgetClassResponse>(
        &mut node,
        &ns,
        "stork/forget_class",
        "ForgetClass",
    )?;
    let save_srv = server::<SaveModelsRequest, SaveModelsResponse>(
        &mut node,
        &ns,
        "stork/save_models",
        "SaveModels",
    )?;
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
    let entities = Entities {
        joints,
        tactile,
        events,
        posterior_pub,
        decision_pub,
        diag_pub,
        label_srv,
        list_srv,
        forget_srv,
        save_srv,
    };
    let result = run_loop(&config, &mut p, &store, &entities, changes_rx, &node).await;
    // Clean shutdown: entities, then the node, then the spinner, the context last.
    drop(entities);
    drop(node);
    spinner.abort();
    let _ = spinner.await;
    drop(context);
    result
}

/// The node's subscriptions, publishers and servers.
struct Entities {
    joints: ros2_client::Subscription<JointState>,
    tactile: ros2_client::Subscription<TactileState>,
    events: ros2_client::Subscription<GraspEvent>,
    posterior_pub: ros2_client::Publisher<ClassPosterior>,
    decision_pub: ros2_client::Publisher<GraspDecision>,
    diag_pub: ros2_client::Publisher<DiagnosticArray>,
    label_srv: ros2_client::Server<LabelFeedbackRequest, LabelFeedbackResponse>,
    list_srv: ros2_client::Server<ListClassesRequest, ListClassesResponse>,
    forget_srv: ros2_client::Server<ForgetClassRequest, ForgetClassResponse>,
    save_srv: ros2_client::Server<SaveModelsRequest, SaveModelsResponse>,
}

/// The state task: one `select!` over every input until a shutdown signal.
async fn run_loop(
    config: &Config,
    p: &mut Pipeline,
    store: &ModelStore,
    en: &Entities,
    mut changes: tokio::sync::mpsc::UnboundedReceiver<Config>,
    node: &Node,
) -> Result<()> {
    let mut joint_stream = std::pin::pin!(en.joints.async_stream());
    let mut tactile_stream = std::pin::pin!(en.tactile.async_stream());
    let mut event_stream = std::pin::pin!(en.events.async_stream());
    let mut label_stream = std::pin::pin!(en.label_srv.receive_request_stream());
    let mut list_stream = std::pin::pin!(en.list_srv.receive_request_stream());
    let mut forget_stream = std::pin::pin!(en.forget_srv.receive_request_stream());
    let mut save_stream = std::pin::pin!(en.save_srv.receive_request_stream());
    let mut tick = tokio::time::interval(Duration::from_secs_f64(config.node.diagnostics_period));
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut interrupt = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())?;
    let mut out = Vec::new();
    let mut latency = Latency::default();
    let mut rejected_at_last_report = 0;
    let mut lost = Lost::default();
    let mut lost_at_last_report = 0;

    loop {
        out.clear();
        // Biased: joint states are drained before tactile states, and both before grasp
        // events, so a tactile message finds its joint state even when both were queued.
        tokio::select! {
            biased;
            Some(r) = joint_stream.next() => match r {
                Ok((m, info)) => {
                    lost.joints.observe(info.publisher_gid(), info.sequence_number());
                    if let Err(e) = p.on_joint_state(&m, &mut out) { say!(node, Warn, "joint state refused: {e}") }
                }
                Err(e) => say!(node, Warn, "joint state unreadable: {e:?}"),
            },
            Some(r) = tactile_stream.next() => match r {
                Ok((m, info)) => {
                    lost.tactile.observe(info.publisher_gid(), info.sequence_number());
                    if let Some(t) = info.source_timestamp() { latency.add_delay(t.to_nanos()) }
                    let t0 = Instant::now();
                    match p.on_tactile(&m, &mut out) {
                        Ok(()) => if !out.is_empty() { latency.add(t0.elapsed().as_secs_f64()) },
                        Err(e) => say!(node, Warn, "tactile state refused: {e}"),
                    }
                }
                Err(e) => say!(node, Warn, "tactile state unreadable: {e:?}"),
            },
            Some(r) = event_stream.next() => match r {
                Ok((m, _)) => if let Err(e) = p.on_grasp_event(&m, &mut out) { say!(node, Warn, "grasp event refused: {e}") },
                Err(e) => say!(node, Warn, "grasp event unreadable: {e:?}"),
            },
            Some(r) = label_stream.next() => if let Ok((id, req)) = r {
                let resp = label(p, store, &req);
                if resp.success { say!(node, Info, "{}", resp.message) } else { say!(node, Warn, "label refused: {}", resp.message) }
                if let Err(e) = en.label_srv.async_send_response(id, resp).await { say!(node, Warn, "label response not sent: {e:?}") }
            } else if let Err(e) = r {
                say!(node, Warn, "label request unreadable: {e:?}");
            },
            Some(r) = list_stream.next() => if let Ok((id, _)) = r {
                if let Err(e) = en.list_srv.async_send_response(id, p.list_classes()).await { say!(node, Warn, "list response not sent: {e:?}") }
            } else if let Err(e) = r {
                say!(node, Warn, "list request unreadable: {e:?}");
            },
            Some(r) = forget_stream.next() => if let Ok((id, req)) = r {
                let resp = if !p.has_class(&req.label) {
                    ForgetClassResponse { success: false, message: format!("no class is named {:?}", req.label) }
                } else if let Some(g) = p.active_grasp() {
                    ForgetClassResponse { success: false, message: format!("grasp {g} is in progress: forget after it ends") }
                } else {
                    match store.remove(&req.label) {
                        Err(e) => ForgetClassResponse { success: false, message: format!("not forgotten: {e:#}") },
                        Ok(()) => match p.forget(&req.label) {
                            Ok(_) => ForgetClassResponse { success: true, message: format!("class {:?} forgotten", req.label) },
                            Err(e) => ForgetClassResponse { success: false, message: e.to_string() },
                        },
                    }
                };
                if let Err(e) = en.forget_srv.async_send_response(id, resp).await { say!(node, Warn, "forget response not sent: {e:?}") }
            } else if let Err(e) = r {
                say!(node, Warn, "forget request unreadable: {e:?}");
            },
            Some(r) = save_stream.next() => if let Ok((id, _)) = r {
                let mut failed = None;
                for e in p.classifier().registry().experts() {
                    if let Err(err) = store.save(e) { failed = Some(format!("{err:#}")); break; }
                }
                let resp = SaveModelsResponse {
                    success: failed.is_none(),
                    message: failed.unwrap_or_else(|| format!("{} experts saved", p.classifier().registry().len())),
                    path: store.dir().display().to_string(),
                };
                if let Err(e) = en.save_srv.async_send_response(id, resp).await { say!(node, Warn, "save response not sent: {e:?}") }
            } else if let Err(e) = r {
                say!(node, Warn, "save request unreadable: {e:?}");
            },
            _ = tick.tick() => {
                let report = diagnostics(p, &mut latency, store, rejected_at_last_report, &lost);
                rejected_at_last_report = p.counters().rejected_total();
                let now_lost = lost.total();
                if now_lost > lost_at_last_report {
                    say!(node, Warn, "{} sensor messages lost in transport since the last report ({now_lost} in all): the node falls behind the publishers, or the network drops them", now_lost - lost_at_last_report);
                }
                lost_at_last_report = now_lost;
                if let Err(e) = en.diag_pub.async_publish(report).await { say!(node, Warn, "diagnostics not published: {e:?}") }
            },
            Some(c) = changes.recv() => p.reconfigure(&c),
            _ = interrupt.recv() => break,
            _ = term.recv() => break,
        }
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
            };
            if let Err(e) = sent {
                say!(node, Warn, "not published: {e}");
            }
        }
    }
    say!(node, Info, "shutting down");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn recent_p99_is_the_nearest_rank_of_the_last_values() {
        let mut r = Recent::default();
        assert_eq!(r.p99(), 0.0);
        for v in 1..=100 {
            r.add(v as f64);
        }
        assert_eq!(r.p99(), 99.0);
        // Only the last RECENT_STEPS values count: large old values are forgotten.
        for _ in 0..RECENT_STEPS {
            r.add(0.5);
        }
        assert_eq!(r.p99(), 0.5);
        r.add(7.0);
        assert_eq!(r.values.len(), RECENT_STEPS);
        assert_eq!(
            r.p99(),
            0.5,
            "one value in 1024 is above the 99th percentile"
        );
    }

    #[test]
    fn ros_args_override_the_configuration() {
        let dir = std::env::temp_dir().join(format!("stork-params-{}.yaml", std::process::id()));
        std::fs::write(
            &dir,
            "stork:\n  ros__parameters:\n    decision.early_decision_steps: 4\n    expert:\n      capacity: 77\n",
        )
        .unwrap();
        let raw = apply_ros_args(
            &RawConfig::default(),
            &args(&[
                "--ros-args",
                "-p",
                "decision.confidence_threshold:=0.9",
                "--params-file",
                dir.to_str().unwrap(),
                "-r",
                "__ns:=/right_hand",
            ]),
        )
        .unwrap()
        .raw;
        assert_eq!(raw.decision.confidence_threshold, 0.9);
        assert_eq!(raw.decision.early_decision_steps, 4);
        assert_eq!(raw.expert.capacity, 77);
        assert_eq!(
            raw.expert.tau, 5,
            "a nested section changes only the keys it names"
        );
        assert_eq!(raw.node.namespace, "/right_hand");
        let raw = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "node.model_dir:=", "-r", "__ns:=/"]),
        )
        .unwrap()
        .raw;
        assert_eq!(
            (raw.node.model_dir.as_str(), raw.node.namespace.as_str()),
            ("", "/")
        );
        raw.validate().unwrap();
        let e = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "expert.capacity:=many"]),
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("do not fit"), "{e:#}");
        let e = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "decision.nope:=1"]),
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("nope"), "{e:#}");
        assert!(apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "--enclave", "x"])
        )
        .is_err());
        let with_enclave = args(&[
            "--ros-args",
            "-p",
            "decision.confidence_threshold:=0.8",
            "-e",
            "/s",
        ]);
        let parsed = apply_ros_args(&RawConfig::default(), &with_enclave).unwrap();
        assert_eq!(parsed.enclave.as_deref(), Some("/s"));
        assert_eq!(parsed.raw.decision.confidence_threshold, 0.8);
        let none = apply_ros_args(&RawConfig::default(), &args(&["--ros-args"])).unwrap();
        assert_eq!(none.enclave, None);
        assert!(apply_ros_args(&RawConfig::default(), &args(&["stray"])).is_err());
    }
}
