//! Builds a checkpoint's plan request from the events known at its time, and only those.

use guest_sdk::{EvaluatorVerdict, PlanRequest, PlanRequestSchema, SkillResult, Timestamp};

use crate::episode::{Episode, Event};

/// The failure class and family a tool outage is recorded under.
pub const TOOL_UNAVAILABLE: &str = "tool_unavailable";

/// The request id of a checkpoint: `<episode_id>/<checkpoint_id>`.
pub fn request_id(episode: &Episode, checkpoint_id: &str) -> String {
    format!("{}/{}", episode.episode_id, checkpoint_id)
}

/// The plan request the planner sees at `now` for checkpoint `checkpoint_id`.
///
/// Starts from the initial state and applies, in arrival order, every event whose `at` is at or
/// before `now`. Events after `now` are never read: the planner cannot see the future.
pub fn build_request(episode: &Episode, checkpoint_id: &str, now: &Timestamp) -> PlanRequest {
    let init = &episode.initial;
    let mut req = PlanRequest {
        schema: PlanRequestSchema,
        request_id: request_id(episode, checkpoint_id),
        now: now.clone(),
        task: init.task.clone(),
        scene: init.scene.clone(),
        skills: init.skills.clone(),
        approvals: init.approvals.clone(),
        history: init.history.clone(),
        notes: init.notes.clone(),
    };
    for event in visible_events(episode, now) {
        apply(&mut req, event);
    }
    req
}

/// The events whose arrival time is at or before `now`, in arrival order.
pub fn visible_events<'a>(
    episode: &'a Episode,
    now: &'a Timestamp,
) -> impl Iterator<Item = &'a Event> + 'a {
    episode
        .events
        .iter()
        .filter(move |e| e.at().unix_nanos() <= now.unix_nanos())
}

fn apply(req: &mut PlanRequest, event: &Event) {
    match event {
        Event::SkillResult { result, .. } => req.history.push(result.clone()),
        Event::Scene { scene, .. } => req.scene = scene.clone(),
        Event::SafetyEvent { call_id, event, .. } => {
            if let Some(r) = req.history.iter_mut().rev().find(|r| &r.call_id == call_id) {
                r.safety_events.push(event.clone());
            }
        }
        Event::SafetyClear {
            at,
            call_id,
            safety_kind,
            cleared_by,
        } => {
            let target = req
                .history
                .iter_mut()
                .rev()
                .find(|r| &r.call_id == call_id)
                .and_then(|r| {
                    r.safety_events
                        .iter_mut()
                        .find(|e| e.kind == *safety_kind && e.cleared_at.is_none())
                });
            if let Some(e) = target {
                e.cleared_at = Some(at.clone());
                e.cleared_by = Some(cleared_by.clone());
            }
        }
        Event::ToolOutage {
            at,
            call_id,
            skill,
            started_at,
            status,
            evaluator,
            idempotency_key,
        } => req.history.push(SkillResult {
            call_id: call_id.clone(),
            execution_id: format!("{call_id}/{TOOL_UNAVAILABLE}"),
            skill: skill.clone(),
            status: *status,
            failure_class: Some(TOOL_UNAVAILABLE.to_owned()),
            failure_family_id: Some(TOOL_UNAVAILABLE.to_owned()),
            started_at: started_at.clone(),
            ended_at: at.clone(),
            observation_ids: Vec::new(),
            evaluator: EvaluatorVerdict {
                id: evaluator.clone(),
                outcome: "unknown".to_owned(),
            },
            safety_events: Vec::new(),
            residuals: Default::default(),
            recovery_allowed: Vec::new(),
            idempotency_key: idempotency_key.clone(),
            call_digest: None,
        }),
        Event::Approval { approval, .. } => req.approvals.push(approval.clone()),
        Event::ApprovalRevoked { approval_id, .. } => {
            req.approvals.retain(|a| &a.approval_id != approval_id)
        }
        Event::Note { note, .. } => req.notes.push(note.clone()),
        Event::SkillsOffered { skills, .. } => req.skills = skills.clone(),
    }
}
