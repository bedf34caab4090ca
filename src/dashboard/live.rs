//! A bag replayed in real time (or `rate` times faster) through a [`NodeCore`], for the
//! dashboard: the same message handling, journalling and durable labels as `stork node`, with
//! the recorded labels taught, or each grasp's label awaited from a page.

use super::{serve_command, Station};
use crate::node::store::ExpertStore;
use crate::node::{NodeCore, Observer};
use crate::replay::{input_of, retime, RecordedGrasp};
use std::time::Duration;
use tokio::time::Instant;

/// Who teaches the grasps of a live replay.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Teacher {
    /// The label recorded in the bag, right after each grasp.
    Recorded,
    /// A person on the page: the replay waits after each grasp until it is labelled.
    Page,
}

/// How a live replay ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// Every grasp was replayed.
    Done,
    /// A shutdown signal came first.
    Stopped,
}

/// What the replay waits for.
#[derive(Clone, Copy)]
enum Wait {
    /// The time of the next message.
    Until(Instant),
    /// A page's label for this grasp.
    Label(u64),
}

/// SIGINT and SIGTERM.
struct Signals {
    term: tokio::signal::unix::Signal,
    interrupt: tokio::signal::unix::Signal,
}

impl Signals {
    fn new() -> std::io::Result<Self> {
        use tokio::signal::unix::{signal, SignalKind};
        Ok(Self {
            term: signal(SignalKind::terminate())?,
            interrupt: signal(SignalKind::interrupt())?,
        })
    }

    async fn recv(&mut self) {
        tokio::select! {
            _ = self.term.recv() => {}
            _ = self.interrupt.recv() => {}
        }
    }
}

/// Serves the station's commands until `wait` is over; `false` if a signal came first.
async fn serve_while<S: ExpertStore>(
    core: &mut NodeCore<S>,
    station: &mut Station,
    signals: &mut Signals,
    wait: Wait,
) -> bool {
    if let Wait::Label(id) = wait {
        station.feed.waiting_for_label(Some(id));
    }
    loop {
        // The time of the next message; a label has none.
        let due = async {
            match wait {
                Wait::Until(at) => tokio::time::sleep_until(at).await,
                Wait::Label(_) => std::future::pending().await,
            }
        };
        tokio::select! {
            biased;
            _ = signals.recv() => return false,
            c = station.commands.recv() => match c {
                Some(c) => {
                    let learned = serve_command(core, &station.feed, c);
                    if let (Wait::Label(id), Some(l)) = (&wait, learned) {
                        if l == *id {
                            station.feed.waiting_for_label(None);
                            return true;
                        }
                    }
                }
                // The server is gone: no label can come, so the replay stops.
                None if matches!(wait, Wait::Label(_)) => {
                    log::error!("the dashboard's server stopped: no label can come");
                    return false;
                }
                // No pages can teach any more; the replay goes on by the clock.
                None => {
                    if let Wait::Until(at) = wait {
                        tokio::time::sleep_until(at).await;
                    }
                    return true;
                }
            },
            _ = due => return true,
        }
    }
}

/// Replays `grasps` at `rate` times their recorded speed, serving the station's commands all
/// along; returns when every grasp is replayed, or at SIGINT/SIGTERM.
pub async fn run_live<S: ExpertStore>(
    core: &mut NodeCore<S>,
    station: &mut Station,
    grasps: &[&RecordedGrasp],
    rate: f64,
    teacher: Teacher,
) -> std::io::Result<Ended> {
    let mut signals = Signals::new()?;
    let mut clock = crate::bag::START_TIME;
    let mut out = Vec::new();
    let scaled = |seconds: f64| Duration::from_secs_f64((seconds / rate).max(0.0));
    for (k, g) in grasps.iter().enumerate() {
        let retimed = retime(g, clock);
        clock = retimed.next_clock;
        let finished = core.pipeline().grasps_finished();
        let gap = if k == 0 { 0.0 } else { crate::bag::GRASP_GAP };
        let start = Instant::now() + scaled(gap);
        let t0 = retimed.messages.first().map_or(0, |(t, _)| *t);
        for (t, m) in &retimed.messages {
            let at = start + scaled(t.saturating_sub(t0) as f64 * 1e-9);
            if !serve_while(core, station, &mut signals, Wait::Until(at)).await {
                return Ok(Ended::Stopped);
            }
            out.clear();
            let Some(input) = input_of(m) else { continue };
            if let Err(e) = core.take(input, &mut out) {
                log::warn!("grasp {} ({}): message refused: {e}", k + 1, g.label);
            }
            station.feed.taken(core.pipeline().sensors(), &out);
        }
        // A grasp whose every message was refused gives no decision and waits for no label.
        if core.pipeline().grasps_finished() == finished {
            log::warn!("grasp {} ({}) gave no decision", k + 1, g.label);
            continue;
        }
        if let Some(id) = after_grasp(core, station, g, teacher) {
            if !serve_while(core, station, &mut signals, Wait::Label(id)).await {
                return Ok(Ended::Stopped);
            }
        }
    }
    Ok(Ended::Done)
}

/// After a grasp's END: its recorded label, as a hint on the page and, with
/// [`Teacher::Recorded`], taught. Returns the grasp whose label the replay now waits for.
fn after_grasp<S: ExpertStore>(
    core: &mut NodeCore<S>,
    station: &Station,
    g: &RecordedGrasp,
    teacher: Teacher,
) -> Option<u64> {
    let (id, _) = core.pipeline().last_finished()?;
    station.feed.recorded(id, &g.label);
    match teacher {
        Teacher::Page => Some(id),
        Teacher::Recorded => {
            let now = crate::clock::system_now();
            let (answer, _) = core.serve_label(id, &g.label, now, Some(&station.feed));
            super::log_label(&answer);
            None
        }
    }
}

/// Serves the station's commands until SIGINT or SIGTERM (after a replay, so that its grasps
/// can still be taught).
pub async fn serve_until_signal<S: ExpertStore>(
    core: &mut NodeCore<S>,
    station: &mut Station,
) -> std::io::Result<()> {
    let mut signals = Signals::new()?;
    while let Some(c) = tokio::select! {
        _ = signals.recv() => None,
        c = station.commands.recv() => c,
    } {
        serve_command(core, &station.feed, c);
    }
    Ok(())
}
