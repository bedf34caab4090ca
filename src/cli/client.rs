//! `stork call` and `stork play`: ROS 2 clients of a running `stork node`, in Rust, so they can
//! use DDS Security (`--security-enclave`) where rclpy cannot. `call` calls one service; `play`
//! publishes a bag's grasps with their recorded timing and teaches each recorded label once
//! the node has decided the grasp (like `launch_scripts/replay_bag.py`).

use super::ros::{client, publisher, qos_reliable, subscribe, SecurityArgs};
use anyhow::{bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::{Node, NodeName, NodeOptions};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use stork::bag::BagMessage;
use stork::interfaces::*;

/// Options every client command has.
#[derive(Debug, Clone, clap::Args)]
pub struct ClientArgs {
    /// The node's namespace (node.namespace), e.g. /robot1.
    #[arg(long, default_value = "", global = true)]
    namespace: String,
    /// Seconds to wait for the node to be discovered and for each answer.
    #[arg(long, default_value_t = 10.0, global = true)]
    timeout: f64,
    #[command(flatten)]
    security: SecurityArgs,
}

/// `stork call`: one service call to a running node.
#[derive(Debug, clap::Args)]
pub struct CallArgs {
    #[command(subcommand)]
    service: Service,
    #[command(flatten)]
    common: ClientArgs,
}

#[derive(Debug, clap::Subcommand)]
enum Service {
    /// `stork/label`: teaches the true label of a finished grasp.
    Label {
        /// The label.
        label: String,
        /// Grasp id (0: the most recent finished grasp).
        #[arg(long, default_value_t = 0)]
        grasp_id: u64,
    },
    /// `stork/list_classes`: the known classes.
    ListClasses,
    /// `stork/forget_class`: removes a class and its model.
    ForgetClass {
        /// The class.
        label: String,
    },
    /// `stork/save_models`: saves every model now.
    SaveModels,
}

/// `stork play`: publishes a bag's grasps to a running node and teaches their labels.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// A rosbag2 MCAP file of grasps (bags/README.md).
    bag: PathBuf,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Skip the first K grasps of the bag.
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// Play only N grasps (after the skipped ones).
    #[arg(long)]
    grasps: Option<usize>,
    /// Publish the grasps but do not call stork/label.
    #[arg(long)]
    no_label: bool,
    #[command(flatten)]
    common: ClientArgs,
}

/// A client node on its own context, with its spinner running.
struct ClientNode {
    node: Node,
    spinner: tokio::task::JoinHandle<()>,
    context: ros2_client::Context,
    timeout: Duration,
    ns: String,
}

impl ClientNode {
    fn new(common: &ClientArgs, role: &str) -> Result<ClientNode> {
        if !(common.timeout > 0.0 && common.timeout.is_finite()) {
            bail!(
                "--timeout must be a positive number of seconds, got {}",
                common.timeout
            );
        }
        let enclave = super::ros::resolve_enclave(&common.security, |k| std::env::var(k).ok())?;
        let (context, _) = super::ros::context(enclave.as_deref())?;
        let ns = super::ros::node_namespace(&common.namespace);
        let mut node = context.new_node(
            NodeName::new(ns, &format!("stork_{role}_{}", std::process::id()))
                .context("invalid --namespace")?,
            // No parameter services: a client's permissions need not cover them.
            NodeOptions::new().start_parameter_services(false),
        )?;
        let node_spin = node.spinner()?.spin();
        let spinner = tokio::spawn(async move {
            let _ = node_spin.await;
        });
        Ok(ClientNode {
            node,
            spinner,
            context,
            timeout: Duration::from_secs_f64(common.timeout),
            ns: common.namespace.clone(),
        })
    }

    /// Shuts down in order: the node, its spinner, the context last (entities are dropped
    /// before, by the caller).
    async fn shutdown(self) {
        drop(self.node);
        self.spinner.abort();
        let _ = self.spinner.await;
        drop(self.context);
    }

    /// Calls `service`; see [`ClientNode::call_with`].
    async fn call<Req, Resp>(
        &mut self,
        service: &str,
        ty: &str,
        req: Req,
        again: AskAgain,
    ) -> Result<Answer<Resp>>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let mut c = client::<Req, Resp>(&mut self.node, &self.ns, service, ty)?;
        self.call_with(&mut c, service, ty, req, again).await
    }

    /// Calls `service` through `c`: waits for the server, then for the answer, both within
    /// the timeout. With [`AskAgain::Yes`], a request unanswered after [`ASK_AGAIN_AFTER`] is
    /// sent again from a new client (new DDS endpoints, which `c` then becomes), while at least
    /// 1.5 times that is left: with DDS Security, RustDDS 0.15 can leave a freshly matched pair
    /// of endpoints without their crypto keys, so that nothing they send ever arrives.
    ///
    /// A repeat is recognised only while the node keeps the grasp: after a restart of the node
    /// it answers "no finished grasp", though the first request's label was saved.
    async fn call_with<Req, Resp>(
        &mut self,
        c: &mut ros2_client::Client<Req, Resp>,
        service: &str,
        ty: &str,
        req: Req,
        again: AskAgain,
    ) -> Result<Answer<Resp>>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let secs = self.timeout.as_secs_f64();
        let deadline = Instant::now() + self.timeout;
        let left = || deadline.saturating_duration_since(Instant::now());
        let mut asked = 0u32;
        let unanswered = |asked: u32| {
            let times = if asked > 1 {
                format!(", asked {asked} times")
            } else {
                String::new()
            };
            anyhow::anyhow!("{service} did not answer within {secs} s{times}")
        };
        loop {
            let found = tokio::time::timeout(left(), c.wait_for_service(&self.node)).await;
            if found.is_err() {
                if asked > 0 {
                    return Err(unanswered(asked));
                }
                bail!(
                    "no {service} server found within {secs} s (is the node running, on this \
                     ROS_DOMAIN_ID and namespace; with DDS Security, does it accept this enclave?)"
                );
            }
            asked += 1;
            let rest = left();
            // Asking again needs time to find the server and answer: otherwise wait out the rest.
            let window = match again {
                AskAgain::Yes if rest > ASK_AGAIN_AFTER + ASK_AGAIN_AFTER / 2 => ASK_AGAIN_AFTER,
                _ => rest,
            };
            match tokio::time::timeout(window, c.async_call_service(req.clone())).await {
                Ok(Ok(response)) => {
                    return Ok(Answer {
                        response,
                        asked_again: asked > 1,
                    })
                }
                Ok(Err(e)) => bail!("{service} failed: {e:?}"),
                Err(_) if window >= rest => return Err(unanswered(asked)),
                Err(_) => {
                    log::warn!(
                        "{service}: no answer within {} s, asking again from new endpoints",
                        window.as_secs_f64()
                    );
                    *c = client::<Req, Resp>(&mut self.node, &self.ns, service, ty)?;
                }
            }
        }
    }
}

/// How long a client waits for an answer before it asks again (where it may).
const ASK_AGAIN_AFTER: Duration = Duration::from_secs(5);

/// Whether a request may be sent again when its answer is late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AskAgain {
    /// Asking twice does what asking once does, or the repeat is recognised (a repeated
    /// label of a named grasp is refused as already labelled with that label).
    Yes,
    /// A repeat could do something else: forgetting a class (a second request would report
    /// the class unknown), or labelling "the most recent grasp" (another may have finished).
    No,
}

/// A service's answer, and whether the request was sent more than once.
struct Answer<Resp> {
    response: Resp,
    asked_again: bool,
}

/// What a label's answer says: `Ok` with the message of a learned label, `Err` with the node's
/// reason for refusing it. A refusal only because an earlier copy of the same request, sent
/// from this client, was learned (its answer was lost, so the request was sent again) counts as
/// learned.
fn label_answer(
    a: &Answer<LabelFeedbackResponse>,
    grasp_id: u64,
    label: &str,
) -> std::result::Result<String, String> {
    let repeat = stork::pipeline::LabelError::AlreadyLabelled {
        grasp: grasp_id,
        label: label.to_string(),
    };
    let r = &a.response;
    if r.success {
        Ok(r.message.clone())
    } else if a.asked_again && r.message == repeat.to_string() {
        Ok(format!(
            "grasp {grasp_id} learned as {label:?} (answer to a repeated request)"
        ))
    } else {
        Err(r.message.clone())
    }
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

/// Runs `stork call`.
pub fn call(args: CallArgs) -> Result<()> {
    runtime()?.block_on(call_async(args))
}

async fn call_async(args: CallArgs) -> Result<()> {
    let mut n = ClientNode::new(&args.common, "call")?;
    let result = call_one(&mut n, args.service).await;
    n.shutdown().await;
    result
}

async fn call_one(n: &mut ClientNode, service: Service) -> Result<()> {
    match service {
        Service::Label { label, grasp_id } => {
            let again = if grasp_id == 0 {
                AskAgain::No
            } else {
                AskAgain::Yes
            };
            let req = LabelFeedbackRequest {
                grasp_id,
                label: label.clone(),
            };
            let a = n.call("stork/label", "LabelFeedback", req, again).await?;
            match label_answer(&a, grasp_id, &label) {
                Ok(m) => println!("{m} ({} classes)", a.response.num_classes),
                Err(m) => bail!("label refused: {m}"),
            }
        }
        Service::ListClasses => {
            let req = ListClassesRequest {
                structure_needs_at_least_one_member: 0,
            };
            let r: ListClassesResponse = n
                .call("stork/list_classes", "ListClasses", req, AskAgain::Yes)
                .await?
                .response;
            if !r.success {
                bail!("list_classes failed: {}", r.message);
            }
            for (i, c) in r.classes.iter().enumerate() {
                let grasps = r.grasps_learned.get(i).copied().unwrap_or(0);
                let bv = r.basis_vectors.get(i).copied().unwrap_or(0);
                println!("{c}\t{grasps} grasps\t{bv} basis vectors");
            }
        }
        Service::ForgetClass { label } => {
            let r: ForgetClassResponse = n
                .call(
                    "stork/forget_class",
                    "ForgetClass",
                    ForgetClassRequest { label },
                    AskAgain::No,
                )
                .await?
                .response;
            if !r.success {
                bail!("forget_class refused: {}", r.message);
            }
            println!("{}", r.message);
        }
        Service::SaveModels => {
            let req = SaveModelsRequest {
                structure_needs_at_least_one_member: 0,
            };
            let r: SaveModelsResponse = n
                .call("stork/save_models", "SaveModels", req, AskAgain::Yes)
                .await?
                .response;
            if !r.success {
                bail!("save_models failed: {}", r.message);
            }
            println!("{} ({})", r.message, r.path);
        }
    }
    Ok(())
}

/// What the player has heard from the node, per grasp id.
#[derive(Default)]
struct Heard {
    posteriors: HashMap<u64, usize>,
    decisions: HashMap<u64, GraspDecision>,
}

/// Runs `stork play`.
pub fn play(args: PlayArgs) -> Result<()> {
    if !(args.rate > 0.0 && args.rate.is_finite()) {
        bail!("--rate must be a positive number, got {}", args.rate);
    }
    let bytes =
        std::fs::read(&args.bag).with_context(|| format!("cannot read {}", args.bag.display()))?;
    let messages =
        stork::bag::read_bag(&bytes).with_context(|| format!("in {}", args.bag.display()))?;
    let mut grasps = stork::replay::split_grasps(&messages)
        .with_context(|| format!("in {}", args.bag.display()))?;
    grasps.drain(..args.skip.min(grasps.len()));
    if let Some(n) = args.grasps {
        grasps.truncate(n);
    }
    if grasps.is_empty() {
        bail!(
            "no grasps to play in {} (--skip {})",
            args.bag.display(),
            args.skip
        );
    }
    runtime()?.block_on(play_async(&args, grasps))
}

/// Waits until `cond` holds of what was heard, or `timeout` passes; returns whether it held.
async fn wait_for(heard: &Mutex<Heard>, timeout: Duration, cond: impl Fn(&Heard) -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        if cond(&heard.lock().expect("not poisoned")) {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

async fn play_async(args: &PlayArgs, grasps: Vec<stork::replay::RecordedGrasp>) -> Result<()> {
    let mut n = ClientNode::new(&args.common, "player")?;
    let result = play_grasps(&mut n, args, &grasps).await;
    n.shutdown().await;
    result
}

async fn play_grasps(
    n: &mut ClientNode,
    args: &PlayArgs,
    grasps: &[stork::replay::RecordedGrasp],
) -> Result<()> {
    let ns = n.ns.clone();
    let q = qos_reliable();
    let node = &mut n.node;
    let joints =
        publisher::<JointState>(node, &ns, "joint_states", ("sensor_msgs", "JointState"), &q)?;
    let tactile = publisher::<TactileState>(
        node,
        &ns,
        "tactile_states",
        ("stork_msgs", "TactileState"),
        &q,
    )?;
    let events = publisher::<GraspEvent>(
        node,
        &ns,
        "stork/grasp_event",
        ("stork_msgs", "GraspEvent"),
        &q,
    )?;
    let posteriors = subscribe::<ClassPosterior>(
        node,
        &ns,
        "stork/posterior",
        ("stork_msgs", "ClassPosterior"),
        &q,
    )?;
    let decisions = subscribe::<GraspDecision>(
        node,
        &ns,
        "stork/decision",
        ("stork_msgs", "GraspDecision"),
        &q,
    )?;
    let mut label = if args.no_label {
        None
    } else {
        Some(client::<LabelFeedbackRequest, LabelFeedbackResponse>(
            node,
            &ns,
            "stork/label",
            "LabelFeedback",
        )?)
    };
    let heard = Arc::new(Mutex::new(Heard::default()));
    let h = heard.clone();
    let listener = tokio::spawn(async move {
        let p = posteriors.async_stream();
        let d = decisions.async_stream();
        futures::pin_mut!(p, d);
        loop {
            tokio::select! {
                Some(Ok((m, _))) = p.next() => {
                    *h.lock().expect("not poisoned").posteriors.entry(m.grasp_id).or_default() += 1;
                }
                Some(Ok((m, _))) = d.next() => {
                    if !m.early {
                        h.lock().expect("not poisoned").decisions.insert(m.grasp_id, m);
                    }
                }
                else => break,
            }
        }
    });
    let result = publish_grasps(
        n,
        args,
        grasps,
        (&joints, &tactile, &events),
        &mut label,
        &heard,
    )
    .await;
    listener.abort();
    let _ = listener.await;
    result
}

type Publishers<'a> = (
    &'a ros2_client::Publisher<JointState>,
    &'a ros2_client::Publisher<TactileState>,
    &'a ros2_client::Publisher<GraspEvent>,
);

async fn publish_grasps(
    n: &mut ClientNode,
    args: &PlayArgs,
    grasps: &[stork::replay::RecordedGrasp],
    (joints, tactile, events): Publishers<'_>,
    label: &mut Option<ros2_client::Client<LabelFeedbackRequest, LabelFeedbackResponse>>,
    heard: &Mutex<Heard>,
) -> Result<()> {
    let found = tokio::time::timeout(n.timeout, async {
        joints.wait_for_subscription(&n.node).await;
        tactile.wait_for_subscription(&n.node).await;
        events.wait_for_subscription(&n.node).await;
        if let Some(c) = label.as_ref() {
            c.wait_for_service(&n.node).await;
        }
    })
    .await;
    if found.is_err() {
        bail!(
            "no stork node found within {} s (its topics and stork/label; with DDS Security, \
             does it accept this enclave?)",
            n.timeout.as_secs_f64()
        );
    }
    tokio::time::sleep(Duration::from_millis(500)).await; // discovery settles both ways
    let settle = Duration::from_secs(2);
    let mut failed = Unpublished::default();
    let (mut known, mut hits) = (0usize, 0usize);
    let mut seen = std::collections::HashSet::new();
    let t_wall0 = Instant::now();
    let t_bag0 = grasps
        .first()
        .and_then(|g| g.messages.first())
        .map_or(0, |m| m.log_time);
    for (i, g) in grasps.iter().enumerate() {
        let mut grasp_id = 0;
        let mut sent = 0usize;
        for m in &g.messages {
            let due = t_wall0
                + Duration::from_secs_f64(
                    m.log_time.saturating_sub(t_bag0) as f64 * 1e-9 / args.rate,
                );
            tokio::time::sleep_until(due.into()).await;
            let gap = match &m.message {
                BagMessage::Joint(j) => {
                    failed.note("joint_states", joints.async_publish(j.clone()).await);
                    Duration::from_millis(3)
                }
                BagMessage::Tactile(t) => {
                    failed.note("tactile_states", tactile.async_publish(t.clone()).await);
                    sent += 1;
                    Duration::from_millis(3)
                }
                BagMessage::Event(e) => {
                    grasp_id = e.grasp_id;
                    if e.event == GraspEvent::END {
                        let id = grasp_id;
                        let ok = wait_for(heard, settle, |h| {
                            h.posteriors.get(&id).copied().unwrap_or(0) >= sent
                        })
                        .await;
                        if !ok {
                            eprintln!(
                                "grasp {id}: not every step classified before END (a node that \
                                 saw later stamps refuses earlier ones: see its /diagnostics)"
                            );
                        }
                    }
                    failed.note("stork/grasp_event", events.async_publish(e.clone()).await);
                    Duration::from_millis(5)
                }
                BagMessage::Label(_) => Duration::ZERO,
            };
            // Keeps a joint state ahead of its tactile state on the wire.
            tokio::time::sleep(gap).await;
        }
        let id = grasp_id;
        if !wait_for(heard, n.timeout, |h| h.decisions.contains_key(&id)).await {
            bail!(
                "no decision for grasp {id} within {} s",
                n.timeout.as_secs_f64()
            );
        }
        let d = heard.lock().expect("not poisoned").decisions[&id].clone();
        let mut taught = String::new();
        if let Some(c) = label.as_mut() {
            let req = LabelFeedbackRequest {
                grasp_id: id,
                label: g.label.clone(),
            };
            let a = n
                .call_with(c, "stork/label", "LabelFeedback", req, AskAgain::Yes)
                .await?;
            taught = match label_answer(&a, id, &g.label) {
                Ok(m) => format!("; {m}"),
                Err(m) => bail!("label of grasp {id} refused: {m}"),
            };
        }
        if seen.contains(&g.label) {
            known += 1;
            hits += usize::from(d.label == g.label);
        }
        seen.insert(g.label.clone());
        println!(
            "grasp {:>3} (id {id}) {:<20} -> {:<22} {:.3}{taught}",
            i + 1,
            g.label,
            format!("{:?}", d.label),
            d.confidence
        );
    }
    if known > 0 {
        println!(
            "accuracy (grasps of known classes) {:.3} ({hits}/{known})",
            hits as f64 / known as f64
        );
    }
    if let Some(first) = failed.first {
        bail!(
            "{} messages could not be published, so the node saw incomplete grasps (first: {first})",
            failed.count
        );
    }
    Ok(())
}

/// Messages the player could not publish: how many, and the first error.
#[derive(Default)]
struct Unpublished {
    count: usize,
    first: Option<String>,
}

impl Unpublished {
    /// Counts a failed publish on `topic` (and logs the first).
    fn note<E: std::fmt::Debug>(&mut self, topic: &str, r: Result<(), E>) {
        if let Err(e) = r {
            self.count += 1;
            if self.first.is_none() {
                log::warn!("cannot publish on {topic}: {e:?}");
                self.first = Some(format!("{topic}: {e:?}"));
            }
        }
    }
}
