//! The static gate before anything is compiled (CONTRACT.md §1–3): the `analysis` crate's
//! findings, turned into the runner's refusal. The runner has no checks of its own beyond the
//! engine's shape (one memory and one table per instance, the pooling allocator's layout).

use analysis::{Code, Finding, RunnerOutcome};

use crate::{Outcome, Refusal};

/// What the static pass learned about an accepted module.
#[derive(Clone, Debug, Default)]
pub(crate) struct ModuleFacts {
    /// `module::name` of every import, in order.
    pub imports: Vec<String>,
}

/// Runs [`analysis::analyze`] and refuses the module with the finding
/// [`analysis::Analysis::runner_refusal`] picks (an invalid module or refused feature first,
/// then a memory or table past the limit, a forbidden import, a missing export); the detail
/// names every finding of that code. A start section is not refused: it runs metered.
pub(crate) fn inspect(wasm: &[u8], policy: &policy::RunnerPolicy) -> Result<ModuleFacts, Refusal> {
    let a = analysis::analyze(wasm, policy);
    if let Some(r) = refusal_of(&a) {
        return Err(r);
    }
    // The engine runs one memory and one table per instance (a policy that allows
    // multi-memory still cannot get a second one).
    let memories = a.facts.memories.len();
    if memories > 1 {
        return Err(Refusal::new(
            Outcome::InvalidModule,
            format!("module declares {memories} memories (at most one)"),
        ));
    }
    let tables = a.facts.tables.len();
    if tables > 1 {
        return Err(Refusal::new(
            Outcome::InvalidModule,
            format!("module declares {tables} tables (at most one)"),
        ));
    }
    Ok(ModuleFacts {
        imports: a.facts.imports,
    })
}

/// The refusal an analysis implies, if any ([`analysis::Analysis::runner_refusal`]).
pub(crate) fn refusal_of(a: &analysis::Analysis) -> Option<Refusal> {
    let (outcome, first) = a.runner_refusal()?;
    let same: Vec<&Finding> = a.findings.iter().filter(|f| f.code == first.code).collect();
    Some(Refusal::new(outcome_of(outcome), detail(first.code, &same)))
}

fn outcome_of(o: RunnerOutcome) -> Outcome {
    match o {
        RunnerOutcome::ForbiddenImport => Outcome::ForbiddenImport,
        RunnerOutcome::InvalidModule => Outcome::InvalidModule,
        RunnerOutcome::MissingExport => Outcome::MissingExport,
        RunnerOutcome::MemoryLimit => Outcome::MemoryLimit,
    }
}

/// One line: what kind of refusal, the first finding, then how many more of the same code.
fn detail(code: Code, findings: &[&Finding]) -> String {
    let prefix = match code {
        Code::NotWasm | Code::InvalidModule => "not a valid wasm module: ",
        Code::RefusedFeature => "refused feature ",
        Code::ForbiddenImport => "import ",
        Code::MemoryTooLarge => "initial memory growth refused: ",
        Code::TableTooLarge => "initial table growth refused: ",
        Code::MissingExport
        | Code::StartSection
        | Code::ModuleTooLarge
        | Code::TooManyFunctions
        | Code::FunctionTooLarge
        | Code::DataTooLarge => "",
    };
    let mut out = String::from(prefix);
    let mut rest = findings.iter().map(|f| f.message.replace('\n', " "));
    out.push_str(&rest.next().unwrap_or_default());
    let more: Vec<String> = rest.collect();
    if !more.is_empty() {
        out.push_str(&format!(" (and {} more: {})", more.len(), more.join("; ")));
    }
    out
}
