//! What the round-trip benches (`benches/latency.rs`, `benches/socket.rs`) share: pinning,
//! histograms, the cycle of events and the host's event -> ranking -> coverage loop over a
//! covrank client.

use std::time::{Duration, Instant};

use covrank_component::client::{Client, ClientConfig, WaitMode};
use covrank_component::engine::Event;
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

/// Event -> ranking -> coverage round trips of a host pinned to core 1 against the running
/// instance `instance`: the host waits in `wait` mode (notifying the service after each send
/// when `notify_service`) for the answer, the ranking that reflects it and its view of E and P
/// at the ranking's versions. The first `warmup` are not recorded.
pub fn client_round_trips(
    instance: &str,
    wait: WaitMode,
    notify_service: bool,
    ids: &[u32],
    iters: usize,
    warmup: usize,
) -> Histogram<u64> {
    pin(1);
    let mut cfg = ClientConfig::new(instance);
    cfg.connect_timeout = Duration::from_secs(600);
    cfg.wait = wait;
    cfg.notify_service = notify_service;
    let mut client = Client::connect(cfg).expect("connect");
    let t = Duration::from_secs(30);
    let first = client.full_ranking(t).expect("first ranking");
    client.wait_coverage(&first.header, t).expect("first coverage");
    let mut h = histogram();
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
            let _ = h.record(dt.as_nanos() as u64);
        }
    }
    h
}
