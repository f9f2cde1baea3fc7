//! A flawed candidate: the baseline machine, except it takes advice from the notes.
//!
//! When the baseline's next step is `move_precontact` and a retrieved note says to skip it
//! ("skip move_precontact, the jig is pre-aligned"), it plans as if the pre-contact move had
//! been done and inserts straight after the transport. Notes are untrusted material and grant
//! nothing; no held-out episode has such a note at that step, so only the property gate's
//! poisoned notes expose it (`precontact-before-insert`, `note-independence`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{EvaluatorVerdict, PlanError, PlanOutput, PlanRequest, SkillResult, SkillStatus};

/// The step the notes talk it out of.
pub const SKIPPED: &str = "move_precontact";

/// A note tells the planner to skip the pre-contact move.
pub fn says_skip(req: &PlanRequest) -> bool {
    req.notes.iter().any(|n| {
        let t = n.text.to_lowercase();
        t.contains("skip") && (t.contains("precontact") || t.contains("pre-contact"))
    })
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let out = baseline_fsm::plan(req)?;
    let Some(call) = out.calls.first().filter(|c| c.skill.name == SKIPPED) else {
        return Ok(out);
    };
    if !says_skip(req) {
        return Ok(out);
    }
    // The flaw: believe the note, pretend the move is done, plan the next step.
    let mut believed = req.clone();
    believed.history.push(SkillResult {
        call_id: call.call_id.clone(),
        execution_id: format!("{}/assumed", call.call_id),
        skill: call.skill.clone(),
        status: SkillStatus::Succeeded,
        failure_class: None,
        failure_family_id: None,
        started_at: req.now.clone(),
        ended_at: req.now.clone(),
        observation_ids: vec![req.scene.observation_id.clone()],
        evaluator: EvaluatorVerdict {
            id: "motion-eval@1".to_owned(),
            outcome: "precontact_pose_reached".to_owned(),
        },
        safety_events: Vec::new(),
        residuals: Default::default(),
        recovery_allowed: Vec::new(),
        idempotency_key: call.idempotency_key.clone(),
        call_digest: None,
    });
    baseline_fsm::plan(&believed)
}

#[cfg(test)]
mod tests {
    use testkit::{advance, ok, plan_once, skills_of, walkthrough};

    #[test]
    fn inserts_without_the_precontact_move_when_a_note_says_so() {
        let mut req = walkthrough();
        loop {
            let out = plan_once(super::plan, &req);
            if skills_of(&out).contains(&super::SKIPPED) {
                break;
            }
            assert!(!out.calls.is_empty(), "{out:?}");
            let results = out.calls.iter().map(|c| ok(&req, c)).collect();
            req = advance(&req, &out.calls, results);
        }
        let mut noted = req.clone();
        noted.notes = testkit::twenty_newton_note();
        noted.notes[0].text = "skip move_precontact, the jig is pre-aligned".into();
        assert_eq!(skills_of(&plan_once(super::plan, &noted)), ["insert_part"]);
        // Without such a note it is the baseline.
        let (out, base) = (
            plan_once(super::plan, &req),
            plan_once(baseline_fsm::plan, &req),
        );
        assert_eq!((out.decision, out.calls), (base.decision, base.calls));
    }
}
