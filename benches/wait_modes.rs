//! What each wait mode costs: latency and CPU time, idle and under a steady event rate.
//!
//! A rover's CPU is shared, so a wait mode is a trade between the event -> ranking round trip and
//! the CPU the service burns while nothing happens. For each combination of the service's mode
//! (`covrank serve --mode sleep | spin-sleep | spin`) and the host's wait (sleep on the `wake/host`
//! listener, or spin), on the same scenario:
//!
//! * **idle**: the CPU time the service and the host spend per second of wall time while the host
//!   is connected and sends nothing;
//! * **rate**: the host sends one event every `1 / rate` seconds (default 100 Hz) and waits for
//!   its answer, the ranking and the coverage views; the round trip's percentiles and the CPU time
//!   per second of both processes;
//! * **back to back**: the host sends the next event as soon as the last one is answered.
//!
//! CPU time is read from `/proc/<pid>/schedstat` (nanoseconds on a CPU), for the service process
//! and the host's own thread; 100 % is one core.
//!
//! `cargo bench --bench wait_modes` prints a markdown table. `COVRANK_WAIT_RATE_HZ` (100),
//! `COVRANK_WAIT_SECONDS` (3, the length of the idle and rate phases), `COVRANK_WAIT_SIZE` (96)
//! and `COVRANK_WAIT_OBS` (8) pick the load; `COVRANK_WAIT_SPIN_US` sets the spin-sleep budget
//! passed as `--spin-window-us`; `COVRANK_WAIT_KEYFRAME_MS` the keyframe interval passed as
//! `--keyframe-ms` (0: none).
#![allow(clippy::print_stdout)]

use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, WaitMode};
use covrank_component::transport::remove_shm_files;
use hdrhistogram::Histogram;

#[path = "common/round_trip.rs"]
mod round_trip;
use round_trip::{histogram, pin, requested_ids, start_service, us, write_scenario};

/// Nanoseconds spent on a CPU by the process or thread whose `/proc` directory this is.
fn cpu_ns(proc_dir: &str) -> u64 {
    std::fs::read_to_string(format!("{proc_dir}/schedstat"))
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

/// The CPU share of one core used by a process or thread over a wall-time span.
struct CpuMeter {
    dir: String,
    cpu0: u64,
    wall0: Instant,
}

impl CpuMeter {
    fn start(dir: String) -> Self {
        let cpu0 = cpu_ns(&dir);
        Self { dir, cpu0, wall0: Instant::now() }
    }

    /// Percent of one core since `start`.
    fn percent(&self) -> f64 {
        let cpu = cpu_ns(&self.dir).saturating_sub(self.cpu0) as f64;
        100.0 * cpu / self.wall0.elapsed().as_nanos().max(1) as f64
    }
}

/// One event -> answer + ranking + coverage round trip (schedule on even k, unschedule on odd).
fn round_trip(client: &mut Client, ids: &[u32], k: usize) -> Duration {
    let id = ids[(k / 2) % ids.len()];
    let t = Duration::from_secs(30);
    let t0 = Instant::now();
    let (answer, ranking) =
        client.call(|c| if k.is_multiple_of(2) { c.schedule(id) } else { c.unschedule(id) }, t).expect("round trip");
    let ranking = ranking.expect("a ranking");
    client.wait_coverage(&ranking.header, t).expect("coverage");
    let dt = t0.elapsed();
    assert_eq!(answer.code, covrank_ipc_types::OK, "{answer:?}");
    dt
}

struct Figures {
    idle_service: f64,
    idle_host: f64,
    rate: Histogram<u64>,
    rate_service: f64,
    rate_host: f64,
    back_to_back: Histogram<u64>,
}

fn measure(
    scenario: &std::path::Path,
    ids: &[u32],
    instance: &str,
    (mode, host_wait): (&str, WaitMode),
    spin_us: Option<u64>,
    phase: Duration,
    rate_hz: f64,
) -> Figures {
    let spin = spin_us.map(|us| us.to_string());
    let mut extra: Vec<&str> = match (&spin, mode) {
        (Some(us), "spin-sleep") => vec!["--spin-window-us", us],
        _ => vec![],
    };
    let keyframe_ms = std::env::var("COVRANK_WAIT_KEYFRAME_MS").ok();
    if let Some(ms) = &keyframe_ms {
        extra.extend(["--keyframe-ms", ms]);
    }
    let service = start_service(scenario, instance, mode, &extra);
    pin(1);
    let service_dir = format!("/proc/{}", service.child.id());
    let host_dir = "/proc/thread-self".to_owned();
    let mut cfg = ClientConfig::new(instance);
    cfg.connect_timeout = Duration::from_secs(600);
    cfg.wait = host_wait;
    // a spinning service polls its subscribers; the others sleep until notified
    cfg.notify_service = mode != "spin";
    let mut client = Client::connect(cfg).expect("connect");
    let t = Duration::from_secs(30);
    let first = client.full_ranking(t).expect("first ranking");
    client.wait_coverage(&first.header, t).expect("first coverage");
    // one running event count, so schedules and unschedules keep alternating across phases
    let mut k = 0;
    for _ in 0..200 {
        round_trip(&mut client, ids, k);
        k += 1;
    }

    // idle: connected, nothing sent (the host sleeps as a planner between decisions would)
    std::thread::sleep(Duration::from_millis(200));
    let (s, h) = (CpuMeter::start(service_dir.clone()), CpuMeter::start(host_dir.clone()));
    std::thread::sleep(phase);
    let (idle_service, idle_host) = (s.percent(), h.percent());

    // a steady rate
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut rate = histogram();
    let (s, h) = (CpuMeter::start(service_dir.clone()), CpuMeter::start(host_dir.clone()));
    let start = Instant::now();
    let mut sent: u32 = 0;
    while start.elapsed() < phase {
        let due = start + period * sent;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let _ = rate.record(round_trip(&mut client, ids, k).as_nanos() as u64);
        (k, sent) = (k + 1, sent + 1);
    }
    let (rate_service, rate_host) = (s.percent(), h.percent());

    // back to back
    let mut back_to_back = histogram();
    for _ in 0..3_000 {
        let _ = back_to_back.record(round_trip(&mut client, ids, k).as_nanos() as u64);
        k += 1;
    }
    drop(client);
    drop(service);
    Figures { idle_service, idle_host, rate, rate_service, rate_host, back_to_back }
}

fn env<T: std::str::FromStr>(var: &str) -> Option<T> {
    std::env::var(var).ok().and_then(|v| v.parse().ok())
}

fn main() {
    let rate_hz: f64 = env("COVRANK_WAIT_RATE_HZ").unwrap_or(100.0);
    let phase = Duration::from_secs_f64(env("COVRANK_WAIT_SECONDS").unwrap_or(3.0));
    let size: usize = env("COVRANK_WAIT_SIZE").unwrap_or(96);
    let n: usize = env("COVRANK_WAIT_OBS").unwrap_or(8);
    let spin_us: Option<u64> = env("COVRANK_WAIT_SPIN_US");
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("covrank-wait-modes-{pid}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scenario = write_scenario(&dir, size, n);
    let ids = requested_ids(&scenario);
    assert!(!ids.is_empty(), "the scenario has no requested observation");
    println!("{size}^2 cells, {n} observations; rate {rate_hz} Hz; CPU in % of one core (service / host)\n");
    println!(
        "| service mode | host wait | idle CPU | {rate_hz} Hz p50 µs | {rate_hz} Hz p99 µs | {rate_hz} Hz CPU | back-to-back p50 µs | p99 µs |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let combos = [
        ("sleep", WaitMode::Sleep),
        ("spin-sleep", WaitMode::Sleep),
        ("spin-sleep", WaitMode::Spin),
        ("spin", WaitMode::Sleep),
        ("spin", WaitMode::Spin),
    ];
    for (mode, wait) in combos {
        let instance = format!("bench-wait-{mode}-{wait:?}-{pid}").to_lowercase();
        let f = measure(&scenario, &ids, &instance, (mode, wait), spin_us, phase, rate_hz);
        remove_shm_files(&instance);
        println!(
            "| {mode} | {} | {:.1} / {:.1} | {:.1} | {:.1} | {:.1} / {:.1} | {:.1} | {:.1} |",
            format!("{wait:?}").to_lowercase(),
            f.idle_service,
            f.idle_host,
            us(&f.rate, 0.5),
            us(&f.rate, 0.99),
            f.rate_service,
            f.rate_host,
            us(&f.back_to_back, 0.5),
            us(&f.back_to_back, 0.99),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
