//! The echo guest as an Extism plugin: the same work as `guests/echo` (`echo::respond`: read
//! the request's `schema`, `request_id` and `now`, write the request text back inside a
//! plan-output), with Extism's ABI (input and output through the Extism kernel) instead of
//! stdin/stdout.
//!
//! Built for `wasm32-wasip1` (the Extism PDK supports it; `wasm32-unknown-unknown` is not
//! installed on this toolchain) by `cargo xtask bench`, into `bench/wasm/extism_echo.wasm`.

use extism_pdk::{FnResult, plugin_fn};

/// plan-request JSON in, plan-output JSON out.
#[plugin_fn]
pub fn plan(input: Vec<u8>) -> FnResult<Vec<u8>> {
    let mut bytes = echo::respond(&input).map_err(|e| extism_pdk::Error::msg(e.to_string()))?;
    bytes.push(b'\n');
    Ok(bytes)
}
