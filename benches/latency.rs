//! Latency harness (percentiles, not means) at the user's scale: the raw iceoryx2 ping-pong
//! floor, the in-process engine and the event -> ranking round trip through `covrank serve`,
//! measured in the same run, on 96^2, 512^2 and 2048^2 grids with 8, 1 000 and 10 000
//! observations.
//!
//! * floor: two threads pinned to cores 0 and 1, busy-spinning, a 56-byte event out and a
//!   64-byte answer back over plain iceoryx2 publish-subscribe (no covrank code).
//! * engine: the same scenario built in process; per event what the service does besides the
//!   transport: apply, suggestions, top-K rankings, upper bound.
//! * service: `covrank serve` on that scenario as a child pinned to core 0, the host pinned to
//!   core 1; the host schedules and unschedules requested observations in turn (cycling through
//!   them, each event applied by the engine) and waits for its answer, the ranking that reflects
//!   it and its view of E and P at the ranking's versions (changed windows applied). Modes: spin
//!   (both sides busy-poll, no notifications; every size), spin-sleep and sleep (the smallest
//!   site only).
//!
//! The engine runs on one thread in both: the service is pinned to core 0 and the host spins on
//! core 1, so the service has one core (`serve --threads 1`); an in-process engine left free to
//! put its large re-scores on the idle second core would do work the service cannot.
//!
//! The last columns are the service overhead in units of the floor p50. The first is per
//! event against the in-process engine: both runs apply the same events in the same order from
//! the same state, so event k costs the engine the same work in both; the column is the median
//! over events of (service round trip of event k - in-process engine time of event k). The
//! second is per event against the service's own engine: each ranking carries the service's
//! time on the event it answers and the engine's part of it
//! ([`service_ns`](covrank_ipc_types::RankingHeader::service_ns),
//! [`engine_ns`](covrank_ipc_types::RankingHeader::engine_ns)), so the column is the median over
//! events of (round trip - the service's engine time on that event): no difference between two
//! processes' engines (heap layout, caches) enters it. The next two split that overhead (medians
//! over events): the service's time beyond its engine (validation, journal, coverage windows,
//! filling in the ranking) and the time outside the service (the transport both ways and the
//! host's own work: taking the ranking, applying the windows to its view). Then (service p50 -
//! in-process engine p50). The runs alternate schedules and unschedules, whose costs differ, so
//! at many observations the distributions have two modes and a p50 falls between them wherever
//! the run's noise puts it: the difference of p50s then moves by several floors from run to run
//! while the per-event medians stay. The last three: the floor measured again just before the
//! row's service run (a guest's vCPU placement, and the floor with it, can move within a run),
//! the overhead against the service's own engine in µs, and that over the row's own floor.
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
use round_trip::{
    RoundTrip, client_round_trips, histogram, nth_event, pin, requested_ids, start_service, to_histogram, us,
    write_scenario,
};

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

/// Raw iceoryx2 pub-sub ping-pong, busy-spin, two pinned threads.
fn floor(instance: &str, iters: usize, warmup: usize) -> Histogram<u64> {
    let barrier = Arc::new(Barrier::new(2));
    let total = iters + warmup;
    let b2 = barrier.clone();
    let inst = instance.to_owned();
    let pong_thread = std::thread::spawn(move || {
        pin(0);
        let node = node(&inst);
        let (ping, pong) = floor_services(&node);
        let sub = ping.subscriber_builder().create().expect("subscriber");
        let publisher = pong.publisher_builder().create().expect("publisher");
        b2.wait();
        b2.wait();
        let mut n = 0;
        while n < total {
            if let Ok(Some(s)) = sub.receive() {
                let seq = s.payload().sequence;
                drop(s);
                let _ = publisher.send_copy(wire::Answer { sequence: seq, ..Default::default() });
                n += 1;
            } else {
                core::hint::spin_loop();
            }
        }
    });
    pin(1);
    let node = node(instance);
    let (ping, pong) = floor_services(&node);
    let publisher = ping.publisher_builder().create().expect("publisher");
    let sub = pong.subscriber_builder().create().expect("subscriber");
    barrier.wait();
    barrier.wait();
    let mut h = histogram();
    for i in 0..total {
        let ev = wire::ObservationEvent { sequence: i as u64, kind: wire::EVENT_SCHEDULE, ..Default::default() };
        let t0 = Instant::now();
        while publisher.send_copy(ev).unwrap_or(0) == 0 {
            core::hint::spin_loop();
        }
        loop {
            if let Ok(Some(s)) = sub.receive()
                && s.payload().sequence == i as u64
            {
                break;
            }
            core::hint::spin_loop();
        }
        if i >= warmup {
            let _ = h.record(t0.elapsed().as_nanos() as u64);
        }
    }
    let _ = pong_thread.join();
    h
}

/// event -> ranking -> coverage round trips through the service.
fn service(
    scenario: &std::path::Path,
    ids: &[u32],
    instance: &str,
    mode: &str,
    iters: usize,
    warmup: usize,
) -> Vec<RoundTrip> {
    let spin_host = mode != "sleep";
    // (one thread: the service has core 0, the host spins on core 1)
    let extra: &[&str] = if spin_host { &["--threads", "1", "--no-notify"] } else { &["--threads", "1"] };
    let _svc = start_service(scenario, instance, mode, extra);
    let wait = if spin_host { WaitMode::Spin } else { WaitMode::Sleep };
    client_round_trips(instance, wait, mode != "spin", ids, iters, warmup)
}

/// The same work without IPC: engine apply + suggestions + top-K rankings + upper bound (what the
/// service does per event, minus transport and coverage publication), each event's nanoseconds
/// in event order.
fn engine_only(scenario: &std::path::Path, ids: &[u32], iters: usize, warmup: usize) -> Vec<u64> {
    let mut engine = Scenario::load(scenario)
        .expect("scenario")
        .build_with(&EngineConfig::default(), Threads::count(1))
        .expect("engine");
    pin(1);
    let mut times = Vec::with_capacity(iters);
    let mut sink = 0.0;
    for i in 0..iters + warmup {
        let e = nth_event(ids, i);
        let t0 = Instant::now();
        engine.apply(&e).expect("applies");
        let _ = (engine.suggest_add(), engine.suggest_shed());
        sink += engine.requested_ranking().take(32).map(|e| e.contribution).sum::<f64>();
        sink += engine.pending_ranking().take(32).map(|e| e.contribution).sum::<f64>();
        sink += engine.upper_bound(32) + engine.executed_score() + engine.pending_score();
        let dt = t0.elapsed();
        if i >= warmup {
            times.push(dt.as_nanos() as u64);
        }
    }
    assert!(sink.is_finite());
    times
}

/// The median over events of `service[k] - engine[k]`, microseconds (the events both runs
/// recorded).
fn per_event_overhead(service: &[u64], engine: &[u64]) -> f64 {
    median_us(service.iter().zip(engine).map(|(&s, &e)| s as i64 - e as i64))
}

/// The median of nanosecond differences, microseconds.
fn median_us(d: impl Iterator<Item = i64>) -> f64 {
    let mut d: Vec<i64> = d.collect();
    d.sort_unstable();
    d.get(d.len() / 2).map_or(f64::NAN, |&x| x as f64 / 1000.0)
}

fn row(name: &str, h: &Histogram<u64>, overheads: &[f64]) {
    let mut cells = [const { String::new() }; 8];
    for (cell, x) in cells.iter_mut().zip(overheads) {
        *cell = format!("{x:.2}");
    }
    println!(
        "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
        h.len(),
        us(h, 0.5),
        us(h, 0.99),
        us(h, 0.999),
        h.max() as f64 / 1000.0,
        cells.join(" | "),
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
    let f = floor(&floor_instance, 100_000 * scale, 10_000);
    remove_shm_files(&floor_instance);
    let floor_p50 = us(&f, 0.5);
    println!(
        "| round trip | samples | p50 µs | p99 µs | p99.9 µs | max µs | overhead / floor: per event (median of service - in-process engine) | per event (median of service - the service's engine) | of which in the service beyond its engine | of which outside the service | (service p50 - in-process engine p50) / floor | floor p50 µs just before this row | overhead µs (service - the service's engine) | the same / the floor just before |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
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
            // (as many engine events as the longest service run and one warm-up for all, so
            // service sample k and engine sample k are the same event from the same state)
            let longest = modes.iter().map(|&(_, iters)| iters).max().unwrap_or(5_000);
            let warmup = longest / 10;
            let engine = engine_only(&scenario, &ids, longest * scale, warmup);
            let e = to_histogram(&engine);
            row(&format!("{size}^2, {n} obs: engine in process"), &e, &[]);
            for (mode, iters) in modes {
                // the floor again just before this run: the guest's vCPU placement, and the
                // floor with it, can move within a run
                let row_floor_instance = format!("bench-floor-{mode}-{size}-{n}-{pid}");
                let row_floor = us(&floor(&row_floor_instance, 20_000 * scale, 2_000), 0.5);
                remove_shm_files(&row_floor_instance);
                let instance = format!("bench-{mode}-{size}-{n}-{pid}");
                let trips = service(&scenario, &ids, &instance, mode, iters * scale, warmup);
                remove_shm_files(&instance);
                let times: Vec<u64> = trips.iter().map(|t| t.total).collect();
                let h = to_histogram(&times);
                let per_event = per_event_overhead(&times, &engine) / floor_p50;
                let own_us = median_us(trips.iter().map(|t| t.total as i64 - t.engine as i64));
                let inside = median_us(trips.iter().map(|t| t.service as i64 - t.engine as i64)) / floor_p50;
                let outside = median_us(trips.iter().map(|t| t.total as i64 - t.service as i64)) / floor_p50;
                let of_p50s = (us(&h, 0.5) - us(&e, 0.5)) / floor_p50;
                row(
                    &format!("{size}^2, {n} obs: covrank event -> ranking + coverage, {mode}"),
                    &h,
                    &[per_event, own_us / floor_p50, inside, outside, of_p50s, row_floor, own_us, own_us / row_floor],
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
