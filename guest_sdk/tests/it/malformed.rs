//! Bytes that are not exactly one JSON document are refused as `not-json`: no panic, no stack
//! overflow, no partial parse.

use guest_sdk::DocErrorKind::{self, *};
use guest_sdk::{PlanOutput, PlanRequest, from_json};

use crate::common::{example_text, parse};

fn refused(doc: &str, bytes: &[u8]) -> guest_sdk::DocError {
    match parse(doc, bytes) {
        Ok(()) => panic!("{doc}: accepted {:?}", String::from_utf8_lossy(bytes)),
        Err(e) => e,
    }
}

fn assert_kind(doc: &str, bytes: &[u8], kind: DocErrorKind) -> guest_sdk::DocError {
    let e = refused(doc, bytes);
    assert_eq!(e.kind(), kind, "{doc}: {e}");
    assert!(!e.message().is_empty());
    e
}

#[test]
fn invalid_utf8_inside_a_string() {
    let text = example_text("plan-request");
    let mut bytes = text
        .replacen("ep-001/step-0", "ep-001/\u{1}", 1)
        .into_bytes();
    let at = bytes.iter().position(|b| *b == 1).expect("marker");
    bytes.splice(at..=at, [0xff, 0xfe]);
    let e = assert_kind("plan-request", &bytes, NotJson);
    assert_eq!(e.path(), "request_id", "{e}");
}

#[test]
fn invalid_utf8_between_tokens() {
    let mut bytes = example_text("plan-output").into_bytes();
    bytes.insert(1, 0xc3); // a lone UTF-8 lead byte where a key should start
    assert_kind("plan-output", &bytes, NotJson);
}

#[test]
fn overlong_utf8_encoding() {
    // `/` encoded in two bytes (0xc0 0xaf) is not UTF-8.
    let text = example_text("plan-output");
    let bytes = text
        .replacen("plan-0042", "plan\u{1}", 1)
        .into_bytes()
        .into_iter()
        .flat_map(|b| if b == 1 { vec![0xc0, 0xaf] } else { vec![b] })
        .collect::<Vec<_>>();
    assert_kind("plan-output", &bytes, NotJson);
}

#[test]
fn byte_order_mark_is_refused() {
    let mut bytes = vec![0xef, 0xbb, 0xbf];
    bytes.extend_from_slice(example_text("plan-output").as_bytes());
    assert_kind("plan-output", &bytes, NotJson);
}

#[test]
fn trailing_garbage_is_refused() {
    let text = example_text("plan-output");
    for tail in [
        "x",
        "}",
        " {}",
        "\n{\"schema\": \"airlock.plan-output/v1\"}",
        ",",
        "\0",
    ] {
        let e = assert_kind("plan-output", format!("{text}{tail}").as_bytes(), NotJson);
        assert_eq!(e.path(), ".", "tail {tail:?}: {e}");
    }
}

#[test]
fn trailing_whitespace_is_fine() {
    let text = example_text("plan-output");
    parse("plan-output", format!("{text}\n\t \r\n").as_bytes()).expect("whitespace is JSON");
}

#[test]
fn empty_and_truncated_input() {
    assert_kind("plan-request", b"", NotJson);
    assert_kind("plan-request", b"   ", NotJson);
    let text = example_text("plan-request");
    for cut in [1, text.len() / 3, text.len() / 2, text.len() - 2] {
        assert_kind("plan-request", &text.as_bytes()[..cut], NotJson);
    }
}

#[test]
fn duplicate_keys_are_refused() {
    // Two readers could disagree on which `decision` counts: refuse the document.
    let text = example_text("plan-output").replacen(
        "\"decision\": \"continue\"",
        "\"decision\": \"continue\", \"decision\": \"stop\"",
        1,
    );
    let e = assert_kind("plan-output", text.as_bytes(), InvalidValue);
    assert!(e.message().contains("duplicate field `decision`"), "{e}");
}

#[test]
fn not_an_object() {
    for doc in ["[]", "null", "\"airlock.plan-request/v1\"", "42"] {
        assert_kind("plan-request", doc.as_bytes(), InvalidValue);
    }
}

/// 200 000 levels of nesting where any JSON value is allowed (a call's arguments), and where
/// none is (a top-level array, an unknown field): each is refused, never by overflowing the
/// stack. The parse runs on a 1 MiB stack, a wasm32-wasip1 guest's default.
#[test]
fn deeply_nested_input_does_not_overflow_the_stack() {
    const DEPTH: usize = 200_000;
    let handle = std::thread::Builder::new()
        .stack_size(1 << 20)
        .spawn(|| {
            let arrays = format!("{}{}", "[".repeat(DEPTH), "]".repeat(DEPTH));
            let objects = format!("{}1{}", "{\"a\":".repeat(DEPTH), "}".repeat(DEPTH));
            let call = example_text("skill-call");
            let output = example_text("plan-output");
            let mut kinds = Vec::new();
            for deep in [&arrays, &objects] {
                // Inside a free-form argument value.
                let text = call.replacen(
                    "\"part_id\": \"bracket-red\"",
                    &format!("\"part_id\": {deep}"),
                    1,
                );
                kinds.push(parse("skill-call", text.as_bytes()).map_err(|e| e.kind()));
                // As a whole call list.
                let text = output.replacen("\"calls\": []", &format!("\"calls\": [{deep}]"), 1);
                kinds.push(
                    from_json::<PlanOutput>(text.as_bytes())
                        .map(drop)
                        .map_err(|e| e.kind()),
                );
                // As an unknown field, and as the whole document.
                let text = output.replacen("{", &format!("{{\"deep\": {deep},"), 1);
                kinds.push(
                    from_json::<PlanOutput>(text.as_bytes())
                        .map(drop)
                        .map_err(|e| e.kind()),
                );
                kinds.push(
                    from_json::<PlanRequest>(deep.as_bytes())
                        .map(drop)
                        .map_err(|e| e.kind()),
                );
                // Unclosed.
                let open = &deep[..DEPTH];
                kinds.push(
                    from_json::<PlanRequest>(open.as_bytes())
                        .map(drop)
                        .map_err(|e| e.kind()),
                );
            }
            kinds
        })
        .expect("spawn");
    let kinds = handle
        .join()
        .expect("deep nesting must not crash the parser");
    assert_eq!(kinds.len(), 10);
    assert!(kinds.iter().all(Result::is_err), "{kinds:?}");
    // Where a value may be anything, the depth limit is what refuses it.
    assert_eq!(kinds[0], Err(NotJson));
    assert_eq!(kinds[5], Err(NotJson));
}
