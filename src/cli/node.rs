//! `stork node`: loads the configuration, applies the ROS arguments, opens the model directory
//! (at configure, for a managed node) and runs the node ([`stork::ros::event_loop::serve`]
//! around a [`stork::node::NodeCore`]).

use super::config::load_raw_config;
use super::ros::SecurityArgs;
use anyhow::{Context as _, Result};
use std::path::PathBuf;
use stork::config::Config;
use stork::node::ros_args::{apply_ros_args, node_log_level, RosArgs};
use stork::node::store::default_dir;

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
    #[cfg(feature = "dashboard")]
    #[command(flatten)]
    dashboard: super::dashboard::DashboardArgs,
    /// ROS arguments: `--ros-args [-p KEY:=VALUE]... [--params-file FILE] [-r __ns:=/NS]`.
    /// Keys are the configuration's dotted keys, e.g. `decision.confidence_threshold`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    ros_args: Vec<String>,
}

/// Runs `stork node`.
pub fn run(args: NodeArgs) -> Result<()> {
    let (base, from) = load_raw_config(args.config.as_deref())?;
    if let Some(default) = from.filter(|_| args.config.is_none()) {
        // The default file alone must be valid, so its errors name it.
        base.validate()
            .with_context(|| format!("in {}", default.display()))?;
    }
    let RosArgs {
        raw,
        enclave: enclave_name,
        use_sim_time,
    } = apply_ros_args(&base, &args.ros_args)?;
    // As with rcl: ROS_SECURITY_ENCLAVE_OVERRIDE wins over `--ros-args --enclave`.
    let enclave =
        stork::ros::dds::resolve_enclave(args.security.security_enclave.as_deref(), |k| {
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
            (!config.node().model_dir().is_empty())
                .then(|| PathBuf::from(&config.node().model_dir()))
        })
        .unwrap_or_else(default_dir);
    let open_at = dir.clone();
    let open = move |config: &Config| {
        let (core, journalled) = super::model_dir::open_core(config, &open_at)?;
        log::info!(
            "hand profile {}; {} classes loaded from {}, {journalled} finished grasps kept for a \
             label",
            config.features().hand().layout(),
            core.num_classes(),
            core.store().dir().display()
        );
        Ok::<_, anyhow::Error>(core)
    };
    let mut open_boxed: stork::ros::event_loop::Opener =
        Box::new(move |c: &Config| open(c).map_err(|e| format!("{e:#}")));
    // A plain node opens its model directory now, so that a directory that cannot be used
    // stops it before it joins the network; a managed node opens it at configure.
    let core = match config.node().lifecycle() {
        true => None,
        false => Some(open_boxed(&config).map_err(anyhow::Error::msg)?),
    };
    let classes = core.as_ref().map(|c| c.list()).unwrap_or_default();
    #[cfg(feature = "dashboard")]
    let (station, server) = args
        .dashboard
        .start(
            "node",
            config.features().hand(),
            config.pipeline().finished_grasps_kept(),
            config.decision().params().confidence_threshold,
            dir.display().to_string(),
            &classes,
        )?
        .unzip();
    #[cfg(not(feature = "dashboard"))]
    let station = {
        let _ = classes;
        None
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let options = stork::ros::event_loop::ServeOptions {
        enclave,
        use_sim_time,
        station,
        rosout: node_log_level(&args.ros_args)?,
    };
    runtime.block_on(stork::ros::event_loop::serve(
        raw, config, core, open_boxed, options,
    ))?;
    #[cfg(feature = "dashboard")]
    drop(server);
    Ok(())
}
