//! The self-contained HTML page: inline CSS and SVG, no script, no external resource.

use std::fmt::Write as _;

use promotion::stage::StageRecord;

use crate::plot::ecdf_svg;
use crate::{
    ApprovalView, Comparison, Counterexamples, Fact, GateView, Identity, ReviewCard, Rollback,
    Verdict, WorstCase,
};

/// Escapes text for HTML element content and double-quoted attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const CSS: &str = r#"
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2rem auto;max-width:72rem;color:#1b1b1b;padding:0 1rem}
h1{font-size:1.5rem;margin-bottom:.2rem}h2{font-size:1.15rem;margin-top:2rem;border-bottom:1px solid #ccc}
code,.mono{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:.85em;word-break:break-all}
table{border-collapse:collapse;margin:.5rem 0;width:100%}th,td{border:1px solid #d0d0d0;padding:.25rem .5rem;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.verdict{font-weight:700;white-space:nowrap}.v-pass{color:#1c6b1c}.v-reject{color:#b00020}
.v-not_measured,.v-unknown,.v-stale,.v-incompatible{color:#9a5b00}
.banner{padding:.6rem 1rem;border-radius:4px;margin:1rem 0;font-size:1.05rem}
.banner.ok{background:#e6f4e6;border:1px solid #1c6b1c}.banner.no{background:#fdecea;border:1px solid #b00020}
.improved{color:#1c6b1c}.degraded{color:#b00020}.same{color:#555}.not_measured{color:#9a5b00}
.muted{color:#666}.plots{display:flex;flex-wrap:wrap;gap:1rem}.plots figure{margin:0}
ul.findings{margin:.2rem 0;padding-left:1.2rem}
"#;

/// Which values of a distribution a plot shows.
type Pick = fn(&crate::Distribution) -> &[u64];

fn verdict_cell(v: Verdict) -> String {
    format!(r#"<td class="verdict v-{0}">{0}</td>"#, escape(v.as_str()))
}

impl ReviewCard {
    /// One self-contained HTML page.
    pub fn html(&self) -> String {
        let mut h = String::new();
        head(&mut h, self);
        banner(&mut h, self);
        identity(&mut h, &self.identity);
        gates(&mut h, &self.gates);
        comparison(&mut h, &self.comparison);
        recovery(&mut h, &self.comparison);
        differences(&mut h, &self.comparison);
        plots(&mut h, &self.comparison);
        counterexamples(&mut h, &self.counterexamples);
        resource_profile(&mut h, &self.resource_profile);
        worst_case(&mut h, &self.worst_case);
        approvals(&mut h, &self.approvals);
        evidence(&mut h, &self.evidence);
        rollback(&mut h, &self.rollback);
        h.push_str("</body></html>\n");
        h
    }
}

/// The document head (title, CSP, inline CSS) and the page heading.
fn head(h: &mut String, card: &ReviewCard) {
    let id = &card.identity;
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; img-src data:\">\
         <title>Review card: {}</title><style>{CSS}</style></head><body>\n",
        escape(&id.skill)
    );
    let _ = writeln!(
        h,
        "<h1>Review card: <span id=\"skill\">{}</span></h1><p class=\"muted\">generated {} · {}</p>",
        escape(&id.skill),
        escape(&card.generated_at),
        escape(&card.schema)
    );
}

/// The overall verdict banner.
fn banner(h: &mut String, card: &ReviewCard) {
    let _ = writeln!(
        h,
        "<div id=\"overall\" class=\"banner {}\" data-verdict=\"{v}\">Overall verdict: \
         <span class=\"verdict v-{v}\">{v}</span> — {}</div>",
        if card.ready_for_approval { "ok" } else { "no" },
        if card.ready_for_approval {
            "every gate passed and every receipt is signed: ready for approval"
        } else {
            "NOT ready for approval"
        },
        v = escape(card.verdict.as_str())
    );
}

/// What the candidate is.
fn identity(h: &mut String, id: &Identity) {
    let _ = writeln!(h, "<h2>Identity</h2><table id=\"identity\">");
    let row = |h: &mut String, k: &str, v: &str| {
        let _ = writeln!(
            h,
            "<tr><th>{}</th><td class=\"mono\">{}</td></tr>",
            escape(k),
            escape(v)
        );
    };
    row(h, "skill@version", &id.skill);
    row(h, "module digest", &id.module_digest.to_string());
    row(h, "manifest digest", &id.manifest_digest.to_string());
    row(h, "reference", &id.reference);
    row(h, "status", &id.status);
    row(h, "interface schema", &id.schema_version);
    row(h, "submitted by", &id.submitters.join(", "));
    row(
        h,
        "submitted at",
        id.submitted_at.as_deref().unwrap_or("unknown"),
    );
    row(
        h,
        "toolchain",
        id.toolchain
            .as_deref()
            .unwrap_or("not measured (a .wasm was submitted)"),
    );
    row(h, "producers", &id.producers.join("; "));
    row(
        h,
        "module bytes",
        &id.module_bytes
            .map_or("not measured".to_owned(), |b| b.to_string()),
    );
    row(
        h,
        "pipeline key",
        id.pipeline_key.as_deref().unwrap_or("none"),
    );
    h.push_str("</table>\n");
}

/// Every gate, its verdict, signature and findings.
fn gates(h: &mut String, gates: &[GateView]) {
    let _ = writeln!(
        h,
        "<h2>Gates</h2><table id=\"gates\"><tr><th>gate</th><th>version</th><th>verdict</th>\
         <th>signed</th><th>what was measured</th></tr>"
    );
    for g in gates {
        let _ = write!(
            h,
            "<tr data-gate=\"{}\" data-verdict=\"{}\"><td>{}</td><td>{}</td>{}<td>{}</td><td>{}",
            escape(&g.gate),
            escape(g.verdict.as_str()),
            escape(&g.gate),
            escape(g.version.as_deref().unwrap_or("-")),
            verdict_cell(g.verdict),
            match (&g.receipt, g.signed) {
                (None, _) => "no receipt",
                (Some(_), true) => "signed",
                (Some(_), false) => "UNSIGNED",
            },
            escape(&g.summary)
        );
        if !g.findings.is_empty() {
            h.push_str("<ul class=\"findings\">");
            for f in &g.findings {
                let _ = write!(h, "<li>{}</li>", escape(f));
            }
            h.push_str("</ul>");
        }
        h.push_str("</td></tr>\n");
    }
    h.push_str("</table>\n");
}

/// The comparison's columns and the per-axis table.
fn comparison(h: &mut String, cmp: &Comparison) {
    let _ = writeln!(
        h,
        "<h2>Candidate, baseline and promoted version on the same episodes</h2>"
    );
    if !cmp.same_corpus {
        h.push_str("<p class=\"not_measured\">The columns are not all measured on the candidate's corpus (or the candidate is not measured): compare with care.</p>\n");
    }
    h.push_str("<table id=\"columns\"><tr><th>column</th><th>skill</th><th>module</th><th>report</th><th>corpus</th><th>note</th></tr>\n");
    for c in &cmp.columns {
        let _ = writeln!(
            h,
            "<tr data-role=\"{}\"><td>{}</td><td>{}</td><td class=\"mono\">{}</td><td class=\"mono\">{}</td><td class=\"mono\">{}</td><td class=\"{}\">{}</td></tr>",
            escape(&c.role),
            escape(&c.role),
            escape(c.skill.as_deref().unwrap_or("-")),
            escape(&or_dash(c.module_digest.as_ref())),
            escape(&or_dash(c.report_digest.as_ref())),
            escape(&or_dash(c.corpus_digest.as_ref())),
            if c.measured { "" } else { "not_measured" },
            escape(&c.note)
        );
    }
    h.push_str("</table>\n<table id=\"axes\"><tr><th>axis</th><th>better</th>");
    for c in &cmp.columns {
        let _ = write!(h, "<th>{}</th>", escape(&c.role));
    }
    h.push_str("<th>candidate vs baseline</th></tr>\n");
    for r in &cmp.axes {
        let _ = write!(
            h,
            "<tr data-axis=\"{}\"><td>{}</td><td>{}</td>",
            escape(&r.axis),
            escape(&r.axis),
            escape(&r.better)
        );
        for (t, v) in r.text.iter().zip(&r.values) {
            let _ = write!(
                h,
                "<td class=\"num{}\">{}</td>",
                if v.is_none() { " not_measured" } else { "" },
                escape(t)
            );
        }
        let _ = writeln!(h, "<td class=\"{0}\">{0}</td></tr>", escape(&r.change));
    }
    h.push_str("</table>\n");
}

/// Checkpoints per recovery state and transition, per column (nothing when no column has the
/// machine's counts).
fn recovery(h: &mut String, cmp: &Comparison) {
    if cmp.recovery.is_empty() {
        return;
    }
    h.push_str("<h3>Recovery state machine</h3><p>Checkpoints per state the cell was in and per transition the planner's answer made (policies/recovery.toml), on every checkpoint.</p>\n<table id=\"recovery\"><tr><th>kind</th><th>state or transition</th>");
    for c in &cmp.columns {
        let _ = write!(h, "<th>{}</th>", escape(&c.role));
    }
    h.push_str("</tr>\n");
    for r in &cmp.recovery {
        let illegal = r.legal == Some(false);
        let _ = write!(
            h,
            "<tr data-kind=\"{}\"{}><td>{}</td><td>{}</td>",
            escape(&r.kind),
            if illegal { " class=\"illegal\"" } else { "" },
            escape(&r.kind),
            escape(&r.label)
        );
        for (t, v) in r.text.iter().zip(&r.values) {
            let _ = write!(
                h,
                "<td class=\"num{}\">{}</td>",
                if v.is_none() { " not_measured" } else { "" },
                escape(t)
            );
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// Checkpoints where the columns' decisions or results differ.
fn differences(h: &mut String, cmp: &Comparison) {
    let _ = writeln!(
        h,
        "<h3>Per-episode decision differences</h3><p>{} of {} checkpoints differ in decision or result.</p>",
        cmp.differences.len(),
        cmp.checkpoints
    );
    if cmp.differences.is_empty() {
        return;
    }
    h.push_str("<table id=\"differences\"><tr><th>episode / checkpoint</th>");
    for c in &cmp.columns {
        let _ = write!(h, "<th>{}</th>", escape(&c.role));
    }
    h.push_str("</tr>\n");
    for d in &cmp.differences {
        let _ = write!(
            h,
            "<tr><td class=\"mono\">{}/{}</td>",
            escape(&d.episode),
            escape(&d.checkpoint)
        );
        for (dec, p) in d.decisions.iter().zip(&d.passed) {
            let (class, tail) = match p {
                Some(true) => ("v-pass", " ✓"),
                Some(false) => ("v-reject", " ✗ fail"),
                None => ("muted", ""),
            };
            let _ = write!(
                h,
                "<td class=\"{class}\">{}{tail}</td>",
                escape(dec.as_deref().unwrap_or("-"))
            );
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// The fuel and wall-time distributions (plotters SVG), or why they are not measured.
fn plots(h: &mut String, cmp: &Comparison) {
    h.push_str("<h2>Fuel and latency distributions</h2><div class=\"plots\">\n");
    let plots: [(&str, &str, &str, Pick); 2] = [
        (
            "plot-fuel",
            "Fuel per invocation",
            "fuel (instructions)",
            |d| &d.fuel,
        ),
        (
            "plot-latency",
            "Wall time per invocation",
            "wall time (µs)",
            |d| &d.wall_us,
        ),
    ];
    for (id, title, x, pick) in plots {
        match ecdf_svg(title, x, &cmp.distributions, pick) {
            Ok(svg) => {
                let _ = writeln!(h, "<figure id=\"{id}\">{svg}</figure>");
            }
            Err(why) => {
                let _ = writeln!(
                    h,
                    "<p id=\"{id}\" class=\"not_measured\">{}: not measured ({})</p>",
                    escape(title),
                    escape(&why)
                );
            }
        }
    }
    h.push_str("</div>\n");
}

/// The counterexample corpus replay and the property tests, and what they found.
fn counterexamples(h: &mut String, cx: &Counterexamples) {
    let _ = writeln!(
        h,
        "<h2>Counterexamples found</h2><table id=\"counterexamples\">\
         <tr><th>source</th><th>verdict</th><th>what</th></tr>\
         <tr data-gate=\"counterexample-replay\">"
    );
    let _ = writeln!(
        h,
        "<td>counterexample corpus replay</td>{}<td>{} of {} bundles reproduce a flaw</td></tr>",
        verdict_cell(cx.replay_verdict),
        cx.replay_failures.len(),
        cx.replay_checkpoints
            .map_or("?".to_owned(), |n| n.to_string())
    );
    let _ = writeln!(
        h,
        "<tr data-gate=\"property-tests\"><td>property tests</td>{}<td>seed {}, {} cases, {} failures</td></tr></table>",
        verdict_cell(cx.property_verdict),
        escape(cx.seed.as_deref().unwrap_or("-")),
        cx.cases.map_or("-".to_owned(), |n| n.to_string()),
        cx.failures.map_or("-".to_owned(), |n| n.to_string()),
    );
    let found: Vec<&String> = cx.replay_failures.iter().chain(&cx.found).collect();
    if found.is_empty() {
        h.push_str("<p>No counterexample found.</p>\n");
    } else {
        h.push_str("<ul class=\"findings mono\">");
        for f in found {
            let _ = write!(h, "<li>{}</li>", escape(f));
        }
        h.push_str("</ul>\n");
    }
}

/// The resource-profile receipt's facts, one row each.
fn resource_profile(h: &mut String, facts: &[Fact]) {
    h.push_str("<h2>Resource profile</h2><table id=\"resources\">");
    for f in facts {
        let _ = write!(
            h,
            "<tr><th>{}</th><td class=\"mono\">{}</td></tr>",
            escape(&f.name),
            escape(&f.value)
        );
    }
    h.push_str("</table>\n");
}

/// The worst case per stress class, or that it is not measured.
fn worst_case(h: &mut String, worst: &[WorstCase]) {
    h.push_str("<h2>Worst case per stress class</h2>");
    if worst.is_empty() {
        h.push_str(
            "<p class=\"not_measured\">not measured: no stress set in the resource profile</p>\n",
        );
        return;
    }
    h.push_str("<table id=\"worst-case\"><tr><th>class</th><th>runs</th><th>incomplete</th><th>fuel max</th><th>memory max (B)</th><th>wall max (µs)</th><th>request max (B)</th></tr>");
    for w in worst {
        let _ = write!(
            h,
            "<tr><th>{}</th><td>{}</td><td>{}</td><td class=\"mono\">{}</td><td class=\"mono\">{}</td><td class=\"mono\">{}</td><td class=\"mono\">{}</td></tr>",
            escape(&w.class),
            w.worst.runs,
            w.worst.incomplete,
            w.worst.fuel_max,
            w.worst.peak_memory_max,
            w.worst.wall_us_max,
            w.worst.bytes_max
        );
    }
    h.push_str("</table>\n");
}

/// The approvals attached to the candidate, each checked now.
fn approvals(h: &mut String, approvals: &[ApprovalView]) {
    h.push_str("<h2>Approvals</h2>");
    if approvals.is_empty() {
        h.push_str("<p id=\"approvals\">No approval.</p>\n");
        return;
    }
    h.push_str("<table id=\"approvals\"><tr><th>approval</th><th>reviewer</th><th>risk classes</th><th>expires</th><th>valid now</th></tr>\n");
    for a in approvals {
        let _ = writeln!(
            h,
            "<tr><td class=\"mono\">{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td></tr>",
            escape(a.approval_id.as_deref().unwrap_or("?")),
            escape(a.reviewer.as_deref().unwrap_or("?")),
            escape(&a.risk_classes.join(", ")),
            escape(a.expires_at.as_deref().unwrap_or("?")),
            if a.valid { "v-pass" } else { "v-reject" },
            if a.valid {
                "valid".to_owned()
            } else {
                escape(&format!("invalid: {}", a.problem.as_deref().unwrap_or("?")))
            }
        );
    }
    h.push_str("</table>\n");
}

/// The ladder of evidence stages with their denominators.
fn evidence(h: &mut String, stages: &[StageRecord]) {
    h.push_str("<h2>Evidence stages</h2>\n<table id=\"stages\"><tr><th>stage</th><th>status</th><th>denominators</th><th>why</th></tr>\n");
    for st in stages {
        let counts: Vec<String> = st
            .denominators
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        let _ = writeln!(
            h,
            "<tr data-stage=\"{}\" data-status=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(st.stage.name()),
            escape(st.status.as_str()),
            escape(st.stage.name()),
            escape(st.status.as_str()),
            escape(&counts.join(", ")),
            escape(st.reason.as_deref().unwrap_or(""))
        );
    }
    h.push_str("</table>\n");
}

/// What `airlock rollback` would restore, with the target's full tuple when recorded.
fn rollback(h: &mut String, rb: &Rollback) {
    let _ = writeln!(
        h,
        "<h2>Rollback</h2><p id=\"rollback\" class=\"mono\">{}</p><p class=\"muted\">{}</p>",
        escape(&rb.tuple()),
        escape(&rb.explanation)
    );
    if let Some(t) = &rb.restores {
        let opt = |d: &Option<policy::Digest>| {
            d.map_or_else(|| "not recorded".to_owned(), |d| d.to_string())
        };
        let g = &t.evidence_generations;
        let _ = writeln!(
            h,
            "<table id=\"rollback-tuple\"><tr><td>skill</td><td class=\"mono\">{}</td></tr><tr><td>implementation</td><td class=\"mono\">{}</td></tr><tr><td>schema</td><td class=\"mono\">{}</td></tr><tr><td>policies</td><td class=\"mono\">{}</td></tr><tr><td>held-out corpus</td><td class=\"mono\">{}</td></tr><tr><td>counterexamples</td><td class=\"mono\">{}</td></tr><tr><td>shadow log</td><td class=\"mono\">{}</td></tr><tr><td>frame tree · calibration at promotion</td><td class=\"mono\">{} · {}</td></tr><tr><td>evidence generations</td><td class=\"mono\">{} · {} · {}</td></tr></table>",
            escape(&t.skill),
            escape(&t.implementation_digest.to_string()),
            escape(&t.schema_version),
            escape(&opt(&t.policies_digest)),
            escape(&opt(&t.corpus_digest)),
            escape(&opt(&t.counterexamples_digest)),
            escape(&opt(&t.shadow_log_digest)),
            escape(&t.frame_tree),
            escape(&t.calibration),
            escape(&g.frame_trees.join(", ")),
            escape(&g.calibrations.join(", ")),
            escape(&g.evaluators.join(", "))
        );
    }
}

/// A value's text, or `-` when there is none (a column not measured).
fn or_dash(v: Option<&impl std::fmt::Display>) -> String {
    v.map_or_else(|| "-".to_owned(), ToString::to_string)
}

#[cfg(test)]
mod tests {
    use super::escape;

    #[test]
    fn escape_covers_markup_and_quotes() {
        assert_eq!(
            escape(r#"<script>alert("x")</script> & 'y'"#),
            "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &#39;y&#39;"
        );
    }
}
