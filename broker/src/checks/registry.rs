//! Registry: the skill is registered at that version, offered by the request, and called with
//! the registry's risk class.

use guest_sdk::SkillCall;
use policy::SkillSpec;

use super::Ctx;
use crate::{Code, Finding};

impl Ctx<'_> {
    pub(crate) fn registry(
        &self,
        call: &SkillCall,
        spec: Option<&SkillSpec>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        let Some(spec) = spec else {
            let versions: Vec<String> = self
                .p
                .registry
                .versions(&call.skill.name)
                .map(|s| format!("`{}`", s.version))
                .collect();
            if versions.is_empty() {
                fs.push(Finding::new(
                    id,
                    Code::UnknownSkill,
                    format!("no skill `{}` is registered", call.skill.name),
                ));
            } else {
                fs.push(Finding::new(
                    id,
                    Code::SkillVersionMismatch,
                    format!(
                        "`{}` is not registered; registered version(s): {}",
                        call.skill.id(),
                        versions.join(", ")
                    ),
                ));
            }
            return;
        };
        if !self.req.skills.contains(&call.skill) {
            fs.push(Finding::new(
                id,
                Code::SkillNotOffered,
                format!("`{}` is not among the request's skills", call.skill.id()),
            ));
        }
        if call.risk_class != spec.risk_class {
            fs.push(Finding::new(
                id,
                Code::RiskClassMismatch,
                format!(
                    "risk class `{}` is not `{}`, the registry's for `{}`",
                    call.risk_class,
                    spec.risk_class,
                    spec.id()
                ),
            ));
        }
    }
}
