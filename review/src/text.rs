//! The terminal summary.

use std::fmt::Write as _;

use crate::{
    ApprovalView, Comparison, Counterexamples, GateView, Identity, ReviewCard, Verdict, WorstCase,
};

/// Differences listed in the terminal summary (the HTML page and JSON have all of them).
const MAX_DIFFS: usize = 15;

fn mark(signed: bool, has_receipt: bool) -> &'static str {
    match (has_receipt, signed) {
        (false, _) => "-",
        (true, true) => "signed",
        (true, false) => "UNSIGNED",
    }
}

impl ReviewCard {
    /// The terminal summary, one fact a line.
    pub fn text(&self) -> String {
        let mut s = String::new();
        identity(&mut s, &self.identity);
        verdict(&mut s, self);
        gates(&mut s, &self.gates);
        axes(&mut s, &self.comparison);
        recovery(&mut s, &self.comparison);
        columns(&mut s, &self.comparison);
        differences(&mut s, &self.comparison);
        counterexamples(&mut s, &self.counterexamples);
        worst_case(&mut s, &self.worst_case);
        approvals(&mut s, &self.approvals);
        let _ = writeln!(s, "rollback  {}", self.rollback.tuple());
        not_pass(&mut s, self);
        s
    }
}

/// What the candidate is: skill, digests, status, who submitted it, toolchain, producers.
fn identity(s: &mut String, id: &Identity) {
    let _ = writeln!(s, "review    {} {}", id.skill, id.module_digest);
    let _ = writeln!(
        s,
        "          manifest {} ({}); status {}; schema {}",
        id.manifest_digest, id.reference, id.status, id.schema_version
    );
    let _ = writeln!(
        s,
        "          submitted by {} at {}; toolchain {}",
        if id.submitters.is_empty() {
            "unknown".to_owned()
        } else {
            id.submitters.join(", ")
        },
        id.submitted_at.as_deref().unwrap_or("unknown"),
        id.toolchain
            .as_deref()
            .unwrap_or("not measured (a .wasm was submitted)")
    );
    if !id.producers.is_empty() {
        let _ = writeln!(s, "          producers {}", id.producers.join("; "));
    }
}

/// The overall verdict and whether the card is ready for approval.
fn verdict(s: &mut String, card: &ReviewCard) {
    let _ = writeln!(
        s,
        "verdict   {} ({})",
        card.verdict.as_str(),
        if card.ready_for_approval {
            "every gate passed and is signed: ready for approval"
        } else {
            "NOT ready for approval"
        }
    );
}

/// One line per gate, then its findings.
fn gates(s: &mut String, gates: &[GateView]) {
    for g in gates {
        let _ = writeln!(
            s,
            "gate      {:<22} {:<13} {:<8} {}",
            g.gate,
            g.verdict.as_str(),
            mark(g.signed, g.receipt.is_some()),
            g.summary
        );
        for f in &g.findings {
            let _ = writeln!(s, "            {f}");
        }
    }
}

/// The per-axis table, one column per comparison column.
fn axes(s: &mut String, cmp: &Comparison) {
    let _ = write!(s, "compare   {:<28}", "axis");
    for c in &cmp.columns {
        let _ = write!(s, " {:>14}", c.role);
    }
    let _ = writeln!(s, "  change");
    for row in &cmp.axes {
        let _ = write!(s, "          {:<28}", row.axis);
        for t in &row.text {
            let _ = write!(s, " {t:>14}");
        }
        let _ = writeln!(s, "  {}", row.change);
    }
}

/// Checkpoints per recovery state and transition (nothing when no column has them).
fn recovery(s: &mut String, cmp: &Comparison) {
    if cmp.recovery.is_empty() {
        return;
    }
    let _ = write!(
        s,
        "recovery  {:<44}",
        "checkpoints (policies/recovery.toml)"
    );
    for c in &cmp.columns {
        let _ = write!(s, " {:>14}", c.role);
    }
    let _ = writeln!(s);
    for row in &cmp.recovery {
        let label = match (row.kind.as_str(), row.legal) {
            ("transition", Some(false)) => format!("{} ILLEGAL", row.label),
            ("state", _) => format!("state {}", row.label),
            _ => row.label.clone(),
        };
        let _ = write!(s, "          {label:<44}");
        for t in &row.text {
            let _ = write!(s, " {t:>14}");
        }
        let _ = writeln!(s);
    }
}

/// Where each column's data came from, and whether they share the candidate's corpus.
fn columns(s: &mut String, cmp: &Comparison) {
    for c in &cmp.columns {
        let _ = writeln!(
            s,
            "column    {:<14} {} {}",
            c.role,
            c.skill.as_deref().unwrap_or("-"),
            c.note
        );
    }
    if !cmp.same_corpus {
        let _ = writeln!(
            s,
            "          the columns are NOT measured on the same corpus (or the candidate is not measured)"
        );
    }
}

/// Checkpoints where the measured columns' decisions or results differ (the first
/// [`MAX_DIFFS`]).
fn differences(s: &mut String, cmp: &Comparison) {
    let _ = writeln!(
        s,
        "episodes  {} of {} checkpoints differ in decision or result{}",
        cmp.differences.len(),
        cmp.checkpoints,
        if cmp.differences.len() > MAX_DIFFS {
            format!(" (first {MAX_DIFFS} shown; all in --html/--json)")
        } else {
            String::new()
        }
    );
    for d in cmp.differences.iter().take(MAX_DIFFS) {
        let cells: Vec<String> = cmp
            .columns
            .iter()
            .zip(d.decisions.iter().zip(&d.passed))
            .filter(|(c, _)| c.measured)
            .map(|(c, (dec, p))| {
                format!(
                    "{}={}{}",
                    c.role,
                    dec.as_deref().unwrap_or("-"),
                    match p {
                        Some(true) => "",
                        Some(false) => "(fail)",
                        None => "",
                    }
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "          {}/{}: {}",
            d.episode,
            d.checkpoint,
            cells.join("  ")
        );
    }
}

/// The counterexample corpus replay and the property tests, and what they found.
fn counterexamples(s: &mut String, cx: &Counterexamples) {
    let _ = writeln!(
        s,
        "counterex replay {}: {} of {} bundles reproduce a flaw; property tests {}: seed {}, {} cases, {} failures",
        cx.replay_verdict.as_str(),
        cx.replay_failures.len(),
        cx.replay_checkpoints
            .map_or("?".to_owned(), |n| n.to_string()),
        cx.property_verdict.as_str(),
        cx.seed.as_deref().unwrap_or("-"),
        cx.cases.map_or("-".to_owned(), |n| n.to_string()),
        cx.failures.map_or("-".to_owned(), |n| n.to_string()),
    );
    for f in cx.replay_failures.iter().chain(&cx.found) {
        let _ = writeln!(s, "          {f}");
    }
}

/// The worst case per stress class, or that it is not measured.
fn worst_case(s: &mut String, worst: &[WorstCase]) {
    if worst.is_empty() {
        let _ = writeln!(
            s,
            "worst case not measured (no stress set in the resource profile)"
        );
    }
    for w in worst {
        let _ = writeln!(
            s,
            "worst case {:<16} {} runs{} · fuel ≤ {} · memory ≤ {} B · wall ≤ {} µs · request ≤ {} B",
            w.class,
            w.worst.runs,
            if w.worst.incomplete > 0 {
                format!(" ({} DID NOT COMPLETE)", w.worst.incomplete)
            } else {
                String::new()
            },
            w.worst.fuel_max,
            w.worst.peak_memory_max,
            w.worst.wall_us_max,
            w.worst.bytes_max
        );
    }
}

/// The approvals attached to the candidate, each checked now.
fn approvals(s: &mut String, approvals: &[ApprovalView]) {
    if approvals.is_empty() {
        let _ = writeln!(s, "approvals none");
    }
    for a in approvals {
        let _ = writeln!(
            s,
            "approval  {} by {} for [{}] until {}: {}",
            a.approval_id.as_deref().unwrap_or("?"),
            a.reviewer.as_deref().unwrap_or("?"),
            a.risk_classes.join(", "),
            a.expires_at.as_deref().unwrap_or("?"),
            if a.valid {
                "valid".to_owned()
            } else {
                format!("INVALID ({})", a.problem.as_deref().unwrap_or("?"))
            }
        );
    }
}

/// The gates that did not pass, when the verdict is not `pass`.
fn not_pass(s: &mut String, card: &ReviewCard) {
    if card.verdict == Verdict::Pass {
        return;
    }
    let bad: Vec<&str> = card
        .gates
        .iter()
        .filter(|g| g.verdict != Verdict::Pass)
        .map(|g| g.gate.as_str())
        .collect();
    let _ = writeln!(s, "not pass  {}", bad.join(", "));
}
