//! The other hosts the runner is compared with, each running the same module on the same
//! request bytes and returning the guest's stdout.

use std::io::Cursor;

/// A host error, as one line.
pub type HostResult<T> = Result<T, String>;

fn line(e: impl std::fmt::Display) -> String {
    e.to_string().replace('\n', " ")
}

/// The guest's argv in every host (the runner's too).
const ARGS: [&str; 1] = ["planner"];

/// Stdout cap for the comparison hosts (the runner's policy default).
const STDOUT_CAP: usize = 1 << 20;

/// wasmtime 48 with its default configuration, used the naive way.
pub struct NaiveWasmtime {
    engine: wasmtime::Engine,
}

/// A wasmtime module compiled once by [`NaiveWasmtime::compile`].
pub struct WasmtimeModule(wasmtime::Module);

impl NaiveWasmtime {
    pub fn new() -> NaiveWasmtime {
        NaiveWasmtime {
            engine: wasmtime::Engine::default(),
        }
    }

    /// The naive way: new `Module` (validate + compile), new `Linker` with WASI, new WASI
    /// context and `Store`, instantiate, `_start`, for every call.
    pub fn call_naive(&self, wasm: &[u8], request: &[u8]) -> HostResult<Vec<u8>> {
        let module = wasmtime::Module::new(&self.engine, wasm).map_err(line)?;
        self.call_module(&WasmtimeModule(module), request)
    }

    pub fn compile(&self, wasm: &[u8]) -> HostResult<WasmtimeModule> {
        wasmtime::Module::new(&self.engine, wasm)
            .map(WasmtimeModule)
            .map_err(line)
    }

    /// The module compiled once; still a new `Linker`, WASI context and `Store` per call.
    pub fn call_module(&self, module: &WasmtimeModule, request: &[u8]) -> HostResult<Vec<u8>> {
        use wasmtime_wasi::p2::pipe::{MemoryInputPipe, MemoryOutputPipe};
        let mut linker: wasmtime::Linker<wasmtime_wasi::p1::WasiP1Ctx> =
            wasmtime::Linker::new(&self.engine);
        wasmtime_wasi::p1::add_to_linker_sync(&mut linker, |s| s).map_err(line)?;
        let stdout = MemoryOutputPipe::new(STDOUT_CAP);
        let ctx = wasmtime_wasi::WasiCtxBuilder::new()
            .stdin(MemoryInputPipe::new(request.to_vec()))
            .stdout(stdout.clone())
            .args(&ARGS)
            .build_p1();
        let mut store = wasmtime::Store::new(&self.engine, ctx);
        let instance = linker.instantiate(&mut store, &module.0).map_err(line)?;
        let start = instance
            .get_typed_func::<(), ()>(&mut store, "_start")
            .map_err(line)?;
        if let Err(e) = start.call(&mut store, ()) {
            match e.downcast_ref::<wasmtime_wasi::I32Exit>() {
                Some(exit) if exit.0 == 0 => {}
                Some(exit) => return Err(format!("guest exited with status {}", exit.0)),
                None => return Err(line(e)),
            }
        }
        drop(store);
        Ok(stdout.contents().to_vec())
    }
}

/// The wasmi interpreter (2.x) with `wasmi_wasi`, fuel metering on like the runner.
pub struct Wasmi {
    engine: wasmi::Engine,
    linker: wasmi::Linker<wasmi_wasi::WasiCtx>,
    fuel: u64,
}

/// A module translated once by [`Wasmi::compile`] (wasmi compiles function bodies lazily).
pub struct WasmiModule(wasmi::Module);

impl Wasmi {
    pub fn new(fuel: u64) -> HostResult<Wasmi> {
        let mut config = wasmi::Config::default();
        config.consume_fuel(true);
        let engine = wasmi::Engine::new(&config);
        let mut linker = wasmi::Linker::new(&engine);
        wasmi_wasi::add_to_linker(&mut linker, |ctx| ctx).map_err(line)?;
        Ok(Wasmi {
            engine,
            linker,
            fuel,
        })
    }

    pub fn compile(&self, wasm: &[u8]) -> HostResult<WasmiModule> {
        wasmi::Module::new(&self.engine, wasm)
            .map(WasmiModule)
            .map_err(line)
    }

    /// Module and linker prepared once (wasmi's best case); a fresh WASI context, `Store` and
    /// instance per call, like the runner.
    pub fn call(&self, module: &WasmiModule, request: &[u8]) -> HostResult<Vec<u8>> {
        use wasmi_wasi::wasi_common::pipe::{ReadPipe, WritePipe};
        let stdout = WritePipe::new_in_memory();
        let mut builder = wasmi_wasi::WasiCtxBuilder::new();
        builder
            .stdin(Box::new(ReadPipe::from(request)))
            .stdout(Box::new(stdout.clone()));
        for a in ARGS {
            builder.arg(a).map_err(line)?;
        }
        let mut store = wasmi::Store::new(&self.engine, builder.build());
        store.set_fuel(self.fuel).map_err(line)?;
        let instance = self
            .linker
            .instantiate_and_start(&mut store, &module.0)
            .map_err(line)?;
        let start = instance
            .get_typed_func::<(), ()>(&store, "_start")
            .map_err(line)?;
        if let Err(e) = start.call(&mut store, ()) {
            match e.i32_exit_status() {
                Some(0) => {}
                Some(n) => return Err(format!("guest exited with status {n}")),
                None => return Err(line(e)),
            }
        }
        drop(store);
        let bytes: Cursor<Vec<u8>> = stdout
            .try_into_inner()
            .map_err(|_| "wasmi stdout pipe still shared".to_owned())?;
        Ok(bytes.into_inner())
    }
}

/// Extism (1.30, its own wasmtime 43) with the echo plugin.
#[cfg(feature = "extism")]
pub struct Extism {
    compiled: extism::CompiledPlugin,
}

#[cfg(feature = "extism")]
impl Extism {
    /// Compiles the plugin once (WASI on: the plugin is built for wasm32-wasip1).
    pub fn new(wasm: &[u8]) -> HostResult<Extism> {
        let manifest = extism::Manifest::new([extism::Wasm::data(wasm.to_vec())]);
        let compiled = extism::PluginBuilder::new(manifest)
            .with_wasi(true)
            .compile()
            .map_err(line)?;
        Ok(Extism { compiled })
    }

    /// A new plugin (store, linker, instance) from the compiled one, one call: a fresh
    /// instance per invocation, as the runner gives.
    pub fn plugin(&self) -> HostResult<extism::Plugin> {
        extism::Plugin::new_from_compiled(&self.compiled).map_err(line)
    }

    /// Calls `plan` on `plugin` (Extism keeps the instance between calls of one plugin).
    pub fn call(plugin: &mut extism::Plugin, request: &[u8]) -> HostResult<Vec<u8>> {
        plugin
            .call::<&[u8], &[u8]>("plan", request)
            .map(<[u8]>::to_vec)
            .map_err(line)
    }
}
