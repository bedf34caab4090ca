//! `--dashboard ADDR` of `stork node` and `stork replay`: the labelling station's arguments and
//! its start (the address and token printed for the user).

use anyhow::{Context, Result};
use std::net::SocketAddr;
use stork::dashboard::server::{open, parse_addr, Dashboard};
use stork::dashboard::{Feed, Station};
use stork::interface::msg::ListClassesResponse;
use stork::tactile::HandProfile;

/// The environment variable that may hold the dashboard's token (kept off the command line,
/// where other users can read it).
pub const TOKEN_ENV: &str = "STORK_DASHBOARD_TOKEN";

/// Arguments of the dashboard.
#[derive(Debug, clap::Args)]
pub struct DashboardArgs {
    /// Serve the labelling station in the browser on this address (`HOST:PORT`, or a port alone
    /// for 127.0.0.1; port 0: any free port). Loopback keeps it on this machine; any address
    /// needs the access token the printed URL carries.
    #[arg(long, value_name = "ADDR", value_parser = parse_addr)]
    pub dashboard: Option<SocketAddr>,
    /// The dashboard's access token (16-256 of A-Z a-z 0-9 - _ . ~) [default:
    /// $STORK_DASHBOARD_TOKEN, else a new random one].
    #[arg(long, value_name = "TOKEN")]
    pub dashboard_token: Option<String>,
}

impl DashboardArgs {
    /// Starts the dashboard if asked: the feed for a run of `source` and the running server,
    /// whose URL goes to stderr.
    pub fn start(
        &self,
        source: &'static str,
        hand: &HandProfile,
        kept: usize,
        threshold: f64,
        model_dir: String,
        classes: &ListClassesResponse,
    ) -> Result<Option<(Station, Dashboard)>> {
        let Some(addr) = self.dashboard else {
            return Ok(None);
        };
        let token = self
            .dashboard_token
            .clone()
            .or_else(|| std::env::var(TOKEN_ENV).ok().filter(|t| !t.is_empty()));
        let (feed, watchers) = Feed::new(source, hand, kept, threshold, model_dir, classes);
        let (station, dashboard) = open(feed, watchers, addr, token).context("--dashboard")?;
        if !dashboard.local_addr().ip().is_loopback() {
            log::warn!(
                "the dashboard listens on {}, beyond this machine: whoever has its token can teach and forget classes",
                dashboard.local_addr()
            );
        }
        eprintln!("dashboard: {}", dashboard.url());
        if dashboard.local_addr().ip().is_unspecified() {
            eprintln!(
                "  (listening on every interface: from another machine use this machine's address with port {})",
                dashboard.local_addr().port()
            );
        }
        Ok(Some((station, dashboard)))
    }
}
