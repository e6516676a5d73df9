//! Shared-memory permissions against a second local user (`covrank-probe`, created with
//! `useradd` when missing; the commands run as it through `runuser`). Needs root: without it
//! each test prints why it skipped.
//!
//! - every /dev/shm file of a running instance is owner-only, the other user can neither write
//!   the node-id counter nor attach (and is told which file is not its own), and a clean stop
//!   removes every file of the prefix;
//! - a counter the other user planted under the predictable name is named as such instead of
//!   iceoryx2's `UnableToGenerateUniqueNodeId`;
//! - two users each run their own instance under their own `COVRANK_IPC_ROOT`.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use common::{ServiceProcess, T};
use covrank_ipc_types as wire;

const PROBE_USER: &str = "covrank-probe";

/// The probe user's uid, creating the user when missing; `None` (with the reason printed) when
/// the test cannot run.
fn probe_user(test: &str) -> Option<u32> {
    static CREATE: Mutex<()> = Mutex::new(());
    let root = std::fs::metadata("/proc/self").map(|m| m.uid() == 0).unwrap_or(false);
    if !root {
        eprintln!("{test}: skipped: needs root (to create and act as a second user)");
        return None;
    }
    let _serial = CREATE.lock().unwrap_or_else(|e| e.into_inner());
    let uid = || {
        let o = Command::new("id").args(["-u", PROBE_USER]).output().ok()?;
        String::from_utf8_lossy(&o.stdout).trim().parse::<u32>().ok()
    };
    if let Some(u) = uid() {
        return Some(u);
    }
    let created = Command::new("useradd")
        .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", PROBE_USER])
        .status();
    match (created, uid()) {
        (_, Some(u)) => Some(u),
        (r, None) => {
            eprintln!("{test}: skipped: could not create user {PROBE_USER}: {r:?}");
            None
        }
    }
}

/// Runs `sh -c script` as the probe user.
fn as_probe(script: &str) -> Output {
    Command::new("runuser")
        .args(["-u", PROBE_USER, "--", "sh", "-c", script])
        .stdin(Stdio::null())
        .output()
        .expect("runuser")
}

fn covrank_exe() -> &'static str {
    env!("CARGO_BIN_EXE_covrank")
}

fn mgmt_file(prefix: &str) -> Option<String> {
    common::shm_files(prefix).into_iter().find(|n| n.ends_with(".global_mgmt"))
}

#[test]
fn an_instance_is_owner_only_and_a_clean_stop_removes_it() {
    let Some(_probe) = probe_user("owner_only") else { return };
    let mut svc = ServiceProcess::start("perm-owner", 8);
    let prefix = svc.prefix.clone();
    let mut c = svc.client();
    let files = common::shm_files(&prefix);
    assert!(files.iter().any(|n| n.ends_with(".global_mgmt")), "{files:?}");
    for name in &files {
        let meta = std::fs::metadata(format!("/dev/shm/{name}")).expect("shm file");
        assert_eq!(meta.permissions().mode() & 0o077, 0, "{name}: mode {:o}", meta.permissions().mode());
        assert_eq!(meta.uid(), 0, "{name}");
    }
    // the other user can neither write the counter nor attach
    let mgmt = mgmt_file(&prefix).expect("counter");
    let w = as_probe(&format!("printf XXXXXXXXXXXXXXXX > /dev/shm/{mgmt}"));
    assert!(!w.status.success(), "the other user wrote the node-id counter");
    let watch = as_probe(&format!("timeout 20 {} watch --prefix {prefix}", covrank_exe()));
    let err = String::from_utf8_lossy(&watch.stderr);
    assert!(!watch.status.success(), "the other user attached: {}", String::from_utf8_lossy(&watch.stdout));
    assert!(err.contains("permission denied on"), "names what was denied: {err}");
    assert!(!err.contains("UnableToGenerateUniqueNodeId"), "{err}");
    eprintln!("the other user is told: {}", err.trim());
    // this user is served as before
    let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    // a clean stop leaves nothing of the prefix behind
    drop(c);
    assert_eq!(svc.stop(), Some(true), "clean exit");
    let left = common::shm_files(&prefix);
    assert!(left.is_empty(), "left in /dev/shm after a clean stop: {left:?}");
}

#[test]
fn a_counter_planted_by_another_user_is_named() {
    let Some(probe) = probe_user("planted_counter") else { return };
    // the counter's name is predictable: learn it from a scratch instance
    let mut scratch = ServiceProcess::start("perm-scratch", 8);
    drop(scratch.client());
    let name = mgmt_file(&scratch.prefix).expect("counter");
    let tail = name.strip_prefix(&format!("covrank_{}", scratch.prefix)).expect("prefix").to_owned();
    scratch.stop();
    drop(scratch);

    let prefix = common::unique_prefix("perm-planted");
    let planted = format!("/dev/shm/covrank_{prefix}{tail}");
    let p = as_probe(&format!("umask 0; printf XXXXXXXXXXXXXXXX > {planted}"));
    assert!(p.status.success(), "planting: {}", String::from_utf8_lossy(&p.stderr));
    let o = Command::new(covrank_exe())
        .args(["serve", "--scenario"])
        .arg(common::scenario())
        .args(["--prefix", &prefix])
        .env("RUST_LOG", "warn")
        .output()
        .expect("covrank serve");
    let _ = std::fs::remove_file(&planted);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "served on a counter of another user");
    assert!(err.contains(&planted) && err.contains(&format!("belongs to uid {probe}")), "{err}");
    eprintln!("the service says: {}", err.trim());
    common::remove_shm_files(&prefix);
}

#[test]
fn two_users_serve_side_by_side_under_their_own_roots() {
    let Some(_probe) = probe_user("own_roots") else { return };
    // this user's instance on the default root, the other user's under its own directory
    let svc = ServiceProcess::start("perm-side", 8);
    let prefix = common::unique_prefix("perm-probe");
    let root = format!("/tmp/covrank-probe-root-{}", std::process::id());
    let exe = covrank_exe();
    let scenario = common::scenario();
    let script = format!(
        "export COVRANK_IPC_ROOT={root} RUST_LOG=warn; {exe} serve --scenario {} --prefix {prefix} & pid=$!; \
         timeout 5 {exe} watch --prefix {prefix} > {root}.watch 2>&1; kill -TERM $pid; wait $pid; echo served=$?; cat {root}.watch",
        scenario.display()
    );
    let o = as_probe(&script);
    let out = String::from_utf8_lossy(&o.stdout);
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_file(format!("{root}.watch"));
    assert!(out.contains("served=0"), "the other user's service: {out} {}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("descriptor") || out.contains("ranking"), "the other user's monitor saw nothing: {out}");
    // and this user's instance is untouched
    let mut c = svc.client();
    let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    std::thread::sleep(Duration::from_millis(10));
    common::remove_shm_files(&prefix);
}
