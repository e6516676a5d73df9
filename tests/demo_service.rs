//! `covrank demo` over iceoryx2: the demo starts `covrank serve` as a child process and plans
//! through the IPC client. The same mission in-process must come out identical (same engine,
//! same seed, same events), and the service must leave nothing in /dev/shm.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("covrank-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn demo(out: &PathBuf, extra: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_covrank"))
        .args(["demo", "--quick", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("covrank runs");
    assert!(o.status.success(), "demo {extra:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json")
}

#[test]
fn the_demo_over_the_service_matches_the_in_process_run() {
    let (a, b) = (temp_dir("demo-svc"), temp_dir("demo-inproc"));
    let over_ipc = demo(&a, &[]);
    let local = demo(&b, &["--in-process"]);
    assert!(over_ipc["transport"].as_str().is_some_and(|t| t.starts_with("iceoryx2")), "{}", over_ipc["transport"]);
    assert_eq!(local["transport"], "in-process");
    assert_eq!(over_ipc["executed_ids"], local["executed_ids"]);
    assert_eq!(over_ipc["final_states"], local["final_states"]);
    let (x, y) = (over_ipc["coverage_true_terrain"].as_f64(), local["coverage_true_terrain"].as_f64());
    assert!(x.is_some() && x == y, "{x:?} vs {y:?}");
    assert_eq!(over_ipc["planner"]["events_refused"].as_u64(), Some(0));
    let prefix = over_ipc["service_prefix"].as_str().expect("service prefix").to_string();
    let left = covrank_component::transport::shm_files(&prefix);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}
