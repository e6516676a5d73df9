//! `covrank serve` stops promptly and cleanly on SIGTERM (idle, during start-up, under a flood of
//! events, in spin mode), leaving nothing of its prefix in /dev/shm; a second service on a served prefix is
//! refused with a message naming the cause. The exit times are measured and printed; the test
//! only bounds them generously (a hang, not a performance figure).

mod common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, ClientError};

/// Generous: the service exits in tens of milliseconds; this catches a hang.
const BOUND: Duration = Duration::from_secs(5);

/// The service's log file (a file, not a pipe: a full pipe nobody reads would block the service).
fn log_path(prefix: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("covrank-shutdown-{prefix}.log"))
}

/// A `covrank serve` child that a failing test does not leave running: dropped while it still
/// runs, it is killed and reaped and its prefix's files are removed.
struct Served {
    child: Child,
    prefix: String,
}

impl std::ops::Deref for Served {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.child
    }
}

impl std::ops::DerefMut for Served {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.child
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
            common::remove_shm_files(&self.prefix);
        }
    }
}

fn serve(prefix: &str, mode: &str) -> Served {
    let log = std::fs::File::create(log_path(prefix)).expect("log file");
    let child = common::covrank_command()
        .arg("serve")
        .arg("--scenario")
        .arg(common::scenario())
        .args(["--prefix", prefix, "--mode", mode])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn covrank serve");
    Served { child, prefix: prefix.to_owned() }
}

fn connect(prefix: &str) -> Client {
    let mut cfg = ClientConfig::new(prefix);
    cfg.connect_timeout = Duration::from_secs(30);
    Client::connect(cfg).expect("client connects")
}

/// SIGTERM, then waits (SIGKILL after a minute): the time to exit and whether it succeeded.
fn terminate(child: &mut Child) -> (Duration, bool) {
    let start = Instant::now();
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return (start.elapsed(), status.success());
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            return (start.elapsed(), false);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn stderr_of(prefix: &str) -> String {
    std::fs::read_to_string(log_path(prefix)).unwrap_or_default()
}

fn check_stop(label: &str, prefix: &str, child: &mut Child) {
    stop(label, prefix, child);
    assert_nothing_left(label, prefix);
}

fn stop(label: &str, prefix: &str, child: &mut Child) {
    let (took, ok) = terminate(child);
    eprintln!("SIGTERM ({label}): exited after {:.1} ms", took.as_secs_f64() * 1e3);
    let errors = stderr_of(prefix);
    let _ = std::fs::remove_file(log_path(prefix));
    assert!(ok, "{label}: exit status not success; stderr: {errors}");
    assert!(took < BOUND, "{label}: took {took:?}");
    assert!(!errors.contains("panicked"), "{label}: {errors}");
}

fn assert_nothing_left(label: &str, prefix: &str) {
    let left = common::shm_files(prefix);
    common::remove_shm_files(prefix);
    assert!(left.is_empty(), "{label}: left in /dev/shm after a clean stop: {left:?}");
}

#[test]
fn sigterm_stops_an_idle_service_promptly() {
    for mode in ["sleep", "spin-sleep", "spin"] {
        let prefix = common::unique_prefix(&format!("term-idle-{mode}"));
        let mut child = serve(&prefix, mode);
        drop(connect(&prefix)); // up and serving
        std::thread::sleep(Duration::from_millis(200));
        check_stop(&format!("idle, {mode} mode"), &prefix, &mut child);
    }
}

#[test]
fn sigterm_during_start_up_stops_cleanly() {
    // the termination handler is in place before the instance's first file exists: a SIGTERM
    // as soon as it appears (the service still creating its streams, publishing its first
    // ranking) stops it with success and nothing left behind, never the default kill
    for round in 0..5 {
        let prefix = common::unique_prefix(&format!("term-start-{round}"));
        let mut child = serve(&prefix, "sleep");
        let start = Instant::now();
        while common::shm_files(&prefix).is_empty() {
            assert!(start.elapsed() < Duration::from_secs(60), "the instance never appeared");
            std::thread::sleep(Duration::from_micros(200));
        }
        check_stop(&format!("during start-up, round {round}"), &prefix, &mut child);
    }
}

#[test]
fn sigterm_stops_a_flooded_service_promptly() {
    let prefix = common::unique_prefix("term-flood");
    let mut child = serve(&prefix, "sleep");
    let p = prefix.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    // the flooding host: schedule / unschedule as fast as it can until the service is gone
    let flood = std::thread::spawn(move || {
        let mut c = connect(&p);
        let _ = ready_tx.send(());
        let mut sent = 0u64;
        loop {
            let r = if sent.is_multiple_of(2) { c.schedule(5) } else { c.unschedule(5) };
            match r {
                Ok(_) => sent += 1,
                Err(ClientError::NotDelivered { .. }) => std::thread::yield_now(),
                Err(ClientError::ServiceGone) => return sent,
                Err(e) => panic!("flood: {e}"),
            }
            if sent.is_multiple_of(256) {
                let _ = c.latest_ranking();
            }
        }
    });
    ready_rx.recv().expect("flood connected");
    std::thread::sleep(Duration::from_millis(500));
    stop("under a flood of events", &prefix, &mut child);
    let sent = flood.join().expect("flood thread");
    eprintln!("the flood sent {sent} events before the service stopped");
    // the host noticed the service had gone and dropped its client: nothing is left
    assert_nothing_left("under a flood of events", &prefix);
}

#[test]
fn a_second_service_on_a_served_prefix_is_refused_by_name() {
    let prefix = common::unique_prefix("term-second");
    let mut first = serve(&prefix, "sleep");
    drop(connect(&prefix));
    let second = common::covrank_command()
        .arg("serve")
        .arg("--scenario")
        .arg(common::scenario())
        .args(["--prefix", &prefix])
        .env("RUST_LOG", "warn")
        .output()
        .expect("second covrank serve");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "a second service started");
    assert!(err.contains(&format!("another covrank service already serves prefix {prefix:?}")), "{err}");
    // the first one is unharmed
    let mut c = connect(&prefix);
    let (a, _) = c.call(|c| c.schedule(5), common::T).expect("first service answers");
    assert_eq!(a.code, covrank_ipc_types::OK);
    drop(c);
    check_stop("after a refused second service", &prefix, &mut first);
}
