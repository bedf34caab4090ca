//! Teaching from a page: the commands a page sends, carried out on the node's state by the task
//! that owns it, as the node's services do.

use super::Feed;
use crate::interface::msg::{ForgetClassResponse, LabelFeedbackResponse};
use crate::node::store::ExpertStore;
use crate::node::NodeCore;
use tokio::sync::{mpsc, oneshot};

/// Teaching sent by a page, carried out by the task that owns the node's state.
#[derive(Debug)]
pub enum Command {
    /// Learn a finished grasp's label, as `stork/label` does.
    Label {
        /// The grasp (0 = the most recent).
        grasp_id: u64,
        /// Its true label.
        label: String,
        /// Where the answer goes.
        reply: oneshot::Sender<LabelFeedbackResponse>,
    },
    /// Forget a class, as `stork/forget_class` does.
    Forget {
        /// The class.
        label: String,
        /// Where the answer goes.
        reply: oneshot::Sender<ForgetClassResponse>,
    },
}

/// Carries out a page's command on the node's state, as the node's services do, and writes
/// the outcome to the feed; returns the grasp a label was learned for.
pub fn serve_command<S: ExpertStore>(
    core: &mut NodeCore<S>,
    feed: &Feed,
    command: Command,
) -> Option<u64> {
    match command {
        Command::Label {
            grasp_id,
            label,
            reply,
        } => {
            let now = crate::clock::system_now();
            let (answer, learned) = core.serve_label(grasp_id, &label, now, Some(feed));
            log_label(&answer);
            // A page that went away needs no answer.
            let _ = reply.send(answer);
            learned
        }
        Command::Forget { label, reply } => {
            let answer = core.serve_forget(&label, Some(feed));
            if answer.success {
                log::info!("{}", answer.message);
            } else {
                log::warn!("forget refused: {}", answer.message);
            }
            let _ = reply.send(answer);
            None
        }
    }
}

/// Logs the answer to a label, as the node's service logs it.
pub fn log_label(answer: &LabelFeedbackResponse) {
    if answer.success {
        log::info!("{}", answer.message);
    } else {
        log::warn!("label refused: {}", answer.message);
    }
}

/// The next command, or (without a station) a future that never completes.
pub async fn next_command(commands: &mut Option<mpsc::Receiver<Command>>) -> Option<Command> {
    match commands {
        Some(c) => c.recv().await,
        None => std::future::pending().await,
    }
}
