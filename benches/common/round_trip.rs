//! What the round-trip benches (`benches/latency.rs`, `benches/socket.rs`,
//! `benches/wait_modes.rs`) share: pinning, histograms, the bench site, a `covrank serve` child,
//! the cycle of events and the host's event -> ranking -> coverage loop over a covrank client.
#![allow(dead_code)] // each bench uses a part

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, WaitMode};
use covrank_component::engine::{EngineConfig, Event, ObsState, Scenario};
use covrank_component::transport::stop_service_process;
use covrank_ipc_types as wire;
use hdrhistogram::Histogram;

/// Pins the calling thread to `core` (when the machine has it).
pub fn pin(core: usize) {
    if core_affinity::get_core_ids().is_some_and(|ids| ids.len() > core) {
        core_affinity::set_for_current(core_affinity::CoreId { id: core });
    }
}

/// A histogram of nanoseconds, 1 ns to 10 s, three significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("histogram bounds")
}

/// The `q` quantile of `h`, microseconds.
pub fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1000.0
}

/// The k-th event of a run: schedule then unschedule each requested id in turn.
pub fn nth_event(ids: &[u32], k: usize) -> Event {
    let id = ids[(k / 2) % ids.len()];
    if k.is_multiple_of(2) { Event::Schedule(id) } else { Event::Unschedule(id) }
}

/// A histogram of `samples` (nanoseconds).
pub fn to_histogram(samples: &[u64]) -> Histogram<u64> {
    let mut h = histogram();
    for &ns in samples {
        let _ = h.record(ns.max(1));
    }
    h
}

/// One event -> ranking -> coverage round trip as the host saw it, with the service's own
/// account of it from the ranking header (nanoseconds).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoundTrip {
    /// the host's round trip: send, answer, ranking, its view of E and P at the ranking
    pub total: u64,
    /// [`wire::RankingHeader::service_ns`]: message taken off its stream -> ranking ready
    pub service: u64,
    /// [`wire::RankingHeader::engine_ns`]: the engine's part of `service`
    pub engine: u64,
}

/// Event -> ranking -> coverage round trips of a host pinned to core 1 against the running
/// instance `instance`: the host waits in `wait` mode (notifying the service after each send
/// when `notify_service`) for the answer, the ranking that reflects it and its view of E and P
/// at the ranking's versions. Each round trip after the first `warmup`, in event order (event
/// `warmup + k` of [`nth_event`] is sample `k`): its nanoseconds and the service's times of the
/// event from its ranking.
pub fn client_round_trips(
    instance: &str,
    wait: WaitMode,
    notify_service: bool,
    ids: &[u32],
    iters: usize,
    warmup: usize,
) -> Vec<RoundTrip> {
    pin(1);
    let mut cfg = ClientConfig::new(instance);
    cfg.connect_timeout = Duration::from_secs(600);
    cfg.wait = wait;
    cfg.notify_service = notify_service;
    let mut client = Client::connect(cfg).expect("connect");
    let t = Duration::from_secs(30);
    let first = client.full_ranking(t).expect("first ranking");
    client.wait_coverage(&first.header, t).expect("first coverage");
    let mut times = Vec::with_capacity(iters);
    for i in 0..iters + warmup {
        let event = nth_event(ids, i);
        let t0 = Instant::now();
        let (answer, ranking) = client
            .call(
                |c| match &event {
                    Event::Unschedule(id) => c.unschedule(*id),
                    Event::Schedule(id) => c.schedule(*id),
                    _ => unreachable!("the runs schedule and unschedule only"),
                },
                t,
            )
            .expect("round trip");
        let ranking = ranking.expect("a ranking");
        client.wait_coverage(&ranking.header, t).expect("coverage");
        let dt = t0.elapsed();
        assert_eq!(answer.code, wire::OK, "{answer:?}");
        if i >= warmup {
            let h = &ranking.header;
            times.push(RoundTrip { total: dt.as_nanos() as u64, service: h.service_ns, engine: h.engine_ns });
        }
    }
    times
}

/// A `covrank serve` child; dropping it stops it (SIGTERM, then SIGKILL after 5 s) and removes
/// its /dev/shm files.
pub struct Service {
    /// the process
    pub child: Child,
    /// its instance prefix
    pub instance: String,
}

impl Drop for Service {
    fn drop(&mut self) {
        stop_service_process(&mut self.child, &self.instance);
    }
}

/// Starts `covrank serve` on `scenario` as instance `instance` in `mode`, pinned to core 0, with
/// top-K 32 and the `extra` arguments.
pub fn start_service(scenario: &std::path::Path, instance: &str, mode: &str, extra: &[&str]) -> Service {
    let exe = env!("CARGO_BIN_EXE_covrank");
    let mut cmd = Command::new("taskset");
    cmd.args(["-c", "0", exe, "serve", "--prefix", instance, "--mode", mode, "--top-k", "32"])
        .arg("--scenario")
        .arg(scenario)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    cmd.args(extra);
    let child = cmd.spawn().expect("spawn covrank serve");
    Service { child, instance: instance.to_owned() }
}

/// A site: synthetic craters of `size`^2 cells of 0.5 m, `n` navcam observations uniformly
/// inside it (a 30 % share pending), written as a scenario file. Returns the file.
pub fn write_scenario(dir: &std::path::Path, size: usize, n: usize) -> std::path::PathBuf {
    use rand::{Rng, SeedableRng};
    let cell = 0.5;
    let side = size as f64 * cell;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64 ^ size as u64);
    let mut s = format!(
        "[terrain]\ndem = \"synthetic:craters?seed=7&size={size}&cell={cell}\"\n\n\
         [[instrument]]\nname = \"navcam\"\nmast_height = 1.5\nfov_deg = 360.0\n\
         r0 = 0.6\nr1 = 6.0\nq1 = 0.5\nr2 = 9.0\nq_spread = 0.2\n"
    );
    for id in 1..=n {
        let (x, y) = (rng.random::<f64>() * side, rng.random::<f64>() * side);
        let state = if rng.random::<f64>() < 0.3 { "pending" } else { "requested" };
        s.push_str(&format!(
            "\n[[observation]]\nid = {id}\ninstrument = \"navcam\"\nx = {x}\ny = {y}\nstate = \"{state}\"\n"
        ));
    }
    let path = dir.join(format!("site-{size}-{n}.toml"));
    std::fs::write(&path, s).expect("write the scenario");
    path
}

/// The requested ids of a scenario (the events cycle through them).
pub fn requested_ids(scenario: &std::path::Path) -> Vec<u32> {
    let engine = Scenario::load(scenario).expect("scenario").build(&EngineConfig::default()).expect("engine");
    engine.observations().into_iter().filter(|(_, s)| *s == ObsState::Requested).map(|(o, _)| o.id).collect()
}
