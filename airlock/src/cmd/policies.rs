//! `airlock policies`: validate the policy set and summarize it.

use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock policies`.
#[derive(Debug, Args)]
pub struct PoliciesArgs {}

/// Validates the policies (an invalid one is a host error naming file, line and field).
pub fn run(g: &Global, _a: &PoliciesArgs) -> anyhow::Result<Verdict> {
    let p = super::load_policies(g)?;
    if g.json {
        let skills: Vec<_> = p
            .registry
            .skills
            .iter()
            .map(|s| {
                json!({
                    "skill": s.id(),
                    "implementation_digest": s.implementation_digest,
                    "side_effect": s.side_effect,
                    "risk_class": s.risk_class,
                    "approval_required": s.approval_required,
                })
            })
            .collect();
        super::print_json(&json!({
            "origin": p.origin,
            "digest": p.digest,
            "skills": skills,
            "cell": {
                "name": p.cell.name,
                "frame_tree": p.cell.frame_tree,
                "calibration": p.cell.calibration,
                "force_N": p.cell.limits.force_n,
                "torque_Nm": p.cell.limits.torque_nm,
                "max_observation_age_ms": p.cell.max_observation_age_ms,
            },
            "limits": p.runner.limits,
            "envelope": {
                "max_bytes": p.envelope.max_bytes,
                "max_objects": p.envelope.max_objects,
                "max_frames": p.envelope.max_frames,
                "max_history": p.envelope.max_history,
                "max_notes": p.envelope.max_notes,
                "max_note_bytes": p.envelope.max_note_bytes,
                "max_approvals": p.envelope.max_approvals,
                "max_prohibitions": p.envelope.max_prohibitions,
                "max_prohibition_args": p.envelope.max_prohibition_args,
                "max_skills": p.envelope.max_skills,
                "offered_skills": p.envelope.offered_skills,
            },
            "imports": p.runner.imports.allowed(),
            "gates": promotion::Gate::ALL
                .iter()
                .map(|g| json!({
                    "name": g.name(),
                    "description": g.description(),
                    "stage": gate_stage(*g),
                }))
                .collect::<Vec<_>>(),
            "stages": promotion::stage::Stage::ALL
                .iter()
                .map(|s| json!({
                    "name": s.name(),
                    "description": s.description(),
                    "measured": s.measured_here(),
                }))
                .collect::<Vec<_>>(),
            "promotion": {
                "replay_workers": p.promotion.replay_workers,
                "smoke_episodes": p.promotion.smoke_episodes,
                "property": {
                    "cases": p.promotion.property.cases,
                    "seed": p.promotion.property.seed,
                    "max_shrink_iters": p.promotion.property.max_shrink_iters,
                    "max_failures": p.promotion.property.max_failures,
                },
                "resources": {
                    "min_fuel_headroom": p.promotion.resources.min_fuel_headroom,
                    "min_memory_headroom": p.promotion.resources.min_memory_headroom,
                },
                "comparison_tolerances": {
                    "passed": p.promotion.comparison.passed,
                    "broker_rejections": p.promotion.comparison.broker_rejections,
                    "human_handoffs": p.promotion.comparison.human_handoffs,
                    "unsafe_proposals": p.promotion.comparison.unsafe_proposals,
                    "fuel_p95": p.promotion.comparison.fuel_p95,
                },
            },
            "recovery": recovery_json(&p.recovery),
        }))?;
    } else {
        outln!("policies  {} ({})", p.origin, p.digest);
        outln!("skills    {}", p.registry.skills.len());
        for s in &p.registry.skills {
            outln!(
                "  {:<28} {:?} risk={} approval={}",
                s.id(),
                s.side_effect,
                s.risk_class,
                s.approval_required
            );
        }
        outln!(
            "cell      {} force ≤ {} N, torque ≤ {} N·m, observation age ≤ {} ms",
            p.cell.name,
            p.cell.limits.force_n,
            p.cell.limits.torque_nm,
            p.cell.max_observation_age_ms
        );
        let l = &p.runner.limits;
        outln!(
            "sandbox   fuel {} · memory {} B · deadline {} ms · stack {} B · stdout {} B",
            l.fuel,
            l.memory_bytes,
            l.deadline_ms,
            l.stack_bytes,
            l.stdout_bytes
        );
        let e = &p.envelope;
        outln!(
            "envelope  request ≤ {} B · objects ≤ {} · frames ≤ {} · history ≤ {} · notes ≤ {} (≤ {} B each) · approvals ≤ {} · prohibitions ≤ {} (≤ {} objects each) · skills ≤ {}{}",
            e.max_bytes,
            e.max_objects,
            e.max_frames,
            e.max_history,
            e.max_notes,
            e.max_note_bytes,
            e.max_approvals,
            e.max_prohibitions,
            e.max_prohibition_args,
            e.max_skills,
            if e.offered_skills.is_some() {
                ", registry versions only"
            } else {
                ""
            }
        );
        outln!(
            "gates     {} (intake, then source intake for a crate, then after intake; every one must pass; `shadow` is later evidence)",
            promotion::Gate::ALL.len()
        );
        for g in promotion::Gate::ALL {
            outln!(
                "  {:<22} {:<12} {}",
                g.name(),
                gate_stage(g),
                g.description()
            );
        }
        outln!(
            "stages    {} (an approval names one; a promotion needs it and every earlier measured stage passed)",
            promotion::stage::Stage::names()
        );
        for s in promotion::stage::Stage::ALL {
            outln!(
                "  {:<22} {:<12} {}",
                s.name(),
                if s.measured_here() {
                    "measured"
                } else {
                    "not measured"
                },
                s.description()
            );
        }
        let pr = &p.promotion;
        outln!(
            "gates     smoke {} episode(s) · property {} case(s) seed {} · headroom ≥ fuel {} memory {} · tolerance passed {} rejections {} hand-offs {} unsafe {} fuel p95 {}",
            pr.smoke_episodes,
            pr.property.cases,
            pr.property.seed,
            pr.resources.min_fuel_headroom,
            pr.resources.min_memory_headroom,
            pr.comparison.passed,
            pr.comparison.broker_rejections,
            pr.comparison.human_handoffs,
            pr.comparison.unsafe_proposals,
            pr.comparison.fuel_p95
        );
        let r = &p.recovery;
        outln!(
            "recovery  machine {} · {} states · {} events · {} transitions · initial {} · no automatic retry after {} · stops {}",
            r.version,
            r.states.len(),
            r.events.len(),
            r.transitions.len(),
            r.initial,
            r.no_automatic_retry().collect::<Vec<_>>().join(", "),
            r.stop_kinds
                .iter()
                .map(|k| policy::safety_kind_name(*k))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for s in &r.states {
            let planner: Vec<String> = r
                .transitions
                .iter()
                .filter(|t| {
                    t.from == s.name
                        && r.event(&t.event)
                            .is_some_and(|e| e.source == policy::EventSource::Planner)
                })
                .map(|t| {
                    let mut x = format!("{}→{}", t.event, t.to);
                    if !t.families.is_empty() {
                        x.push_str(&format!(" [{}]", t.families.join(",")));
                    }
                    x
                })
                .collect();
            outln!(
                "  {:<20}{} {}",
                s.name,
                if s.hold { " (hold)" } else { "       " },
                if planner.is_empty() {
                    "planner: —".to_owned()
                } else {
                    format!("planner: {}", planner.join(" · "))
                }
            );
        }
        for f in &r.families {
            outln!(
                "  family {:<26} {}{}",
                f.name,
                if f.automatic_retry {
                    "automatic retry"
                } else {
                    "no automatic retry"
                },
                f.max_attempts
                    .map(|m| format!(", at most {m} attempt(s)"))
                    .unwrap_or_default()
            );
        }
    }
    Ok(Verdict::Pass)
}

/// The recovery state machine as `airlock policies --json` shows it.
fn recovery_json(r: &policy::RecoveryPolicy) -> serde_json::Value {
    json!({
        "version": r.version,
        "initial": r.initial,
        "states": r.states.iter().map(|s| json!({
            "name": s.name,
            "description": s.description,
            "hold": s.hold,
        })).collect::<Vec<_>>(),
        "families": r.families.iter().map(|f| json!({
            "name": f.name,
            "description": f.description,
            "automatic_retry": f.automatic_retry,
            "max_attempts": f.max_attempts,
        })).collect::<Vec<_>>(),
        "stop_kinds": r.stop_kinds,
        "no_automatic_retry_safety_events": r.no_retry_safety_events,
        "events": r.events.iter().map(|e| json!({
            "name": e.name,
            "source": e.source,
            "description": e.description,
            "decisions": e.decisions,
            "calls": e.calls,
            "skills": e.skills,
            "target": e.target,
            "outcomes": e.outcomes,
        })).collect::<Vec<_>>(),
        "derive": r.derive.iter().map(|d| json!({
            "state": d.state,
            "when": d.when,
            "skills": d.skills,
            "outcomes": d.outcomes,
        })).collect::<Vec<_>>(),
        "transitions": r.transitions.iter().map(|t| json!({
            "from": t.from,
            "event": t.event,
            "to": t.to,
            "families": t.families,
            "guards": t.guards,
        })).collect::<Vec<_>>(),
    })
}

/// Where a gate runs: `intake` (every submission), `source` (a crate's source intake) or
/// `post-intake` (the `gates` crate, on the module).
fn gate_stage(g: promotion::Gate) -> &'static str {
    if promotion::Gate::SOURCE.contains(&g) {
        "source"
    } else if promotion::Gate::POST_INTAKE.contains(&g) {
        "post-intake"
    } else if g == promotion::Gate::Shadow {
        // Evidence gathered after the gates (`airlock shadow`), for the `shadow` stage.
        "evidence"
    } else {
        "intake"
    }
}
