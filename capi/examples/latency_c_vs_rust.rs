//! Event -> ranking -> coverage round trips of a C host (through libcovrank) against the Rust
//! client's, in the same run, alternated round by round on the same spinning service, medians
//! side by side.
//!
//! ```text
//! cmake -S host_example -B build-release -DCOVRANK_CARGO_PROFILE=release
//! cmake --build build-release --target latency
//! ```
//! (the `latency` target runs `cargo run --release -p covrank-capi --example latency_c_vs_rust --
//! <covrank_latency_c> <covrank>`). Rows as `benches/latency.rs`'s client rows: 96^2 cells with 8
//! observations and 512^2 with 1 000 (`COVRANK_SIZES` = "96:8,512:1000"), `COVRANK_ROUNDS`
//! rounds (default 6) of `COVRANK_ITERS` round trips (default 2 000) per side. The service is
//! pinned to CPU 0, both hosts to CPU 1. Each round trip schedules or unschedules one of the
//! requested observations of the first full ranking (in turn), waits for its answer and ranking,
//! then until E and P have caught up.
#![allow(clippy::print_stdout)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, WaitMode};
use covrank_component::transport::stop_service_process;
use hdrhistogram::Histogram;

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("histogram bounds")
}

/// A seeded site like benches/latency.rs's: synthetic craters of `size`^2 cells of 0.5 m, `n`
/// navcam observations (about 30 % pending). Positions from a splitmix64 stream.
fn write_scenario(dir: &Path, size: usize, n: usize) -> PathBuf {
    let mut state = (n as u64) ^ ((size as u64) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let side = size as f64 * 0.5;
    let mut s = format!(
        "[terrain]\ndem = \"synthetic:craters?seed=7&size={size}&cell=0.5\"\n\n[[instrument]]\nname = \"navcam\"\n\
         mast_height = 1.5\nfov_deg = 360.0\nr0 = 0.6\nr1 = 6.0\nq1 = 0.5\nr2 = 9.0\nq_spread = 0.2\n"
    );
    for id in 1..=n {
        let (x, y) = (next() * side, next() * side);
        let state = if next() < 0.3 { "pending" } else { "requested" };
        s.push_str(&format!(
            "\n[[observation]]\nid = {id}\ninstrument = \"navcam\"\nx = {x}\ny = {y}\nstate = \"{state}\"\n"
        ));
    }
    let path = dir.join(format!("site-{size}-{n}.toml"));
    std::fs::write(&path, s).expect("write the scenario");
    path
}

struct Service {
    child: Child,
    instance: String,
}

impl Drop for Service {
    fn drop(&mut self) {
        stop_service_process(&mut self.child, &self.instance);
    }
}

fn rust_round(instance: &str, iters: usize, warmup: usize, h: &mut Histogram<u64>) {
    let mut cfg = ClientConfig::new(instance);
    cfg.connect_timeout = Duration::from_secs(600);
    cfg.wait = WaitMode::Spin;
    cfg.notify_service = false;
    let mut client = Client::connect(cfg).expect("connect");
    let t = Duration::from_secs(30);
    let first = client.full_ranking(t).expect("first ranking");
    client.wait_coverage(&first.header, t).expect("first coverage");
    let ids: Vec<u32> = first.requested.iter().map(|e| e.id).collect();
    assert!(!ids.is_empty(), "no requested observations");
    for k in 0..iters + warmup {
        let id = ids[(k / 2) % ids.len()];
        let t0 = Instant::now();
        let seq = if k % 2 == 0 { client.schedule(id) } else { client.unschedule(id) }.expect("send");
        let answer = client.wait_answer(seq, t).expect("answer");
        Client::accepted(&answer).expect("accepted");
        let ranking = client.wait_ranking(seq, false, t).expect("ranking");
        client.wait_coverage(&ranking.header, t).expect("coverage");
        let dt = t0.elapsed();
        if k >= warmup {
            let _ = h.record(dt.as_nanos() as u64);
        }
    }
}

fn c_round(c_host: &Path, instance: &str, iters: usize, warmup: usize, h: &mut Histogram<u64>) {
    let out = Command::new(c_host)
        .args([instance, &iters.to_string(), &warmup.to_string()])
        .stderr(Stdio::inherit())
        .output()
        .expect("run the C host");
    assert!(out.status.success(), "the C host failed: {}", out.status);
    let text = String::from_utf8_lossy(&out.stdout);
    for ns in text.lines().filter_map(|l| l.trim().parse::<u64>().ok()) {
        let _ = h.record(ns);
    }
}

fn env_usize(var: &str, default: usize) -> usize {
    std::env::var(var).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1e3
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (Some(c_host), Some(covrank)) = (args.next(), args.next()) else {
        eprintln!("usage: latency_c_vs_rust <covrank_latency_c> <covrank>");
        std::process::exit(2);
    };
    let (c_host, covrank) = (PathBuf::from(c_host), PathBuf::from(covrank));
    let rounds = env_usize("COVRANK_ROUNDS", 6);
    let iters = env_usize("COVRANK_ITERS", 2_000);
    let warmup = iters / 10;
    let sizes = std::env::var("COVRANK_SIZES").unwrap_or_else(|_| "96:8,512:1000".to_owned());
    let dir = std::env::temp_dir().join(format!("covrank-latency-c-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    if core_affinity::get_core_ids().is_some_and(|ids| ids.len() > 1) {
        core_affinity::set_for_current(core_affinity::CoreId { id: 1 });
    }
    println!(
        "| grid | observations | Rust client p50 (us) | C host p50 (us) | C / Rust | Rust p99 | C p99 | samples per side |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for spec in sizes.split(',') {
        let (size, n) = spec.split_once(':').expect("size:observations");
        let (size, n): (usize, usize) = (size.parse().expect("size"), n.parse().expect("observations"));
        let scenario = write_scenario(&dir, size, n);
        let instance = format!("latc_{}_{size}_{n}", std::process::id());
        let child = Command::new("taskset")
            .args(["-c", "0"])
            .arg(&covrank)
            .args([
                "-q",
                "serve",
                "--prefix",
                &instance,
                "--mode",
                "spin",
                "--top-k",
                "32",
                "--no-notify",
                "--scenario",
            ])
            .arg(&scenario)
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn covrank serve");
        let _service = Service { child, instance: instance.clone() };
        let (mut rust, mut c) = (histogram(), histogram());
        for round in 0..rounds {
            // alternate which side goes first, so neither always runs on a warmer service
            if round % 2 == 0 {
                rust_round(&instance, iters, warmup, &mut rust);
                c_round(&c_host, &instance, iters, warmup, &mut c);
            } else {
                c_round(&c_host, &instance, iters, warmup, &mut c);
                rust_round(&instance, iters, warmup, &mut rust);
            }
        }
        println!(
            "| {size}^2 | {n} | {:.2} | {:.2} | {:.3} | {:.2} | {:.2} | {} |",
            us(&rust, 0.5),
            us(&c, 0.5),
            us(&c, 0.5) / us(&rust, 0.5),
            us(&rust, 0.99),
            us(&c, 0.99),
            rust.len()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
