//! A restart that loses nothing: a long mixed sequence of messages (adds, schedules, unschedules,
//! commits, executes, rescinds, withdrawals, terrain and priority patches, some refused) sent to
//! `covrank serve --state-dir D`, with the service killed by SIGKILL at seeded random points
//! (sometimes with messages in flight) and restarted on the same state directory each time; the
//! host recovers through `client::recovery`. At the end the full ranking, the scores and E and P
//! equal, bit for bit, those of a run that never crashed, and the journal holds every message
//! exactly once, in order, with the same outcome as in that run.
//!
//! `COVRANK_KILL_SEED` picks another kill schedule; the seed and the kill points are printed.

use std::path::Path;
use std::time::{Duration, Instant};

use covrank_component::client::recovery::{Message, RecoveringClient};
use covrank_component::client::{Client, ClientConfig};
use covrank_component::engine::{EngineConfig, Scenario};
use covrank_component::service::journal::{self, Entry};
use covrank_component::service::snapshot;
use covrank_component::service::{CoverageService, ServiceConfig, StateConfig};
use covrank_ipc_types::{self as wire, GridKind, GridScope, RequestKind, Window};

mod common;
use common::{ServiceProcess, T, TempDir};

const K: usize = 8;
const MESSAGES: usize = 480;
const KILLS: usize = 24;
const SNAPSHOT_EVERY: &str = "40";

/// A small seeded generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The message sequence: valid most of the time by a model of the lifecycle, a few refusals.
fn plan(d: &wire::Descriptor, seed: u64) -> Vec<Message> {
    let mut rng = Rng(seed | 1);
    let (rows, cols, cell) = (d.rows, d.cols, d.cell_size);
    let (w, h) = (f64::from(cols) * cell, f64::from(rows) * cell);
    // id -> state: 0 requested, 1 pending, 2 committed, 3 executed
    let mut live: Vec<(u32, u8)> = Vec::new();
    let mut next_id = 1000u32;
    let mut out = Vec::new();
    let event = |kind: u16, id: u32| wire::ObservationEvent { kind, id, ..Default::default() };
    while out.len() < MESSAGES {
        let roll = rng.below(100);
        let pick = |rng: &mut Rng, live: &[(u32, u8)], state: u8| {
            let c: Vec<usize> = (0..live.len()).filter(|&i| live[i].1 == state).collect();
            (!c.is_empty()).then(|| c[rng.below(c.len() as u64) as usize])
        };
        let msg = match roll {
            0..30 => {
                next_id += 1;
                live.push((next_id, 0));
                Message::Event(wire::ObservationEvent {
                    kind: wire::EVENT_ADD,
                    id: next_id,
                    x: d.origin_x + 1.0 + rng.unit() * (w - 2.0),
                    y: d.origin_y - 1.0 - rng.unit() * (h - 2.0),
                    azimuth_deg: rng.unit() * 360.0,
                    cost: 0.5 + rng.unit(),
                    instrument: rng.below(u64::from(d.instrument_count)) as u16,
                    ..Default::default()
                })
            }
            30..50 => match pick(&mut rng, &live, 0) {
                Some(i) => {
                    live[i].1 = 1;
                    Message::Event(event(wire::EVENT_SCHEDULE, live[i].0))
                }
                None => continue,
            },
            50..58 => match pick(&mut rng, &live, 1) {
                Some(i) => {
                    live[i].1 = 0;
                    Message::Event(event(wire::EVENT_UNSCHEDULE, live[i].0))
                }
                None => continue,
            },
            58..68 => match pick(&mut rng, &live, 1) {
                Some(i) => {
                    live[i].1 = 2;
                    Message::Event(event(wire::EVENT_COMMIT, live[i].0))
                }
                None => continue,
            },
            68..78 => match pick(&mut rng, &live, 2) {
                Some(i) => {
                    live[i].1 = 3;
                    Message::Event(event(wire::EVENT_EXECUTE, live[i].0))
                }
                None => continue,
            },
            78..81 => match pick(&mut rng, &live, 2) {
                Some(i) => {
                    live[i].1 = 0;
                    Message::Event(event(wire::EVENT_RESCIND, live[i].0))
                }
                None => continue,
            },
            81..86 => match pick(&mut rng, &live, 0).or_else(|| pick(&mut rng, &live, 1)) {
                Some(i) => {
                    let id = live.swap_remove(i).0;
                    Message::Event(event(wire::EVENT_WITHDRAW, id))
                }
                None => continue,
            },
            86..88 => Message::Event(event(wire::EVENT_SCHEDULE, 999_999)), // refused: unknown id
            88..100 => {
                let terrain = roll < 94;
                let pr = 1 + rng.below(6) as u32;
                let pc = 1 + rng.below(6) as u32;
                let window = Window {
                    row0: rng.below(u64::from(rows - pr)) as u32,
                    col0: rng.below(u64::from(cols - pc)) as u32,
                    rows: pr,
                    cols: pc,
                };
                let values =
                    (0..window.cells()).map(|_| if terrain { rng.unit() * 2.0 } else { rng.unit() } as f32).collect();
                let kind = if terrain { GridKind::Terrain } else { GridKind::Priority };
                Message::Grid { kind, scope: GridScope::Patch, window, values }
            }
            _ => unreachable!(),
        };
        out.push(msg);
    }
    out
}

/// What the comparison looks at, as bits.
#[derive(Debug, PartialEq)]
struct Final {
    requested: Vec<(u32, u64, u8)>,
    pending: Vec<(u32, u64, u8)>,
    scores: (u64, u64, u64),
    counts: (u32, u32, u32, u32),
    executed: Vec<u32>,
    pending_grid: Vec<u32>,
    /// (sequence, applied?) of every sequenced record, in journal order
    journal: Vec<(u64, bool)>,
}

fn serve_args(dir: &TempDir) -> Vec<String> {
    ["--state-dir", dir.str(), "--snapshot-every", SNAPSHOT_EVERY, "--keep-journal"].map(String::from).to_vec()
}

fn start(prefix: &str, dir: &TempDir) -> ServiceProcess {
    let args = serve_args(dir);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    ServiceProcess::start_with(prefix.to_owned(), K, &args)
}

/// Restarts the service after a crash. iceoryx2 may still see the dead service's ports for a
/// moment (`HangsInCreation`): a start that exits at once is retried after a dead-node cleanup.
fn restart(prefix: &str, dir: &TempDir, host: &mut RecoveringClient) -> ServiceProcess {
    let old = host.client().epoch();
    for attempt in 0..20 {
        host.client().cleanup_dead_nodes();
        let mut svc = start(prefix, dir);
        let deadline = Instant::now() + T;
        while svc.running() && Instant::now() < deadline {
            let _ = host.client().latest_ranking();
            if host.client().service_gone() {
                // the client noticed the death on its own: connect to the restarted service
                let _ = host.client().reconnect();
            }
            if host.client().descriptor().epoch != old {
                return svc;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        eprintln!("restart attempt {attempt} exited: retrying");
        svc.crash();
        std::mem::forget(svc); // its drop would remove the prefix's files
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("the service does not restart on {prefix}");
}

fn connect(prefix: &str) -> Client {
    let mut cfg = ClientConfig::new(prefix);
    cfg.connect_timeout = Duration::from_secs(30);
    Client::connect(cfg).expect("client connects")
}

/// Every sequenced record of every journal segment, in order.
fn journal_records(dir: &Path) -> Vec<(u64, bool)> {
    let (_, segments) = snapshot::list(dir).expect("state dir");
    let mut out = Vec::new();
    for start in segments {
        let (entries, _, _) = journal::read_segment(&journal::segment_path(dir, start)).expect("segment");
        for e in entries {
            match e {
                Entry::Applied { sequence, .. } => out.push((sequence, true)),
                Entry::Passed { sequence } => out.push((sequence, false)),
                Entry::Claim { .. } | Entry::Release => {}
            }
        }
    }
    out
}

/// Runs the sequence; kills the service after the messages at `kills` (with a seeded number of
/// messages in flight and a seeded delay). Returns the final state and the restart times.
fn run(test: &str, seed: u64, kills: &[usize]) -> (Final, Vec<Duration>) {
    let dir = TempDir::new(test);
    let prefix = common::unique_prefix(test);
    let mut svc = start(&prefix, &dir);
    let client = connect(&prefix);
    let messages = plan(client.descriptor(), seed);
    let mut host = RecoveringClient::new(client);
    let mut rng = Rng(seed.rotate_left(17) | 1);
    let mut restarts = Vec::new();
    let mut crashed = Vec::new();
    // messages in flight at the kills: handled but unanswered, sent again, answered before it
    let mut outcomes = (0, 0, 0);
    let mut i = 0;
    while i < messages.len() {
        if kills.contains(&i) {
            // a burst in flight, a delay, then SIGKILL
            let burst = (1 + rng.below(3) as usize).min(messages.len() - i);
            for m in &messages[i..i + burst] {
                let _ = host.send(m.clone());
            }
            let delay = Duration::from_micros([0, 40, 120, 400, 1500][rng.below(5) as usize]);
            let t = Instant::now();
            while t.elapsed() < delay {
                std::hint::spin_loop();
            }
            svc.crash();
            let t = Instant::now();
            // a dropped ServiceProcess removes the prefix's /dev/shm files: keep the dead ones
            // until the end
            crashed.push(std::mem::replace(&mut svc, restart(&prefix, &dir, &mut host)));
            let r = host.recover(T).unwrap_or_else(|e| panic!("recovery after the kill at message {i}: {e}"));
            restarts.push(t.elapsed());
            outcomes.0 += r.handled_unanswered.len();
            outcomes.1 += r.resent.len();
            outcomes.2 += r.answered_before.len();
            for a in &r.resent {
                assert!(
                    a.code == wire::OK || a.code == wire::ERR_UNKNOWN_ID || a.code == wire::ERR_INVALID_TRANSITION,
                    "resent {} answered {:?}",
                    a.sequence,
                    a.error_code()
                );
            }
            i += burst;
            continue;
        }
        let (a, _) = host.call(messages[i].clone(), T).unwrap_or_else(|e| panic!("message {i}: {e}"));
        assert_ne!(a.code, wire::ERR_EPOCH_UNACKNOWLEDGED, "message {i}");
        i += 1;
    }
    assert!(host.unanswered().is_empty(), "unanswered at the end: {:?}", host.unanswered());
    let journal = journal_records(dir.path());
    let c = host.client();
    let full = c.full_ranking(T).expect("full ranking");
    c.wait_coverage(&full.header, T).expect("coverage");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    let entries = |v: &[wire::RankEntry]| v.iter().map(|e| (e.id, e.contribution.to_bits(), e.state)).collect();
    let executed = bits(c.executed_coverage().expect("E").expect("E view").values());
    let pending_grid = bits(c.pending_coverage().expect("P").expect("P view").values());
    let h = full.header;
    let result = Final {
        requested: entries(&full.requested),
        pending: entries(&full.pending),
        scores: (h.executed_score.to_bits(), h.pending_score.to_bits(), h.upper_bound.to_bits()),
        counts: (h.requested, h.pending, h.committed, h.executed),
        executed,
        pending_grid,
        journal,
    };
    drop(host);
    drop(svc);
    drop(crashed);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
    if !kills.is_empty() {
        // what a restart from this state directory costs: snapshot load + rebuild, journal replay
        let engine =
            Scenario::load(&common::scenario()).expect("scenario").build(&EngineConfig::default()).expect("engine");
        let mut config = ServiceConfig::new(&common::unique_prefix("restart-time"));
        config.handle_signals = false;
        config.state = Some(StateConfig { snapshot_every: 40, ..StateConfig::new(dir.path()) });
        let name = config.instance.clone();
        let service = CoverageService::open(engine, config).expect("restarts in process");
        let r = service.restored();
        eprintln!(
            "restart from the final state: snapshot at record {} loaded and rebuilt in {:.2} ms, {} records replayed in {:.2} ms",
            r.snapshot_records,
            r.load.as_secs_f64() * 1e3,
            r.replayed,
            r.replay.as_secs_f64() * 1e3
        );
        // the claim (1), the messages, the full-ranking request (and the release the dropped
        // client sends without waiting, if the service took it before it stopped)
        assert!(r.last_sequence >= MESSAGES as u64 + 2, "every message of the host restored: {}", r.last_sequence);
        drop(service);
        common::remove_shm_files(&name);
        eprintln!(
            "in flight at the kills: {} handled but unanswered (not sent again), {} sent again, {} answered before the kill",
            outcomes.0, outcomes.1, outcomes.2
        );
    }
    (result, restarts)
}

#[test]
fn a_service_killed_at_random_points_loses_nothing_and_applies_nothing_twice() {
    common::pin_host();
    let seed = std::env::var("COVRANK_KILL_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(20_261_218u64);
    let mut rng = Rng(seed);
    let mut kills: Vec<usize> = Vec::new();
    while kills.len() < KILLS {
        let k = 1 + rng.below(MESSAGES as u64 - 4) as usize;
        if !kills.iter().any(|&o| o.abs_diff(k) < 4) {
            kills.push(k);
        }
    }
    kills.sort_unstable();
    eprintln!("COVRANK_KILL_SEED={seed}: SIGKILL after messages {kills:?}");
    let (crashed, restarts) = run("restart-kill", seed, &kills);
    let (reference, _) = run("restart-ref", seed, &[]);
    let ms: Vec<String> = restarts.iter().map(|d| format!("{:.0}", d.as_secs_f64() * 1e3)).collect();
    eprintln!("restart (spawn to recovered host), ms: {}", ms.join(" "));
    assert_eq!(restarts.len(), KILLS);
    // the journal: every message of the host exactly once, in order (claim = 1, then 2 ..)
    let expected: Vec<u64> = (2..2 + MESSAGES as u64).collect();
    let seqs: Vec<u64> = crashed.journal.iter().map(|(s, _)| *s).collect();
    assert_eq!(seqs, expected, "each message journaled exactly once, in order");
    let applied = crashed.journal.iter().filter(|(_, a)| *a).count();
    eprintln!("{applied} of {MESSAGES} messages applied, {} refused, identical in both runs", MESSAGES - applied);
    assert!(applied > MESSAGES / 2, "the sequence is mostly valid ({applied} applied)");
    let first_difference = crashed.journal.iter().zip(&reference.journal).position(|(a, b)| a != b);
    assert_eq!(first_difference, None, "same outcome per message as the run that never crashed");
    assert_eq!(crashed.counts, reference.counts);
    assert_eq!(crashed.scores, reference.scores, "scores bit for bit");
    assert_eq!(crashed.requested, reference.requested, "requested ranking bit for bit");
    assert_eq!(crashed.pending, reference.pending, "pending ranking bit for bit");
    assert!(crashed.executed == reference.executed, "E bit for bit");
    assert!(crashed.pending_grid == reference.pending_grid, "P bit for bit");
}

/// Messages a restarted service has not had acknowledged are refused with
/// `ERR_EPOCH_UNACKNOWLEDGED` naming the next expected number, and change nothing.
#[test]
fn a_restarted_service_refuses_the_host_until_it_acknowledges_the_epoch() {
    common::pin_host();
    let dir = TempDir::new("restart-ack");
    let prefix = common::unique_prefix("restart-ack");
    let args = serve_args(&dir);
    let mut args: Vec<&str> = args.iter().map(String::as_str).collect();
    args.extend(["--fsync", "message"]); // the other policy than the kill test's
    let mut svc = ServiceProcess::start_with(prefix.clone(), K, &args);
    let mut c = connect(&prefix);
    let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    let before = c.full_ranking(T).expect("full");
    svc.crash();
    c.cleanup_dead_nodes();
    let svc2 = ServiceProcess::start_with(prefix.clone(), K, &args);
    let deadline = Instant::now() + T;
    // the client notices the death on its own and connects anew (without claiming: the
    // restored claim waits for the acknowledgement)
    while c.descriptor().flags & wire::DESCRIPTOR_FLAG_AWAITING_ACK == 0 {
        assert!(Instant::now() < deadline, "no restarted descriptor");
        if c.latest_ranking().is_err() || c.service_gone() {
            let _ = c.reconnect();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(c.descriptor().controller, c.host_id(), "the restored controller");
    assert_ne!(c.descriptor().flags & wire::DESCRIPTOR_FLAG_DURABLE, 0);
    let seq = c.schedule(7).expect("sent");
    let a = c.wait_answer(seq, T).expect("answered");
    assert_eq!(a.error_code(), Ok(wire::ErrorCode::EpochUnacknowledged));
    assert_eq!(a.expected_sequence, 4, "claim 1, schedule 2, full ranking 3 applied");
    c.set_next_sequence(seq); // nothing was sequenced
    let mut host = RecoveringClient::new(c);
    let r = host.recover(T).expect("recovered");
    assert_eq!(r.expected_sequence, 4);
    let c = host.client();
    let full = c.full_ranking(T).expect("full");
    assert_eq!(full.requested, before.requested, "state restored, the refused schedule not applied");
    assert_eq!(full.pending, before.pending);
    let (a, _) = c.call(|c| c.schedule(7), T).expect("answered");
    assert_eq!((a.code, a.flags), (wire::OK, 0), "sequencing goes on without a gap");
    let _ = c.request(RequestKind::Release);
    drop(host);
    drop(svc2);
    drop(svc);
}
