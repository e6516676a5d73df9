//! Latency harness (percentiles, not means) at the user's scale: the raw iceoryx2 ping-pong
//! floor, the in-process engine and the event -> ranking round trip through `covrank serve`,
//! measured in the same run, on 96^2, 512^2 and 2048^2 grids with 8, 1 000 and 10 000
//! observations.
//!
//! * floor: a thread pinned to core 1 and a partner pinned to core 0, busy-spinning, a 56-byte
//!   event out and a 64-byte answer back over plain iceoryx2 publish-subscribe (no covrank code).
//! * engine floor: the same, but the partner runs the row's engine events on its own engine
//!   between each event and its answer, timed: the round trip beyond that engine time is what
//!   raw iceoryx2 costs a host whose answers come from this engine (after a long event the
//!   transport's state on both sides, and the host's, are out of cache; the floor, taken back to
//!   back, never sees that).
//! * engine: the same scenario built in process; per event what the service does besides the
//!   transport: apply, suggestions, top-K rankings, upper bound.
//! * service: `covrank serve` on that scenario as a child pinned to core 0, the host pinned to
//!   core 1; the host schedules and unschedules requested observations in turn (cycling through
//!   them, each event applied by the engine) and waits for its answer, the ranking that reflects
//!   it and its view of E and P at the ranking's versions (the changed windows taken out of
//!   shared memory; the client writes them into its grids in the host's next wait, while the
//!   service works, or when the host reads a view: `taken -> grid` below). Modes: spin
//!   (both sides busy-poll, no notifications; every size), spin-sleep and sleep (the smallest
//!   site only).
//!
//! The engine runs on one thread in both: the service is pinned to core 0 and the host spins on
//! core 1, so the service has one core (`serve --threads 1`); an in-process engine left free to
//! put its large re-scores on the idle second core would do work the service cannot.
//!
//! A guest's vCPU placement, and the floor with it, moves by up to 3x within a run, so each
//! service row is measured in 10 blocks, each right after a block of 2 000 floor round trips and
//! one of the engine floor (as many round trips as the service's block) taken with the service
//! paused (SIGSTOP: core 0 is the floors' partners') and a few untimed events after it resumes.
//! The service's overhead is taken against its own engine: each ranking carries the service's
//! time on the event it answers and the engine's part of it
//! ([`service_ns`](covrank_ipc_types::RankingHeader::service_ns),
//! [`engine_ns`](covrank_ipc_types::RankingHeader::engine_ns)), so the overhead of an event is
//! (round trip - the service's engine time on it): no difference between two processes' engines
//! (heap layout, caches) enters it. Columns after the percentiles: the service's engine time
//! (median); the overhead (median over events, µs); its split into the service's time beyond
//! its engine (validation, journal, coverage windows, filling in the ranking) and the time
//! outside the service (the transport both ways and the host's own work: taking the ranking,
//! taking the windows); the floor of the row's blocks (median); overhead / floor,
//! the median over blocks of (the block's median overhead / its floor block's median) with the
//! lowest and highest block; the engine floor (median beyond its engine) and overhead / engine
//! floor likewise; and, against the in-process engine, the median over events of
//! (round trip of event k - in-process time of event k) over the row's floor (both runs apply the
//! same events in the same order from the same state, but two processes' engines differ by more
//! than the overhead at many observations); last, what the host's read of P right after an
//! event costs (every 8th event): the client writing the window it took into its grid, which a
//! host that does not read at once has done in its next wait; and the size of the changed window
//! of P the ranking carried (median, cells: the bounding box of the cells the event changed).
//!
//! `cargo bench --bench latency` prints a markdown table; `COVRANK_LATENCY_ITERS` scales the
//! sample counts, `COVRANK_LATENCY_SIZES=96,512` and `COVRANK_LATENCY_OBS=8,1000` pick rows.
#![allow(clippy::print_stdout)]

use std::sync::{Arc, Barrier};
use std::time::Instant;

use covrank_component::client::WaitMode;
use covrank_component::engine::{EngineConfig, Scenario, Threads};
use covrank_ipc_types::{self as wire, ServiceNames};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

#[path = "common/round_trip.rs"]
mod round_trip;
use round_trip::{HostLoop, RoundTrip, nth_event, pin, requested_ids, start_service, to_histogram, us, write_scenario};

use covrank_component::transport::remove_shm_files;

fn node(instance: &str) -> Node<ipc::Service> {
    let names = ServiceNames::new(instance).expect("instance name");
    let mut config = Config::default();
    config.global.prefix = FileName::new(names.global_prefix.as_bytes()).expect("prefix");
    NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node")
}

/// The two services of the floor measurement (ping: host -> partner, pong: back).
type FloorService<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

fn floor_services(node: &Node<ipc::Service>) -> (FloorService<wire::ObservationEvent>, FloorService<wire::Answer>) {
    let ping = node
        .service_builder(&ServiceName::new("floor/ping").expect("name"))
        .publish_subscribe::<wire::ObservationEvent>()
        .open_or_create()
        .expect("ping service");
    let pong = node
        .service_builder(&ServiceName::new("floor/pong").expect("name"))
        .publish_subscribe::<wire::Answer>()
        .open_or_create()
        .expect("pong service");
    (ping, pong)
}

/// What the floor's partner does between a ping and its pong.
enum PartnerWork {
    /// nothing: the transport alone (the floor)
    Nothing,
    /// the next event of [`nth_event`]'s order on its own engine of the row's scenario, as
    /// [`engine_event`] (the service's engine work, with raw iceoryx2 around it)
    Engine { scenario: std::path::PathBuf, ids: Vec<u32> },
}

/// Raw iceoryx2 pub-sub ping-pong, busy-spin: the host side on the calling thread (core 1) and
/// a partner thread pinned to core 0 that answers a block of pings when asked and sleeps in
/// between (leaving core 0 to the service, which is paused while the floor runs). The partner
/// does its [`PartnerWork`] between each ping and its pong and reports how long that took.
struct Floor {
    blocks: std::sync::mpsc::Sender<usize>,
    /// the partner's work per round trip of the block it finished (nanoseconds)
    done: std::sync::mpsc::Receiver<Vec<u64>>,
    partner: Option<std::thread::JoinHandle<()>>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, wire::ObservationEvent, ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, wire::Answer, ()>,
    _node: Node<ipc::Service>,
    sequence: u64,
}

impl Floor {
    fn new(instance: &str, work: PartnerWork) -> Self {
        let (blocks, block_rx) = std::sync::mpsc::channel::<usize>();
        let (done_tx, done) = std::sync::mpsc::channel();
        let ready = Arc::new(Barrier::new(2));
        let partner_ready = ready.clone();
        let inst = instance.to_owned();
        let partner = std::thread::spawn(move || {
            pin(0);
            let mut engine = match &work {
                PartnerWork::Nothing => None,
                PartnerWork::Engine { scenario, ids } => Some((one_thread_engine(scenario), ids.clone(), 0)),
            };
            let node = node(&inst);
            let (ping, pong) = floor_services(&node);
            let sub = ping.subscriber_builder().create().expect("subscriber");
            let publisher = pong.publisher_builder().create().expect("publisher");
            partner_ready.wait();
            while let Ok(n) = block_rx.recv() {
                if n == 0 {
                    break;
                }
                let mut work_ns = Vec::with_capacity(n);
                while work_ns.len() < n {
                    if let Ok(Some(s)) = sub.receive() {
                        let sequence = s.payload().sequence;
                        drop(s);
                        work_ns.push(engine.as_mut().map_or(0, |(engine, ids, k)| {
                            *k += 1;
                            engine_event(engine, ids, *k - 1)
                        }));
                        let _ = publisher.send_copy(wire::Answer { sequence, ..Default::default() });
                    } else {
                        core::hint::spin_loop();
                    }
                }
                let _ = done_tx.send(work_ns);
            }
        });
        let node = node(instance);
        let (ping, pong) = floor_services(&node);
        let publisher = ping.publisher_builder().create().expect("publisher");
        let subscriber = pong.subscriber_builder().create().expect("subscriber");
        ready.wait();
        // both sides connected before the first ping
        std::thread::sleep(std::time::Duration::from_millis(10));
        Self { blocks, done, partner: Some(partner), publisher, subscriber, _node: node, sequence: 0 }
    }

    /// `warmup` untimed round trips, then `n` timed ones: each one's nanoseconds beyond the
    /// partner's work (the round trip itself when the partner does nothing).
    fn block(&mut self, n: usize, warmup: usize) -> Vec<u64> {
        pin(1);
        self.blocks.send(n + warmup).expect("the floor's partner runs");
        let mut times = Vec::with_capacity(n);
        for _ in 0..n + warmup {
            self.sequence += 1;
            let ev =
                wire::ObservationEvent { sequence: self.sequence, kind: wire::EVENT_SCHEDULE, ..Default::default() };
            let t0 = Instant::now();
            while self.publisher.send_copy(ev).unwrap_or(0) == 0 {
                core::hint::spin_loop();
            }
            loop {
                if let Ok(Some(s)) = self.subscriber.receive()
                    && s.payload().sequence == self.sequence
                {
                    break;
                }
                core::hint::spin_loop();
            }
            times.push(t0.elapsed().as_nanos() as u64);
        }
        let work = self.done.recv().expect("the floor's partner finished the block");
        times.iter().zip(&work).skip(warmup).map(|(&t, &w)| t.saturating_sub(w)).collect()
    }
}

impl Drop for Floor {
    fn drop(&mut self) {
        let _ = self.blocks.send(0);
        if let Some(p) = self.partner.take() {
            let _ = p.join();
        }
    }
}

/// Blocks of round trips a row alternates with blocks of the floor.
const BLOCKS: usize = 10;
/// Round trips per floor block (after a tenth as many untimed).
const FLOOR_BLOCK: usize = 2_000;

/// A service row: round trips in [`BLOCKS`] blocks, each after a block of the floor and one of
/// the engine floor taken with the service paused (so all see the machine of the same moment)
/// and a few untimed events (the pause leaves caches as the floors left them).
struct Alternated {
    /// every timed round trip, with its event's number in [`nth_event`]'s order
    trips: Vec<(usize, RoundTrip)>,
    /// every floor round trip of the row's blocks (nanoseconds)
    floor: Vec<u64>,
    /// per block: median of (round trip - the service's engine) / median of its floor block
    ratios: Vec<f64>,
    /// every round trip of the engine floor's blocks beyond its partner's engine (nanoseconds)
    engine_floor: Vec<u64>,
    /// per block: median of (round trip - the service's engine) / median of its engine floor
    /// block
    engine_ratios: Vec<f64>,
}

/// The floors a service row's blocks alternate with.
struct Floors<'a> {
    /// the transport alone
    plain: &'a mut Floor,
    /// raw iceoryx2 round trips whose partner runs the row's engine events
    engine: &'a mut Floor,
}

/// event -> ranking -> coverage round trips through `covrank serve` in `mode`, alternated with the
/// `floors`: `warmup` untimed events first, then `iters` timed in [`BLOCKS`] blocks.
fn service(
    scenario: &std::path::Path,
    ids: &[u32],
    instance: &str,
    mode: &str,
    (iters, warmup): (usize, usize),
    floors: Floors<'_>,
) -> Alternated {
    let spin_host = mode != "sleep";
    // (one thread: the service has core 0, the host spins on core 1)
    let extra: &[&str] = if spin_host { &["--threads", "1", "--no-notify"] } else { &["--threads", "1"] };
    let svc = start_service(scenario, instance, mode, extra);
    let wait = if spin_host { WaitMode::Spin } else { WaitMode::Sleep };
    let mut host = HostLoop::connect(instance, wait, mode != "spin", ids);
    host.run(warmup);
    let (per_block, rewarm) = block_plan(iters);
    let mut out = Alternated {
        trips: Vec::new(),
        floor: Vec::new(),
        ratios: Vec::new(),
        engine_floor: Vec::new(),
        engine_ratios: Vec::new(),
    };
    for _ in 0..BLOCKS {
        svc.pause();
        let f = floors.plain.block(FLOOR_BLOCK, FLOOR_BLOCK / 10);
        let ef = floors.engine.block(per_block, rewarm.max(5));
        svc.resume();
        host.run(rewarm);
        let first = host.next_event();
        let trips = host.run(per_block);
        let overhead = median(trips.iter().map(|t| t.total as i64 - t.engine as i64));
        out.ratios.push(overhead / median(f.iter().map(|&x| x as i64)));
        out.engine_ratios.push(overhead / median(ef.iter().map(|&x| x as i64)));
        out.floor.extend(f);
        out.engine_floor.extend(ef);
        out.trips.extend(trips.into_iter().enumerate().map(|(k, t)| (first + k, t)));
    }
    out
}

/// A row of `iters` round trips in [`BLOCKS`] blocks: the timed round trips per block and the
/// untimed ones before each (after the pause).
fn block_plan(iters: usize) -> (usize, usize) {
    let per_block = iters.div_ceil(BLOCKS);
    (per_block, (per_block / 10).min(50))
}

/// Events a row's service run goes through (warm-up, and the untimed ones after each pause).
fn events_of_run(iters: usize, warmup: usize) -> usize {
    let (per_block, rewarm) = block_plan(iters);
    warmup + BLOCKS * (per_block + rewarm)
}

/// The row's engine built in process, on one thread (the service's `--threads 1`).
fn one_thread_engine(scenario: &std::path::Path) -> covrank_component::engine::CoverageEngine {
    Scenario::load(scenario).expect("scenario").build_with(&EngineConfig::default(), Threads::count(1)).expect("engine")
}

/// Event `k` of [`nth_event`]'s order on `engine` with what the service does after it besides
/// the transport: apply, suggestions, top-K rankings, upper bound. Its nanoseconds.
fn engine_event(engine: &mut covrank_component::engine::CoverageEngine, ids: &[u32], k: usize) -> u64 {
    let e = nth_event(ids, k);
    let t0 = Instant::now();
    engine.apply(&e).expect("applies");
    let _ = (engine.suggest_add(), engine.suggest_shed());
    let mut sink = 0.0;
    engine.ranked_entries(32, |e| sink += e.contribution);
    sink += engine.upper_bound(32) + engine.executed_score() + engine.pending_score();
    let ns = t0.elapsed().as_nanos() as u64;
    assert!(std::hint::black_box(sink).is_finite());
    ns
}

/// The same work without IPC (what the service does per event, minus transport and coverage
/// publication, [`engine_event`]): the nanoseconds of each of the first `n` events of
/// [`nth_event`]'s order.
fn engine_only(scenario: &std::path::Path, ids: &[u32], n: usize) -> Vec<u64> {
    let mut engine = one_thread_engine(scenario);
    pin(1);
    (0..n).map(|k| engine_event(&mut engine, ids, k)).collect()
}

/// The median of nanosecond values (NaN when there are none).
fn median(d: impl Iterator<Item = i64>) -> f64 {
    let mut d: Vec<i64> = d.collect();
    d.sort_unstable();
    d.get(d.len() / 2).map_or(f64::NAN, |&x| x as f64)
}

/// The median of `ratios` with the lowest and highest, as a table cell (sorts `ratios`).
fn median_and_range(ratios: &mut [f64]) -> String {
    ratios.sort_by(f64::total_cmp);
    match (ratios.first(), ratios.get(ratios.len() / 2), ratios.last()) {
        (Some(lo), Some(mid), Some(hi)) => format!("{mid:.2} ({lo:.2} - {hi:.2})"),
        _ => String::new(),
    }
}

/// A table row: the round trip's percentiles (µs), then `cells` as they are.
fn row(name: &str, h: &Histogram<u64>, cells: &[String]) {
    let mut all = [const { String::new() }; 11];
    for (cell, x) in all.iter_mut().zip(cells) {
        cell.clone_from(x);
    }
    println!(
        "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
        h.len(),
        us(h, 0.5),
        us(h, 0.99),
        us(h, 0.999),
        h.max() as f64 / 1000.0,
        all.join(" | "),
    );
}

fn list(var: &str, default: &[usize]) -> Vec<usize> {
    std::env::var(var)
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

fn main() {
    let scale: usize = std::env::var("COVRANK_LATENCY_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("covrank-latency-{pid}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let floor_instance = format!("bench-floor-{pid}");
    let mut floor = Floor::new(&floor_instance, PartnerWork::Nothing);
    let f = to_histogram(&floor.block(100_000 * scale, 10_000));
    println!(
        "| round trip | samples | p50 µs | p99 µs | p99.9 µs | max µs | the service's engine, median µs | \
         overhead µs: median of (round trip - the service's engine) | of which in the service beyond its engine | \
         of which outside the service | floor p50 µs (blocks alternated with the row's) | \
         overhead / floor: median over blocks (min - max) | \
         engine floor µs: raw iceoryx2 round trip whose partner runs the same engine events, beyond that engine | \
         overhead / engine floor: median over blocks (min - max) | (round trip - in-process engine) / floor, median | \
         taken -> grid: the host's read of P right after an event, median µs | \
         changed window of P the ranking carries, cells, median |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    row("raw iceoryx2 ping-pong, busy-spin (floor)", &f, &[]);
    for size in list("COVRANK_LATENCY_SIZES", &[96, 512, 2048]) {
        for n in list("COVRANK_LATENCY_OBS", &[8, 1000, 10_000]) {
            let scenario = write_scenario(&dir, size, n);
            let ids = requested_ids(&scenario);
            if ids.is_empty() {
                continue;
            }
            let modes: &[(&str, usize)] = if size == 96 && n == 8 {
                &[("spin", 20_000), ("spin-sleep", 20_000), ("sleep", 3_000)]
            } else {
                &[("spin", 5_000)]
            };
            // (the in-process engine goes through the events of the longest service run, so each
            // service round trip has the in-process time of the same event from the same state)
            let longest = modes.iter().map(|&(_, iters)| iters).max().unwrap_or(5_000) * scale;
            let warmup = longest / 10;
            let engine = engine_only(&scenario, &ids, events_of_run(longest, warmup));
            let e = to_histogram(&engine[warmup..]);
            row(&format!("{size}^2, {n} obs: engine in process"), &e, &[]);
            let engine_floor_instance = format!("bench-engine-floor-{size}-{n}-{pid}");
            let mut engine_floor = Floor::new(
                &engine_floor_instance,
                PartnerWork::Engine { scenario: scenario.clone(), ids: ids.clone() },
            );
            for &(mode, iters) in modes {
                let instance = format!("bench-{mode}-{size}-{n}-{pid}");
                let floors = Floors { plain: &mut floor, engine: &mut engine_floor };
                let mut run = service(&scenario, &ids, &instance, mode, (iters * scale, warmup), floors);
                remove_shm_files(&instance);
                let times: Vec<u64> = run.trips.iter().map(|(_, t)| t.total).collect();
                let h = to_histogram(&times);
                let trips = || run.trips.iter().map(|(_, t)| t);
                let engine_us = median(trips().map(|t| t.engine as i64)) / 1e3;
                let own = median(trips().map(|t| t.total as i64 - t.engine as i64)) / 1e3;
                let inside = median(trips().map(|t| t.service as i64 - t.engine as i64)) / 1e3;
                let outside = median(trips().map(|t| t.total as i64 - t.service as i64)) / 1e3;
                let row_floor = median(run.floor.iter().map(|&x| x as i64)) / 1e3;
                let view_read = median(trips().filter_map(|t| t.view_read.map(|v| v as i64))) / 1e3;
                let window_cells = median(trips().map(|t| t.pending_window_cells as i64));
                let vs_in_process = median(run.trips.iter().map(|(k, t)| t.total as i64 - engine[*k] as i64)) / 1e3;
                let ratio = median_and_range(&mut run.ratios);
                let engine_floor_us = median(run.engine_floor.iter().map(|&x| x as i64)) / 1e3;
                let engine_ratio = median_and_range(&mut run.engine_ratios);
                row(
                    &format!("{size}^2, {n} obs: covrank event -> ranking + coverage, {mode}"),
                    &h,
                    &[
                        format!("{engine_us:.1}"),
                        format!("{own:.2}"),
                        format!("{inside:.2}"),
                        format!("{outside:.2}"),
                        format!("{row_floor:.2}"),
                        ratio,
                        format!("{engine_floor_us:.2}"),
                        engine_ratio,
                        format!("{:.2}", vs_in_process / row_floor),
                        format!("{view_read:.2}"),
                        format!("{window_cells:.0}"),
                    ],
                );
            }
            drop(engine_floor);
            remove_shm_files(&engine_floor_instance);
        }
    }
    drop(floor);
    remove_shm_files(&floor_instance);
    let _ = std::fs::remove_dir_all(&dir);
}
