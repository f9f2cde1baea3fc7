//! The WASI preview 1 context of one invocation: request on stdin, capped stdout/stderr,
//! frozen clocks, seeded random, no environment, no preopens (unless a snapshot is granted).

use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::Duration;

use bytes::Bytes;
use chacha20::ChaCha12Rng;
use chacha20::rand_core::SeedableRng;
use wasmtime_wasi::cli::{IsTerminal, StdoutStream};
use wasmtime_wasi::p2::pipe::MemoryInputPipe;
use wasmtime_wasi::p2::{OutputStream, Pollable, StreamError, StreamResult};
use wasmtime_wasi::{HostMonotonicClock, HostWallClock, WasiCtxBuilder};

/// The guest's argv.
pub(crate) const ARGS: [&str; 1] = ["planner"];

/// Where a granted snapshot directory appears to the guest.
pub(crate) const SNAPSHOT_GUEST_PATH: &str = "/snapshot";

/// Raised (inside the WASI error) when the guest writes past the stdout limit.
#[derive(Debug, thiserror::Error)]
#[error("stdout exceeded {0} bytes")]
pub(crate) struct StdoutOverflow(pub u64);

/// What happens to bytes past the cap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Overflow {
    /// Stop the guest (stdout: `output-too-large`).
    Trap,
    /// Keep the first `cap` bytes, drop the rest, let the guest go on (stderr).
    Truncate,
}

#[derive(Debug, Default)]
struct PipeState {
    data: Vec<u8>,
    overflowed: bool,
}

/// An in-memory output pipe that holds at most `cap` bytes.
#[derive(Clone, Debug)]
pub(crate) struct CappedPipe {
    cap: usize,
    mode: Overflow,
    state: Arc<Mutex<PipeState>>,
}

impl CappedPipe {
    pub(crate) fn new(cap: u64, mode: Overflow) -> Self {
        Self {
            cap: usize::try_from(cap).unwrap_or(usize::MAX),
            mode,
            state: Arc::new(Mutex::new(PipeState::default())),
        }
    }

    fn lock(&self) -> MutexGuard<'_, PipeState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Appends; returns false when bytes were refused or dropped because of the cap.
    fn push(&self, bytes: &[u8]) -> bool {
        let mut s = self.lock();
        let room = self.cap.saturating_sub(s.data.len());
        if bytes.len() <= room {
            s.data.extend_from_slice(bytes);
            return true;
        }
        if let Some(head) = bytes.get(..room) {
            s.data.extend_from_slice(head);
        }
        s.overflowed = true;
        false
    }

    /// The captured bytes and whether anything went past the cap.
    pub(crate) fn take(&self) -> (Vec<u8>, bool) {
        let mut s = self.lock();
        (std::mem::take(&mut s.data), s.overflowed)
    }

    fn write_bytes(&self, bytes: &[u8]) -> StreamResult<()> {
        if self.push(bytes) || self.mode == Overflow::Truncate {
            Ok(())
        } else {
            Err(StreamError::Trap(wasmtime::Error::new(StdoutOverflow(
                u64::try_from(self.cap).unwrap_or(u64::MAX),
            ))))
        }
    }
}

impl IsTerminal for CappedPipe {
    fn is_terminal(&self) -> bool {
        false
    }
}

impl StdoutStream for CappedPipe {
    fn p2_stream(&self) -> Box<dyn OutputStream> {
        Box::new(self.clone())
    }

    fn async_stream(&self) -> Box<dyn tokio::io::AsyncWrite + Send + Sync> {
        Box::new(self.clone())
    }
}

#[wasmtime_wasi::async_trait]
impl Pollable for CappedPipe {
    async fn ready(&mut self) {}
}

impl OutputStream for CappedPipe {
    fn write(&mut self, bytes: Bytes) -> StreamResult<()> {
        self.write_bytes(&bytes)
    }

    fn flush(&mut self) -> StreamResult<()> {
        Ok(())
    }

    fn check_write(&mut self) -> StreamResult<usize> {
        // Always accept a chunk: going past the cap is detected in `write`, so a flood is
        // stopped (stdout) or dropped (stderr) instead of blocking.
        Ok(4096)
    }
}

impl tokio::io::AsyncWrite for CappedPipe {
    fn poll_write(
        self: Pin<&mut Self>,
        _cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        match self.write_bytes(buf) {
            Ok(()) => Poll::Ready(Ok(buf.len())),
            Err(_) => Poll::Ready(Err(std::io::Error::other("stdout limit exceeded"))),
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}

/// A wall clock stopped at one instant.
struct FrozenWall(Duration);

impl HostWallClock for FrozenWall {
    fn resolution(&self) -> Duration {
        Duration::from_nanos(1)
    }
    fn now(&self) -> Duration {
        self.0
    }
}

/// A monotonic clock stopped at one value (the request's `now` in nanoseconds).
struct FrozenMonotonic(u64);

impl HostMonotonicClock for FrozenMonotonic {
    fn resolution(&self) -> u64 {
        1
    }
    fn now(&self) -> u64 {
        self.0
    }
}

/// Everything the context needs for one invocation.
pub(crate) struct Setup<'a> {
    pub request: &'a [u8],
    pub now_unix_nanos: u64,
    pub seed: [u8; 32],
    pub stdout: CappedPipe,
    pub stderr: CappedPipe,
    pub snapshot: Option<&'a std::path::Path>,
}

/// Builds the preview 1 context.
pub(crate) fn context(s: Setup<'_>) -> wasmtime::Result<wasmtime_wasi::p1::WasiP1Ctx> {
    let mut b = WasiCtxBuilder::new();
    b.stdin(MemoryInputPipe::new(s.request.to_vec()))
        .stdout(s.stdout)
        .stderr(s.stderr)
        .args(&ARGS)
        .wall_clock(FrozenWall(Duration::from_nanos(s.now_unix_nanos)))
        .monotonic_clock(FrozenMonotonic(s.now_unix_nanos))
        // The guest's random stream, pinned by name (guest_sdk/ABI.md §5 states it byte for
        // byte; `runner/tests/it/random.rs` checks it against an independent ChaCha12): a
        // generator named after its algorithm, never `rand::rngs::StdRng`, whose algorithm
        // any rand release may change. `random_get` draws from `secure_random`.
        .secure_random(ChaCha12Rng::from_seed(s.seed))
        .insecure_random(ChaCha12Rng::from_seed(derive(&s.seed, 1)))
        .insecure_random_seed(u128::from_le_bytes(first16(&derive(&s.seed, 2))))
        .max_random_size(1024 * 1024)
        .allow_tcp(false)
        .allow_udp(false)
        .allow_ip_name_lookup(false);
    if let Some(dir) = s.snapshot {
        b.preopened_dir(dir, SNAPSHOT_GUEST_PATH, wasmtime_wasi::FsPerms::ReadOnly)?;
    }
    Ok(b.build_p1())
}

fn derive(seed: &[u8; 32], n: u8) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update(seed);
    h.update([n]);
    h.finalize().into()
}

fn first16(b: &[u8; 32]) -> [u8; 16] {
    let mut out = [0u8; 16];
    for (o, i) in out.iter_mut().zip(b.iter()) {
        *o = *i;
    }
    out
}
