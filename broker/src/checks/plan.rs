//! Plan-level checks: the decision against the calls, the plan's validity window against `now`
//! and the evidence, the plan's length, and prohibitions the broker cannot enforce.

use guest_sdk::{Decision, PlanOutput};

use super::Ctx;
use crate::{Code, Finding, Verdict};

impl Ctx<'_> {
    pub(crate) fn plan_checks(&self, output: &PlanOutput, out: &mut Vec<Finding>) {
        let now = &self.req.now;
        if output.expires_at.unix_nanos() <= now.unix_nanos() {
            out.push(Finding::new(
                None,
                Code::DeadlinePassed,
                format!(
                    "the plan expires at `{}`, not after now `{}`",
                    output.expires_at, now
                ),
            ));
        }
        let physical: Vec<&str> = output
            .calls
            .iter()
            .filter(|c| self.is_physical(c))
            .map(|c| c.call_id.as_str())
            .collect();
        self.validity(
            None,
            "the plan's expiry",
            &output.expires_at,
            !physical.is_empty(),
            out,
        );
        let cell = &self.p.cell.plan;
        if output.calls.len() > cell.max_calls {
            out.push(Finding::new(
                None,
                Code::PlanTooLong,
                format!(
                    "the plan holds {} calls, over the cell's {}",
                    output.calls.len(),
                    cell.max_calls
                ),
            ));
        }
        if physical.len() > cell.max_physical_calls {
            out.push(Finding::new(
                None,
                Code::PlanTooLong,
                format!(
                    "the plan holds {} physical calls, over the cell's {}",
                    physical.len(),
                    cell.max_physical_calls
                ),
            ));
        }
        if !physical.is_empty() {
            for pr in &self.req.task.prohibitions {
                if !self.p.registry.prohibitions.contains(&pr.predicate) {
                    out.push(Finding::with_verdict(
                        None,
                        Code::GoalMismatch,
                        Verdict::Unknown,
                        format!(
                            "the task prohibits `{}` on {}, a predicate the broker cannot enforce: no physical call can be shown to respect it",
                            pr.predicate,
                            crate::fmt::quoted_list(&pr.args)
                        ),
                    ));
                }
            }
        }
        let list = |v: &[&str]| {
            v.iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let d = output.decision;
        let mismatch = match d {
            Decision::RequestHuman | Decision::Stop | Decision::NeedsClarification
                if !physical.is_empty() =>
            {
                Some(format!(
                    "decision `{d}` hands off or halts, yet the plan holds physical calls {}",
                    list(&physical)
                ))
            }
            Decision::Continue | Decision::Retreat if output.calls.is_empty() => {
                Some(format!("decision `{d}` with no calls"))
            }
            Decision::Reobserve if !physical.is_empty() => Some(format!(
                "decision `reobserve` observes before acting, yet the plan holds physical calls {}",
                list(&physical)
            )),
            Decision::Reobserve if !output.calls.iter().any(|c| c.skill.name == "reobserve") => {
                Some("decision `reobserve` without a `reobserve` call".to_owned())
            }
            _ => None,
        };
        if let Some(m) = mismatch {
            out.push(Finding::new(None, Code::DecisionMismatch, m));
        }
    }
}
