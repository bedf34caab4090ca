//! `stork replay --dashboard`: a bag's grasps in real time through a node's core, with the
//! labelling station in the browser.

use anyhow::Result;
use std::path::PathBuf;
use stork::config::Config;
use stork::dashboard::live::{run_live, serve_until_signal, Ended, Teacher};
use stork::replay::RecordedGrasp;

/// The arguments of `stork replay` for a replay with the labelling station.
#[derive(Debug, clap::Args)]
pub struct LiveArgs {
    #[command(flatten)]
    pub dashboard: super::dashboard::DashboardArgs,
    /// With --dashboard: replay at this many times the recorded speed.
    #[arg(long, default_value_t = 1.0, requires = "dashboard", value_parser = parse_rate)]
    rate: f64,
    /// With --dashboard: who teaches each grasp (`page`: the replay waits after each grasp
    /// until it is labelled on the page).
    #[arg(long, value_enum, default_value = "recorded", requires = "dashboard")]
    labels: Labels,
    /// With --dashboard: the model directory the labels are saved in (as `stork node` saves
    /// them) [default: a new directory under the system's temporary directory].
    #[arg(long, requires = "dashboard")]
    model_dir: Option<PathBuf>,
}

/// Who teaches a replay with a dashboard.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Labels {
    /// The labels recorded in the bag.
    Recorded,
    /// A person on the dashboard's page.
    Page,
}

fn parse_rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(r) if r > 0.0 && r <= 1000.0 => Ok(r),
        _ => Err(format!("must be a number in (0, 1000], got {text:?}")),
    }
}

/// `stork replay --dashboard`: the grasps in real time through a node's core, with the
/// labelling station; it serves the page after the last grasp until SIGINT or SIGTERM.
pub fn live(args: &LiveArgs, config: &Config, grasps: &[&RecordedGrasp]) -> Result<()> {
    let dir = args.model_dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("stork-replay-{}", std::process::id()))
    });
    let (mut core, _) = super::model_dir::open_core(config, &dir)?;
    let Some((mut station, server)) = args.dashboard.start(
        "replay",
        config.features().hand(),
        config.pipeline().finished_grasps_kept(),
        config.decision().params().confidence_threshold,
        dir.display().to_string(),
        &core.list(),
    )?
    else {
        return Ok(());
    };
    eprintln!(
        "replaying {} grasps at {}x, labels {}, models in {}",
        grasps.len(),
        args.rate,
        match args.labels {
            Labels::Recorded => "as recorded",
            Labels::Page => "from the page",
        },
        dir.display()
    );
    let teacher = match args.labels {
        Labels::Recorded => Teacher::Recorded,
        Labels::Page => Teacher::Page,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let ended = run_live(&mut core, &mut station, grasps, args.rate, teacher).await?;
        if ended == Ended::Done {
            station.feed.finished();
            eprintln!(
                "replay done: {} classes; the dashboard serves until Ctrl-C",
                core.num_classes()
            );
            serve_until_signal(&mut core, &mut station).await?;
        }
        anyhow::Ok(())
    })?;
    drop(server);
    Ok(())
}
