//! The goals of the classify action (`stork/classify_grasp`): at most one is open at a time,
//! tied to the grasp it opened. Its feedback is that grasp's posteriors, its result the grasp's
//! decision at END (or at the goal's step limit), a cancel ends the grasp with the decision so
//! far. The request ids of result requests are the caller's type `R`, so this holds no DDS.

use crate::interface::action::{
    cancel, status, CancelGoalRequest, ClassifyGraspResult, GoalId, GoalInfo, Uuid,
};
use crate::interface::msg::{ClassPosterior, GraspDecision, Time};
use std::collections::VecDeque;
use thiserror::Error;

/// Ended goals whose results stay available to a result request.
pub const ENDED_KEPT: usize = 16;

/// Why a goal is rejected.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum GoalRefused {
    /// The node does not take input.
    #[error("the node is {0}: a goal is accepted only while it is active")]
    NotActive(String),
    /// Another goal's grasp is open.
    #[error("goal {goal} is classifying grasp {grasp}: one grasp at a time")]
    GoalOpen {
        /// The open goal, as hex.
        goal: String,
        /// Its grasp.
        grasp: u64,
    },
    /// A grasp opened by a grasp event (or automatic segmentation) is in progress.
    #[error(
        "grasp {0} is in progress (opened on stork/grasp_event or by contact): one grasp at a time"
    )]
    GraspOpen(u64),
    /// The START the goal stands for was refused.
    #[error("the grasp cannot start: {0}")]
    Start(String),
}

/// A goal id as hex, as ROS tools print it.
pub fn hex(id: &GoalId) -> String {
    id.iter().map(|b| format!("{b:02x}")).collect()
}

/// The open goal.
#[derive(Clone, Debug)]
struct Open {
    id: GoalId,
    grasp: u64,
    max_steps: u32,
    accepted: Time,
    canceling: bool,
}

/// An ended goal.
#[derive(Clone, Debug)]
struct Ended {
    id: GoalId,
    accepted: Time,
    status: i8,
    result: ClassifyGraspResult,
}

/// A result to send: to the request `R`, the goal's status and result.
pub type Reply<R> = (R, i8, ClassifyGraspResult);

/// What a posterior means for the open goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// The goal it is feedback for.
    pub goal: GoalId,
    /// The goal's step limit is reached: the caller ends the grasp.
    pub limit_reached: bool,
}

/// The action's goals.
#[derive(Debug)]
pub struct Goals<R> {
    open: Option<Open>,
    ended: VecDeque<Ended>,
    /// Result requests for the open goal, answered when it ends.
    waiting: Vec<(GoalId, R)>,
}

impl<R> Default for Goals<R> {
    fn default() -> Self {
        Self {
            open: None,
            ended: VecDeque::new(),
            waiting: Vec::new(),
        }
    }
}

impl<R> Goals<R> {
    /// Whether a goal may be accepted: the node `active` (else `state` names where it is), no
    /// goal open and no grasp `in_progress`.
    pub fn check(
        &self,
        active: bool,
        state: &str,
        in_progress: Option<u64>,
    ) -> Result<(), GoalRefused> {
        if !active {
            return Err(GoalRefused::NotActive(state.to_string()));
        }
        if let Some(o) = &self.open {
            return Err(GoalRefused::GoalOpen {
                goal: hex(&o.id),
                grasp: o.grasp,
            });
        }
        match in_progress {
            Some(g) => Err(GoalRefused::GraspOpen(g)),
            None => Ok(()),
        }
    }

    /// A goal accepted at `accepted`, which opened `grasp`.
    pub fn open(&mut self, id: GoalId, grasp: u64, max_steps: u32, accepted: Time) {
        self.open = Some(Open {
            id,
            grasp,
            max_steps,
            accepted,
            canceling: false,
        });
    }

    /// The grasp of the open goal.
    pub fn open_grasp(&self) -> Option<u64> {
        self.open.as_ref().map(|o| o.grasp)
    }

    /// Whether the posterior `p` is feedback for the open goal, and whether it reaches its step
    /// limit.
    pub fn posterior(&self, p: &ClassPosterior) -> Option<Progress> {
        let o = self.open.as_ref().filter(|o| o.grasp == p.grasp_id)?;
        Some(Progress {
            goal: o.id,
            limit_reached: o.max_steps > 0 && p.step >= o.max_steps && !o.canceling,
        })
    }

    /// A decision: the one at the end of the open goal's grasp ends the goal (succeeded, or
    /// canceled when a cancel ended it); the replies to its waiting result requests (`None`:
    /// no goal ended).
    pub fn decision(&mut self, d: &GraspDecision) -> Option<Vec<Reply<R>>> {
        if d.early || self.open_grasp() != Some(d.grasp_id) {
            return None;
        }
        let o = self.open.take().expect("open");
        let status = if o.canceling {
            status::CANCELED
        } else {
            status::SUCCEEDED
        };
        Some(self.end(o, status, d.clone()))
    }

    /// The open goal's grasp ended without a decision (the node was deactivated, or shut
    /// down): the goal is aborted.
    pub fn abandoned(&mut self) -> Vec<Reply<R>> {
        match self.open.take() {
            Some(o) => self.end(o, status::ABORTED, GraspDecision::default()),
            None => Vec::new(),
        }
    }

    fn end(&mut self, o: Open, status: i8, decision: GraspDecision) -> Vec<Reply<R>> {
        let result = ClassifyGraspResult { decision };
        let replies = std::mem::take(&mut self.waiting)
            .into_iter()
            .map(|(_, r)| (r, status, result.clone()))
            .collect();
        if self.ended.len() == ENDED_KEPT {
            self.ended.pop_front();
        }
        self.ended.push_back(Ended {
            id: o.id,
            accepted: o.accepted,
            status,
            result,
        });
        replies
    }

    /// A cancel request, with `CancelGoal`'s policy: the return code and the goals now
    /// canceling (the open one at most; the caller then ends its grasp).
    pub fn cancel(&mut self, req: &CancelGoalRequest) -> (i8, Vec<GoalInfo>) {
        let named = req.goal_info.goal_id.uuid;
        let stamp = &req.goal_info.stamp;
        let zero_id = named == [0; 16];
        let zero_stamp = stamp.sec == 0 && stamp.nanosec == 0;
        let before = |t: &Time| !zero_stamp && t.as_secs_f64() <= stamp.as_secs_f64();
        if let Some(o) = self.open.as_mut() {
            let hit = (zero_id && zero_stamp) || o.id == named || before(&o.accepted);
            if hit {
                o.canceling = true;
                let info = GoalInfo {
                    goal_id: Uuid { uuid: o.id },
                    stamp: o.accepted.clone(),
                };
                return (cancel::NONE, vec![info]);
            }
        }
        let code = if zero_id {
            cancel::REJECTED
        } else if self.ended.iter().any(|e| e.id == named) {
            cancel::GOAL_TERMINATED
        } else {
            cancel::UNKNOWN_GOAL
        };
        (code, Vec::new())
    }

    /// Whether the open goal is canceling.
    pub fn canceling(&self) -> bool {
        self.open.as_ref().is_some_and(|o| o.canceling)
    }

    /// A result request for `goal`: answered at once when the goal has ended (or is not known:
    /// status unknown), else kept until it ends.
    pub fn result_request(&mut self, goal: GoalId, req: R) -> Option<Reply<R>> {
        if self.open.as_ref().is_some_and(|o| o.id == goal) {
            self.waiting.push((goal, req));
            return None;
        }
        Some(match self.ended.iter().find(|e| e.id == goal) {
            Some(e) => (req, e.status, e.result.clone()),
            None => (req, status::UNKNOWN, ClassifyGraspResult::default()),
        })
    }

    /// Every goal's id, acceptance time and status: the open one and those ended.
    pub fn statuses(&self) -> Vec<(GoalId, Time, i8)> {
        let mut s: Vec<(GoalId, Time, i8)> = self
            .ended
            .iter()
            .map(|e| (e.id, e.accepted.clone(), e.status))
            .collect();
        if let Some(o) = &self.open {
            let st = if o.canceling {
                status::CANCELING
            } else {
                status::EXECUTING
            };
            s.push((o.id, o.accepted.clone(), st));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn posterior(grasp: u64, step: u32) -> ClassPosterior {
        ClassPosterior {
            grasp_id: grasp,
            step,
            ..Default::default()
        }
    }

    fn decision(grasp: u64, early: bool) -> GraspDecision {
        GraspDecision {
            grasp_id: grasp,
            early,
            label: "book".into(),
            confidence: 0.9,
            ..Default::default()
        }
    }

    fn at(sec: i32) -> Time {
        Time { sec, nanosec: 0 }
    }

    #[test]
    fn one_goal_at_a_time_and_only_while_active() {
        let mut g = Goals::<u32>::default();
        let e = g.check(false, "inactive", None).unwrap_err().to_string();
        assert_eq!(
            e,
            "the node is inactive: a goal is accepted only while it is active"
        );
        assert_eq!(
            g.check(true, "active", Some(4)),
            Err(GoalRefused::GraspOpen(4))
        );
        assert!(g.check(true, "active", None).is_ok());
        g.open([1; 16], 5, 0, at(1));
        let e = g.check(true, "active", Some(5)).unwrap_err().to_string();
        assert!(e.starts_with("goal 0101"), "{e}");
        assert!(e.contains("grasp 5"), "{e}");
    }

    #[test]
    fn feedback_limit_and_result_at_the_decision_at_end() {
        let mut g = Goals::<u32>::default();
        g.open([2; 16], 7, 3, at(1));
        assert_eq!(g.posterior(&posterior(6, 1)), None, "another grasp");
        let p = g.posterior(&posterior(7, 2)).unwrap();
        assert_eq!((p.goal, p.limit_reached), ([2; 16], false));
        assert!(g.posterior(&posterior(7, 3)).unwrap().limit_reached);
        // A result request before the end waits; an early decision does not end the goal.
        assert!(g.result_request([2; 16], 10).is_none());
        assert!(g.decision(&decision(7, true)).is_none());
        let replies = g.decision(&decision(7, false)).unwrap();
        assert_eq!(replies.len(), 1);
        let (req, st, result) = &replies[0];
        assert_eq!((*req, *st), (10, status::SUCCEEDED));
        assert_eq!(result.decision.label, "book");
        assert_eq!(g.open_grasp(), None);
        // Asked again later: answered from the ended goals; an unknown goal: status unknown.
        let (_, st, _) = g.result_request([2; 16], 11).unwrap();
        assert_eq!(st, status::SUCCEEDED);
        let (_, st, _) = g.result_request([9; 16], 12).unwrap();
        assert_eq!(st, status::UNKNOWN);
        assert_eq!(g.statuses(), vec![([2; 16], at(1), status::SUCCEEDED)]);
    }

    #[test]
    fn cancel_policy_and_status() {
        let mut g = Goals::<u32>::default();
        let req = |id: GoalId, sec: i32| CancelGoalRequest {
            goal_info: GoalInfo {
                goal_id: Uuid { uuid: id },
                stamp: at(sec),
            },
        };
        assert_eq!(g.cancel(&req([0; 16], 0)).0, cancel::REJECTED);
        assert_eq!(g.cancel(&req([3; 16], 0)).0, cancel::UNKNOWN_GOAL);
        g.open([3; 16], 1, 0, at(5));
        assert_eq!(g.cancel(&req([4; 16], 0)).0, cancel::UNKNOWN_GOAL);
        assert_eq!(
            g.cancel(&req([0; 16], 4)).0,
            cancel::REJECTED,
            "accepted after the stamp"
        );
        let (code, canceling) = g.cancel(&req([0; 16], 5));
        assert_eq!((code, canceling.len()), (cancel::NONE, 1));
        assert!(g.canceling());
        assert_eq!(g.statuses()[0].2, status::CANCELING);
        assert!(!g
            .posterior(&posterior(1, 99))
            .is_none_or(|p| p.limit_reached));
        let r = g.decision(&decision(1, false)).unwrap();
        assert!(r.is_empty(), "no request waited");
        assert_eq!(g.result_request([3; 16], 1).unwrap().1, status::CANCELED);
        assert_eq!(g.cancel(&req([3; 16], 0)).0, cancel::GOAL_TERMINATED);
    }

    #[test]
    fn an_abandoned_grasp_aborts_its_goal_and_old_goals_are_forgotten() {
        let mut g = Goals::<u32>::default();
        g.open([5; 16], 2, 0, at(1));
        assert!(g.result_request([5; 16], 1).is_none());
        let r = g.abandoned();
        assert_eq!(r[0].1, status::ABORTED);
        assert!(g.abandoned().is_empty());
        for i in 0..ENDED_KEPT as u8 {
            g.open([i + 10; 16], 3, 0, at(2));
            g.decision(&decision(3, false));
        }
        assert_eq!(g.statuses().len(), ENDED_KEPT);
        assert_eq!(g.result_request([5; 16], 2).unwrap().1, status::UNKNOWN);
    }
}
