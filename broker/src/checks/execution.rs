//! Execution rules across the history: idempotency by content, retry budgets per failure
//! family (recovery steps included), no automatic retry, and uncleared stops.

use guest_sdk::SkillCall;

use super::{Ctx, PlanState};
use crate::fmt::{failure_family, status_str};
use crate::recovery::{self, NoRetry};
use crate::{Code, EarlierResult, Finding, Verdict, call_digest};

impl<'a> Ctx<'a> {
    /// Idempotency, checked before anything else. Returns whether the other checks run: a key
    /// used twice in the plan, a key that already ran for another call, and a key that already
    /// ran for this very call (`already-executed`: nothing runs again) end the call's checks.
    pub(crate) fn idempotency<'s>(
        &self,
        call: &'s SkillCall,
        state: &mut PlanState<'s>,
        fs: &mut Vec<Finding>,
    ) -> bool {
        let id = Some(call.call_id.as_str());
        let key = call.idempotency_key.as_str();
        if !state.seen_keys.insert(key) {
            fs.push(Finding::new(
                id,
                Code::DuplicateIdempotencyKey,
                format!("idempotency key `{key}` is used by an earlier call of this plan"),
            ));
            return false;
        }
        // The latest delivery of the key (a result may be delivered twice).
        let Some(r) = self
            .req
            .history
            .iter()
            .rev()
            .find(|r| r.idempotency_key == key)
        else {
            return true;
        };
        if r.skill != call.skill {
            fs.push(Finding::new(
                id,
                Code::DuplicateIdempotencyKey,
                format!(
                    "idempotency key `{key}` already ran for `{}` (execution `{}`), this call is `{}`",
                    r.skill.id(),
                    r.execution_id,
                    call.skill.id()
                ),
            ));
            return false;
        }
        let digest = call_digest(call);
        match r.call_digest.as_deref() {
            None => fs.push(Finding::with_verdict(
                id,
                Code::IdempotencyConflict,
                Verdict::Unknown,
                format!(
                    "idempotency key `{key}` already ran as execution `{}`, which records no call digest: that this is the same call cannot be shown",
                    r.execution_id
                ),
            )),
            Some(d) if digest == d => {
                let mut f = Finding::new(
                    id,
                    Code::AlreadyExecuted,
                    format!(
                        "idempotency key `{key}` already ran as execution `{}` ({}) for this same call (content {digest}); the earlier result is returned, nothing runs again",
                        r.execution_id,
                        status_str(r.status)
                    ),
                );
                f.earlier_result = Some(EarlierResult {
                    call_id: r.call_id.clone(),
                    execution_id: r.execution_id.clone(),
                    status: r.status,
                });
                fs.push(f);
            }
            Some(d) => fs.push(Finding::new(
                id,
                Code::IdempotencyConflict,
                format!(
                    "idempotency key `{key}` already ran as execution `{}` for content {d}; this call's content is {digest} (skill, arguments or receipt differ): a key names one call",
                    r.execution_id
                ),
            )),
        }
        false
    }

    pub(crate) fn execution(&self, call: &SkillCall, fs: &mut Vec<Finding>) {
        let id = Some(call.call_id.as_str());
        let history = &self.req.history;
        // Retry budget per failure family: the call's own family, the family of every failed
        // earlier result of the same skill (renaming a class or a call id changes nothing), and
        // the family whose recovery branch this call's skill is a step of, when the branch's
        // failure is the latest result of its skill (a retreat, reobserve or realign begins the
        // next attempt).
        let mut families: Vec<&str> = vec![call.failure_policy.failure_family.as_str()];
        for r in history.iter().filter(|r| r.skill.name == call.skill.name) {
            if let Some(f) = failure_family(r)
                && !families.contains(&f)
            {
                families.push(f);
            }
        }
        for rec in &self.p.registry.recoveries {
            if !rec.steps.contains(&call.skill.name) {
                continue;
            }
            let latest = history.iter().rev().find(|r| r.skill.name == rec.after);
            if let Some(r) = latest
                && failure_family(r) == Some(rec.failure_family.as_str())
                && !families.contains(&rec.failure_family.as_str())
            {
                families.push(rec.failure_family.as_str());
            }
        }
        for fam in families {
            let failures = history
                .iter()
                .filter(|r| failure_family(r) == Some(fam))
                .count();
            // The task's budget, capped by the family's `max_attempts` in recovery.toml.
            let asked = self.req.retry_attempts(fam);
            let budget = self.p.recovery.budget(fam, asked);
            if failures > budget as usize {
                let step = if fam == call.failure_policy.failure_family {
                    String::new()
                } else {
                    format!(" (`{}` would begin another attempt)", call.skill.name)
                };
                let whose = if budget < asked {
                    format!(
                        "retry budget of {budget} (the task asks {asked}; recovery.toml caps the family at {budget})"
                    )
                } else {
                    format!("task's retry budget of {budget}")
                };
                fs.push(Finding::new(
                    id,
                    Code::RetryBudgetExhausted,
                    format!(
                        "failure family `{fam}` has {failures} failure(s), over the {whose}{step}"
                    ),
                ));
            }
        }
        if !self.is_physical(call) {
            return;
        }
        // No automatic retry and stops: the families and safety-event kinds of recovery.toml,
        // read by the same rules as the state machine's (`crate::recovery`).
        match recovery::no_retry(self.p, history) {
            Some(NoRetry::Failure { result: r, family: c }) => fs.push(Finding::new(
                id,
                Code::NoAutomaticRetry,
                format!(
                    "the latest failure (execution `{}`) is `{c}`: no automatic retry, a human decides",
                    r.execution_id
                ),
            )),
            Some(NoRetry::SafetyEvent { result: r, kind }) => {
                // On any result, successful or not: a force exceedance is a human's call.
                fs.push(Finding::new(
                    id,
                    Code::NoAutomaticRetry,
                    format!(
                        "execution `{}` ({}) raised a `{}` safety event no human has cleared: no automatic retry",
                        r.execution_id,
                        status_str(r.status),
                        policy::safety_kind_name(kind)
                    ),
                ));
            }
            None => {}
        }
        if let Some((r, e)) = recovery::uncleared_stop(self.p, history) {
            fs.push(Finding::new(
                id,
                Code::SafeStopActive,
                format!(
                    "a `{}` at `{}` (execution `{}`) is not cleared: no physical call may run",
                    policy::safety_kind_name(e.kind),
                    e.at,
                    r.execution_id
                ),
            ));
        }
    }
}
