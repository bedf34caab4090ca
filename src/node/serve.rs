//! The one way into the node's core. Every shell (the DDS event loop, the labelling station,
//! the live replay, `stork replay`) hands its input messages to [`NodeCore::take`], labels to
//! [`NodeCore::serve_label`] and forgets to [`NodeCore::serve_forget`] (saving and listing are
//! [`NodeCore::save_response`] and [`NodeCore::list`]); an [`Observer`] (the station) is shown
//! what each did, from the core's checked values, never from the raw messages.

use super::store::ExpertStore;
use super::{LabelRefused, Learned, NodeCore};
use crate::interface::msg::{ForgetClassResponse, LabelFeedbackResponse, ListClassesResponse};
use crate::pipeline::{Input, InputError, Output, Sensors};

/// What is shown the core's work (the labelling station's feed).
pub trait Observer {
    /// An input was taken: `sensors` holds the latest accepted values, `out` its outputs.
    fn taken(&self, sensors: &Sensors, out: &[Output]);
    /// A label was learned (or refused) at `now` (seconds since the epoch); `classes` is the
    /// list afterwards.
    fn labelled(
        &self,
        result: &Result<Learned, LabelRefused>,
        classes: &ListClassesResponse,
        now: f64,
    );
    /// A class was forgotten; `classes` is the list afterwards.
    fn forgot(&self, classes: &ListClassesResponse);
}

impl<S: ExpertStore> NodeCore<S> {
    /// Takes one input message through the pipeline, then journals a grasp it ended before
    /// anything is published: a client that sees a grasp's decision can label it after a
    /// crash. Outputs go to `out`; a refusal is counted and returned.
    pub fn take(&mut self, input: Input<'_>, out: &mut Vec<Output>) -> Result<(), InputError> {
        let taken = self.pipeline.take(input, out);
        self.journal_finished();
        // Fleet records that arrived during a grasp are learned once it ended.
        self.settle_fleet();
        taken
    }

    /// Learns a finished grasp's true label as `stork/label` does (grasp 0 = the most recent)
    /// and answers as it answers; `observer` is shown the result at `now` (seconds since the
    /// epoch). Returns the answer and the grasp learned, if it was.
    pub fn serve_label(
        &mut self,
        grasp_id: u64,
        label: &str,
        now: f64,
        observer: Option<&dyn Observer>,
    ) -> (LabelFeedbackResponse, Option<u64>) {
        let result = self.label(grasp_id, label);
        let answer = self.label_answer(&result);
        if let Some(o) = observer {
            o.labelled(&result, &self.list(), now);
        }
        (answer, result.ok().map(|l| l.grasp))
    }

    /// Forgets a class as `stork/forget_class` does and answers as it answers; `observer` is
    /// shown the classes left.
    pub fn serve_forget(
        &mut self,
        label: &str,
        observer: Option<&dyn Observer>,
    ) -> ForgetClassResponse {
        let answer = self.forget_response(label);
        if let (Some(o), true) = (observer, answer.success) {
            o.forgot(&self.list());
        }
        answer
    }
}
