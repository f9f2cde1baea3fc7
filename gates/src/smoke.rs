//! `smoke`: a few sandbox runs — the CONTRACT.md example request and the first checkpoint of
//! the first held-out episodes — must each complete with a valid plan-output.

use policy::Digest;
use promotion::facts::{SmokeFacts, SmokeRun};
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt};
use replay::Corpus;

use crate::Code;
use crate::sandbox::SandboxPlanner;
use crate::scenes::CONTRACT_EXAMPLE;
use crate::{Candidate, GATES_VERSION};

/// Runs the smoke gate. `corpus` is the held-out corpus or why it could not be read.
pub fn gate(
    planner: &SandboxPlanner,
    corpus: Result<&Corpus, &str>,
    episodes: usize,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start(promotion::Gate::Smoke.name(), GATES_VERSION);
    g.input("module", c.subject_digest());
    let mut requests: Vec<(String, Vec<u8>)> = vec![(
        "contract-example".to_owned(),
        CONTRACT_EXAMPLE.as_bytes().to_vec(),
    )];
    match corpus {
        Ok(corpus) => {
            g.input("corpus", corpus.digest);
            for u in corpus.units.iter().take(episodes) {
                if let Some(cp) = u.checkpoints.first() {
                    requests.push((format!("{}/{}", u.id, cp.id), cp.request_bytes.clone()));
                }
            }
        }
        Err(why) => {
            g.finding(GateFinding::not_measured(
                Code::CorpusUnavailable.code(),
                format!("the held-out episodes were not run: {why}"),
            ));
        }
    }
    let mut runs = Vec::new();
    for (name, bytes) in &requests {
        match planner.run(bytes) {
            Ok(r) => {
                let valid = r.is_completed() && r.output.is_some();
                if !valid {
                    g.finding(GateFinding::reject(
                        r.outcome.code(),
                        format!(
                            "`{name}`: outcome `{}`{}",
                            r.outcome.code(),
                            if r.detail.is_empty() {
                                String::new()
                            } else {
                                format!(": {}", r.detail)
                            }
                        ),
                    ));
                }
                runs.push(SmokeRun {
                    request: name.clone(),
                    request_digest: Digest::of(bytes),
                    outcome: r.outcome.code().to_owned(),
                    valid_output: valid,
                    fuel_used: r.fuel_used,
                    peak_memory_bytes: r.peak_memory_bytes,
                    decision: r.output.as_ref().map(|o| o.decision.as_str().to_owned()),
                });
            }
            Err(e) => {
                g.finding(GateFinding::not_measured(
                    Code::HostError.code(),
                    format!("`{name}`: the sandbox failed: {e}"),
                ));
            }
        }
    }
    let facts = SmokeFacts {
        runs: Some(runs),
        requests: Some(requests.len() as u64),
        wall_ms: None,
    };
    crate::record_facts(&mut g, &facts);
    g.finish(&c.subject, c.actor)
}
