//! A dead service is noticed by the client on its own: `covrank serve` as a child process is
//! killed with SIGKILL while the host waits and while it sends; the client returns
//! [`ClientError::ServiceGone`] (not a timeout, not "delivered") without the host calling
//! anything else, every call after that does too, and [`Client::reconnect`] attaches to a
//! restarted service. The detection times are measured and printed (a liveness check: the waits
//! have long timeouts, so `ServiceGone` instead of `Timeout` shows the service was noticed).

mod common;

use std::time::{Duration, Instant};

use common::{ServiceProcess, T};
use covrank_component::client::{Client, ClientError, Role};
use covrank_ipc_types as wire;

const K: usize = 8;

/// Kills `svc` (SIGKILL, reaped) after `delay` on another thread; returns the service (for its
/// cleanup) and the instant of the kill.
fn kill_later(mut svc: ServiceProcess, delay: Duration) -> std::thread::JoinHandle<(ServiceProcess, Instant)> {
    std::thread::spawn(move || {
        std::thread::sleep(delay);
        let at = Instant::now();
        svc.crash();
        (svc, at)
    })
}

fn assert_gone<T: std::fmt::Debug>(what: &str, r: Result<T, ClientError>) {
    assert!(matches!(r, Err(ClientError::ServiceGone)), "{what} after the service died: {r:?}");
}

/// Every kind of call returns `ServiceGone` once the client noticed.
fn assert_every_call_gone(c: &mut Client) {
    assert!(c.service_gone());
    if c.role() == Role::Control {
        assert_gone("schedule", c.schedule(5));
        assert_gone("a request", c.request(wire::RequestKind::FullRanking));
    }
    assert_gone("latest_ranking", c.latest_ranking());
    assert_gone("wait_answer", c.wait_answer(1, Duration::from_millis(50)));
    assert_gone("next_ranking", c.next_ranking(None, Duration::from_millis(50)));
    assert_gone("executed_coverage", c.executed_coverage().map(|v| v.is_some()));
    assert_gone("check_service", c.check_service());
}

/// Reconnects to a restarted service on the same prefix (new epoch, host id kept, sequence
/// numbers continued) and applies an event.
fn reconnect_and_apply(c: &mut Client, prefix: &str) -> ServiceProcess {
    let (host, epoch, next) = (c.host_id(), c.epoch(), c.next_sequence());
    let svc = ServiceProcess::start_on(prefix.to_owned(), K);
    c.reconnect().expect("reconnect to the restarted service");
    assert!(!c.service_gone());
    assert_ne!(c.epoch(), epoch, "a restarted service has a new epoch");
    assert_eq!(c.host_id(), host);
    assert!(c.next_sequence() > next, "sequence numbers continue");
    let (a, r) = c.call(|c| c.schedule(5), T).expect("answered after reconnect");
    assert_eq!(a.code, wire::OK);
    assert!(r.is_some());
    svc
}

#[test]
fn a_service_killed_while_the_host_waits_is_noticed() {
    common::pin_host();
    let svc = ServiceProcess::start("liveness-wait", K);
    let prefix = svc.prefix.clone();
    let mut c = svc.client();
    let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
    assert_eq!(a.code, wire::OK);

    // what a forced check costs (a due check on every call is one clock read)
    let n = 200;
    let t = Instant::now();
    for _ in 0..n {
        c.check_service().expect("alive");
    }
    eprintln!(
        "liveness probe: {:.1} us per check ({n} checks; machine shared)",
        t.elapsed().as_secs_f64() * 1e6 / n as f64
    );

    let killer = kill_later(svc, Duration::from_millis(300));
    // a ranking that never comes: only the service's death ends this wait early
    let r = c.wait_ranking(u64::MAX - 1, false, Duration::from_secs(60));
    let noticed = Instant::now();
    let (svc, killed) = killer.join().expect("killer thread");
    assert_gone("wait_ranking", r);
    eprintln!("killed while waiting: noticed after {:.0} ms", (noticed - killed).as_secs_f64() * 1e3);
    gone_then_back(c, svc, &prefix);
}

/// After a detected death: every call says `ServiceGone`, reconnecting to a restarted service
/// works, and nothing of the prefix is left in /dev/shm (the dead service's `ServiceProcess` goes
/// last: it removes the prefix's files).
fn gone_then_back(mut c: Client, svc: ServiceProcess, prefix: &str) {
    assert_every_call_gone(&mut c);
    let svc2 = reconnect_and_apply(&mut c, prefix);
    drop(c);
    drop(svc2);
    drop(svc);
    assert!(common::shm_files(prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(prefix));
}

#[test]
fn a_service_killed_while_the_host_sends_is_noticed() {
    common::pin_host();
    let svc = ServiceProcess::start("liveness-send", K);
    let prefix = svc.prefix.clone();
    let mut c = svc.client();
    let killer = kill_later(svc, Duration::from_millis(300));
    let start = Instant::now();
    let (mut sent, mut not_delivered, mut last_ok) = (0u64, 0u64, start);
    let gone = loop {
        // schedule / unschedule 5 back to back, answers left unread (the service drains them)
        let r = if sent.is_multiple_of(2) { c.schedule(5) } else { c.unschedule(5) };
        match r {
            Ok(_) => {
                sent += 1;
                last_ok = Instant::now();
            }
            Err(ClientError::NotDelivered { .. }) => not_delivered += 1,
            Err(ClientError::ServiceGone) => break Instant::now(),
            Err(e) => panic!("unexpected error while sending: {e}"),
        }
        if sent.is_multiple_of(64) {
            let _ = c.latest_ranking();
        }
        assert!(start.elapsed() < Duration::from_secs(60), "the dead service was never noticed");
    };
    let (svc, killed) = killer.join().expect("killer thread");
    let after = last_ok.saturating_duration_since(killed);
    eprintln!(
        "killed while sending: noticed after {:.0} ms; {sent} sends delivered, {not_delivered} not delivered; last delivered send {:.0} ms after the kill",
        (gone - killed).as_secs_f64() * 1e3,
        after.as_secs_f64() * 1e3
    );
    assert!(gone > killed, "noticed only after the kill");
    gone_then_back(c, svc, &prefix);
}

/// A service stopped cleanly (SIGTERM) is gone too: a monitor waiting for rankings hears so.
#[test]
fn a_stopped_service_is_noticed_by_a_monitor() {
    common::pin_host();
    let mut svc = ServiceProcess::start("liveness-stop", K);
    let mut m = svc.monitor();
    let first = m.next_ranking(None, T).expect("ranking").expect("history");
    let stopped = Instant::now();
    assert_eq!(svc.stop(), Some(true), "clean exit");
    let after = Some((first.header.epoch, first.header.ranking_number));
    let r = loop {
        match m.next_ranking(after, Duration::from_secs(60)) {
            Ok(Some(_)) => continue,
            other => break other,
        }
    };
    eprintln!("stopped service: the monitor noticed after {:.0} ms", stopped.elapsed().as_secs_f64() * 1e3);
    assert_gone("next_ranking", r);
    assert_every_call_gone(&mut m);
}
