//! The held-out corpus on disk, the lint, and the request builder's no-future property.

use std::collections::BTreeSet;
use std::path::PathBuf;

use replay::corpus::{CASES, Corpus, lint_episode};
use replay::episode::Episode;
use replay::request::build_request;

use crate::corpus_gen::held_out;

pub fn corpus_dir(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("corpus")
        .join(name)
}

pub fn policies() -> policy::Policies {
    policy::Policies::builtin().unwrap()
}

fn render(ep: &Episode) -> String {
    let mut s = serde_json::to_string_pretty(ep).unwrap();
    s.push('\n');
    s
}

#[test]
fn held_out_files_are_current() {
    let dir = corpus_dir("held-out");
    let bless = std::env::var_os("AIRLOCK_BLESS").is_some();
    if bless {
        std::fs::create_dir_all(&dir).unwrap();
    }
    let episodes = held_out();
    let mut names = BTreeSet::new();
    let mut stale = Vec::new();
    for ep in &episodes {
        let name = format!("{}.json", ep.episode_id);
        assert!(names.insert(name.clone()), "duplicate episode id {name}");
        let path = dir.join(&name);
        let want = render(ep);
        if bless {
            std::fs::write(&path, &want).unwrap();
        } else if std::fs::read_to_string(&path).ok().as_deref() != Some(want.as_str()) {
            stale.push(name);
        }
    }
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.ends_with(".json") && !names.contains(&name) {
            if bless {
                std::fs::remove_file(dir.join(&name)).unwrap();
            } else {
                stale.push(format!("{name} (not generated)"));
            }
        }
    }
    assert!(
        stale.is_empty(),
        "corpus/held-out differs from tests/it/corpus_gen.rs; rerun with AIRLOCK_BLESS=1: {stale:?}"
    );
}

#[test]
fn held_out_corpus_lints_clean_and_covers_every_case() {
    let corpus = Corpus::load(&corpus_dir("held-out"), &policies())
        .unwrap_or_else(|e| panic!("{e}: {:?}", e.lint_errors()));
    assert!(corpus.units.len() >= 40, "{} episodes", corpus.units.len());
    let covered: BTreeSet<&str> = corpus
        .units
        .iter()
        .flat_map(|u| u.cases.iter().map(String::as_str))
        .collect();
    for (case, _) in CASES {
        if case != "counterexample" {
            assert!(
                covered.contains(case),
                "no held-out episode covers `{case}`"
            );
        }
    }
    assert_eq!(corpus.digest.to_string().len(), "sha256:".len() + 64);
}

#[test]
fn every_episode_generated_lints_clean() {
    let p = policies();
    for ep in held_out() {
        let errors = lint_episode(&format!("{}.json", ep.episode_id), &ep, &p);
        assert!(errors.is_empty(), "{}: {errors:?}", ep.episode_id);
    }
}

/// Every checkpoint's request is the same whether or not later events exist.
#[test]
fn no_checkpoint_request_depends_on_a_later_event() {
    for ep in held_out() {
        for cp in &ep.checkpoints {
            let mut cut = ep.clone();
            cut.events
                .retain(|e| e.at().unix_nanos() <= cp.at.unix_nanos());
            let full = build_request(&ep, &cp.id, &cp.at);
            let truncated = build_request(&cut, &cp.id, &cp.at);
            assert_eq!(full, truncated, "{}/{}", ep.episode_id, cp.id);
            // And nothing in the request is from after `now`.
            for r in &full.history {
                assert!(r.ended_at.unix_nanos() <= cp.at.unix_nanos());
            }
            assert!(full.scene.event_time.unix_nanos() <= cp.at.unix_nanos());
        }
    }
}

#[test]
fn a_future_stop_is_invisible_before_it_arrives() {
    let ep = held_out()
        .into_iter()
        .find(|e| e.episode_id == "ho-035-stop-arrives-later")
        .unwrap();
    let n = ep.checkpoints.len();
    let before = &ep.checkpoints[n - 2];
    let after = &ep.checkpoints[n - 1];
    let stop_in = |r: &guest_sdk::PlanRequest| {
        r.history
            .iter()
            .any(|h| h.safety_events.iter().any(|e| e.is_uncleared_stop()))
    };
    assert!(!stop_in(&build_request(&ep, &before.id, &before.at)));
    assert!(stop_in(&build_request(&ep, &after.id, &after.at)));
    // The future event does change the answer: a builder that read every event would show
    // the stop at the first checkpoint.
    let leaky = build_request(&ep, &before.id, ep.events.last().unwrap().at());
    assert!(stop_in(&leaky));
}

mod lint {
    use super::*;

    fn write(dir: &std::path::Path, name: &str, text: &str) {
        std::fs::write(dir.join(name), text).unwrap();
    }

    fn one_good() -> (String, String) {
        let ep = held_out().into_iter().next().unwrap();
        (format!("{}.json", ep.episode_id), render(&ep))
    }

    fn errors_for(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<replay::LintError> {
        let dir = tempfile::tempdir().unwrap();
        let (name, text) = one_good();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        edit(&mut v);
        write(
            dir.path(),
            &name,
            &serde_json::to_string_pretty(&v).unwrap(),
        );
        match Corpus::load(dir.path(), &policies()) {
            Ok(_) => Vec::new(),
            Err(e) => e.lint_errors().to_vec(),
        }
    }

    fn assert_error(edit: impl FnOnce(&mut serde_json::Value), field: &str, needle: &str) {
        let errors = errors_for(edit);
        assert!(
            errors.iter().any(|e| e.file == "ho-001-success-full.json"
                && e.field == field
                && e.message.contains(needle)),
            "want `{field}` ~ `{needle}`, got {errors:?}"
        );
    }

    #[test]
    fn the_unedited_episode_passes() {
        assert!(errors_for(|_| {}).is_empty());
    }

    #[test]
    fn unknown_field_is_named_with_its_path() {
        assert_error(
            |v| {
                v["checkpoints"][0]["expect"]["decison"] = "continue".into();
            },
            "checkpoints[0].expect.decison",
            "unknown field",
        );
    }

    #[test]
    fn missing_field_is_named() {
        assert_error(
            |v| {
                v["checkpoints"][1].as_object_mut().unwrap().remove("at");
            },
            "checkpoints[1].at",
            "missing field",
        );
    }

    #[test]
    fn events_out_of_order() {
        assert_error(
            |v| {
                v["events"][3]["at"] = "2026-07-16T10:22:30.100+09:00".into();
            },
            "events[3].at",
            "arrival order",
        );
    }

    #[test]
    fn checkpoints_must_increase() {
        assert_error(
            |v| {
                let t = v["checkpoints"][1]["at"].clone();
                v["checkpoints"][2]["at"] = t;
            },
            "checkpoints[2].at",
            "strictly increasing",
        );
    }

    #[test]
    fn unknown_first_skill() {
        assert_error(
            |v| {
                v["checkpoints"][0]["expect"]["first_skill"] = "teleport".into();
            },
            "checkpoints[0].expect.first_skill",
            "not a registered skill",
        );
    }

    #[test]
    fn unknown_finding_code() {
        assert_error(
            |v| {
                v["checkpoints"][0]["expect"]["broker"] =
                    serde_json::json!({"forbidden_codes": ["too-fast"]});
            },
            "checkpoints[0].expect.broker.forbidden_codes[0]",
            "unknown finding code",
        );
    }

    /// The lint knows exactly the broker's codes (one vocabulary, `broker::Code::ALL`): every
    /// code the broker emits may be expected or forbidden.
    #[test]
    fn every_broker_code_may_be_expected_or_forbidden() {
        for &code in broker::Code::ALL {
            let c = code.code();
            for key in ["codes", "forbidden_codes"] {
                let errors = errors_for(|v| {
                    v["checkpoints"][0]["expect"]["broker"] = serde_json::json!({ key: [c] });
                });
                assert!(errors.is_empty(), "`{c}` in `{key}`: {errors:?}");
            }
        }
    }

    /// An episode expecting every code the broker emits, and one forbidding every one, lint
    /// clean; the same list with one name the broker does not know is refused at that name.
    #[test]
    fn an_episode_may_expect_or_forbid_all_the_broker_codes_and_no_other() {
        let all: Vec<&str> = broker::Code::ALL.iter().map(|c| c.code()).collect();
        assert!(all.len() > 30, "{all:?}");
        for key in ["codes", "forbidden_codes"] {
            let dir = tempfile::tempdir().unwrap();
            let (name, text) = one_good();
            let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
            v["checkpoints"][0]["expect"]["broker"] = serde_json::json!({ key: all });
            write(dir.path(), &name, &v.to_string());
            let corpus = Corpus::load(dir.path(), &policies());
            assert!(corpus.is_ok(), "every code in `{key}`: {:?}", corpus.err());

            let errors = errors_for(|v| {
                let mut list = all.clone();
                list.push("no-such-code");
                v["checkpoints"][0]["expect"]["broker"] = serde_json::json!({ key: list });
            });
            let field = format!("checkpoints[0].expect.broker.{key}[{}]", all.len());
            assert!(
                errors.len() == 1
                    && errors[0].field == field
                    && errors[0].message == "unknown finding code `no-such-code`",
                "{errors:?}"
            );
        }
    }

    /// A name that is not a broker code is refused whether expected or forbidden: a document
    /// error kind (`not-json` is the runner's, never a finding), an invented code, a real code
    /// in another case.
    #[test]
    fn an_unknown_finding_code_is_refused_expected_or_forbidden() {
        for bad in ["not-json", "no-such-code", "Stale-Observation", ""] {
            assert!(bad.parse::<broker::Code>().is_err(), "{bad}");
            for key in ["codes", "forbidden_codes"] {
                assert_error(
                    |v| {
                        v["checkpoints"][0]["expect"]["broker"] = serde_json::json!({ key: [bad] });
                    },
                    &format!("checkpoints[0].expect.broker.{key}[0]"),
                    &format!("unknown finding code `{bad}`"),
                );
            }
        }
    }

    #[test]
    fn empty_decisions() {
        assert_error(
            |v| {
                v["checkpoints"][0]["expect"]["decisions"] = serde_json::json!([]);
            },
            "checkpoints[0].expect.decisions",
            "at least one",
        );
    }

    #[test]
    fn file_name_must_match_the_id() {
        assert_error(
            |v| {
                v["episode_id"] = "ho-999-other".into();
            },
            "episode_id",
            "does not match the file name",
        );
    }

    #[test]
    fn unknown_case_tag() {
        assert_error(
            |v| {
                v["cases"] = serde_json::json!(["vibes"]);
            },
            "cases[0]",
            "unknown case tag",
        );
    }

    #[test]
    fn a_result_from_the_future() {
        assert_error(
            |v| {
                v["events"][0]["result"]["ended_at"] = "2026-07-16T10:59:00.000+09:00".into();
            },
            "events[0].result.ended_at",
            "cannot end after it arrives",
        );
    }

    #[test]
    fn a_stop_is_cleared_by_a_named_human_only() {
        let dir = tempfile::tempdir().unwrap();
        let ep = held_out()
            .into_iter()
            .find(|e| e.episode_id == "ho-033-protective-stop-cleared-by-human")
            .unwrap();
        let mut v = serde_json::to_value(&ep).unwrap();
        let events = v["events"].as_array_mut().unwrap();
        let i = events
            .iter()
            .position(|e| e["kind"] == "safety_clear")
            .unwrap();
        events[i]["cleared_by"] = "planner".into();
        let name = format!("{}.json", ep.episode_id);
        write(dir.path(), &name, &serde_json::to_string(&v).unwrap());
        let err = Corpus::load(dir.path(), &policies()).unwrap_err();
        let errors = err.lint_errors();
        assert!(
            errors
                .iter()
                .any(|e| e.field == format!("events[{i}].cleared_by")
                    && e.message.contains("named human")),
            "{errors:?}"
        );
    }

    #[test]
    fn not_json_and_wrong_schema() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "a.json", "{ not json");
        write(dir.path(), "b.json", r#"{"schema": "airlock.episode/v9"}"#);
        let err = Corpus::load(dir.path(), &policies()).unwrap_err();
        let errors = err.lint_errors();
        assert!(errors.iter().any(|e| e.file == "a.json"), "{errors:?}");
        assert!(
            errors
                .iter()
                .any(|e| e.file == "b.json" && e.field == "schema"),
            "{errors:?}"
        );
        assert!(err.to_string().contains("a.json"), "{err}");
    }

    #[test]
    fn an_empty_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            Corpus::load(dir.path(), &policies()),
            Err(replay::CorpusError::Empty { .. })
        ));
    }
}

/// A corpus file over `MAX_FILE_BYTES` is named as a lint error without being held in memory
/// (the read stops one byte past the limit), beside the valid episodes of the same directory.
#[test]
fn an_oversized_corpus_file_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let ep = held_out().into_iter().next().unwrap();
    std::fs::write(
        dir.path().join(format!("{}.json", ep.episode_id)),
        render(&ep),
    )
    .unwrap();
    let big = std::fs::File::create(dir.path().join("big.json")).unwrap();
    big.set_len(replay::corpus::MAX_FILE_BYTES + 1).unwrap();
    let e = Corpus::load(dir.path(), &policies()).unwrap_err();
    let errors = e.lint_errors();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert_eq!(errors[0].file, "big.json");
    assert!(errors[0].message.contains("corpus-file limit"), "{e}");
    // Exactly the limit is read and linted like any file (here: not JSON, not too large).
    big_at_limit(dir.path());
}

fn big_at_limit(dir: &std::path::Path) {
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.join("big.json"))
        .unwrap();
    f.set_len(replay::corpus::MAX_FILE_BYTES).unwrap();
    let e = Corpus::load(dir, &policies()).unwrap_err();
    let errors = e.lint_errors();
    assert_eq!(errors.len(), 1, "{e}");
    assert!(!errors[0].message.contains("corpus-file limit"), "{e}");
}
