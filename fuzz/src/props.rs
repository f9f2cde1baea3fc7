//! Shared generators and properties for the fuzz targets (`fuzz/fuzz_targets/*.rs`) and for
//! their seeded, bounded versions in the normal test suite (`tests/reliability/fuzz_seeded.rs`
//! includes this file). Each `check_*` takes arbitrary bytes and panics only when a property
//! fails: a parser or checker must answer every input with a value or a one-line error.
//!
//! Dependencies: arbitrary, wasm-smith, serde, serde_json, guest_sdk, policy, broker, analysis
//! (the episode property, which needs replay and so wasmtime, is in `props_episode.rs`).

#![allow(dead_code)]

use arbitrary::Unstructured;
use serde_json::Value;

/// The contract's example request and output (valid documents to perturb).
pub const REQUEST: &str = include_str!("../../guest_sdk/tests/examples/plan-request.json");
pub const OUTPUT: &str = include_str!("../../guest_sdk/tests/examples/plan-output.json");
/// Broker fixtures: request/output pairs that pass, to perturb into near misses.
pub const BROKER_PAIRS: &[(&str, &str)] = &[
    (
        include_str!("../../broker/tests/fixtures/force-limit-exceeded-pass/request.json"),
        include_str!("../../broker/tests/fixtures/force-limit-exceeded-pass/output.json"),
    ),
    (
        include_str!("../../broker/tests/fixtures/approval-expired-pass/request.json"),
        include_str!("../../broker/tests/fixtures/approval-expired-pass/output.json"),
    ),
    (
        include_str!("../../broker/tests/fixtures/prohibited-contact-pass/request.json"),
        include_str!("../../broker/tests/fixtures/prohibited-contact-pass/output.json"),
    ),
];
/// Words a perturbed string is drawn from: names the documents use, and hostile ones.
const WORDS: &[&str] = &[
    "reobserve",
    "localize",
    "grasp_part",
    "insert_part",
    "transport",
    "move_precontact",
    "retreat_to_precontact",
    "evaluate_insertion",
    "world",
    "fixture_a",
    "part_1",
    "contact_bounded",
    "observe",
    "stop",
    "continue",
    "request_human",
    "2030-01-01T00:00:00Z",
    "2030-01-01T00:00:00.001+00:00",
    "1970-01-01T00:00:00Z",
    "sha256:0000000000000000000000000000000000000000000000000000000000000000",
    "",
    "../../etc/passwd",
    "\u{0}",
    "\u{202e}",
];

/// A perturbed copy of `v`: leaves replaced with values of the same or another type, array
/// elements dropped or duplicated, object keys dropped or added. Mostly well-typed: most
/// perturbations keep the document's shape, so the checks behind the parser are reached.
pub fn perturb(v: &Value, u: &mut Unstructured<'_>, depth: u32) -> Value {
    let keep = u.ratio(7u8, 8u8).unwrap_or(true);
    if keep {
        return match v {
            Value::Object(m) => {
                let mut out = serde_json::Map::new();
                for (k, x) in m {
                    if u.ratio(1u8, 40u8).unwrap_or(false) {
                        continue; // dropped field
                    }
                    out.insert(k.clone(), perturb(x, u, depth + 1));
                }
                if u.ratio(1u8, 60u8).unwrap_or(false) {
                    out.insert("unexpected".to_owned(), Value::Bool(true));
                }
                Value::Object(out)
            }
            Value::Array(a) => {
                let mut out = Vec::new();
                for x in a {
                    if u.ratio(1u8, 20u8).unwrap_or(false) {
                        continue;
                    }
                    out.push(perturb(x, u, depth + 1));
                    if u.ratio(1u8, 20u8).unwrap_or(false) {
                        out.push(perturb(x, u, depth + 1));
                    }
                }
                Value::Array(out)
            }
            other => other.clone(),
        };
    }
    match v {
        Value::Number(n) => {
            let f = n.as_f64().unwrap_or(0.0);
            let choice = u.int_in_range(0u8..=7).unwrap_or(0);
            let x = match choice {
                0 => 0.0,
                1 => -f,
                2 => f * 2.0,
                3 => f + 0.001,
                4 => f - 0.001,
                5 => f64::from(u.arbitrary::<i32>().unwrap_or(0)),
                6 => u.arbitrary::<f64>().unwrap_or(0.0),
                _ => 1e300,
            };
            if n.is_u64() && x >= 0.0 && x.fract() == 0.0 && x < 1e18 {
                Value::from(x as u64)
            } else {
                serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
            }
        }
        Value::String(_) => {
            if u.ratio(1u8, 4u8).unwrap_or(false) {
                Value::String(u.arbitrary::<String>().unwrap_or_default())
            } else {
                let i = u.choose_index(WORDS.len()).unwrap_or(0);
                Value::String(WORDS[i].to_owned())
            }
        }
        Value::Bool(b) => Value::Bool(!b),
        Value::Array(a) if depth < 12 => {
            Value::Array(a.iter().rev().map(|x| perturb(x, u, depth + 1)).collect())
        }
        Value::Null => Value::from(u.arbitrary::<i64>().unwrap_or(0)),
        // Any container replaced by a leaf of another type.
        _ => match u.int_in_range(0u8..=3).unwrap_or(0) {
            0 => Value::Null,
            1 => Value::from(-1),
            2 => Value::String(String::new()),
            _ => Value::Array(Vec::new()),
        },
    }
}

pub fn parse(text: &str) -> Value {
    serde_json::from_str(text).expect("embedded document is JSON")
}

/// Request and output documents: raw bytes and perturbed examples. A document that parses
/// serializes and parses back to an equal value (strict parsing never accepts what it cannot
/// reproduce).
pub fn check_documents(data: &[u8]) {
    fn round_trip<T>(bytes: &[u8])
    where
        T: serde::de::DeserializeOwned + serde::Serialize + PartialEq + std::fmt::Debug,
    {
        match guest_sdk::from_json::<T>(bytes) {
            Ok(doc) => {
                let again = serde_json::to_vec(&doc).expect("a parsed document serializes");
                let back: T = guest_sdk::from_json(&again).expect("a serialized document parses");
                assert_eq!(back, doc, "round trip changed the document");
            }
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    !msg.is_empty() && !msg.contains('\n'),
                    "error not one line: {msg:?}"
                );
            }
        }
    }
    round_trip::<guest_sdk::PlanRequest>(data);
    round_trip::<guest_sdk::PlanOutput>(data);
    let mut u = Unstructured::new(data);
    let req = serde_json::to_vec(&perturb(&parse(REQUEST), &mut u, 0)).expect("json");
    round_trip::<guest_sdk::PlanRequest>(&req);
    let out = serde_json::to_vec(&perturb(&parse(OUTPUT), &mut u, 0)).expect("json");
    round_trip::<guest_sdk::PlanOutput>(&out);
}

/// The built-in policy sources, every file of `policy::FILES` (taken from the policy crate so
/// the set cannot drift: a missing file would be the only error ever reached).
pub fn policy_sources() -> Vec<(&'static str, String)> {
    policy::Policies::builtin_sources()
        .iter()
        .map(|(name, text)| (*name, (*text).to_owned()))
        .collect()
}

/// Policy parsing: one file replaced by the input, or the input spliced into it at a line
/// boundary. Every result is a policy set or one error naming the file.
pub fn check_policies(data: &[u8]) {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let mut sources = policy_sources();
    let i = usize::from(sel) % sources.len();
    let text = String::from_utf8_lossy(rest).into_owned();
    let file = sources[i].0;
    if sel & 0x80 == 0 {
        sources[i].1 = text;
    } else {
        let lines: Vec<&str> = sources[i].1.lines().collect();
        let at = usize::from(sel >> 2) % (lines.len() + 1);
        let mut out = lines[..at].join("\n");
        out.push('\n');
        out.push_str(&text);
        out.push('\n');
        out.push_str(&lines[at..].join("\n"));
        sources[i].1 = out;
    }
    if let Err(e) = policy::Policies::from_sources("fuzz", &sources) {
        let msg = e.to_string();
        assert!(msg.contains(file), "error names no file (`{file}`): {msg}");
    }
}

pub fn builtin() -> &'static policy::Policies {
    static P: std::sync::OnceLock<policy::Policies> = std::sync::OnceLock::new();
    P.get_or_init(|| policy::Policies::builtin().expect("built-in policies"))
}

/// Static analysis on arbitrary bytes and on wasm-smith modules: always a report, the same
/// report twice, and `not-wasm` exactly when the bytes lack the wasm header.
pub fn check_analysis(data: &[u8]) {
    let policy = &builtin().runner;
    let a = analysis::analyze(data, policy);
    assert_eq!(
        a,
        analysis::analyze(data, policy),
        "analysis is not deterministic"
    );
    if !data.starts_with(b"\0asm") {
        assert!(
            a.findings.iter().any(|f| f.code == analysis::Code::NotWasm),
            "non-wasm bytes without a not-wasm finding"
        );
    }
    let mut u = Unstructured::new(data);
    let Ok(config) = u.arbitrary::<wasm_smith::Config>() else {
        return;
    };
    let Ok(module) = wasm_smith::Module::new(config, &mut u) else {
        return;
    };
    let bytes = module.to_bytes();
    let a = analysis::analyze(&bytes, policy);
    assert!(
        a.findings.iter().all(|f| f.code != analysis::Code::NotWasm),
        "a wasm-smith module called not-wasm"
    );
}

/// The broker on well-typed outputs (perturbed passing fixtures) and on raw bytes: the same
/// report twice; `pass` only with every finding passing; raw bytes that are not a
/// plan-output never pass.
pub fn check_broker(data: &[u8]) {
    let policies = builtin();
    let mut u = Unstructured::new(data);
    let i = u.choose_index(BROKER_PAIRS.len()).unwrap_or(0);
    let (req_text, out_text) = BROKER_PAIRS[i];
    let req: guest_sdk::PlanRequest = guest_sdk::from_json_str(req_text).expect("fixture");
    let out = serde_json::to_vec(&perturb(&parse(out_text), &mut u, 0)).expect("json");
    for bytes in [out.as_slice(), data] {
        let r = broker::check(policies, &req, bytes);
        assert_eq!(
            r,
            broker::check(policies, &req, bytes),
            "broker is not deterministic"
        );
        if r.is_pass() {
            assert!(
                r.findings
                    .iter()
                    .all(|f| f.verdict == broker::Verdict::Pass),
                "pass with a non-pass finding"
            );
            assert!(
                guest_sdk::from_json::<guest_sdk::PlanOutput>(bytes).is_ok(),
                "pass for bytes that are not a plan-output"
            );
        }
    }
    // A perturbed request too (the broker trusts no field of it either).
    let req2 = serde_json::to_vec(&perturb(&parse(req_text), &mut u, 0)).expect("json");
    if let Ok(req2) = guest_sdk::from_json::<guest_sdk::PlanRequest>(&req2) {
        let r = broker::check(policies, &req2, out_text.as_bytes());
        assert_eq!(r, broker::check(policies, &req2, out_text.as_bytes()));
    }
}
