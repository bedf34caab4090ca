//! `stork call` and `stork play`: the command line of the Rust clients of a running
//! `stork node` ([`stork::ros::client`]), which can use DDS Security
//! (`--security-enclave`) where rclpy cannot. `call` calls one service; `play` publishes a
//! bag's grasps with their recorded timing and teaches each recorded label once the node has
//! decided the grasp (like `launch_scripts/replay_bag.py`).

use super::ros::SecurityArgs;
use anyhow::{bail, Context as _, Result};
use std::collections::HashSet;
use std::path::PathBuf;
use stork::interface::msg::*;
use stork::interface::{FORGET_CLASS, LABEL, LIST_CLASSES, SAVE_MODELS};
use stork::ros::client::{label_answer, play, AskAgain, ClientNode, Played};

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

impl ClientArgs {
    fn node(&self, role: &str) -> Result<ClientNode> {
        Ok(ClientNode::new(
            &self.namespace,
            self.timeout,
            self.security.security_enclave.as_deref(),
            role,
        )?)
    }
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

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

/// Runs `stork call`.
pub fn call(args: CallArgs) -> Result<()> {
    runtime()?.block_on(async {
        let mut n = args.common.node("call")?;
        let result = call_one(&mut n, args.service).await;
        n.shutdown().await;
        result
    })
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
            let a = n.call(&LABEL, req, again).await?;
            match label_answer(&a, grasp_id, &label) {
                Ok(m) => println!("{m} ({} classes)", a.response.num_classes),
                Err(m) => bail!("label refused: {m}"),
            }
        }
        Service::ListClasses => {
            let req = ListClassesRequest {
                structure_needs_at_least_one_member: 0,
            };
            let r = n.call(&LIST_CLASSES, req, AskAgain::Yes).await?.response;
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
            let req = ForgetClassRequest { label };
            let r = n.call(&FORGET_CLASS, req, AskAgain::No).await?.response;
            if !r.success {
                bail!("forget_class refused: {}", r.message);
            }
            println!("{}", r.message);
        }
        Service::SaveModels => {
            let req = SaveModelsRequest {
                structure_needs_at_least_one_member: 0,
            };
            let r = n.call(&SAVE_MODELS, req, AskAgain::Yes).await?.response;
            if !r.success {
                bail!("save_models failed: {}", r.message);
            }
            println!("{} ({})", r.message, r.path);
        }
    }
    Ok(())
}

/// Runs `stork play`.
pub fn play_bag(args: PlayArgs) -> Result<()> {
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
    let (mut known, mut hits) = (0usize, 0usize);
    let mut seen = HashSet::new();
    let report = |p: Played<'_>| {
        if !p.settled {
            eprintln!(
                "grasp {}: not every step classified before END (a node that saw later stamps \
                 refuses earlier ones: see its /diagnostics)",
                p.id
            );
        }
        let truth = &p.grasp.label;
        if seen.contains(truth) {
            known += 1;
            hits += usize::from(p.decision.label == *truth);
        }
        seen.insert(truth.clone());
        let taught = p.taught.map(|m| format!("; {m}")).unwrap_or_default();
        println!(
            "grasp {:>3} (id {}) {:<20} -> {:<22} {:.3}{taught}",
            p.index + 1,
            p.id,
            truth,
            format!("{:?}", p.decision.label),
            p.decision.confidence
        );
    };
    let result = runtime()?.block_on(async {
        let mut n = args.common.node("player")?;
        let result = play(&mut n, &grasps, args.rate, !args.no_label, report).await;
        n.shutdown().await;
        result.map_err(anyhow::Error::from)
    });
    if known > 0 && result.is_ok() {
        println!(
            "accuracy (grasps of known classes) {:.3} ({hits}/{known})",
            hits as f64 / known as f64
        );
    }
    result
}
