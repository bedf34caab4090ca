//! The classify action's DDS side (`stork/classify_grasp`): ros2-client's action server
//! entities, read without waiting from the node's event loop, with the goals kept by
//! [`Goals`](crate::node::classify::Goals). Goal, cancel and result requests are taken at every
//! turn of the loop's action tick; feedback and results go out as the core's outputs arrive.

use super::dds::{dds, name, qos_reliable, qos_service, RosError};
use crate::interface::action::{
    CancelGoalRequest, ClassifyGraspFeedback, ClassifyGraspGoal, ClassifyGraspResult, GoalId,
};
use crate::interface::msg::{ClassPosterior, Time};
use crate::interface::CLASSIFY_GRASP;
use crate::node::classify::{Goals, Reply};
use ros2_client::action::{
    ActionServer, ActionServerQosPolicies, GetResultResponse, GoalStatusEnum, SendGoalResponse,
};
use ros2_client::action_msgs::{GoalInfo, GoalStatus, GoalStatusArray};
use ros2_client::{
    builtin_interfaces, qos::Durability, qos::History, unique_identifier_msgs::UUID,
    ActionTypeName, Node, ServiceMapping,
};

/// The request id of a result request.
type RequestId = ros2_client::RmwRequestId;

/// A goal request taken: its request, id and goal.
pub struct GoalRequest {
    request: RequestId,
    /// The goal's id.
    pub id: GoalId,
    /// The goal.
    pub goal: ClassifyGraspGoal,
}

/// The action server and its goals.
pub struct ClassifyServer {
    server: ActionServer<ClassifyGraspGoal, ClassifyGraspResult, ClassifyGraspFeedback>,
    /// The goals.
    pub goals: Goals<RequestId>,
}

fn uuid(id: GoalId) -> UUID {
    UUID {
        uuid: uuid::Uuid::from_bytes(id),
    }
}

fn ros_time(t: &Time) -> builtin_interfaces::Time {
    builtin_interfaces::Time::new(t.sec, t.nanosec)
}

fn status_enum(s: i8) -> GoalStatusEnum {
    use crate::interface::action::status::*;
    match s {
        ACCEPTED => GoalStatusEnum::Accepted,
        EXECUTING => GoalStatusEnum::Executing,
        CANCELING => GoalStatusEnum::Canceling,
        SUCCEEDED => GoalStatusEnum::Succeeded,
        CANCELED => GoalStatusEnum::Canceled,
        ABORTED => GoalStatusEnum::Aborted,
        _ => GoalStatusEnum::Unknown,
    }
}

impl ClassifyServer {
    /// The server under the namespace `ns`.
    pub fn new(node: &mut Node, ns: &str) -> Result<Self, RosError> {
        let (rel, package, ty) = CLASSIFY_GRASP;
        let qos = ActionServerQosPolicies {
            goal_service: qos_service(),
            result_service: qos_service(),
            cancel_service: qos_service(),
            feedback_publisher: qos_reliable(),
            // Action clients ask for the latest status list on joining (transient local).
            status_publisher: qos_reliable()
                .durability(Durability::TransientLocal)
                .history(History::KeepLast { depth: 1 }),
        };
        let server = node
            .create_action_server(
                ServiceMapping::Enhanced,
                &name(ns, rel)?,
                &ActionTypeName::new(package, ty),
                qos,
            )
            .map_err(dds(format!("serve the action {rel}")))?;
        Ok(Self {
            server,
            goals: Goals::default(),
        })
    }

    /// The next goal request, if one has arrived.
    pub fn take_goal(&self) -> Result<Option<GoalRequest>, RosError> {
        let taken = self
            .server
            .receive_goal()
            .map_err(dds("read a classify goal"))?;
        Ok(taken.map(|(request, g)| GoalRequest {
            request,
            id: *g.goal_id.uuid.as_bytes(),
            goal: g.goal,
        }))
    }

    /// Answers a goal request: accepted at `stamp`, or rejected.
    pub fn answer_goal(
        &self,
        g: &GoalRequest,
        accepted: bool,
        stamp: &Time,
    ) -> Result<(), RosError> {
        self.server
            .send_goal_response(
                g.request,
                SendGoalResponse {
                    accepted,
                    stamp: ros_time(stamp),
                },
            )
            .map_err(dds("answer a classify goal"))
    }

    /// Serves the cancel requests that have arrived; returns whether the open goal is now
    /// canceling (the caller ends its grasp).
    pub fn serve_cancels(&mut self) -> Result<bool, RosError> {
        let mut canceling = false;
        while let Some((req, msg)) = self
            .server
            .receive_cancel_request()
            .map_err(dds("read a cancel request"))?
        {
            // ros2-client keeps the request's fields to itself: read them through serde.
            let mirror: CancelGoalRequest = serde_json::to_value(&msg)
                .and_then(serde_json::from_value)
                .map_err(dds("read a cancel request's goal"))?;
            let (code, infos) = self.goals.cancel(&mirror);
            canceling |= !infos.is_empty();
            let response = ros2_client::action_msgs::CancelGoalResponse {
                return_code: cancel_code(code),
                goals_canceling: infos
                    .iter()
                    .map(|i| GoalInfo {
                        goal_id: uuid(i.goal_id.uuid),
                        stamp: ros_time(&i.stamp),
                    })
                    .collect(),
            };
            self.server
                .send_cancel_response(req, response)
                .map_err(dds("answer a cancel request"))?;
        }
        if canceling {
            self.publish_statuses()?;
        }
        Ok(canceling)
    }

    /// Serves the result requests that have arrived: those of ended goals at once, the open
    /// goal's when it ends.
    pub fn serve_results(&mut self) -> Result<(), RosError> {
        while let Some((req, r)) = self
            .server
            .receive_result_request()
            .map_err(dds("read a result request"))?
        {
            if let Some(reply) = self.goals.result_request(*r.goal_id.uuid.as_bytes(), req) {
                self.send(vec![reply])?;
            }
        }
        Ok(())
    }

    /// Sends results.
    pub fn send(&self, replies: Vec<Reply<RequestId>>) -> Result<(), RosError> {
        for (req, status, result) in replies {
            self.server
                .send_result(
                    req,
                    GetResultResponse {
                        status: status_enum(status),
                        result,
                    },
                )
                .map_err(dds("send a classify result"))?;
        }
        Ok(())
    }

    /// Publishes the posterior `p` as the feedback of `goal`.
    pub fn feedback(&self, goal: GoalId, p: &ClassPosterior) -> Result<(), RosError> {
        self.server
            .send_feedback(
                uuid(goal),
                ClassifyGraspFeedback {
                    posterior: p.clone(),
                },
            )
            .map_err(|e| RosError::Dds {
                what: "publish classify feedback".into(),
                source: format!("{e:?}").into(),
            })
    }

    /// Publishes every goal's status.
    pub fn publish_statuses(&self) -> Result<(), RosError> {
        let list = self
            .goals
            .statuses()
            .into_iter()
            .map(|(id, accepted, status)| GoalStatus {
                goal_info: GoalInfo {
                    goal_id: uuid(id),
                    stamp: ros_time(&accepted),
                },
                status: status_enum(status),
            })
            .collect();
        self.server
            .send_goal_statuses(GoalStatusArray { status_list: list })
            .map_err(|e| RosError::Dds {
                what: "publish the classify goals' statuses".into(),
                source: format!("{e:?}").into(),
            })
    }
}

fn cancel_code(code: i8) -> ros2_client::action_msgs::CancelGoalResponseEnum {
    use crate::interface::action::cancel::*;
    use ros2_client::action_msgs::CancelGoalResponseEnum as C;
    match code {
        NONE => C::None,
        UNKNOWN_GOAL => C::UnknownGoal,
        GOAL_TERMINATED => C::GoalTerminated,
        _ => C::Rejected,
    }
}
