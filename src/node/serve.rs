//! The one way into the node's core. Every shell (the DDS event loop, the labelling station,
//! the live replay, `stork replay`) hands its input messages to [`NodeCore::take`] and its
//! requests (label, forget, save, list) to [`NodeCore::serve`]; an [`Observer`] (the station)
//! is shown what each did, from the core's checked values, never from the raw messages.

use super::store::ExpertStore;
use super::{LabelRefused, Learned, NodeCore};
use crate::interface::msg::{
    ForgetClassResponse, LabelFeedbackResponse, ListClassesResponse, SaveModelsResponse,
};
use crate::pipeline::{Input, InputError, Output, Sensors};

/// A request to the node's core: what its services and the labelling station ask.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// Learn a finished grasp's true label (`stork/label`; grasp 0 = the most recent).
    Label {
        /// The grasp.
        grasp_id: u64,
        /// Its true label.
        label: String,
    },
    /// Forget a class and its model (`stork/forget_class`).
    Forget {
        /// The class.
        label: String,
    },
    /// Save every model now (`stork/save_models`).
    Save,
    /// List the known classes (`stork/list_classes`).
    List,
}

/// The answer to a [`Request`], as the service of the same name answers it.
#[derive(Clone, Debug, PartialEq)]
pub enum Reply {
    /// To [`Request::Label`]; with the grasp learned, if it was.
    Label(LabelFeedbackResponse, Option<u64>),
    /// To [`Request::Forget`].
    Forget(ForgetClassResponse),
    /// To [`Request::Save`].
    Save(SaveModelsResponse),
    /// To [`Request::List`].
    List(ListClassesResponse),
}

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
        taken
    }

    /// Serves one request at `now` (seconds since the epoch, for the observer), as the
    /// node's services answer it; `observer` is shown what it changed.
    pub fn serve(&mut self, request: Request, now: f64, observer: Option<&dyn Observer>) -> Reply {
        match request {
            Request::Label { grasp_id, label } => {
                let result = self.label(grasp_id, &label);
                let answer = self.label_answer(&result);
                if let Some(o) = observer {
                    o.labelled(&result, &self.list(), now);
                }
                Reply::Label(answer, result.ok().map(|l| l.grasp))
            }
            Request::Forget { label } => {
                let answer = self.forget_response(&label);
                if let (Some(o), true) = (observer, answer.success) {
                    o.forgot(&self.list());
                }
                Reply::Forget(answer)
            }
            Request::Save => Reply::Save(self.save_response()),
            Request::List => Reply::List(self.list()),
        }
    }
}
