//! The echo guest as an Extism plugin: the same work as `guests/echo` (strict parse of the
//! plan-request, `echo::plan`, compact serialisation of the plan-output), with Extism's ABI
//! (input and output through the Extism kernel) instead of stdin/stdout.
//!
//! Built for `wasm32-wasip1` (the Extism PDK supports it; `wasm32-unknown-unknown` is not
//! installed on this toolchain) by `cargo xtask bench`, into `bench/wasm/extism_echo.wasm`.

use extism_pdk::{FnResult, plugin_fn};

/// plan-request JSON in, plan-output JSON out.
#[plugin_fn]
pub fn plan(input: Vec<u8>) -> FnResult<Vec<u8>> {
    let request: guest_sdk::PlanRequest = guest_sdk::from_json(&input)
        .map_err(|e| extism_pdk::Error::msg(format!("invalid request: {e}")))?;
    let output = echo::plan(&request).map_err(|e| extism_pdk::Error::msg(e.to_string()))?;
    let mut bytes = serde_json::to_vec(&output)?;
    bytes.push(b'\n');
    Ok(bytes)
}
