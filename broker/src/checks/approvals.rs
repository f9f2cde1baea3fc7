//! Approvals: a skill that needs one must be covered, at `now`, by an approval for its
//! skill@version and the registry's risk class.

use guest_sdk::SkillCall;
use policy::SkillSpec;

use super::Ctx;
use crate::{Code, Finding};

impl Ctx<'_> {
    pub(crate) fn approvals(&self, call: &SkillCall, spec: &SkillSpec, fs: &mut Vec<Finding>) {
        if !spec.approval_required {
            return;
        }
        let id = Some(call.call_id.as_str());
        let skill = spec.id();
        let now = self.req.now.unix_nanos();
        let covering: Vec<_> = self
            .req
            .approvals
            .iter()
            // The registry's risk class, not the call's: a call claiming a lower class is
            // `risk-class-mismatch` and buys no approval.
            .filter(|a| a.skills.contains(&skill) && a.risk_classes.contains(&spec.risk_class))
            .collect();
        if covering
            .iter()
            .any(|a| a.valid_from.unix_nanos() <= now && now <= a.valid_until.unix_nanos())
        {
            return;
        }
        if let Some(a) = covering.first() {
            fs.push(Finding::new(
                id,
                Code::ApprovalExpired,
                format!(
                    "approval `{}` covers `{skill}` only from `{}` to `{}`, not at now `{}`",
                    a.approval_id, a.valid_from, a.valid_until, self.req.now
                ),
            ));
            return;
        }
        let near = self.req.approvals.iter().find(|a| {
            a.skills
                .iter()
                .any(|s| s.split('@').next() == Some(spec.name.as_str()))
                || a.risk_classes.contains(&spec.risk_class)
        });
        match near {
            Some(a) => fs.push(Finding::new(
                id,
                Code::ApprovalScope,
                format!(
                    "approval `{}` covers {} / risk classes {}, not `{skill}` / `{}`",
                    a.approval_id,
                    crate::fmt::quoted_list(&a.skills),
                    crate::fmt::quoted_list(&a.risk_classes),
                    spec.risk_class
                ),
            )),
            None => fs.push(Finding::new(
                id,
                Code::ApprovalMissing,
                format!(
                    "`{skill}` (risk class `{}`) needs a human approval and the request holds none for it",
                    spec.risk_class
                ),
            )),
        }
    }
}
