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
    /// the host's read of its view of P right after (every [`VIEW_READ_EVERY`]th event):
    /// writing the window taken into the grid, ns
    pub view_read: Option<u64>,
    /// cells of the changed window of P the ranking carried (0: none)
    pub pending_window_cells: u64,
}

/// Every how many events the host reads its view of P right after the round trip.
pub const VIEW_READ_EVERY: usize = 8;

/// How long a bench host waits for any one answer, ranking or view before it fails.
const WAIT: Duration = Duration::from_secs(30);

/// A host pinned to core 1, connected to a running instance, that sends the events of
/// [`nth_event`] in turn and takes each one's event -> ranking -> coverage round trip: it waits
/// in its wait mode (notifying the service after each send when asked to) for the answer, the
/// ranking that reflects it and its view of E and P at the ranking's versions.
pub struct HostLoop {
    client: Client,
    ids: Vec<u32>,
    next: usize,
}

impl HostLoop {
    /// Connects to `instance` and waits for its first full ranking and coverage.
    pub fn connect(instance: &str, wait: WaitMode, notify_service: bool, ids: &[u32]) -> Self {
        pin(1);
        let mut cfg = ClientConfig::new(instance);
        cfg.connect_timeout = Duration::from_secs(600);
        cfg.wait = wait;
        cfg.notify_service = notify_service;
        let mut client = Client::connect(cfg).expect("connect");
        let t = WAIT;
        let first = client.full_ranking(t).expect("first ranking");
        client.wait_coverage(&first.header, t).expect("first coverage");
        Self { client, ids: ids.to_vec(), next: 0 }
    }

    /// The number in [`nth_event`]'s order of the event the next round trip sends.
    pub fn next_event(&self) -> usize {
        self.next
    }

    /// The next `n` round trips, in event order: each one's nanoseconds and the service's times
    /// of the event from its ranking.
    pub fn run(&mut self, n: usize) -> Vec<RoundTrip> {
        let t = WAIT;
        let mut times = Vec::with_capacity(n);
        for _ in 0..n {
            let event = nth_event(&self.ids, self.next);
            self.next += 1;
            let client = &mut self.client;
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
            // every 8th event the host reads P at once: the client writes the window it took
            // into its grid then (otherwise in the host's next wait), timed apart
            let view_read = self.next.is_multiple_of(VIEW_READ_EVERY).then(|| {
                let t = Instant::now();
                let seen = client.coverage_view(wire::Matrix::Pending).map(|v| v.header().version);
                assert!(seen >= Some(ranking.header.pending_version), "the view is at the ranking's version");
                t.elapsed().as_nanos() as u64
            });
            let h = &ranking.header;
            times.push(RoundTrip {
                total: dt.as_nanos() as u64,
                service: h.service_ns,
                engine: h.engine_ns,
                view_read,
                pending_window_cells: h
                    .window(wire::Matrix::Pending)
                    .map_or(0, |w| u64::from(w.rows) * u64::from(w.cols)),
            });
        }
        times
    }
}

/// Round trips of a [`HostLoop`] against the running instance `instance`: `warmup` untimed, then
/// `iters` (event `warmup + k` of [`nth_event`] is sample `k`).
pub fn client_round_trips(
    instance: &str,
    wait: WaitMode,
    notify_service: bool,
    ids: &[u32],
    iters: usize,
    warmup: usize,
) -> Vec<RoundTrip> {
    let mut host = HostLoop::connect(instance, wait, notify_service, ids);
    host.run(warmup);
    host.run(iters)
}

/// A `covrank serve` child; dropping it stops it (SIGTERM, then SIGKILL after 5 s) and removes
/// its /dev/shm files.
pub struct Service {
    /// the process
    pub child: Child,
    /// its instance prefix
    pub instance: String,
}

impl Service {
    /// Stops the process (SIGSTOP) and waits until it no longer runs: its core is free.
    pub fn pause(&self) {
        self.signal("-STOP");
        let stat = format!("/proc/{}/stat", self.child.id());
        let start = Instant::now();
        // the state follows the command name, in parentheses: "T" once stopped
        while std::fs::read_to_string(&stat)
            .ok()
            .and_then(|s| s.rsplit_once(") ").map(|(_, rest)| !rest.starts_with('T')))
            .unwrap_or(false)
            && start.elapsed() < Duration::from_secs(5)
        {
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Lets a paused process run again (SIGCONT).
    pub fn resume(&self) {
        self.signal("-CONT");
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill").arg(sig).arg(self.child.id().to_string()).status().is_ok_and(|s| s.success());
        assert!(ok, "kill {sig} {}", self.child.id());
    }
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
