//! The build jail and the jailed cargo runs: vendoring, `cargo metadata`, cargo-deny and the
//! two builds.
//!
//! The jail is bubblewrap (`bwrap`, Debian's `bubblewrap` package): a small, setuid-free tool
//! that builds a fresh mount namespace from explicit binds, the one Flatpak relies on. Inside
//! there is only:
//!
//! - the system's `/usr` (and the `/bin`, `/lib*` links to it), read-only: the C toolchain that
//!   links build scripts and proc-macros, and libc. It holds no secret; `/etc` is absent, so are
//!   `/home`, `/root`, `/var`, `/run` and the host's `/tmp`;
//! - the pinned toolchain (its sysroot, from `rustc --print sysroot` run outside any project
//!   directory), read-only; cargo and rustc are called from it directly, never through rustup;
//! - the submission copy, read-only, at its host path (so the metadata's paths mean the same
//!   inside and out);
//! - the vendored registry sources of exactly the locked dependencies (`cargo vendor --locked
//!   --offline`, itself jailed, from a private `CARGO_HOME` that sees only the host's registry
//!   index and `.crate` cache, read-only), read-only, and a generated `CARGO_HOME` whose
//!   `config.toml` only replaces crates.io by that directory;
//! - a private target directory: a tmpfs of at most `target_bytes`, gone with the jail (the
//!   module is copied out to a one-file output directory).
//!
//! No network (a fresh network namespace with loopback only), fresh PID/IPC/UTS namespaces,
//! no `$HOME` beyond the private cargo home, uid/gid 65534 with no capabilities, a new session
//! (no terminal injection), and `prlimit` limits per process: CPU seconds, address space, file
//! size and process count. When airlock runs as root the jail drops to uid 65534 with `setpriv`
//! (the kernel does not count processes of uid 0 against a limit); otherwise bubblewrap maps
//! the caller to uid 65534 in a user namespace and forbids nested ones.
//!
//! A path outside the jail does not exist there, so `include_str!("/etc/hostname")` fails to
//! build and is refused as `path-outside-jail` naming the path; a `.cargo/config.toml` or
//! `rust-toolchain.toml` above the temporary directory is never seen, because every cargo run
//! has only jail directories above it.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::PromotionError;
use crate::receipt::GateFinding;

use super::metadata::Meta;

/// The uid and gid every jailed process runs as.
pub const JAIL_UID: u32 = 65_534;

/// The rustc flags recorded in the build receipt (placeholders for the private paths).
pub const RUSTFLAGS_SHOWN: [&str; 4] = [
    "--remap-path-prefix=<copy>=/airlock/guest",
    "--remap-path-prefix=<target>=/airlock/target",
    "--remap-path-prefix=<vendored sources>=/cargo/vendor",
    "--forbid=unsafe_code",
];

/// `[airlock.jail]` of `guest-deny.toml`, as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawJailPolicy {
    toolchain: Option<String>,
    cpu_seconds: Option<u64>,
    memory_bytes: Option<u64>,
    file_bytes: Option<u64>,
    processes: Option<u64>,
    target_bytes: Option<u64>,
    build_timeout_s: Option<u64>,
    #[serde(default)]
    allow_unjailed: bool,
}

/// The build jail's toolchain and limits.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct JailPolicy {
    /// The rustup toolchain the jail uses (`RUSTUP_TOOLCHAIN` for the sysroot lookup); `None`:
    /// rustup's default outside any project directory.
    pub toolchain: Option<String>,
    /// CPU seconds per process (`RLIMIT_CPU`).
    pub cpu_seconds: u64,
    /// Address space per process, bytes (`RLIMIT_AS`).
    pub memory_bytes: u64,
    /// Largest file a jailed process may write, bytes (`RLIMIT_FSIZE`).
    pub file_bytes: u64,
    /// Most processes of the jail user (`RLIMIT_NPROC`).
    pub processes: u64,
    /// Size of the private target directory (a tmpfs), bytes.
    pub target_bytes: u64,
    /// Wall-time limit of each jailed cargo run, seconds.
    pub build_timeout_s: u64,
    /// Build without the jail when it cannot be made (a trusted test machine only); otherwise
    /// such a build is `not_measured`.
    pub allow_unjailed: bool,
}

impl Default for JailPolicy {
    fn default() -> Self {
        Self {
            toolchain: None,
            cpu_seconds: 900,
            memory_bytes: 8 << 30,
            file_bytes: 1 << 30,
            processes: 512,
            target_bytes: 4 << 30,
            build_timeout_s: 600,
            allow_unjailed: false,
        }
    }
}

impl RawJailPolicy {
    pub(crate) fn validate(self) -> Result<JailPolicy, String> {
        let d = JailPolicy::default();
        let ranged = |name: &str, v: Option<u64>, default: u64, lo: u64, hi: u64| {
            let v = v.unwrap_or(default);
            if (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(format!("`{name}` = {v} is outside {lo}..={hi}"))
            }
        };
        if let Some(t) = &self.toolchain
            && (t.is_empty()
                || !t
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_')))
        {
            return Err(format!("`toolchain` = `{t}` is not a toolchain name"));
        }
        Ok(JailPolicy {
            toolchain: self.toolchain,
            cpu_seconds: ranged("cpu_seconds", self.cpu_seconds, d.cpu_seconds, 1, 86_400)?,
            memory_bytes: ranged(
                "memory_bytes",
                self.memory_bytes,
                d.memory_bytes,
                256 << 20,
                1 << 40,
            )?,
            file_bytes: ranged(
                "file_bytes",
                self.file_bytes,
                d.file_bytes,
                1 << 20,
                1 << 40,
            )?,
            processes: ranged("processes", self.processes, d.processes, 8, 65_536)?,
            target_bytes: ranged(
                "target_bytes",
                self.target_bytes,
                d.target_bytes,
                16 << 20,
                1 << 40,
            )?,
            build_timeout_s: ranged(
                "build_timeout_s",
                self.build_timeout_s,
                d.build_timeout_s,
                1,
                86_400,
            )?,
            allow_unjailed: self.allow_unjailed,
        })
    }
}

/// The private working directory of one intake (mode 0700, removed on drop).
#[derive(Debug)]
pub(crate) struct Work {
    tmp: tempfile::TempDir,
}

impl Work {
    pub(crate) fn new() -> Result<Self, PromotionError> {
        let tmp = tempfile::Builder::new()
            .prefix("airlock-intake-")
            .tempdir()
            .map_err(|source| PromotionError::Io {
                what: "cannot create a temporary directory".to_owned(),
                source,
            })?;
        Ok(Self { tmp })
    }
    fn root(&self) -> &Path {
        self.tmp.path()
    }
    /// The first copy of the submission.
    pub(crate) fn copy_a(&self) -> PathBuf {
        self.root().join("a").join("src")
    }
    /// The second copy (the second build).
    pub(crate) fn copy_b(&self) -> PathBuf {
        self.root().join("b").join("src")
    }
    fn vendor(&self) -> PathBuf {
        self.root().join("vendor")
    }
    /// `CARGO_HOME` of the vendoring step (sees the host registry, read-only).
    fn vendor_home(&self) -> PathBuf {
        self.root().join("vendor-home")
    }
    /// `CARGO_HOME` of every later step (only the source replacement).
    fn cargo_home(&self) -> PathBuf {
        self.root().join("cargo-home")
    }
    /// Files the jail reads: the metadata and the cargo-deny configuration.
    pub(crate) fn meta_dir(&self) -> PathBuf {
        self.root().join("meta")
    }
    fn log(&self, name: &str) -> PathBuf {
        self.root().join(format!("{name}.log"))
    }
}

/// The toolchain the jail uses.
#[derive(Clone, Debug)]
pub struct Toolchain {
    /// Its sysroot (canonical).
    pub sysroot: PathBuf,
    /// `rustc -vV`.
    pub version: BTreeMap<String, String>,
    /// The host C compiler as linker for build scripts and proc-macros (canonical, under
    /// `/usr`), with the environment variable that names it.
    linker: Option<(String, PathBuf)>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
enum Mode {
    /// bwrap run by root: no user namespace; `setpriv` drops to uid 65534 inside.
    Root { bwrap: PathBuf, setpriv: PathBuf },
    /// bwrap run by another user: a user namespace maps it to uid 65534.
    User { bwrap: PathBuf },
    /// No jail (the policy allows it).
    Unjailed,
}

/// A way to run cargo over a submission: the jail, or (when the policy allows) no jail.
#[derive(Clone, Debug)]
pub struct Jail {
    mode: Mode,
    /// The toolchain.
    pub toolchain: Toolchain,
    policy: JailPolicy,
    prlimit: PathBuf,
    /// Host registry index and `.crate` cache (for vendoring), when present.
    registry: Option<PathBuf>,
    /// Why the jail is not used (unjailed mode only).
    unjailed_because: Option<String>,
}

/// One jailed run: what it sees besides the system and the toolchain.
#[derive(Default)]
struct Spec {
    cwd: PathBuf,
    ro: Vec<PathBuf>,
    rw: Vec<PathBuf>,
    tmpfs: Option<(PathBuf, u64)>,
    cargo_home: PathBuf,
    with_registry: bool,
    env: Vec<(String, OsString)>,
}

/// The first executable `name` on `PATH`, canonical.
fn which(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .and_then(|p| p.canonicalize().ok())
}

fn system_tool(name: &str) -> Option<PathBuf> {
    ["/usr/bin", "/bin", "/usr/sbin", "/sbin"]
        .iter()
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

fn host_cargo_home() -> Option<PathBuf> {
    std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
}

/// A command with a clean environment (what rustup needs to find a toolchain), run from `/` so
/// no project directory's `rust-toolchain.toml` or `.cargo/config.toml` is read.
fn clean_command(program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut c = Command::new(program);
    c.env_clear();
    for var in ["PATH", "HOME", "RUSTUP_HOME"] {
        if let Some(v) = std::env::var_os(var) {
            c.env(var, v);
        }
    }
    c.env("CARGO_TERM_COLOR", "never").current_dir("/");
    c
}

fn parse_version(text: &str) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once(": ") {
            m.insert(k.trim().to_owned(), v.trim().to_owned());
        } else if !line.trim().is_empty() {
            m.insert("version".to_owned(), line.trim().to_owned());
        }
    }
    m
}

/// `rustc -vV` of the toolchain the jail of `policy` uses (empty when there is none).
pub fn rustc_version(policy: &JailPolicy) -> BTreeMap<String, String> {
    Toolchain::find(policy)
        .map(|t| t.version)
        .unwrap_or_default()
}

impl Toolchain {
    fn find(policy: &JailPolicy) -> Result<Self, String> {
        let mut c = clean_command("rustc");
        if let Some(t) = &policy.toolchain {
            c.env("RUSTUP_TOOLCHAIN", t);
        }
        let out = c
            .args(["--print", "sysroot"])
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("cannot run rustc: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "no toolchain{}: {}",
                policy
                    .toolchain
                    .as_deref()
                    .map(|t| format!(" `{t}`"))
                    .unwrap_or_default(),
                String::from_utf8_lossy(&out.stderr)
                    .lines()
                    .next()
                    .unwrap_or("rustc failed")
            ));
        }
        let sysroot = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
            .canonicalize()
            .map_err(|e| format!("the toolchain's sysroot cannot be read: {e}"))?;
        for tool in ["bin/cargo", "bin/rustc"] {
            if !sysroot.join(tool).is_file() {
                return Err(format!(
                    "the toolchain at `{}` has no `{tool}`",
                    sysroot.display()
                ));
            }
        }
        if !sysroot.join("lib/rustlib/wasm32-wasip1").is_dir() {
            return Err(format!(
                "the toolchain at `{}` has no wasm32-wasip1 target (`rustup target add wasm32-wasip1`)",
                sysroot.display()
            ));
        }
        let v = clean_command(sysroot.join("bin/rustc"))
            .arg("-vV")
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("cannot run rustc: {e}"))?;
        let version = parse_version(&String::from_utf8_lossy(&v.stdout));
        let linker = version.get("host").and_then(|host| {
            let cc = which("cc")?;
            cc.starts_with("/usr").then(|| {
                (
                    format!(
                        "CARGO_TARGET_{}_LINKER",
                        host.to_ascii_uppercase().replace(['-', '.'], "_")
                    ),
                    cc,
                )
            })
        });
        Ok(Self {
            sysroot,
            version,
            linker,
        })
    }
}

/// Whether bubblewrap works here in `mode` (probed once per process and mode).
fn probe(mode: &Mode, prlimit: &Path) -> Result<(), String> {
    static ROOT: OnceLock<Result<(), String>> = OnceLock::new();
    static USER: OnceLock<Result<(), String>> = OnceLock::new();
    let cell = match mode {
        Mode::Root { .. } => &ROOT,
        Mode::User { .. } => &USER,
        Mode::Unjailed => return Ok(()),
    };
    cell.get_or_init(|| {
        let mut argv = bwrap_base(mode);
        argv.extend(system_binds());
        argv.push("--".into());
        argv.extend(inner_prefix(mode, prlimit, &JailPolicy::default()));
        argv.push("/bin/true".into());
        let (program, args) = argv.split_first().ok_or("no command")?;
        let out = Command::new(program)
            .args(args)
            .env_clear()
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .map_err(|e| format!("cannot run bwrap: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "bwrap cannot make the jail here: {}",
                String::from_utf8_lossy(&out.stderr)
                    .lines()
                    .next()
                    .unwrap_or("failed")
            ))
        }
    })
    .clone()
}

/// bwrap and its namespace flags.
fn bwrap_base(mode: &Mode) -> Vec<OsString> {
    let mut a: Vec<OsString> = Vec::new();
    match mode {
        Mode::Root { bwrap, .. } => {
            a.push(bwrap.into());
            for f in [
                "--unshare-ipc",
                "--unshare-pid",
                "--unshare-net",
                "--unshare-uts",
                "--unshare-cgroup-try",
            ] {
                a.push(f.into());
            }
        }
        Mode::User { bwrap } => {
            a.push(bwrap.into());
            for f in ["--unshare-all", "--disable-userns"] {
                a.push(f.into());
            }
            for f in ["--uid", "--gid"] {
                a.push(f.into());
                a.push(JAIL_UID.to_string().into());
            }
        }
        Mode::Unjailed => {}
    }
    for f in ["--die-with-parent", "--new-session", "--clearenv"] {
        a.push(f.into());
    }
    a
}

/// `/usr` read-only, the top-level links into it (or the directories, on a system without
/// merged `/usr`), a fresh `/proc` of the jail's PID namespace and a minimal `/dev`.
fn system_binds() -> Vec<OsString> {
    let mut a: Vec<OsString> = vec!["--ro-bind".into(), "/usr".into(), "/usr".into()];
    for name in ["bin", "sbin", "lib", "lib32", "lib64", "libx32"] {
        let p = Path::new("/").join(name);
        match std::fs::read_link(&p) {
            Ok(target) => {
                a.push("--symlink".into());
                a.push(target.into());
                a.push(p.into());
            }
            Err(_) if p.is_dir() => {
                a.push("--ro-bind".into());
                a.push(p.clone().into());
                a.push(p.into());
            }
            Err(_) => {}
        }
    }
    for f in ["--proc", "/proc", "--dev", "/dev"] {
        a.push(f.into());
    }
    a
}

/// What runs first inside the jail: the drop to uid 65534 (root mode) and the rlimits.
fn inner_prefix(mode: &Mode, prlimit: &Path, p: &JailPolicy) -> Vec<OsString> {
    let mut a: Vec<OsString> = Vec::new();
    if let Mode::Root { setpriv, .. } = mode {
        a.push(setpriv.into());
        for f in [
            format!("--reuid={JAIL_UID}"),
            format!("--regid={JAIL_UID}"),
            "--clear-groups".to_owned(),
            "--no-new-privs".to_owned(),
            "--inh-caps=-all".to_owned(),
            "--bounding-set=-all".to_owned(),
            "--".to_owned(),
        ] {
            a.push(f.into());
        }
    }
    if *mode != Mode::Unjailed {
        a.push(prlimit.into());
        for f in [
            format!("--cpu={}", p.cpu_seconds),
            format!("--as={}", p.memory_bytes),
            format!("--fsize={}", p.file_bytes),
            format!("--nproc={}", p.processes),
            "--".to_owned(),
        ] {
            a.push(f.into());
        }
    }
    a
}

/// The first error line of a cargo log, and the path it could not read when there is one.
fn first_error(log: &str) -> (String, Option<String>) {
    let line = log
        .lines()
        .find(|l| l.starts_with("error"))
        .unwrap_or("cargo failed")
        .trim()
        .to_owned();
    let path = line.find("couldn't read `").and_then(|at| {
        let start = at + "couldn't read `".len();
        let len = line.get(start..)?.find('`')?;
        line.get(start..start + len).map(str::to_owned)
    });
    (line, path)
}

/// Up to `limit` bytes of the log at `path`, lossy.
fn read_log(path: &Path, limit: u64) -> String {
    use std::io::Read;
    let mut bytes = Vec::new();
    if let Ok(f) = std::fs::File::open(path) {
        let _ = f.take(limit).read_to_end(&mut bytes);
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

fn set_mode(path: &Path, mode: u32) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
}

fn mkdir(path: &Path, owner: bool) -> Result<(), GateFinding> {
    let r = std::fs::create_dir_all(path)
        .and_then(|()| set_mode(path, 0o755))
        .and_then(|()| {
            if owner {
                std::os::unix::fs::chown(path, Some(JAIL_UID), Some(JAIL_UID))
            } else {
                Ok(())
            }
        });
    r.map_err(|e| {
        GateFinding::not_measured(
            "jail-unavailable",
            format!("cannot prepare `{}`: {e}", path.display()),
        )
    })
}

/// Makes every directory and file under `root` readable by the jail user (0755 / 0644).
fn open_up(root: &Path) -> std::io::Result<()> {
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        set_mode(&dir, 0o755)?;
        for e in std::fs::read_dir(&dir)? {
            let e = e?;
            let ft = e.file_type()?;
            if ft.is_dir() {
                stack.push(e.path());
            } else if ft.is_file() {
                set_mode(&e.path(), 0o644)?;
            }
        }
    }
    Ok(())
}

impl Jail {
    /// The jail for `policy`: bubblewrap with the pinned toolchain, or `Err` saying why it cannot
    /// be made (then the gate is `not_measured`), or the unjailed runner when the policy allows
    /// it and the jail cannot be made.
    pub fn new(policy: &JailPolicy) -> Result<Self, String> {
        let toolchain = Toolchain::find(policy)?;
        let registry = host_cargo_home()
            .map(|h| h.join("registry"))
            .filter(|r| r.join("index").is_dir() && r.join("cache").is_dir());
        let prlimit = system_tool("prlimit");
        let is_root = rustix::process::geteuid().is_root();
        let mode = match (which("bwrap").or_else(|| system_tool("bwrap")), &prlimit) {
            (None, _) => Err("bubblewrap (`bwrap`) is not installed".to_owned()),
            (Some(_), None) => Err("`prlimit` (util-linux) is not installed".to_owned()),
            (Some(bwrap), Some(prlimit)) => {
                let mode = if is_root {
                    match system_tool("setpriv") {
                        Some(setpriv) => Ok(Mode::Root { bwrap, setpriv }),
                        None => Err("`setpriv` (util-linux) is not installed".to_owned()),
                    }
                } else {
                    Ok(Mode::User { bwrap })
                };
                mode.and_then(|m| probe(&m, prlimit).map(|()| m))
            }
        };
        let (mode, unjailed_because) = match mode {
            Ok(m) => (m, None),
            Err(why) if policy.allow_unjailed => (Mode::Unjailed, Some(why)),
            Err(why) => {
                return Err(format!(
                    "{why}: the build jail cannot be made, so nothing is built (a policy may allow unjailed builds on a trusted test machine)"
                ));
            }
        };
        Ok(Self {
            mode,
            toolchain,
            policy: policy.clone(),
            prlimit: prlimit.unwrap_or_default(),
            registry,
            unjailed_because,
        })
    }

    /// The jail as a receipt fact.
    pub fn describe(&self) -> serde_json::Value {
        let kind = match &self.mode {
            Mode::Root { .. } => "bwrap (root, setpriv to uid 65534)",
            Mode::User { .. } => "bwrap (user namespace, uid 65534)",
            Mode::Unjailed => "unjailed (allowed by policy)",
        };
        serde_json::json!({
            "kind": kind,
            "unjailed_because": self.unjailed_because,
            "uid": JAIL_UID,
            "network": if self.mode == Mode::Unjailed { "host" } else { "none" },
            "sysroot": self.toolchain.sysroot,
            "visible": ["/usr (read-only)", "toolchain (read-only)", "submission copy (read-only)", "vendored locked sources (read-only)", "private target tmpfs", "private cargo home"],
            "limits": {
                "cpu_seconds": self.policy.cpu_seconds,
                "memory_bytes": self.policy.memory_bytes,
                "file_bytes": self.policy.file_bytes,
                "processes": self.policy.processes,
                "target_bytes": self.policy.target_bytes,
                "timeout_s": self.policy.build_timeout_s,
            },
        })
    }

    fn is_root(&self) -> bool {
        matches!(self.mode, Mode::Root { .. })
    }

    /// The command for `argv` under `spec`.
    fn command(&self, spec: &Spec, argv: Vec<OsString>) -> Command {
        let sysroot = &self.toolchain.sysroot;
        let mut env: Vec<(String, OsString)> = vec![
            (
                "PATH".to_owned(),
                format!("{}/bin:/usr/bin:/bin", sysroot.display()).into(),
            ),
            ("HOME".to_owned(), spec.cargo_home.clone().into()),
            ("CARGO_HOME".to_owned(), spec.cargo_home.clone().into()),
            ("CARGO_TERM_COLOR".to_owned(), "never".into()),
            ("TMPDIR".to_owned(), spec.cargo_home.clone().into()),
            ("RUSTC".to_owned(), sysroot.join("bin/rustc").into()),
        ];
        if let Some((var, cc)) = &self.toolchain.linker {
            env.push((var.clone(), cc.clone().into()));
        }
        env.extend(spec.env.iter().cloned());
        if self.mode == Mode::Unjailed {
            let (program, args) = argv
                .split_first()
                .map_or((OsString::new(), &[][..]), |(p, a)| (p.clone(), a));
            let mut c = Command::new(program);
            c.args(args).env_clear().envs(env).current_dir(&spec.cwd);
            return c;
        }
        let mut a = bwrap_base(&self.mode);
        a.extend(system_binds());
        // Every mount at its host path; the directories above them are the jail's own (0755).
        let mut mounts: Vec<(PathBuf, &str, Option<u64>)> = Vec::new();
        mounts.push((sysroot.clone(), "--ro-bind", None));
        for p in &spec.ro {
            mounts.push((p.clone(), "--ro-bind", None));
        }
        for p in &spec.rw {
            mounts.push((p.clone(), "--bind", None));
        }
        if let Some((p, size)) = &spec.tmpfs {
            mounts.push((p.clone(), "--tmpfs", Some(*size)));
        }
        let registry = match (&self.registry, spec.with_registry) {
            (Some(r), true) => Some(r),
            _ => None,
        };
        if let Some(r) = registry {
            for sub in ["index", "cache"] {
                mounts.push((r.join(sub), "--ro-bind-to", None));
            }
        }
        let targets: Vec<PathBuf> = mounts
            .iter()
            .map(|(p, kind, _)| {
                if *kind == "--ro-bind-to" {
                    let sub = p.file_name().map(PathBuf::from).unwrap_or_default();
                    spec.cargo_home.join("registry").join(sub)
                } else {
                    p.clone()
                }
            })
            .collect();
        let mut dirs: Vec<PathBuf> = Vec::new();
        for t in &targets {
            for anc in t.ancestors().skip(1) {
                let inside_mount = targets.iter().any(|m| anc.starts_with(m));
                if anc == Path::new("/") || anc.starts_with("/usr") || inside_mount {
                    continue;
                }
                if !dirs.iter().any(|d| d == anc) {
                    dirs.push(anc.to_path_buf());
                }
            }
        }
        dirs.sort_by_key(|d| d.components().count());
        for d in dirs {
            a.push("--perms".into());
            a.push("0755".into());
            a.push("--dir".into());
            a.push(d.into());
        }
        let mut order: Vec<usize> = (0..mounts.len()).collect();
        order.sort_by_key(|i| targets.get(*i).map_or(0, |t| t.components().count()));
        for i in order {
            let (Some((src, kind, size)), Some(target)) = (mounts.get(i), targets.get(i)) else {
                continue;
            };
            match (*kind, size) {
                ("--tmpfs", Some(size)) => {
                    a.push("--perms".into());
                    a.push("1777".into());
                    a.push("--size".into());
                    a.push(size.to_string().into());
                    a.push("--tmpfs".into());
                    a.push(target.into());
                }
                ("--ro-bind-to", _) => {
                    a.push("--ro-bind".into());
                    a.push(src.into());
                    a.push(target.into());
                }
                (kind, _) => {
                    a.push(kind.into());
                    a.push(src.into());
                    a.push(target.into());
                }
            }
        }
        for (k, v) in env {
            a.push("--setenv".into());
            a.push(k.into());
            a.push(v);
        }
        a.push("--chdir".into());
        a.push(spec.cwd.clone().into());
        a.push("--".into());
        a.extend(inner_prefix(&self.mode, &self.prlimit, &self.policy));
        a.extend(argv);
        let (program, args) = a
            .split_first()
            .map_or((OsString::new(), &[][..]), |(p, r)| (p.clone(), r));
        let mut c = Command::new(program);
        c.args(args).env_clear().current_dir("/");
        c
    }

    /// Runs `cmd` (its own process group) with stdout to `out` and stderr to `log`, under
    /// `timeout`. `Err` is the finding (a timeout is `build-timeout`, a failure to start is
    /// `not_measured`).
    fn run(
        &self,
        mut cmd: Command,
        out: Stdio,
        log: &Path,
        timeout: Duration,
        what: &str,
    ) -> Result<std::process::ExitStatus, GateFinding> {
        let log_file = std::fs::File::create(log).map_err(|e| {
            GateFinding::not_measured("jail-unavailable", format!("cannot log: {e}"))
        })?;
        cmd.stdin(Stdio::null())
            .stdout(out)
            .stderr(Stdio::from(log_file));
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let mut child = cmd.spawn().map_err(|e| {
            GateFinding::not_measured("jail-unavailable", format!("cannot run {what}: {e}"))
        })?;
        let deadline = Instant::now() + timeout;
        loop {
            match child.try_wait() {
                Ok(Some(s)) => return Ok(s),
                Ok(None) if Instant::now() >= deadline => {
                    // Its own process group: end all of it (bwrap takes the jail with it).
                    let _ = rustix::process::kill_process_group(
                        rustix::process::Pid::from_child(&child),
                        rustix::process::Signal::KILL,
                    );
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(GateFinding::reject(
                        "build-timeout",
                        format!("{what} took longer than {} s", timeout.as_secs()),
                    ));
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(50)),
                Err(e) => {
                    return Err(GateFinding::not_measured(
                        "jail-unavailable",
                        format!("cannot wait for {what}: {e}"),
                    ));
                }
            }
        }
    }

    fn cargo(&self) -> OsString {
        self.toolchain.sysroot.join("bin/cargo").into()
    }

    /// Vendors the locked registry dependencies of copy `a` into the work directory and writes
    /// the cargo home every later step uses. Jailed: it sees the host's registry index and
    /// `.crate` cache read-only, nothing else of the host's cargo home.
    pub(crate) fn vendor(&self, work: &Work, timeout: Duration) -> Result<(), GateFinding> {
        let root = self.is_root();
        let home = work.vendor_home();
        for d in [home.join("registry/index"), home.join("registry/cache")] {
            mkdir(&d, root)?;
        }
        mkdir(&home.join("registry"), root)?;
        mkdir(&home, root)?;
        mkdir(&work.vendor(), root)?;
        mkdir(&work.meta_dir(), false)?;
        let copy = work.copy_a();
        open_up(&work.root().join("a")).map_err(|e| {
            GateFinding::not_measured("jail-unavailable", format!("cannot prepare the copy: {e}"))
        })?;
        let spec = Spec {
            cwd: copy.clone(),
            ro: vec![copy.clone()],
            rw: vec![home.clone(), work.vendor()],
            cargo_home: if self.mode == Mode::Unjailed {
                host_cargo_home().unwrap_or(home)
            } else {
                home
            },
            with_registry: true,
            ..Spec::default()
        };
        let mut argv = vec![self.cargo()];
        for a in [
            "vendor",
            "--locked",
            "--offline",
            "--versioned-dirs",
            "--manifest-path",
        ] {
            argv.push(a.into());
        }
        argv.push(copy.join("Cargo.toml").into());
        argv.push(work.vendor().into());
        let log = work.log("vendor");
        let status = self.run(
            self.command(&spec, argv),
            Stdio::null(),
            &log,
            timeout,
            "cargo vendor",
        )?;
        if !status.success() {
            let (line, _) = first_error(&read_log(&log, 64 * 1024));
            return Err(GateFinding::reject("metadata-failed", line));
        }
        let home = work.cargo_home();
        mkdir(&home, root)?;
        let config = format!(
            "[source.crates-io]\nreplace-with = \"airlock-vendored\"\n\n[source.airlock-vendored]\ndirectory = {}\n\n[net]\noffline = true\n",
            toml::Value::String(work.vendor().display().to_string())
        );
        let path = home.join("config.toml");
        std::fs::write(&path, config)
            .and_then(|()| set_mode(&path, 0o644))
            .map_err(|e| {
                GateFinding::not_measured(
                    "jail-unavailable",
                    format!("cannot write the cargo config: {e}"),
                )
            })
    }

    /// The jail of the later steps: the copy, the vendored sources and the cargo home.
    fn later_spec(&self, work: &Work, copy: &Path) -> Spec {
        Spec {
            cwd: copy.to_path_buf(),
            ro: vec![copy.to_path_buf(), work.vendor(), work.meta_dir()],
            rw: vec![work.cargo_home()],
            cargo_home: work.cargo_home(),
            ..Spec::default()
        }
    }

    /// `cargo metadata --locked --offline` of copy `a`, jailed; the JSON is kept in the work
    /// directory for cargo-deny.
    pub(crate) fn metadata(&self, work: &Work, timeout: Duration) -> Result<Meta, GateFinding> {
        let copy = work.copy_a();
        let spec = self.later_spec(work, &copy);
        let mut argv = vec![self.cargo()];
        for a in [
            "metadata",
            "--locked",
            "--offline",
            "--format-version",
            "1",
            "--filter-platform",
            "wasm32-wasip1",
            "--manifest-path",
        ] {
            argv.push(a.into());
        }
        argv.push(copy.join("Cargo.toml").into());
        let path = work.meta_dir().join("metadata.json");
        let out = std::fs::File::create(&path).map_err(|e| {
            GateFinding::not_measured("jail-unavailable", format!("cannot keep metadata: {e}"))
        })?;
        let log = work.log("metadata");
        let status = self.run(
            self.command(&spec, argv),
            Stdio::from(out),
            &log,
            timeout,
            "cargo metadata",
        )?;
        if !status.success() {
            let (line, _) = first_error(&read_log(&log, 64 * 1024));
            return Err(GateFinding::reject("metadata-failed", line));
        }
        let _ = set_mode(&path, 0o644);
        let bytes = super::tree::read_bounded(&path, 64 << 20)
            .map_err(|e| GateFinding::reject("metadata-failed", format!("metadata: {e}")))?;
        Meta::parse(&bytes, path).map_err(|e| GateFinding::reject("metadata-failed", e))
    }

    /// Runs cargo-deny (`argv` after the program) jailed like `cargo metadata`, with the
    /// cargo-deny binary `deny` visible read-only. Returns stdout + stderr.
    pub(crate) fn cargo_deny(
        &self,
        work: &Work,
        deny: &Path,
        args: Vec<OsString>,
        timeout: Duration,
    ) -> Result<(bool, String), GateFinding> {
        let copy = work.copy_a();
        let mut spec = self.later_spec(work, &copy);
        spec.ro.push(deny.to_path_buf());
        let mut argv = vec![deny.as_os_str().to_owned()];
        argv.extend(args);
        let log = work.log("cargo-deny");
        let status = self.run(
            self.command(&spec, argv),
            Stdio::null(),
            &log,
            timeout,
            "cargo-deny",
        )?;
        Ok((status.success(), read_log(&log, 4 << 20)))
    }

    /// One jailed release build of the copy at `src`, paths remapped, `unsafe_code` forbidden,
    /// under `timeout`; the module's bytes.
    pub(crate) fn build(
        &self,
        work: &Work,
        src: &Path,
        bin: &str,
        timeout: Duration,
    ) -> Result<Vec<u8>, GateFinding> {
        let base = src.parent().unwrap_or(src).to_path_buf();
        let target = base.join("target");
        let out_dir = base.join("out");
        mkdir(&out_dir, self.is_root())?;
        open_up(src).map_err(|e| {
            GateFinding::not_measured("jail-unavailable", format!("cannot prepare the copy: {e}"))
        })?;
        if self.mode == Mode::Unjailed {
            mkdir(&target, false)?;
        }
        let flags = [
            format!("--remap-path-prefix={}=/airlock/guest", src.display()),
            format!("--remap-path-prefix={}=/airlock/target", target.display()),
            format!(
                "--remap-path-prefix={}=/cargo/vendor",
                work.vendor().display()
            ),
            "--forbid=unsafe_code".to_owned(),
        ];
        let built = target.join(format!("wasm32-wasip1/release/{bin}.wasm"));
        let module = out_dir.join(format!("{bin}.wasm"));
        let mut spec = self.later_spec(work, src);
        spec.rw.push(out_dir.clone());
        if self.mode != Mode::Unjailed {
            spec.tmpfs = Some((target.clone(), self.policy.target_bytes));
        }
        spec.env = vec![
            ("CARGO_TARGET_DIR".to_owned(), target.clone().into()),
            (
                "CARGO_ENCODED_RUSTFLAGS".to_owned(),
                flags.join("\u{1f}").into(),
            ),
            ("CARGO_INCREMENTAL".to_owned(), "0".into()),
            ("TMPDIR".to_owned(), target.clone().into()),
            ("AIRLOCK_BUILT".to_owned(), built.into()),
            ("AIRLOCK_OUT".to_owned(), module.clone().into()),
        ];
        let mut argv: Vec<OsString> = vec![
            "/bin/sh".into(),
            "-c".into(),
            "\"$@\" && cp -- \"$AIRLOCK_BUILT\" \"$AIRLOCK_OUT\"".into(),
            "sh".into(),
            self.cargo(),
        ];
        for a in [
            "build",
            "--locked",
            "--offline",
            "--release",
            "--target",
            "wasm32-wasip1",
            "--bin",
            bin,
            "--manifest-path",
        ] {
            argv.push(a.into());
        }
        argv.push(src.join("Cargo.toml").into());
        let log = base.join("build.log");
        let status = self.run(
            self.command(&spec, argv),
            Stdio::null(),
            &log,
            timeout,
            "the build",
        )?;
        if !status.success() {
            let (line, path) = first_error(&read_log(&log, 1 << 20));
            return Err(match path {
                Some(p) if !lexically_inside(src, &p) => GateFinding::reject(
                    "path-outside-jail",
                    format!("the build reads `{p}`, outside the submission: {line}"),
                ),
                _ => GateFinding::reject("build-failed", line),
            });
        }
        super::tree::read_bounded(&module, self.policy.file_bytes).map_err(|e| {
            GateFinding::reject("build-failed", format!("no module `{bin}.wasm` built: {e}"))
        })
    }
}

/// True when `path` (absolute, or relative to `root`) stays inside `root` once `.` and `..`
/// are folded.
fn lexically_inside(root: &Path, path: &str) -> bool {
    let p = Path::new(path);
    let joined = if p.is_absolute() {
        p.to_path_buf()
    } else {
        root.join(p)
    };
    let mut out: Vec<std::path::Component<'_>> = Vec::new();
    for c in joined.components() {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            c => out.push(c),
        }
    }
    out.iter().collect::<PathBuf>().starts_with(root)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_an_error_names_is_found() {
        let (line, path) = first_error(
            "   Compiling x\nerror: couldn't read `/etc/hostname`: No such file or directory (os error 2)\n",
        );
        assert!(line.starts_with("error: couldn't read"));
        assert_eq!(path.as_deref(), Some("/etc/hostname"));
        assert!(!lexically_inside(Path::new("/w/a/src"), "/etc/hostname"));
        assert!(!lexically_inside(
            Path::new("/w/a/src"),
            "/w/a/src/src/../../../etc/x"
        ));
        assert!(lexically_inside(
            Path::new("/w/a/src"),
            "/w/a/src/src/data.txt"
        ));
        assert_eq!(first_error("error[E0425]: cannot find value").1, None);
    }

    #[test]
    fn jail_limits_are_validated() {
        let raw: RawJailPolicy = toml::from_str("processes = 2").unwrap();
        assert!(raw.validate().unwrap_err().contains("processes"));
        let raw: RawJailPolicy = toml::from_str("toolchain = \"1.95.0; rm\"").unwrap();
        assert!(raw.validate().is_err());
        let raw: RawJailPolicy = toml::from_str("").unwrap();
        assert_eq!(raw.validate().unwrap(), JailPolicy::default());
    }
}
