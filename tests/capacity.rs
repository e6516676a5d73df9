//! Bounded resources, refused with clear answers: an add beyond `--max-observations` or beyond
//! the memory budget (`--max-state-mb`) is answered `ERR_CAPACITY` (field `id`) and changes
//! nothing, also for a service under a 4 GiB address-space limit flooded with overlapping
//! observations; `--top-k` above its cap is one CLI error naming the cap and the /dev/shm it
//! would map.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use covrank_component::client::{Client, ClientConfig, Observation};
use covrank_ipc_types::{self as wire, ErrorCode};

mod common;
use common::{ServiceProcess, T};

/// Live observations of a ranking header.
fn live(h: &wire::RankingHeader) -> u32 {
    h.requested + h.pending + h.committed + h.executed
}

fn navcam_at(c: &Client, id: u32, x: f64, y: f64) -> Observation {
    let instrument = c.instrument("navcam").expect("navcam");
    Observation { id, instrument, x, y, azimuth_deg: 0.0, cost: 1.0 }
}

#[test]
fn an_add_beyond_the_observation_cap_is_refused_and_changes_nothing() {
    common::pin_host();
    let svc = ServiceProcess::start_with(common::unique_prefix("cap-count"), 8, &["--max-observations", "10"]);
    let mut c = svc.client();
    let before = c.full_ranking(T).expect("full");
    assert_eq!(live(&before.header), 8, "the scenario's observations");
    for id in [500, 501] {
        let (a, _) = c.call(|c| c.add(&navcam_at(c, id, 10.0 + f64::from(id - 500), 20.0)), T).expect("answered");
        assert_eq!(a.code, wire::OK);
    }
    let full = c.full_ranking(T).expect("full");
    let (a, r) = c.call(|c| c.add(&navcam_at(c, 502, 30.0, 20.0)), T).expect("answered");
    assert_eq!((a.error_code(), a.field_name_str()), (Ok(ErrorCode::Capacity), "id"));
    assert!(r.is_none());
    let now = c.full_ranking(T).expect("full");
    assert_eq!(live(&now.header), 10);
    assert_eq!((&now.requested, &now.pending), (&full.requested, &full.pending), "nothing changed");
    // a withdrawal makes room again
    let (a, _) = c.call(|c| c.withdraw(500), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    let (a, _) = c.call(|c| c.add(&navcam_at(c, 502, 30.0, 20.0)), T).expect("answered");
    assert_eq!(a.code, wire::OK);
}

/// `covrank serve` under `ulimit -v 4194304`, killed and its /dev/shm files removed on drop.
struct LimitedService {
    prefix: String,
    child: Child,
}

impl LimitedService {
    fn start(extra: &[&str]) -> Self {
        let prefix = common::unique_prefix("cap-budget");
        let child = Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 4194304 && exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_covrank"))
            .args(["serve", "--mode", "sleep", "--prefix", &prefix, "--scenario"])
            .arg(common::scenario())
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .expect("sh runs");
        Self { prefix, child }
    }

    /// Resident set of the service, kB (Linux).
    fn rss_kb(&self) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches(" kB").parse().ok())
    }
}

impl Drop for LimitedService {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        common::remove_shm_files(&self.prefix);
    }
}

#[test]
fn a_flood_of_overlapping_observations_meets_the_memory_budget_under_a_4_gib_limit() {
    common::pin_host();
    let svc = LimitedService::start(&["--max-state-mb", "64", "--max-observations", "100000"]);
    let mut cfg = ClientConfig::new(&svc.prefix);
    cfg.connect_timeout = Duration::from_secs(30);
    let mut c = Client::connect(cfg).expect("connects");
    let (rows, cols, cell) = c.grid_shape();
    let (w, h) = (cols as f64 * cell, rows as f64 * cell);
    let origin = (c.descriptor().origin_x, c.descriptor().origin_y);
    // navcam panoramas on a lattice over the whole site, every one overlapping hundreds
    let mut refused = None;
    let mut accepted = 0u32;
    for k in 0..20_000u32 {
        let (i, j) = (f64::from(k % 97), f64::from((k / 97) % 97));
        let x = origin.0 + 0.5 + (i * 0.49) % (w - 1.0);
        let y = origin.1 - 0.5 - (j * 0.49 + f64::from(k / 9409) * 0.17) % (h - 1.0);
        let (a, _) = c.call(|c| c.add(&navcam_at(c, 10_000 + k, x, y)), T).expect("answered");
        match a.error_code() {
            Ok(ErrorCode::Ok) => accepted += 1,
            Ok(ErrorCode::Capacity) => {
                refused = Some((k, x, y));
                break;
            }
            Ok(ErrorCode::UnknownGround) => {}
            other => panic!("add {k}: {other:?} {}", a.field_name_str()),
        }
    }
    let (k, x, y) = refused.expect("the budget refuses an add before 20 000 observations");
    let rss = svc.rss_kb();
    eprintln!("budget of 64 MiB met after {accepted} adds (add {k} refused); service RSS {rss:?} kB");
    let before = c.full_ranking(T).expect("the service still serves");
    let (a, _) = c.call(|c| c.add(&navcam_at(c, 9_999, x, y)), T).expect("answered");
    assert_eq!(a.error_code(), Ok(ErrorCode::Capacity), "still refused");
    let after = c.full_ranking(T).expect("served");
    assert_eq!(live(&after.header), live(&before.header), "nothing changed");
    assert_eq!(after.header.pending_score.to_bits(), before.header.pending_score.to_bits());
    // a schedule is no add: it still applies
    let id = after.requested[0].id;
    let (a, _) = c.call(|c| c.schedule(id), T).expect("answered");
    assert_eq!(a.code, wire::OK);
}

#[test]
fn top_k_above_its_cap_is_one_clear_error_naming_the_cap_and_the_memory() {
    for limited in [false, true] {
        let mut cmd = if limited {
            let mut c = Command::new("sh");
            c.arg("-c").arg("ulimit -v 4194304 && exec \"$0\" \"$@\"").arg(env!("CARGO_BIN_EXE_covrank"));
            c
        } else {
            common::covrank_command()
        };
        let prefix = common::unique_prefix("cap-topk");
        let out = cmd
            .args(["serve", "--top-k", "1000000", "--prefix", &prefix, "--scenario"])
            .arg(common::scenario())
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.matches("--top-k 1000000 is above the cap of 10000").count(), 1, "{stderr}");
        assert!(stderr.contains("1310 MB of /dev/shm"), "{stderr}");
        assert!(common::shm_files(&prefix).is_empty(), "nothing created in /dev/shm");
    }
    let out = common::covrank(&["serve", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--state-dir", "--fsync", "--snapshot-every", "--max-observations", "--max-state-mb"] {
        assert!(help.contains(flag), "{flag} in serve --help");
    }
}
