//! The sandbox itself: the [`Runner`] (engine, linker, ticker, caches), the [`Prepared`]
//! module, and one run from instantiation to its [`RunReport`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use policy::Digest;
use sha2::{Digest as _, Sha256};
use wasmtime::{Engine, InstancePre, Linker, Module, ResourceLimiter, Store, Trap};

use crate::error::{Refusal, RunnerError};
use crate::outcome::{Outcome, RunReport};
use crate::snapshot::Snapshot;
use crate::{cache, check, engine, wasi};

/// How many prepared modules a runner keeps in memory (by digest).
const MEMORY_CACHE_ENTRIES: usize = 64;

/// How many validated requests a runner remembers (by sha256 of the bytes).
const REQUEST_CACHE_ENTRIES: usize = 1024;

/// The sandbox: one wasmtime engine, one epoch ticker thread, the WASI linker, and an
/// optional compiled-module cache directory. `Send + Sync`; share it across threads.
#[derive(Clone)]
pub struct Runner {
    inner: Arc<Inner>,
    cache_dir: Option<PathBuf>,
    envelope: Option<Arc<policy::Envelope>>,
}

/// A request that passed the strict parse: its `now` in Unix nanoseconds and its sizes.
type ParsedRequest = (u64, Arc<policy::RequestShape>);

struct Inner {
    engine: Engine,
    linker: Linker<State>,
    policy: policy::RunnerPolicy,
    settings: String,
    prepared: Mutex<HashMap<Digest, Prepared>>,
    /// Requests that passed the strict parse: sha256 of the bytes → the request's `now` in
    /// Unix nanoseconds and its sizes. Only valid requests are remembered; the same bytes
    /// always give the same document, so a hit skips the parse and nothing else (the envelope
    /// is checked on every run: clones of a runner share this map, not their envelope).
    requests: Mutex<HashMap<[u8; 32], ParsedRequest>>,
    // Declared last: dropped after the engine handles above.
    _ticker: engine::Ticker,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("limits", &self.inner.policy.limits)
            .field("settings", &self.inner.settings)
            .field("cache_dir", &self.cache_dir)
            .finish()
    }
}

/// Where a prepared module's machine code came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CodeSource {
    /// Compiled by this call.
    Compiled,
    /// Loaded from the compiled-module cache directory (no compilation).
    DiskCache,
    /// Reused from this runner's memory (no compilation, no checks repeated).
    MemoryCache,
}

/// A module that passed the static checks, compiled, with its imports resolved once
/// (`InstancePre`). `Clone + Send + Sync`; every run gets a fresh instance.
#[derive(Clone)]
pub struct Prepared {
    inner: Arc<PreparedInner>,
    source: CodeSource,
}

struct PreparedInner {
    digest: Digest,
    pre: InstancePre<State>,
    facts: check::ModuleFacts,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("digest", &self.inner.digest)
            .field("source", &self.source)
            .finish()
    }
}

impl Prepared {
    /// `sha256:<hex>` of the module bytes.
    pub fn digest(&self) -> Digest {
        self.inner.digest
    }

    /// Where the machine code came from (compiled now, disk cache, memory).
    pub fn source(&self) -> CodeSource {
        self.source
    }

    /// The module's imports as `module::name`.
    pub fn imports(&self) -> &[String] {
        &self.inner.facts.imports
    }
}

/// Host-side options of a [`Runner`]: how much of the host it uses, never what a guest sees or
/// may do. Limits, the WASI context, compiled code and the compiled-module cache key are the
/// same whatever these say, so reports (outcome, fuel, stdout) are too.
///
/// `pool_slots` is the number of instance slots in the pooling allocator, i.e. the most
/// invocations that can run at once (a run past it is the host error
/// [`RunnerError::Busy`]). Each slot reserves `limits.memory_bytes` of address space (64 MiB
/// by default) plus its table and instance state, so the default of 64 slots reserves about
/// 4 GiB: only a reservation. Profiling and benchmark binaries may take another pool size from
/// the environment with [`HostOptions::from_env`] (`AIRLOCK_POOL_SLOTS=2`); [`Runner::new`]
/// never reads the environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HostOptions {
    /// Instance slots in the pooling allocator (`1..=`[`HostOptions::MAX_POOL_SLOTS`]).
    pub pool_slots: u32,
}

impl Default for HostOptions {
    fn default() -> Self {
        HostOptions {
            pool_slots: engine::POOL_SLOTS,
        }
    }
}

impl HostOptions {
    /// The environment variable [`HostOptions::from_env`] reads the pool size from.
    pub const POOL_SLOTS_ENV: &'static str = "AIRLOCK_POOL_SLOTS";

    /// The largest pool accepted.
    pub const MAX_POOL_SLOTS: u32 = 1024;

    /// The defaults, with `pool_slots` from `AIRLOCK_POOL_SLOTS` when it is set. For profiling
    /// and benchmark binaries only; `Err` names the bad value.
    pub fn from_env() -> Result<HostOptions, String> {
        match std::env::var(Self::POOL_SLOTS_ENV) {
            Err(std::env::VarError::NotPresent) => Ok(HostOptions::default()),
            Err(e) => Err(format!("{}: {e}", Self::POOL_SLOTS_ENV)),
            Ok(v) => Self::parse_pool_slots(&v).map(|pool_slots| HostOptions { pool_slots }),
        }
    }

    /// Parses a pool size (`1..=`[`HostOptions::MAX_POOL_SLOTS`]).
    pub fn parse_pool_slots(text: &str) -> Result<u32, String> {
        text.trim()
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=Self::MAX_POOL_SLOTS).contains(n))
            .ok_or_else(|| {
                format!(
                    "{}=`{text}` is not a whole number in 1..={}",
                    Self::POOL_SLOTS_ENV,
                    Self::MAX_POOL_SLOTS
                )
            })
    }
}

/// Per-invocation options.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunOptions<'a> {
    /// Grant this directory read-only at `/snapshot`; its digest goes into the report.
    pub snapshot: Option<&'a Snapshot>,
}

/// Store state of one invocation.
struct State {
    wasi: wasmtime_wasi::p1::WasiP1Ctx,
    limiter: Limiter,
}

/// Marker error raised by the limiter when a growth goes past the policy.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct LimitHit(String);

struct Limiter {
    memory_bytes: usize,
    table_elements: usize,
    peak_memory: usize,
    hit: Option<String>,
}

impl ResourceLimiter for Limiter {
    fn memory_growing(
        &mut self,
        current: usize,
        desired: usize,
        maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired > self.memory_bytes {
            let why = format!(
                "memory growth from {current} to {desired} bytes refused (limit {} bytes)",
                self.memory_bytes
            );
            self.hit = Some(why.clone());
            return Err(wasmtime::Error::new(LimitHit(why)));
        }
        if maximum.is_none_or(|m| desired <= m) {
            self.peak_memory = self.peak_memory.max(desired);
        }
        Ok(true)
    }

    fn table_growing(
        &mut self,
        current: usize,
        desired: usize,
        _maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired > self.table_elements {
            let why = format!(
                "table growth from {current} to {desired} elements refused (limit {})",
                self.table_elements
            );
            self.hit = Some(why.clone());
            return Err(wasmtime::Error::new(LimitHit(why)));
        }
        Ok(true)
    }

    fn instances(&self) -> usize {
        1
    }

    fn tables(&self) -> usize {
        1
    }

    fn memories(&self) -> usize {
        1
    }
}

/// The sizes of a parsed request that the cell's envelope limits.
pub fn request_shape(r: &guest_sdk::PlanRequest, bytes: usize) -> policy::RequestShape {
    policy::RequestShape {
        bytes: u64::try_from(bytes).unwrap_or(u64::MAX),
        objects: r.scene.objects.len(),
        frames: r.scene.frames.len(),
        history: r.history.len(),
        notes: r.notes.len(),
        longest_note_bytes: r.notes.iter().map(|n| n.text.len()).max().unwrap_or(0),
        approvals: r.approvals.len(),
        prohibitions: r.task.prohibitions.len(),
        widest_prohibition: r
            .task
            .prohibitions
            .iter()
            .map(|p| p.args.len())
            .max()
            .unwrap_or(0),
        skills: r.skills.iter().map(|s| s.id()).collect(),
    }
}

impl Runner {
    /// A runner for `policy`: builds the engine (fuel, epoch, pooling allocator sized to the
    /// memory limit, NaN canonicalization, refused features off), the WASI linker and starts
    /// the epoch ticker thread.
    pub fn new(policy: &policy::RunnerPolicy) -> Result<Runner, RunnerError> {
        Runner::with_host_options(policy, HostOptions::default())
    }

    /// [`Runner::new`] with host-side options (see [`HostOptions`]): the same sandbox, limits
    /// and compiled code, only the host's resources differ.
    pub fn with_host_options(
        policy: &policy::RunnerPolicy,
        host: HostOptions,
    ) -> Result<Runner, RunnerError> {
        if host.pool_slots == 0 || host.pool_slots > HostOptions::MAX_POOL_SLOTS {
            return Err(RunnerError::Engine(format!(
                "pool_slots {} is outside 1..={}",
                host.pool_slots,
                HostOptions::MAX_POOL_SLOTS
            )));
        }
        let (engine, settings) = engine::engine(policy, host.pool_slots)?;
        let mut linker: Linker<State> = Linker::new(&engine);
        wasmtime_wasi::p1::add_to_linker_sync(&mut linker, |s: &mut State| &mut s.wasi)
            .map_err(|e| RunnerError::Engine(format!("{e:#}")))?;
        let ticker = engine::Ticker::start(&engine)?;
        Ok(Runner {
            inner: Arc::new(Inner {
                engine,
                linker,
                policy: policy.clone(),
                settings,
                prepared: Mutex::new(HashMap::new()),
                requests: Mutex::new(HashMap::new()),
                _ticker: ticker,
            }),
            cache_dir: None,
            envelope: None,
        })
    }

    /// Keep compiled modules in `dir` (in the store) and load them from there instead of
    /// compiling. See the module `cache` docs for why loading them is safe.
    pub fn with_cache_dir(mut self, dir: PathBuf) -> Self {
        self.cache_dir = Some(dir);
        self
    }

    /// Refuse requests beyond `envelope` (the cell's `envelope.toml`) before they run: a run
    /// on such a request is the host error [`RunnerError::OutsideEnvelope`].
    pub fn with_envelope(mut self, envelope: &policy::Envelope) -> Self {
        self.envelope = Some(Arc::new(envelope.clone()));
        self
    }

    /// The envelope this runner enforces, if any.
    pub fn envelope(&self) -> Option<&policy::Envelope> {
        self.envelope.as_deref()
    }

    /// The limits every run of this runner uses.
    pub fn limits(&self) -> &policy::RunLimits {
        &self.inner.policy.limits
    }

    /// The engine settings that matter for compiled code (part of the cache key).
    pub fn settings(&self) -> &str {
        &self.inner.settings
    }

    /// Static checks (size, validity, refused features, one memory and table, imports on the
    /// allowlist, `_start` and `memory` exported), then compile (or load from the cache) and
    /// resolve imports once.
    pub fn prepare(&self, wasm: &[u8]) -> Result<Prepared, Refusal> {
        let digest = Digest::of(wasm);
        if let Some(p) = self.memory_cached(&digest) {
            return Ok(p);
        }
        let facts = check::inspect(wasm, &self.inner.policy)?;
        let engine = &self.inner.engine;
        let key = cache::key(engine, &self.inner.settings, &digest);
        let cached = self
            .cache_dir
            .as_deref()
            .and_then(|dir| cache::load(engine, dir, &key));
        let (module, source) = match cached {
            Some(m) => (m, CodeSource::DiskCache),
            None => {
                let m = Module::new(engine, wasm).map_err(|e| {
                    Refusal::new(
                        Outcome::InvalidModule,
                        format!("cannot compile: {}", one_line(&e)),
                    )
                })?;
                if let Some(dir) = &self.cache_dir {
                    // A cache that cannot be written only costs a later compilation.
                    let _ = cache::store(dir, &key, &m);
                }
                (m, CodeSource::Compiled)
            }
        };
        // Second net: wasmtime's own view of the imports must match the allowlist too.
        for import in module.imports() {
            if !(matches!(import.ty(), wasmtime::ExternType::Func(_))
                && self
                    .inner
                    .policy
                    .imports
                    .allows_import(import.module(), import.name()))
            {
                return Err(Refusal::new(
                    Outcome::ForbiddenImport,
                    format!(
                        "import `{}::{}` is not on the allowlist",
                        import.module(),
                        import.name()
                    ),
                ));
            }
        }
        let pre = self.inner.linker.instantiate_pre(&module).map_err(|e| {
            Refusal::new(
                Outcome::InvalidModule,
                format!("imports do not match WASI preview 1: {}", one_line(&e)),
            )
        })?;
        let prepared = Prepared {
            inner: Arc::new(PreparedInner { digest, pre, facts }),
            source,
        };
        self.remember(digest, &prepared);
        Ok(prepared)
    }

    fn memory_cached(&self, digest: &Digest) -> Option<Prepared> {
        let map = self
            .inner
            .prepared
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        map.get(digest).map(|p| Prepared {
            inner: Arc::clone(&p.inner),
            source: CodeSource::MemoryCache,
        })
    }

    fn remember(&self, digest: Digest, prepared: &Prepared) {
        let mut map = self
            .inner
            .prepared
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        if map.len() >= MEMORY_CACHE_ENTRIES {
            map.clear();
        }
        map.insert(digest, prepared.clone());
    }

    /// The `now` of `request` (sha256 `sha`) in Unix nanoseconds, after the strict parse into
    /// a plan-request (once per distinct request: see `Inner::requests`).
    fn request_now(&self, request: &[u8], sha: &[u8; 32]) -> Result<u64, RunnerError> {
        let lock = || {
            self.inner
                .requests
                .lock()
                .unwrap_or_else(|p| p.into_inner())
        };
        let hit = lock().get(sha).cloned();
        let (now, shape) = match hit {
            Some(hit) => hit,
            None => {
                let parsed: guest_sdk::PlanRequest =
                    guest_sdk::from_json(request).map_err(RunnerError::InvalidRequest)?;
                let now = u64::try_from(parsed.now.unix_nanos())
                    .map_err(|_| RunnerError::TimeBeforeEpoch(parsed.now.as_str().to_owned()))?;
                let shape = Arc::new(request_shape(&parsed, request.len()));
                let mut map = lock();
                if map.len() >= REQUEST_CACHE_ENTRIES {
                    map.clear();
                }
                map.insert(*sha, (now, Arc::clone(&shape)));
                (now, shape)
            }
        };
        if let Some(envelope) = &self.envelope {
            envelope
                .admit(&shape)
                .map_err(RunnerError::OutsideEnvelope)?;
        }
        Ok(now)
    }

    /// Runs `module` once on `request` in a fresh instance. A guest outcome is always `Ok`;
    /// `Err` is a host error (request not a valid plan-request, too large, no instance slot).
    pub fn run(&self, module: &Prepared, request: &[u8]) -> Result<RunReport, RunnerError> {
        self.run_with(module, request, RunOptions::default())
    }

    /// [`Runner::prepare`] then [`Runner::run`]; a refusal becomes a report with that outcome.
    pub fn run_wasm(&self, wasm: &[u8], request: &[u8]) -> Result<RunReport, RunnerError> {
        match self.prepare(wasm) {
            Ok(p) => self.run(&p, request),
            Err(r) => Ok(self.refused(wasm, request, &r)),
        }
    }

    /// The report for a module refused before it ran.
    pub fn refused(&self, wasm: &[u8], request: &[u8], refusal: &Refusal) -> RunReport {
        RunReport {
            outcome: refusal.outcome(),
            fuel_used: 0,
            peak_memory_bytes: 0,
            wall_us: 0,
            output: None,
            stdout: Vec::new(),
            stderr: String::new(),
            detail: refusal.detail().to_owned(),
            module_digest: Digest::of(wasm),
            request_digest: Digest::of(request),
            limits: self.inner.policy.limits,
            exit_code: None,
            snapshot_digest: None,
        }
    }

    /// The report for a module the runner never held in memory: a file over the module-size
    /// limit, read with [`analysis::read_module`] (its analysis carries the real digest and
    /// length). `None` when the analysis implies no refusal.
    pub fn refused_file(&self, analysis: &analysis::Analysis, request: &[u8]) -> Option<RunReport> {
        let r = check::refusal_of(analysis)?;
        let mut report = self.refused(&[], request, &r);
        report.module_digest = analysis.facts.module_digest;
        Some(report)
    }

    /// [`Runner::run`] with options (a read-only snapshot directory).
    pub fn run_with(
        &self,
        module: &Prepared,
        request: &[u8],
        options: RunOptions<'_>,
    ) -> Result<RunReport, RunnerError> {
        let started = Instant::now();
        let limits = self.inner.policy.limits;
        if !Engine::same(module.inner.pre.module().engine(), &self.inner.engine) {
            return Err(RunnerError::ForeignModule(module.digest().to_string()));
        }
        let size = u64::try_from(request.len()).unwrap_or(u64::MAX);
        if size > limits.request_bytes {
            return Err(RunnerError::RequestTooLarge {
                size,
                limit: limits.request_bytes,
            });
        }
        let request_sha: [u8; 32] = Sha256::digest(request).into();
        let now = self.request_now(request, &request_sha)?;
        let request_digest = Digest::from(request_sha);
        let seed = {
            // The documented seed: over the digests as text (`sha256:<hex>`).
            let mut h = Sha256::new();
            h.update(b"airlock-random/v1\n");
            h.update(module.digest().to_string().as_bytes());
            h.update(b"\n");
            h.update(request_digest.to_string().as_bytes());
            let out: [u8; 32] = h.finalize().into();
            out
        };
        let stdout = wasi::CappedPipe::new(limits.stdout_bytes, wasi::Overflow::Trap);
        let stderr = wasi::CappedPipe::new(limits.stderr_bytes, wasi::Overflow::Truncate);
        let ctx = wasi::context(wasi::Setup {
            request,
            now_unix_nanos: now,
            seed,
            stdout: stdout.clone(),
            stderr: stderr.clone(),
            snapshot: options.snapshot.map(|s| s.path()),
        })
        .map_err(|e| RunnerError::Snapshot {
            path: options
                .snapshot
                .map(|s| s.path().display().to_string())
                .unwrap_or_default(),
            message: one_line(&e),
        })?;
        let mut store = Store::new(
            &self.inner.engine,
            State {
                wasi: ctx,
                limiter: Limiter {
                    memory_bytes: usize::try_from(limits.memory_bytes).unwrap_or(usize::MAX),
                    table_elements: usize::try_from(limits.table_elements).unwrap_or(usize::MAX),
                    peak_memory: 0,
                    hit: None,
                },
            },
        );
        store.limiter(|s| &mut s.limiter);
        store
            .set_fuel(limits.fuel)
            .map_err(|e| RunnerError::Host(one_line(&e)))?;
        store.set_epoch_deadline(engine::deadline_ticks(limits.deadline_ms));
        store.epoch_deadline_trap();

        let result = match module.inner.pre.instantiate(&mut store) {
            Ok(instance) => match instance.get_typed_func::<(), ()>(&mut store, "_start") {
                Ok(start) => Ended::Ran(start.call(&mut store, ())),
                Err(_) => Ended::BadStart,
            },
            Err(e) => {
                if e.downcast_ref::<wasmtime::PoolConcurrencyLimitError>()
                    .is_some()
                {
                    return Err(RunnerError::Busy(one_line(&e)));
                }
                Ended::Ran(Err(e))
            }
        };
        let fuel_left = store.get_fuel().unwrap_or(0);
        let fuel_used = limits.fuel.saturating_sub(fuel_left);
        let limit_hit = store.data().limiter.hit.clone();
        let peak = u64::try_from(store.data().limiter.peak_memory).unwrap_or(u64::MAX);
        drop(store);
        let (out_bytes, out_overflow) = stdout.take();
        let (err_bytes, err_overflow) = stderr.take();
        let mut stderr_text = String::from_utf8_lossy(&err_bytes).into_owned();
        if err_overflow {
            // Keep the report within the cap even after lossy decoding.
            let cap = usize::try_from(limits.stderr_bytes).unwrap_or(usize::MAX);
            while stderr_text.len() > cap {
                stderr_text.pop();
            }
        }

        let (mut outcome, mut detail, exit_code) =
            classify(result, limit_hit, out_overflow, &limits);
        let mut output = None;
        if outcome == Outcome::Completed {
            match guest_sdk::from_json::<guest_sdk::PlanOutput>(&out_bytes) {
                Ok(o) => output = Some(o),
                Err(e) => {
                    outcome = Outcome::InvalidOutput;
                    detail = format!("{} at `{}`: {}", e.kind().code(), e.path(), e.message());
                }
            }
        }
        if err_overflow && !detail.is_empty() {
            detail.push_str(&format!(
                " (stderr truncated at {} bytes)",
                limits.stderr_bytes
            ));
        }
        Ok(RunReport {
            outcome,
            fuel_used,
            peak_memory_bytes: peak,
            wall_us: u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX),
            output,
            stdout: out_bytes,
            stderr: stderr_text,
            detail,
            module_digest: module.digest(),
            request_digest,
            limits,
            exit_code,
            snapshot_digest: options.snapshot.map(Snapshot::digest),
        })
    }
}

/// How the guest stopped.
enum Ended {
    /// Instantiation (with its start section) and `_start` ran, to this result.
    Ran(wasmtime::Result<()>),
    /// `_start` is not a function taking and returning nothing.
    BadStart,
}

/// Maps how the guest stopped to an outcome, a detail line and an exit code.
fn classify(
    ended: Ended,
    limit_hit: Option<String>,
    stdout_overflow: bool,
    limits: &policy::RunLimits,
) -> (Outcome, String, Option<i32>) {
    let err = match ended {
        Ended::Ran(Ok(())) => return (Outcome::Completed, String::new(), None),
        Ended::Ran(Err(e)) => e,
        Ended::BadStart => {
            return (
                Outcome::MissingExport,
                "`_start` is not a function taking and returning nothing".to_owned(),
                None,
            );
        }
    };
    if let Some(exit) = err.downcast_ref::<wasmtime_wasi::I32Exit>() {
        return match exit.0 {
            0 => (Outcome::Completed, String::new(), Some(0)),
            n => (
                Outcome::GuestExit,
                format!("guest exited with status {n}"),
                Some(n),
            ),
        };
    }
    if let Some(why) = limit_hit {
        return (Outcome::MemoryLimit, why, None);
    }
    if stdout_overflow {
        return (
            Outcome::OutputTooLarge,
            format!("stdout exceeded {} bytes", limits.stdout_bytes),
            None,
        );
    }
    match err.downcast_ref::<Trap>() {
        Some(Trap::OutOfFuel) => (
            Outcome::OutOfFuel,
            format!("fuel budget of {} exhausted", limits.fuel),
            None,
        ),
        Some(Trap::Interrupt) => (
            Outcome::DeadlineExceeded,
            format!("deadline of {} ms exceeded", limits.deadline_ms),
            None,
        ),
        Some(Trap::StackOverflow) => (
            Outcome::StackOverflow,
            format!("wasm stack exceeded {} bytes", limits.stack_bytes),
            None,
        ),
        Some(t) => (Outcome::Trap, format!("trap: {t}"), None),
        None => (Outcome::Trap, format!("trap: {}", one_line(&err)), None),
    }
}

/// An error chain on one line.
fn one_line(e: &wasmtime::Error) -> String {
    let mut s = String::new();
    for (i, c) in e.chain().enumerate() {
        if i > 0 {
            s.push_str(": ");
        }
        s.push_str(&c.to_string().replace('\n', " "));
    }
    s
}
