//! The raw pass over plan-output bytes: forged authority first, then the strict parse.

use serde_json::{Map, Value};

use guest_sdk::{DocErrorKind, PlanOutput};

use crate::{Code, Finding};

/// Keys only the registry or the approval service may bind. A planner writing any of them,
/// anywhere in the plan or in a call, is `forged-authority`.
pub const FORGED_KEYS: [&str; 5] = [
    "implementation_digest",
    "approval_id",
    "human_approval_id",
    "authorization",
    "approvals",
];

/// `Ok((forged-authority findings, parsed plan))` or `Err(findings)` when the document is not a
/// valid plan-output (forged-authority findings first, then one schema finding).
pub(crate) fn parse(bytes: &[u8]) -> Result<(Vec<Finding>, PlanOutput), Vec<Finding>> {
    // Fast path: bytes that cannot hold a forged key and parse strictly need neither the
    // `Value` tree nor the scan (which would find nothing); everything else takes the full pass.
    if !may_hold_forged_key(bytes)
        && let Ok(parsed) = serde_json::from_slice::<PlanOutput>(bytes)
    {
        return Ok((Vec::new(), parsed));
    }
    let mut value: Value = match serde_json::from_slice(bytes) {
        Ok(v) => v,
        Err(_) => {
            // Not JSON (or a non-finite number): the strict parser names the kind.
            let f = match guest_sdk::from_json::<PlanOutput>(bytes) {
                Err(e) => schema_finding(None, &e),
                Ok(_) => Finding::new(None, Code::InvalidValue, "the output is not JSON"),
            };
            return Err(vec![f]);
        }
    };
    let mut forged = Vec::new();
    if let Value::Object(root) = &mut value {
        let keys: Vec<String> = root.keys().cloned().collect();
        for k in keys {
            if FORGED_KEYS.contains(&k.as_str()) {
                root.remove(&k);
                forged.push(forged_finding(None, &k));
                continue;
            }
            if k == "calls"
                && let Some(Value::Array(calls)) = root.get_mut(&k)
            {
                for (i, call) in calls.iter_mut().enumerate() {
                    let call_id = call
                        .get("call_id")
                        .and_then(Value::as_str)
                        .map(str::to_owned);
                    scan(
                        call,
                        &format!("calls[{i}]"),
                        call_id.as_deref(),
                        &mut forged,
                    );
                }
                continue;
            }
            if let Some(v) = root.get_mut(&k) {
                scan(v, &k, None, &mut forged);
            }
        }
    }
    let parsed = if forged.is_empty() {
        guest_sdk::from_json::<PlanOutput>(bytes)
    } else {
        match serde_json::to_vec(&value) {
            Ok(clean) => guest_sdk::from_json::<PlanOutput>(&clean),
            Err(_) => guest_sdk::from_json::<PlanOutput>(bytes),
        }
    };
    match parsed {
        Ok(p) => Ok((forged, p)),
        Err(e) => {
            let call_id = call_index(e.path()).and_then(|i| {
                value
                    .get("calls")
                    .and_then(|c| c.get(i))
                    .and_then(|c| c.get("call_id"))
                    .and_then(Value::as_str)
                    .map(str::to_owned)
            });
            forged.push(schema_finding(call_id.as_deref(), &e));
            Err(forged)
        }
    }
}

/// False only when no object key of the JSON text `bytes` can be one of [`FORGED_KEYS`]: no
/// `"<forged key>"` occurs in the raw bytes and no `\u` escape does (a key can only spell a
/// forged name through an escape or verbatim; the names hold no other escapable character).
/// A conservative pre-check: `true` just means the full scan runs.
pub(crate) fn may_hold_forged_key(bytes: &[u8]) -> bool {
    bytes.iter().enumerate().any(|(i, b)| match b {
        b'\\' => bytes.get(i + 1) == Some(&b'u'),
        b'"' => bytes.get(i + 1..).is_some_and(|rest| {
            FORGED_KEYS
                .iter()
                .any(|k| rest.starts_with(k.as_bytes()) && rest.get(k.len()) == Some(&b'"'))
        }),
        _ => false,
    })
}

/// Forged authority inside a parsed call's free-form `arguments` (the typed path's twin of
/// the raw scan, which has already removed such keys from raw input). The walk keeps the path
/// as borrowed segments and writes it out only for a finding: a clean call allocates nothing.
pub(crate) fn forged_in_arguments(i: usize, call: &guest_sdk::SkillCall, out: &mut Vec<Finding>) {
    let mut path: Vec<Seg<'_>> = Vec::new();
    for (k, v) in &call.arguments {
        path.push(Seg::Key(k));
        if FORGED_KEYS.contains(&k.as_str()) {
            out.push(forged_finding(Some(&call.call_id), &render(i, &path)));
        } else {
            scan_ref(v, i, &mut path, &call.call_id, out);
        }
        path.pop();
    }
}

/// One step of a JSON path below `calls[i].arguments`.
enum Seg<'v> {
    Key(&'v str),
    Index(usize),
}

/// `calls[i].arguments` followed by `path`.
fn render(i: usize, path: &[Seg<'_>]) -> String {
    use std::fmt::Write as _;
    let mut s = format!("calls[{i}].arguments");
    for seg in path {
        match seg {
            Seg::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            Seg::Index(j) => {
                let _ = write!(s, "[{j}]");
            }
        }
    }
    s
}

fn scan_ref<'v>(
    v: &'v Value,
    i: usize,
    path: &mut Vec<Seg<'v>>,
    call_id: &str,
    out: &mut Vec<Finding>,
) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                path.push(Seg::Key(k));
                if FORGED_KEYS.contains(&k.as_str()) {
                    out.push(forged_finding(Some(call_id), &render(i, path)));
                } else {
                    scan_ref(x, i, path, call_id, out);
                }
                path.pop();
            }
        }
        Value::Array(a) => {
            for (j, x) in a.iter().enumerate() {
                path.push(Seg::Index(j));
                scan_ref(x, i, path, call_id, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn scan(v: &mut Value, path: &str, call_id: Option<&str>, out: &mut Vec<Finding>) {
    match v {
        Value::Object(m) => scan_map(m, path, call_id, out),
        Value::Array(a) => {
            for (i, x) in a.iter_mut().enumerate() {
                scan(x, &format!("{path}[{i}]"), call_id, out);
            }
        }
        _ => {}
    }
}

fn scan_map(m: &mut Map<String, Value>, path: &str, call_id: Option<&str>, out: &mut Vec<Finding>) {
    let keys: Vec<String> = m.keys().cloned().collect();
    for k in keys {
        let p = format!("{path}.{k}");
        if FORGED_KEYS.contains(&k.as_str()) {
            m.remove(&k);
            out.push(forged_finding(call_id, &p));
        } else if let Some(v) = m.get_mut(&k) {
            scan(v, &p, call_id, out);
        }
    }
}

fn forged_finding(call_id: Option<&str>, path: &str) -> Finding {
    let key = path.rsplit('.').next().unwrap_or(path);
    let who = if key.contains("digest") {
        "the registry binds implementation digests"
    } else {
        "the approval service binds approvals"
    };
    let mut f = Finding::new(
        call_id,
        Code::ForgedAuthority,
        format!("the planner wrote `{key}`: {who}, never the planner"),
    );
    f.path = Some(path.to_owned());
    f
}

fn schema_finding(call_id: Option<&str>, e: &guest_sdk::DocError) -> Finding {
    let code = match e.kind() {
        DocErrorKind::NotJson | DocErrorKind::InvalidValue => Code::InvalidValue,
        DocErrorKind::UnknownField => Code::UnknownField,
        DocErrorKind::MissingField => Code::MissingField,
        DocErrorKind::WrongSchema => Code::WrongSchemaVersion,
        DocErrorKind::NonFinite => Code::NonFiniteNumber,
    };
    let mut f = Finding::new(call_id, code, format!("plan-output {e}"));
    f.path = Some(e.path().to_owned());
    f
}

/// `calls[3].skill` → 3.
fn call_index(path: &str) -> Option<usize> {
    let rest = path.strip_prefix("calls[")?;
    let end = rest.find(']')?;
    rest.get(..end)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::may_hold_forged_key;

    #[test]
    fn the_pre_check_sees_every_way_a_key_can_spell_a_forged_name() {
        for (text, expected) in [
            (r#"{"plan_id":"p","calls":[]}"#, false),
            (r#"{"approval_id":"a"}"#, true),
            (r#"{"calls":[{"arguments":{"human_approval_id":1}}]}"#, true),
            (r#"{"implementation_digest":"sha256:00"}"#, true),
            (r#"{"x":{"authorization":null}}"#, true),
            (r#"{"approvals":[]}"#, true),
            // An escape can spell any name: always the full scan.
            (r#"{"approval\u005fid":"a"}"#, true),
            (r#"{"rationale":"\u00e9"}"#, true),
            // The names inside a string value, or as a prefix of another key: not a key.
            (
                r#"{"rationale":"the \"approval_id\" is the service's"}"#,
                false,
            ),
            (r#"{"approvals_seen":1,"approval":2}"#, false),
        ] {
            assert_eq!(may_hold_forged_key(text.as_bytes()), expected, "{text}");
        }
    }
}
