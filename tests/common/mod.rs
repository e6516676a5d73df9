//! Helpers of the root integration tests: the test data ([`data`]), a temporary directory removed
//! on drop ([`TempDir`]) and the covrank binary ([`covrank`]); for the multi-process service tests,
//! the service as a child process (sleep mode, pinned
//! to core 0 with `taskset` where there are two cores), the test as the host (pinned to core 1),
//! a unique instance prefix per test, a watchdog, clean shutdown and /dev/shm cleanup on drop.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Longest a test may keep its service child alive.
pub const WATCHDOG: Duration = Duration::from_secs(120);
/// Timeout of every single wait on the service.
pub const T: Duration = Duration::from_secs(15);

/// The scenario the tests serve.
pub fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios/small.toml")
}

/// A unique instance prefix: pid + counter + test name.
pub fn unique_prefix(test: &str) -> String {
    let mut p = format!("{}-{}-{test}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
    p.truncate(64);
    p
}

fn two_cores() -> bool {
    core_affinity::get_core_ids().is_some_and(|ids| ids.len() >= 2)
}

/// Pins the calling (test) thread to core 1 when there are two cores.
pub fn pin_host() {
    if two_cores() {
        core_affinity::set_for_current(core_affinity::CoreId { id: 1 });
    }
}

// not every test binary uses both
#[allow(unused_imports)]
pub use covrank_component::transport::{remove_shm_files, shm_files};

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill").arg(sig).arg(pid.to_string()).stderr(Stdio::null()).status();
}

/// `covrank serve` as a child process.
pub struct ServiceProcess {
    pub prefix: String,
    child: Option<Child>,
    watchdog_cancel: Arc<AtomicBool>,
}

impl ServiceProcess {
    /// Starts `covrank serve --mode sleep` on a fresh prefix.
    pub fn start(test: &str, top_k: usize) -> Self {
        Self::start_on(unique_prefix(test), top_k)
    }

    /// Starts the service on a given prefix (a restart).
    pub fn start_on(prefix: String, top_k: usize) -> Self {
        Self::start_with(prefix, top_k, &[])
    }

    /// Starts the service on a given prefix with extra `covrank serve` arguments.
    pub fn start_with(prefix: String, top_k: usize, extra: &[&str]) -> Self {
        let exe = env!("CARGO_BIN_EXE_covrank");
        let mut cmd = if two_cores() {
            let mut c = Command::new("taskset");
            c.args(["-c", "0", exe]);
            c
        } else {
            Command::new(exe)
        };
        cmd.arg("serve")
            .arg("--scenario")
            .arg(scenario())
            .args(["--prefix", &prefix, "--mode", "sleep", "--top-k", &top_k.to_string()])
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        let child = cmd.spawn().expect("spawn covrank serve");
        let pid = child.id();
        let cancel = Arc::new(AtomicBool::new(false));
        let c2 = cancel.clone();
        std::thread::spawn(move || {
            let start = Instant::now();
            while !c2.load(Ordering::Relaxed) {
                if start.elapsed() > WATCHDOG {
                    eprintln!("watchdog: killing service {pid}");
                    signal(pid, "-KILL");
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        Self { prefix, child: Some(child), watchdog_cancel: cancel }
    }

    /// A controlling client of this service (sleep mode).
    pub fn client(&self) -> Client {
        let mut cfg = ClientConfig::new(&self.prefix);
        cfg.connect_timeout = Duration::from_secs(30);
        Client::connect(cfg).expect("client connects to the service")
    }

    /// A monitor of this service (sleep mode).
    pub fn monitor(&self) -> Client {
        let mut cfg = ClientConfig::monitor(&self.prefix);
        cfg.connect_timeout = Duration::from_secs(30);
        Client::connect(cfg).expect("monitor connects to the service")
    }

    /// True while the child has not exited.
    pub fn running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// SIGKILLs the child and reaps it (a crash).
    pub fn crash(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        self.watchdog_cancel.store(true, Ordering::Relaxed);
    }

    /// SIGTERM, then wait up to 10 s, then SIGKILL; always reaped. Returns the exit success.
    pub fn stop(&mut self) -> Option<bool> {
        let mut child = self.child.take()?;
        signal(child.id(), "-TERM");
        let start = Instant::now();
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => break Some(s.success()),
                Ok(None) if start.elapsed() < Duration::from_secs(10) => std::thread::sleep(Duration::from_millis(10)),
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break None;
                }
            }
        };
        self.watchdog_cancel.store(true, Ordering::Relaxed);
        status
    }
}

impl Drop for ServiceProcess {
    fn drop(&mut self) {
        self.stop();
        self.watchdog_cancel.store(true, Ordering::Relaxed);
        remove_shm_files(&self.prefix);
    }
}

// ----- test data, temporary directories, the covrank binary -----

/// A file of the real test data: `$COVRANK_TEST_DATA/name`, or the repository's `tests/data/name`.
pub fn data(name: &str) -> PathBuf {
    match std::env::var_os("COVRANK_TEST_DATA") {
        Some(d) => PathBuf::from(d).join(name),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name),
    }
}

/// A file of `examples/scenarios`.
pub fn example_scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios").join(name)
}

/// A fresh, empty directory under the system's temporary directory, unique per process, test and
/// call; removed with everything in it when dropped (also when the test panics).
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `covrank-<test>-<pid>-<n>` (emptied first if a crashed run left it).
    pub fn new(test: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let d = std::env::temp_dir().join(format!("covrank-{test}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("temp dir {}: {e}", d.display()));
        Self(d)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside the directory.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The directory as UTF-8 (for argument lists).
    pub fn str(&self) -> &str {
        self.0.to_str().expect("utf-8 temp path")
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A command running the covrank binary of this build.
pub fn covrank_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_covrank"))
}

/// Runs the covrank binary with `args` to completion and returns what it printed.
pub fn covrank<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    covrank_command().args(args).output().expect("covrank runs")
}
