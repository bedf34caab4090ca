//! The messages a grasp's decision is published as: the decision, and at its end the label
//! request when the decision is passed or novel.

use crate::classifier::Decision;
use crate::interface::msg::{GraspDecision, Header, LabelRequest};

/// The message of a decision.
pub(super) fn decision_msg(header: &Header, grasp_id: u64, d: &Decision) -> GraspDecision {
    GraspDecision {
        header: header.clone(),
        grasp_id,
        label: d.label.clone(),
        confidence: d.confidence,
        passed: d.passed,
        early: d.early,
        novel: d.novel,
        new_probability: d.new_probability,
        steps: d.steps,
    }
}

/// The label request of an end decision that is passed or novel.
pub(super) fn label_request(header: &Header, grasp_id: u64, d: &Decision) -> Option<LabelRequest> {
    (d.passed || d.novel).then(|| LabelRequest {
        header: header.clone(),
        grasp_id,
        best_class: d.label.clone(),
        confidence: d.confidence,
        new_probability: d.new_probability,
        novel: d.novel,
        passed: d.passed,
        reason: if d.novel {
            LabelRequest::NEW_OBJECT
        } else {
            LabelRequest::BELOW_THRESHOLD
        }
        .to_string(),
    })
}
