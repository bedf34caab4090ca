//! Rust clients of a running `stork node`, so they can use DDS Security where rclpy cannot: a
//! [`ClientNode`] calls the node's services (asking again where that is safe), and [`play`]
//! publishes a bag's grasps with their recorded timing and teaches each recorded label once the
//! node has decided the grasp.

use super::dds::{client, context, dds, publisher, qos_reliable, subscribe, RosError};
use crate::bag::BagMessage;
use crate::interface::msg::{
    GraspDecision, GraspEvent, LabelFeedbackRequest, LabelFeedbackResponse, RosType,
};
use crate::interface::{
    node_namespace, Service, DECISION, GRASP_EVENT, JOINT_STATES, LABEL, POSTERIOR, TACTILE_STATES,
};
use crate::node::LabelReason;
use crate::replay::RecordedGrasp;
use futures::StreamExt;
use ros2_client::{Node, NodeName, NodeOptions};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use thiserror::Error;

/// A client request or a playback that failed.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The DDS side failed.
    #[error(transparent)]
    Ros(#[from] RosError),
    /// A setting out of range.
    #[error("{flag} must be a positive number{unit}, got {value}")]
    Setting {
        /// The setting.
        flag: &'static str,
        /// Its unit, e.g. " of seconds".
        unit: &'static str,
        /// The value given.
        value: f64,
    },
    /// No server of the service was found in time.
    #[error(
        "no {service} server found within {secs} s (is the node running, on this ROS_DOMAIN_ID \
         and namespace; with DDS Security, does it accept this enclave?)"
    )]
    NoServer {
        /// The service.
        service: &'static str,
        /// Seconds waited.
        secs: f64,
    },
    /// The service did not answer in time.
    #[error("{service} did not answer within {secs} s{}", if *asked > 1 { format!(", asked {asked} times") } else { String::new() })]
    NoAnswer {
        /// The service.
        service: &'static str,
        /// Seconds waited.
        secs: f64,
        /// Times asked.
        asked: u32,
    },
    /// The service call failed.
    #[error("{service} failed: {reason}")]
    CallFailed {
        /// The service.
        service: &'static str,
        /// The middleware's error.
        reason: String,
    },
    /// No node was found in time (playback).
    #[error(
        "no stork node found within {0} s (its topics and stork/label; with DDS Security, does \
         it accept this enclave?)"
    )]
    NoNode(f64),
    /// The node did not decide a grasp in time.
    #[error("no decision for grasp {grasp} within {secs} s")]
    NoDecision {
        /// The grasp.
        grasp: u64,
        /// Seconds waited.
        secs: f64,
    },
    /// The node refused a label.
    #[error("label of grasp {grasp} refused: {message}")]
    LabelRefused {
        /// The grasp.
        grasp: u64,
        /// The node's reason.
        message: String,
    },
    /// Messages could not be published.
    #[error(
        "{count} messages could not be published, so the node saw incomplete grasps (first: {first})"
    )]
    Unpublished {
        /// How many.
        count: usize,
        /// The first failure.
        first: String,
    },
}

/// How long a client waits for an answer before it asks again (where it may).
pub const ASK_AGAIN_AFTER: Duration = Duration::from_secs(5);

/// Whether a request may be sent again when its answer is late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AskAgain {
    /// Asking twice does what asking once does, or the repeat is recognised (a repeated
    /// label of a named grasp is refused as already labelled with that label).
    Yes,
    /// A repeat could do something else: forgetting a class (a second request would report
    /// the class unknown), or labelling "the most recent grasp" (another may have finished).
    No,
}

/// A service's answer, and whether the request was sent more than once.
#[derive(Debug)]
pub struct Answer<Resp> {
    /// The response.
    pub response: Resp,
    /// Whether the request was sent more than once.
    pub asked_again: bool,
}

/// What a label's answer says: `Ok` with the message of a learned label, `Err` with the node's
/// reason for refusing it. A refusal only because an earlier copy of the same request, sent
/// from this client, was learned (its answer was lost, so the request was sent again) counts as
/// learned.
pub fn label_answer(
    a: &Answer<LabelFeedbackResponse>,
    grasp_id: u64,
    label: &str,
) -> Result<String, String> {
    let r = &a.response;
    if r.success {
        Ok(r.message.clone())
    } else if a.asked_again && r.reason == LabelReason::RepeatedLabel.code() {
        Ok(format!(
            "grasp {grasp_id} learned as {label:?} (answer to a repeated request)"
        ))
    } else {
        Err(r.message.clone())
    }
}

/// A client node on its own context, with its spinner running.
pub struct ClientNode {
    node: Node,
    spinner: tokio::task::JoinHandle<()>,
    context: ros2_client::Context,
    timeout: Duration,
    ns: String,
}

impl ClientNode {
    /// A client node named `stork_<role>_<pid>` in `namespace`, waiting up to `timeout`
    /// seconds for the node and each answer, secured by `enclave` (or the ROS security
    /// variables).
    pub fn new(
        namespace: &str,
        timeout: f64,
        enclave: Option<&Path>,
        role: &str,
    ) -> Result<ClientNode, ClientError> {
        if !(timeout > 0.0 && timeout.is_finite()) {
            return Err(ClientError::Setting {
                flag: "--timeout",
                unit: " of seconds",
                value: timeout,
            });
        }
        let enclave = super::dds::resolve_enclave(enclave, |k| std::env::var(k).ok())?;
        let (context, _) = context(enclave.as_deref())?;
        let name = NodeName::new(
            node_namespace(namespace),
            &format!("stork_{role}_{}", std::process::id()),
        )
        .map_err(|e| RosError::Name {
            name: namespace.to_string(),
            reason: e.to_string(),
        })?;
        // No parameter services: a client's permissions need not cover them.
        let mut node = context
            .new_node(name, NodeOptions::new().start_parameter_services(false))
            .map_err(dds("create the client node"))?;
        let node_spin = node.spinner().map_err(dds("spin the client node"))?.spin();
        let spinner = tokio::spawn(async move {
            let _ = node_spin.await;
        });
        Ok(ClientNode {
            node,
            spinner,
            context,
            timeout: Duration::from_secs_f64(timeout),
            ns: namespace.to_string(),
        })
    }

    /// Shuts down in order: the node, its spinner, the context last.
    pub async fn shutdown(self) {
        drop(self.node);
        self.spinner.abort();
        let _ = self.spinner.await;
        drop(self.context);
    }

    /// Calls `s`; see [`ClientNode::call_with`].
    pub async fn call<Req, Resp>(
        &mut self,
        s: &Service<Req, Resp>,
        req: Req,
        again: AskAgain,
    ) -> Result<Answer<Resp>, ClientError>
    where
        Req: ros2_client::Message + Clone + RosType + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let mut c = client(&mut self.node, &self.ns, s)?;
        self.call_with(&mut c, s, req, again).await
    }

    /// Calls `s` through `c`: waits for the server, then for the answer, both within the
    /// timeout. With [`AskAgain::Yes`], a request unanswered after [`ASK_AGAIN_AFTER`] is sent
    /// again from a new client (new DDS endpoints, which `c` then becomes), while at least 1.5
    /// times that is left: with DDS Security, RustDDS 0.15 can leave a freshly matched pair of
    /// endpoints without their crypto keys, so that nothing they send ever arrives.
    ///
    /// A repeat is recognised only while the node keeps the grasp: after a restart of the node
    /// it answers "no finished grasp", though the first request's label was saved.
    pub async fn call_with<Req, Resp>(
        &mut self,
        c: &mut ros2_client::Client<Req, Resp>,
        s: &Service<Req, Resp>,
        req: Req,
        again: AskAgain,
    ) -> Result<Answer<Resp>, ClientError>
    where
        Req: ros2_client::Message + Clone + RosType + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let service = s.name;
        let secs = self.timeout.as_secs_f64();
        let deadline = Instant::now() + self.timeout;
        let left = || deadline.saturating_duration_since(Instant::now());
        let mut asked = 0u32;
        let unanswered = |asked| ClientError::NoAnswer {
            service,
            secs,
            asked,
        };
        loop {
            let found = tokio::time::timeout(left(), c.wait_for_service(&self.node)).await;
            if found.is_err() {
                if asked > 0 {
                    return Err(unanswered(asked));
                }
                return Err(ClientError::NoServer { service, secs });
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
                Ok(Err(e)) => {
                    return Err(ClientError::CallFailed {
                        service,
                        reason: format!("{e:?}"),
                    })
                }
                Err(_) if window >= rest => return Err(unanswered(asked)),
                Err(_) => {
                    log::warn!(
                        "{service}: no answer within {} s, asking again from new endpoints",
                        window.as_secs_f64()
                    );
                    *c = client(&mut self.node, &self.ns, s)?;
                }
            }
        }
    }
}

/// One grasp played: what the node decided, and what teaching it said.
#[derive(Debug)]
pub struct Played<'a> {
    /// Its position among the grasps played, 0-based.
    pub index: usize,
    /// The grasp.
    pub grasp: &'a RecordedGrasp,
    /// Its id.
    pub id: u64,
    /// The node's decision at END.
    pub decision: GraspDecision,
    /// The node's answer to the label (`None` when not teaching).
    pub taught: Option<String>,
    /// Whether every step was classified before END.
    pub settled: bool,
}

/// What the player has heard from the node, per grasp id.
#[derive(Default)]
struct Heard {
    posteriors: HashMap<u64, usize>,
    decisions: HashMap<u64, GraspDecision>,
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

/// Publishes `grasps` to the node at `rate` times their recorded speed and, when `teach`,
/// teaches each recorded label once the node has decided the grasp; `on_grasp` hears each
/// grasp played.
pub async fn play(
    n: &mut ClientNode,
    grasps: &[RecordedGrasp],
    rate: f64,
    teach: bool,
    mut on_grasp: impl FnMut(Played<'_>),
) -> Result<(), ClientError> {
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(ClientError::Setting {
            flag: "--rate",
            unit: "",
            value: rate,
        });
    }
    let ns = n.ns.clone();
    let q = qos_reliable();
    let node = &mut n.node;
    let joints = publisher(node, &ns, &JOINT_STATES, &q)?;
    let tactile = publisher(node, &ns, &TACTILE_STATES, &q)?;
    let events = publisher(node, &ns, &GRASP_EVENT, &q)?;
    let posteriors = subscribe(node, &ns, &POSTERIOR, &q)?;
    let decisions = subscribe(node, &ns, &DECISION, &q)?;
    let mut label = if teach {
        Some(client(node, &ns, &LABEL)?)
    } else {
        None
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
    let publishers = Publishers {
        joints: &joints,
        tactile: &tactile,
        events: &events,
    };
    let result = publish_grasps(
        n,
        grasps,
        rate,
        publishers,
        &mut label,
        &heard,
        &mut on_grasp,
    )
    .await;
    listener.abort();
    let _ = listener.await;
    result
}

struct Publishers<'a> {
    joints: &'a ros2_client::Publisher<crate::interface::msg::JointState>,
    tactile: &'a ros2_client::Publisher<crate::interface::msg::TactileState>,
    events: &'a ros2_client::Publisher<GraspEvent>,
}

async fn publish_grasps(
    n: &mut ClientNode,
    grasps: &[RecordedGrasp],
    rate: f64,
    p: Publishers<'_>,
    label: &mut Option<ros2_client::Client<LabelFeedbackRequest, LabelFeedbackResponse>>,
    heard: &Mutex<Heard>,
    on_grasp: &mut impl FnMut(Played<'_>),
) -> Result<(), ClientError> {
    let found = tokio::time::timeout(n.timeout, async {
        p.joints.wait_for_subscription(&n.node).await;
        p.tactile.wait_for_subscription(&n.node).await;
        p.events.wait_for_subscription(&n.node).await;
        if let Some(c) = label.as_ref() {
            c.wait_for_service(&n.node).await;
        }
    })
    .await;
    if found.is_err() {
        return Err(ClientError::NoNode(n.timeout.as_secs_f64()));
    }
    tokio::time::sleep(Duration::from_millis(500)).await; // discovery settles both ways
    let settle = Duration::from_secs(2);
    let mut failed = Unpublished::default();
    let t_wall0 = Instant::now();
    let t_bag0 = grasps
        .first()
        .and_then(|g| g.messages.first())
        .map_or(0, |m| m.log_time);
    for (index, g) in grasps.iter().enumerate() {
        let mut grasp_id = 0;
        let mut sent = 0usize;
        let mut settled = true;
        for m in &g.messages {
            let due = t_wall0
                + Duration::from_secs_f64(m.log_time.saturating_sub(t_bag0) as f64 * 1e-9 / rate);
            tokio::time::sleep_until(due.into()).await;
            let gap = match &m.message {
                BagMessage::Joint(j) => {
                    failed.note(JOINT_STATES.name, p.joints.async_publish(j.clone()).await);
                    Duration::from_millis(3)
                }
                BagMessage::Tactile(t) => {
                    failed.note(
                        TACTILE_STATES.name,
                        p.tactile.async_publish(t.clone()).await,
                    );
                    sent += 1;
                    Duration::from_millis(3)
                }
                BagMessage::Event(e) => {
                    grasp_id = e.grasp_id;
                    if e.event == GraspEvent::END {
                        let id = grasp_id;
                        settled = wait_for(heard, settle, |h| {
                            h.posteriors.get(&id).copied().unwrap_or(0) >= sent
                        })
                        .await;
                    }
                    failed.note(GRASP_EVENT.name, p.events.async_publish(e.clone()).await);
                    Duration::from_millis(5)
                }
                BagMessage::Label(_) => Duration::ZERO,
            };
            // Keeps a joint state ahead of its tactile state on the wire.
            tokio::time::sleep(gap).await;
        }
        let id = grasp_id;
        if !wait_for(heard, n.timeout, |h| h.decisions.contains_key(&id)).await {
            return Err(ClientError::NoDecision {
                grasp: id,
                secs: n.timeout.as_secs_f64(),
            });
        }
        let decision = heard.lock().expect("not poisoned").decisions[&id].clone();
        let mut taught = None;
        if let Some(c) = label.as_mut() {
            let req = LabelFeedbackRequest {
                grasp_id: id,
                label: g.label.clone(),
            };
            let a = n.call_with(c, &LABEL, req, AskAgain::Yes).await?;
            taught = Some(
                label_answer(&a, id, &g.label)
                    .map_err(|message| ClientError::LabelRefused { grasp: id, message })?,
            );
        }
        on_grasp(Played {
            index,
            grasp: g,
            id,
            decision,
            taught,
            settled,
        });
    }
    if let Some(first) = failed.first {
        return Err(ClientError::Unpublished {
            count: failed.count,
            first,
        });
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
