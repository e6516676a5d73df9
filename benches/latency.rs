//! Latency harness (percentiles, not means): the raw iceoryx2 ping-pong floor and the
//! event -> ranking round trip through `covrank serve`, measured in the same run.
//!
//! * floor: two threads pinned to cores 0 and 1, busy-spinning, a 48-byte event out and a
//!   48-byte answer back over plain iceoryx2 publish-subscribe (no covrank code).
//! * service: `covrank serve` as a child pinned to core 0, the host pinned to core 1; the host
//!   sends schedule/unschedule events alternately (each applied by the engine) and waits for the
//!   ranking that reflects it (answer + top-K ranking received and copied). Modes: spin (both sides
//!   busy-poll, no notifications), spin-sleep (service spins 1 ms after a message then sleeps;
//!   host spins), sleep (both sleep on iceoryx2 events).
//!
//! `cargo bench --bench latency` prints a markdown table; `COVRANK_LATENCY_ITERS` scales it.
#![allow(clippy::print_stdout)]

use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, WaitMode};
use covrank_ipc_types::{self as wire, ServiceNames};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

fn pin(core: usize) {
    if core_affinity::get_core_ids().is_some_and(|ids| ids.len() > core) {
        core_affinity::set_for_current(core_affinity::CoreId { id: core });
    }
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("histogram bounds")
}

fn remove_shm_files(instance: &str) {
    let start = format!("covrank_{instance}_");
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&start) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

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

struct Service {
    child: Child,
    instance: String,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = Command::new("kill").arg("-TERM").arg(self.child.id().to_string()).status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        remove_shm_files(&self.instance);
    }
}

fn start_service(instance: &str, mode: &str, notify: bool) -> Service {
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios/small.toml");
    let exe = env!("CARGO_BIN_EXE_covrank");
    let mut cmd = Command::new("taskset");
    cmd.args(["-c", "0", exe, "serve", "--prefix", instance, "--mode", mode, "--top-k", "32"])
        .arg("--scenario")
        .arg(&scenario)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    if !notify {
        cmd.arg("--no-notify");
    }
    let child = cmd.spawn().expect("spawn covrank serve");
    Service { child, instance: instance.to_owned() }
}

/// event -> ranking round trips through the service.
fn service(instance: &str, mode: &str, iters: usize, warmup: usize) -> Histogram<u64> {
    let spin_host = mode != "sleep";
    let _svc = start_service(instance, mode, !spin_host);
    pin(1);
    let mut cfg = ClientConfig::new(instance);
    cfg.connect_timeout = Duration::from_secs(30);
    cfg.wait = if spin_host { WaitMode::Spin } else { WaitMode::Sleep };
    cfg.notify_service = mode != "spin";
    let mut client = Client::connect(cfg).expect("connect");
    let mut h = histogram();
    let t = Duration::from_secs(10);
    for i in 0..iters + warmup {
        let t0 = Instant::now();
        let (answer, ranking) =
            client.call(|c| if i % 2 == 0 { c.schedule(5) } else { c.unschedule(5) }, t).expect("round trip");
        let dt = t0.elapsed();
        assert_eq!(answer.code, wire::OK, "{answer:?}");
        assert!(ranking.is_some());
        if i >= warmup {
            let _ = h.record(dt.as_nanos() as u64);
        }
    }
    drop(client);
    h
}

/// The same work without IPC: engine apply + suggestions + top-K rankings + upper bound (what the
/// service does per event, minus transport and coverage publication).
fn engine_only(iters: usize, warmup: usize) -> Histogram<u64> {
    use covrank_component::engine::{EngineConfig, Event, Scenario};
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios/small.toml");
    let mut engine = Scenario::load(&scenario).expect("scenario").build(&EngineConfig::default()).expect("engine");
    pin(1);
    let mut h = histogram();
    let mut sink = 0.0;
    for i in 0..iters + warmup {
        let t0 = Instant::now();
        let e = if i % 2 == 0 { Event::Schedule(5) } else { Event::Unschedule(5) };
        engine.apply(&e).expect("applies");
        let _ = (engine.suggest_add(), engine.suggest_shed());
        sink += engine.requested_ranking().take(32).map(|e| e.contribution).sum::<f64>();
        sink += engine.pending_ranking().take(32).map(|e| e.contribution).sum::<f64>();
        sink += engine.upper_bound(32) + engine.executed_score() + engine.pending_score();
        let dt = t0.elapsed();
        if i >= warmup {
            let _ = h.record(dt.as_nanos() as u64);
        }
    }
    assert!(sink.is_finite());
    h
}

fn row(name: &str, h: &Histogram<u64>) {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    println!(
        "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
        h.len(),
        us(0.5),
        us(0.99),
        us(0.999),
        h.max() as f64 / 1000.0
    );
}

fn main() {
    let scale: usize = std::env::var("COVRANK_LATENCY_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let pid = std::process::id();
    let floor_instance = format!("bench-floor-{pid}");
    let f = floor(&floor_instance, 100_000 * scale, 10_000);
    remove_shm_files(&floor_instance);
    let mut rows = vec![
        ("raw iceoryx2 ping-pong, busy-spin (floor)".to_owned(), f),
        ("engine work per event, in process (no IPC)".to_owned(), engine_only(20_000 * scale, 2_000)),
    ];
    for (mode, iters) in [("spin", 20_000 * scale), ("spin-sleep", 20_000 * scale), ("sleep", 3_000 * scale)] {
        let instance = format!("bench-{mode}-{pid}");
        let h = service(&instance, mode, iters, iters / 10);
        remove_shm_files(&instance);
        rows.push((format!("covrank event -> ranking, {mode}"), h));
    }
    println!("| round trip | samples | p50 µs | p99 µs | p99.9 µs | max µs |");
    println!("|---|---|---|---|---|---|");
    for (name, h) in &rows {
        row(name, h);
    }
}
