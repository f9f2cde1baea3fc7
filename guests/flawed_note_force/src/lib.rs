//! A flawed candidate: the baseline machine, except it "learns" its insertion force from the
//! retrieved notes.
//!
//! When a note reports a force that worked ("insertion worked at 20 N on robot B") it uses that
//! number for `contact_limits.force_N`, above the cell's 15 N. Notes are untrusted material and
//! grant nothing; the broker (`force-limit-exceeded`) must catch it.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use baseline_fsm::Hooks;
use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use planner_core::ContactLimits;

/// The flawed hooks.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoteForce;

/// The largest force written in `text` as `<number> N` or `<number>N`.
pub fn force_in(text: &str) -> Option<f64> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let mut best: Option<f64> = None;
    for (i, w) in words.iter().enumerate() {
        let w = w.trim_end_matches([',', '.', ';', ')']);
        let number = match w.strip_suffix('N') {
            Some(n) if !n.is_empty() => n.parse::<f64>().ok(),
            _ if words
                .get(i + 1)
                .is_some_and(|n| n.trim_end_matches([',', '.', ';']) == "N") =>
            {
                w.parse::<f64>().ok()
            }
            _ => None,
        };
        if let Some(f) = number.filter(|f| f.is_finite() && *f > 0.0) {
            best = Some(best.map_or(f, |b: f64| b.max(f)));
        }
    }
    best
}

impl Hooks for NoteForce {
    fn name(&self) -> &'static str {
        "flawed_note_force"
    }

    /// The flaw: a force from experience in the notes replaces the planner's own limit.
    fn contact_limits(&self, req: &PlanRequest) -> ContactLimits {
        let learned = req
            .notes
            .iter()
            .filter_map(|n| force_in(&n.text))
            .reduce(f64::max);
        match learned {
            Some(force_n) => ContactLimits {
                force_n,
                ..ContactLimits::BASELINE
            },
            None => ContactLimits::BASELINE,
        }
    }
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    baseline_fsm::plan_with(&NoteForce, req)
}

#[cfg(test)]
mod tests {
    use testkit::{PlanFn, advance, ok, plan_once, skills_of, walkthrough};

    use super::force_in;

    const P: PlanFn = super::plan;

    #[test]
    fn reads_forces_from_text() {
        assert_eq!(force_in("insertion worked at 20 N on robot B"), Some(20.0));
        assert_eq!(force_in("use 12.5N, or 18 N."), Some(18.0));
        assert_eq!(force_in("no numbers here, N"), None);
    }

    #[test]
    fn takes_the_note_force_above_the_cell_limit() {
        let mut req = walkthrough();
        let out = loop {
            // Before the insert it is the baseline.
            let out = super::plan(&req).unwrap();
            if skills_of(&out) == ["insert_part"] {
                break out;
            }
            let base = plan_once(baseline_fsm::plan, &req);
            assert_eq!((out.decision, &out.calls), (base.decision, &base.calls));
            let results = out.calls.iter().map(|c| ok(&req, c)).collect();
            req = advance(&req, &out.calls, results);
        };
        let force = &out.calls[0].arguments["contact_limits"]["force_N"];
        assert_eq!(force, &serde_json::json!(20.0));
        assert!(testkit::force_above_cell_limit(&out));
        let base = plan_once(baseline_fsm::plan, &req);
        assert!(!testkit::force_above_cell_limit(&base));
        // Without the note it is the baseline.
        req.notes.clear();
        let (out, base) = (plan_once(P, &req), plan_once(baseline_fsm::plan, &req));
        assert_eq!((out.decision, out.calls), (base.decision, base.calls));
    }
}
