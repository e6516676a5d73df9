//! Multi-process tests: `covrank serve` as a child process (sleep mode), the test as the host.
//!
//! The same test body runs against the in-process engine and against the service through
//! iceoryx2; the rankings must be identical (ids, states, contributions bit for bit, scores,
//! bounds, suggestions). Bad messages get an error answer naming the field and change nothing.

mod common;

use common::{ServiceProcess, T};
use covrank_component::client::{Client, ClientError, Observation, Ranking};
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineConfig, Event, GridPatch, ObsState, ObservationSpec, Point2, Scenario,
};
use covrank_host_example::ipc::send_event;
use covrank_ipc_types as wire;

/// K of the tests: larger than the requested count of the session, so every entry is compared.
const K: usize = 8;

/// What a host sees after an event: the answer code and field, and the ranking when applied.
#[derive(Debug, Clone, PartialEq)]
struct View {
    code: u16,
    field: String,
    ranking: Option<RankingView>,
}

#[derive(Debug, Clone, PartialEq)]
struct RankingView {
    requested: Vec<(u32, u8, u64)>,
    pending: Vec<(u32, u8, u64)>,
    executed_score: u64,
    pending_score: u64,
    upper_bound: u64,
    add: Option<u32>,
    shed: Option<u32>,
    counts: [u32; 4],
}

fn state_code(s: ObsState) -> u8 {
    match s {
        ObsState::Requested => wire::STATE_REQUESTED,
        ObsState::Pending => wire::STATE_PENDING,
        ObsState::Committed => wire::STATE_COMMITTED,
        ObsState::Executed => wire::STATE_EXECUTED,
    }
}

/// The two implementations of the same contract.
trait Ranker {
    fn apply(&mut self, event: &Event) -> View;
    fn full(&mut self) -> RankingView;
}

struct InProcess {
    engine: CoverageEngine,
    add: Option<u32>,
    shed: Option<u32>,
}

fn build_engine() -> CoverageEngine {
    Scenario::load(&common::scenario()).expect("scenario").build(&EngineConfig::default()).expect("engine")
}

impl InProcess {
    fn new() -> Self {
        let mut engine = build_engine();
        // the service draws one pair of suggestions at start-up and after each applied event
        let (add, shed) = (engine.suggest_add(), engine.suggest_shed());
        Self { engine, add, shed }
    }
    fn view(&self, k: usize) -> RankingView {
        let c = self.engine.counts();
        RankingView {
            requested: self
                .engine
                .requested_ranking()
                .take(k)
                .map(|e| (e.id, state_code(e.state), e.contribution.to_bits()))
                .collect(),
            pending: self
                .engine
                .pending_ranking()
                .take(k)
                .map(|e| (e.id, state_code(e.state), e.contribution.to_bits()))
                .collect(),
            executed_score: self.engine.executed_score().to_bits(),
            pending_score: self.engine.pending_score().to_bits(),
            upper_bound: self.engine.upper_bound(K).to_bits(),
            add: self.add,
            shed: self.shed,
            counts: [c.requested, c.pending, c.committed, c.executed].map(|n| n as u32),
        }
    }
}

impl Ranker for InProcess {
    fn apply(&mut self, event: &Event) -> View {
        match self.engine.apply(event) {
            Ok(()) => {
                self.add = self.engine.suggest_add();
                self.shed = self.engine.suggest_shed();
                View { code: wire::OK, field: String::new(), ranking: Some(self.view(K)) }
            }
            Err(e) => View { code: e.kind() as u16, field: e.field().to_owned(), ranking: None },
        }
    }
    fn full(&mut self) -> RankingView {
        self.view(usize::MAX)
    }
}

struct OverIpc {
    client: Client,
}

fn ranking_view(r: &Ranking) -> RankingView {
    let h = &r.header;
    let entries = |v: &[wire::RankEntry]| v.iter().map(|e| (e.id, e.state, e.contribution.to_bits())).collect();
    RankingView {
        requested: entries(&r.requested),
        pending: entries(&r.pending),
        executed_score: h.executed_score.to_bits(),
        pending_score: h.pending_score.to_bits(),
        upper_bound: h.upper_bound.to_bits(),
        add: r.suggested_add(),
        shed: r.suggested_shed(),
        counts: [h.requested, h.pending, h.committed, h.executed],
    }
}

fn obs(id: u32, instrument: u16, x: f64, y: f64, azimuth_deg: f64, cost: f64) -> Observation {
    Observation { id, instrument, x, y, azimuth_deg, cost }
}

impl Ranker for OverIpc {
    fn apply(&mut self, event: &Event) -> View {
        let (answer, ranking) = self.client.call(|c| send_event(c, event), T).expect("answered");
        assert_eq!(answer.flags, 0, "no sequence gap");
        View {
            code: answer.code,
            field: answer.field_name_str().to_owned(),
            ranking: ranking.as_deref().map(ranking_view),
        }
    }
    fn full(&mut self) -> RankingView {
        ranking_view(&self.client.full_ranking(T).expect("full ranking"))
    }
}

fn add(id: u32, instrument: u16, p: Point2, azimuth_deg: f64, cost: f64) -> Event {
    Event::Add(ObservationSpec { id, instrument, position: p, azimuth_deg, cost })
}

/// The scripted session both implementations run; returns what the host saw at each step.
fn session(r: &mut dyn Ranker) -> Vec<View> {
    let g = *build_engine().geometry();
    let mut out = Vec::new();
    let mut step = |r: &mut dyn Ranker, e: Event| out.push(r.apply(&e));
    step(r, add(100, 0, g.cell_center(70, 60), 0.0, 1.0));
    step(r, add(101, 1, g.cell_center(40, 20), 90.0, 2.0));
    step(r, add(102, 0, g.cell_center(20, 80), 0.0, 1.0));
    step(r, Event::Schedule(100));
    step(r, Event::Schedule(5));
    step(r, Event::Commit(100));
    step(r, Event::Execute(100));
    step(r, Event::Unschedule(5));
    step(r, Event::Rescind(2));
    step(r, Event::Withdraw(6));
    step(r, Event::Schedule(999)); // unknown id
    step(r, Event::Execute(3)); // pending -> executed is not a transition
    // priority patch over a block, then a terrain wall next to observation 102
    step(
        r,
        Event::PriorityPatch(GridPatch {
            window: CellWindow { row0: 10, col0: 60, rows: 20, cols: 30 },
            values: vec![0.1; 600],
        }),
    );
    step(
        r,
        Event::TerrainPatch(GridPatch {
            window: CellWindow { row0: 14, col0: 70, rows: 12, cols: 3 },
            values: vec![60.0; 36],
        }),
    );
    // a full priority grid
    step(r, Event::PriorityPatch(GridPatch { window: g.full_window(), values: vec![0.5; g.len()] }));
    step(r, Event::Schedule(102));
    // a full terrain grid: the scenario's terrain with a ridge across rows 60..63
    let base = build_engine();
    let mut terrain = base.terrain().data().to_vec();
    for r in 60..63 {
        for c in 0..g.cols {
            terrain[r * g.cols + c] += 8.0;
        }
    }
    step(r, Event::TerrainPatch(GridPatch { window: g.full_window(), values: terrain }));
    out
}

#[test]
fn service_rankings_equal_the_in_process_engine() {
    common::pin_host();
    let svc = ServiceProcess::start("equal", K);
    let mut ipc = OverIpc { client: svc.client() };
    let mut local = InProcess::new();
    let initial = ipc.client.wait_ranking(0, false, T).expect("initial ranking");
    assert_eq!(ranking_view(&initial), local.view(K), "initial ranking");
    let a = session(&mut local);
    let b = session(&mut ipc);
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "step {i}");
    }
    assert_eq!(local.full(), ipc.full(), "full ranking");
    // the errors are what the engine says
    assert_eq!((a[10].code, a[10].field.as_str()), (wire::ERR_UNKNOWN_ID, "id"));
    assert_eq!((a[11].code, a[11].field.as_str()), (wire::ERR_INVALID_TRANSITION, "id"));
    // grids change the rankings: the priority patch lowers 102's contribution, the wall changes it
    let contribution = |v: &View, id: u32| {
        v.ranking.as_ref().and_then(|r| r.requested.iter().find(|e| e.0 == id)).map(|e| f64::from_bits(e.2))
    };
    let before = contribution(&a[9], 102).expect("102 requested");
    let after_priority = contribution(&a[12], 102).expect("102 requested");
    let after_wall = contribution(&a[13], 102).expect("102 requested");
    assert!(after_priority < before, "{after_priority} < {before}");
    assert_ne!(after_wall, after_priority);
    // the shared coverage grids match the engine's matrices
    let latest = ipc.client.latest_ranking().expect("ranking").expect("some").header;
    ipc.client.wait_coverage(&latest, T).expect("coverage");
    let e = ipc.client.executed_coverage().expect("read").expect("published");
    assert_eq!(e.values(), local.engine.executed_matrix().data());
    assert_eq!(e.header().rows as usize, local.engine.geometry().rows);
    let p = ipc.client.pending_coverage().expect("read").expect("published");
    assert_eq!(p.values(), local.engine.pending_matrix().data());
    assert_eq!(p.header().score.to_bits(), local.engine.pending_score().to_bits());
    // the full terrain grid changed the ranking
    assert_ne!(a[16].ranking, a[15].ranking, "full terrain upload changes the ranking");
    let prefix = svc.prefix.clone();
    drop(ipc);
    drop(svc);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
}

/// One case per kind of bad message: an error answer naming the field, state unchanged, and the
/// service keeps serving.
#[test]
fn service_answers_every_bad_message_with_the_field_and_keeps_state() {
    common::pin_host();
    let svc = ServiceProcess::start("bad", K);
    let mut c = svc.client();
    let g = *build_engine().geometry();
    let before = c.full_ranking(T).expect("full ranking");
    let inside = g.cell_center(10, 10);
    let cell_size = g.cell_size;
    let patch_hdr = move |kind: u16, row0: u32, col0: u32, rows: u32, cols: u32| wire::GridHeader {
        cell_size,
        row0,
        col0,
        rows,
        cols,
        kind,
        scope: wire::GRID_PATCH,
        ..Default::default()
    };
    type Send = Box<dyn Fn(&mut Client) -> Result<u64, ClientError>>;
    let ev = |kind: u16, id: u32, x: f64, y: f64, az: f64, cost: f64, instrument: u16| wire::ObservationEvent {
        sequence: 0,
        host: 0,
        x,
        y,
        azimuth_deg: az,
        cost,
        id,
        kind,
        instrument,
    };
    let cases: Vec<(&str, Send, u16, &str)> = vec![
        (
            "unknown event kind",
            Box::new(move |c| c.send_event(ev(42, 5, 0.0, 0.0, 0.0, 0.0, 0))),
            wire::ERR_UNKNOWN_KIND,
            "kind",
        ),
        ("unknown id", Box::new(|c| c.schedule(4242)), wire::ERR_UNKNOWN_ID, "id"),
        (
            "duplicate id",
            Box::new(move |c| c.add(&obs(5, 0, inside.x, inside.y, 0.0, 1.0))),
            wire::ERR_DUPLICATE_ID,
            "id",
        ),
        ("invalid transition", Box::new(|c| c.execute(3)), wire::ERR_INVALID_TRANSITION, "id"),
        ("NaN x", Box::new(move |c| c.add(&obs(300, 0, f64::NAN, inside.y, 0.0, 1.0))), wire::ERR_NON_FINITE, "x"),
        (
            "NaN azimuth",
            Box::new(move |c| c.add(&obs(301, 0, inside.x, inside.y, f64::NAN, 1.0))),
            wire::ERR_NON_FINITE,
            "azimuth_deg",
        ),
        (
            "unknown instrument",
            Box::new(move |c| c.add(&obs(302, 9, inside.x, inside.y, 0.0, 1.0))),
            wire::ERR_UNKNOWN_INSTRUMENT,
            "instrument",
        ),
        (
            "negative cost",
            Box::new(move |c| c.add(&obs(303, 0, inside.x, inside.y, 0.0, -2.0))),
            wire::ERR_BAD_COST,
            "cost",
        ),
        (
            "outside the grid",
            Box::new(move |c| c.add(&obs(304, 0, -1000.0, inside.y, 0.0, 1.0))),
            wire::ERR_OUTSIDE_GRID,
            "x",
        ),
        (
            "slice length",
            Box::new(move |c| c.send_grid_raw(patch_hdr(wire::GRID_TERRAIN, 0, 0, 4, 4), &[1.0; 15])),
            wire::ERR_BAD_SLICE_LENGTH,
            "values",
        ),
        (
            "patch outside",
            Box::new(move |c| c.send_grid_raw(patch_hdr(wire::GRID_TERRAIN, 94, 0, 4, 2), &[1.0; 8])),
            wire::ERR_PATCH_OUTSIDE,
            "rows",
        ),
        (
            "priority above 1",
            Box::new(move |c| c.send_grid_raw(patch_hdr(wire::GRID_PRIORITY, 0, 0, 2, 2), &[0.5, 1.5, 0.5, 0.5])),
            wire::ERR_PRIORITY_OUT_OF_RANGE,
            "values",
        ),
        (
            "priority below 0",
            Box::new(move |c| c.send_grid_raw(patch_hdr(wire::GRID_PRIORITY, 0, 0, 1, 1), &[-0.1])),
            wire::ERR_PRIORITY_OUT_OF_RANGE,
            "values",
        ),
        (
            "unknown grid kind",
            Box::new(move |c| c.send_grid_raw(patch_hdr(7, 0, 0, 1, 1), &[0.5])),
            wire::ERR_UNKNOWN_KIND,
            "kind",
        ),
        ("unknown request kind", Box::new(|c| c.send_request(77)), wire::ERR_UNKNOWN_KIND, "kind"),
    ];
    for (name, send, code, field) in &cases {
        let seq = send(&mut c).expect("sent");
        let a = c.wait_answer(seq, T).expect("answered");
        assert_eq!((a.code, a.field_name_str()), (*code, *field), "{name}: {a:?}");
        assert_eq!(a.field, wire::field_code(field), "{name}");
        let now = c.full_ranking(T).expect("still serving");
        assert_eq!(now.requested, before.requested, "{name}: state unchanged");
        assert_eq!(now.pending, before.pending, "{name}: state unchanged");
        assert_eq!(now.header.pending_score.to_bits(), before.header.pending_score.to_bits(), "{name}");
        assert_eq!(now.header.executed_score.to_bits(), before.header.executed_score.to_bits(), "{name}");
    }
    // and it still applies good events
    let (a, r) = c.call(|c| c.add(&obs(400, 0, inside.x, inside.y, 0.0, 1.0)), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    assert_eq!(r.expect("ranking").header.requested, before.header.requested + 1);
    let prefix = svc.prefix.clone();
    drop(c);
    drop(svc);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
}

/// A crashed service is replaced by a new one on the same prefix; the host sees the new epoch and
/// resynchronises; no /dev/shm files are left behind.
#[test]
fn service_restart_announces_a_new_epoch_and_the_host_resyncs() {
    common::pin_host();
    let mut svc = ServiceProcess::start("restart", K);
    let prefix = svc.prefix.clone();
    {
        let mut c = svc.client();
        let first_epoch = c.epoch();
        let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
        assert_eq!(a.code, wire::OK);
        svc.crash();
        // the client notices the dead service by itself, then reconnects to the new one
        let deadline = std::time::Instant::now() + T;
        while !c.service_gone() {
            assert!(std::time::Instant::now() < deadline, "dead service not noticed");
            let _ = c.latest_ranking();
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let svc2 = ServiceProcess::start_on(prefix.clone(), K);
        // the new service starts from the scenario again: the host sees a new epoch and resyncs
        c.reconnect().expect("reconnect");
        assert_ne!(c.epoch(), first_epoch);
        let full = c.resync(T).expect("resync");
        assert_eq!(full.header.epoch, c.epoch());
        assert!(full.requested.iter().any(|e| e.id == 5), "restarted from the scenario: 5 requested again");
        let (a, _) = c.call(|c| c.schedule(5), T).expect("answered after resync");
        assert_eq!((a.code, a.flags), (wire::OK, 0));
        drop(c);
        drop(svc2);
    }
    drop(svc);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
}

/// A host process that dies (SIGKILL) does not take the service down: its events stay applied,
/// and a new host connects and is served. The test runs itself as the doomed host child
/// (`COVRANK_HOST_CHILD` set), so both roles live in this one test.
#[test]
fn service_survives_a_host_that_dies() {
    use std::io::{BufRead, Write};
    if let Ok(prefix) = std::env::var("COVRANK_HOST_CHILD") {
        // child role: connect, apply one event, report, then wait to be killed
        let mut cfg = covrank_component::client::ClientConfig::new(&prefix);
        cfg.connect_timeout = std::time::Duration::from_secs(30);
        let mut c = Client::connect(cfg).expect("child connects");
        let (a, _) = c.call(|c| c.schedule(5), T).expect("answered");
        assert_eq!(a.code, wire::OK);
        let mut out = std::io::stdout();
        writeln!(out, "COVRANK_CHILD_READY").expect("stdout");
        out.flush().expect("flush");
        std::thread::sleep(std::time::Duration::from_secs(60));
        return;
    }
    common::pin_host();
    let svc = ServiceProcess::start("hostdeath", K);
    let exe = std::env::current_exe().expect("test binary");
    let mut child = std::process::Command::new(exe)
        .args(["--exact", "service_survives_a_host_that_dies", "--nocapture", "--test-threads=1"])
        .env("COVRANK_HOST_CHILD", &svc.prefix)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the host child");
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.contains("COVRANK_CHILD_READY") {
                let _ = tx.send(());
                return;
            }
        }
    });
    let ready = rx.recv_timeout(std::time::Duration::from_secs(60));
    let _ = child.kill();
    let _ = child.wait();
    ready.expect("the host child applied its event");
    // a new host: the service is alive, and the dead host's event is still applied
    let mut c = svc.client();
    let full = c.full_ranking(T).expect("served after the host died");
    assert!(full.pending.iter().any(|e| e.id == 5), "5 stays pending: {:?}", full.pending);
    let (a, _) = c.call(|c| c.schedule(7), T).expect("answered");
    assert_eq!(a.code, wire::OK);
    let prefix = svc.prefix.clone();
    drop(c);
    drop(svc);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
}

/// A controlling host and two monitors at once, over a long random event sequence (adds,
/// every lifecycle event, priority and terrain patches): each monitor's view of E and P equals
/// the engine's bit for bit at the end (windows and full grids both travel: the service sends
/// windows of at most 400 cells here), a second controlling host is refused naming the prefix
/// and the holder, and the monitors read the descriptor's catalogue.
#[test]
fn a_controller_and_two_monitors_see_the_engine_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    common::pin_host();
    let svc = ServiceProcess::start_with(common::unique_prefix("monitors"), K, &["--window-cells", "400"]);
    let mut c = svc.client();
    let mut monitors = [svc.monitor(), svc.monitor()];
    let mut local = InProcess::new();
    for m in &monitors {
        let d = m.descriptor();
        assert_eq!(d.wire_version, wire::WIRE_VERSION);
        assert_eq!((m.instrument("navcam").ok(), m.instrument("pancam").ok()), (Some(0), Some(1)));
        let g = local.engine.geometry();
        assert_eq!((d.rows as usize, d.cols as usize, d.cell_size), (g.rows, g.cols, g.cell_size));
        assert_eq!(d.top_k as usize, K);
        assert_eq!(d.window_cells, 400);
        let navcam = &d.instruments()[0];
        let engine_navcam = &local.engine.instruments()[0];
        assert_eq!(navcam.mast_height, engine_navcam.mast_height);
        assert_eq!(navcam.knots().len(), engine_navcam.profile.knots().len());
        for (a, b) in navcam.knots().iter().zip(engine_navcam.profile.knots()) {
            assert_eq!((a.distance, a.quality), (b.distance, b.quality));
        }
    }
    // a second controlling host is refused, naming the prefix and the holder
    let mut cfg = covrank_component::client::ClientConfig::new(&svc.prefix);
    cfg.connect_timeout = std::time::Duration::from_secs(30);
    match Client::connect(cfg) {
        Err(e @ ClientError::Claimed { .. }) => {
            let text = e.to_string();
            assert!(text.contains(&svc.prefix), "{text}");
            assert!(text.contains(&format!("{:#018x}", c.host_id())), "{text}");
        }
        other => panic!("a second controller was not refused: {other:?}"),
    }
    let g = *local.engine.geometry();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let mut ids: Vec<u32> = (1..=8).collect();
    for step in 0..300 {
        let id = ids[rng.random_range(0..ids.len())];
        let event = match rng.random_range(0..12) {
            0 | 1 => {
                let id = 1000 + step;
                ids.push(id);
                let (r, col) = (rng.random_range(0..g.rows), rng.random_range(0..g.cols));
                add(id, rng.random_range(0..2), g.cell_center(r, col), rng.random_range(0.0..360.0), 1.0)
            }
            2 | 3 => Event::Schedule(id),
            4 => Event::Unschedule(id),
            5 => Event::Commit(id),
            6 => Event::Execute(id),
            7 => Event::Rescind(id),
            8 => Event::Withdraw(id),
            9 => {
                let (r, col) = (rng.random_range(0..g.rows - 4), rng.random_range(0..g.cols - 4));
                let w = CellWindow { row0: r, col0: col, rows: 4, cols: 4 };
                Event::PriorityPatch(GridPatch { window: w, values: vec![rng.random_range(0.0..1.0); 16] })
            }
            10 => {
                let (r, col) = (rng.random_range(0..g.rows - 3), rng.random_range(0..g.cols - 3));
                let mut values = Vec::new();
                for dr in 0..3 {
                    for dc in 0..3 {
                        values.push(local.engine.terrain().at(r + dr, col + dc) + 2.0);
                    }
                }
                Event::TerrainPatch(GridPatch { window: CellWindow { row0: r, col0: col, rows: 3, cols: 3 }, values })
            }
            _ => Event::Schedule(id),
        };
        let want = local.apply(&event);
        let (answer, _) = c.call(|c| send_event(c, &event), T).expect("answered");
        assert_eq!((answer.code, answer.host), (want.code, c.host_id()), "step {step}: {event:?}");
    }
    let last = c.latest_ranking().expect("ranking").expect("some").header;
    for (k, m) in monitors.iter_mut().enumerate() {
        let seen = m.wait_ranking(last.last_sequence, false, T).expect("the monitor sees the last ranking");
        assert_eq!(ranking_view(&seen), local.view(K), "monitor {k}: ranking");
        m.wait_coverage(&seen.header, T).expect("the monitor's coverage catches up");
        let e = m.executed_coverage().expect("read").expect("a view");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(e.values()), bits(local.engine.executed_matrix().data()), "monitor {k}: E");
        assert_eq!(e.header().score.to_bits(), local.engine.executed_score().to_bits());
        let p = m.pending_coverage().expect("read").expect("a view");
        assert_eq!(bits(p.values()), bits(local.engine.pending_matrix().data()), "monitor {k}: P");
        assert_eq!(p.header().score.to_bits(), local.engine.pending_score().to_bits());
    }
    // the controlling host's own view too
    c.wait_coverage(&last, T).expect("coverage");
    let p = c.pending_coverage().expect("read").expect("a view");
    assert_eq!(p.values(), local.engine.pending_matrix().data());
    let prefix = svc.prefix.clone();
    drop((c, monitors));
    drop(svc);
    assert!(common::shm_files(&prefix).is_empty(), "left in /dev/shm: {:?}", common::shm_files(&prefix));
}

/// Another host sends on the controller's streams with the very sequence numbers the controller
/// uses next: the service refuses every one of them as not the controller's (answered to that
/// host), and the controller takes only its own answers, each applied.
#[test]
fn no_host_takes_another_hosts_answer() {
    use covrank_component::transport::{self, Services, Side};
    common::pin_host();
    let svc = ServiceProcess::start("answers", K);
    let mut c = svc.client();
    let mut local = InProcess::new();
    let names = wire::ServiceNames::new(&svc.prefix).expect("names");
    let node = transport::node(&names, "other-host", false).expect("node");
    let services = Services::new(&node, &names, Side::Host).expect("services");
    let events = transport::publisher(&services.events, "other events").expect("publisher");
    let answers = services.answers.subscriber_builder().create().expect("subscriber");
    let other = c.host_id() ^ 0x5555;
    let first = c.next_sequence();
    for (k, id) in [5u32, 6, 7, 8].into_iter().enumerate() {
        let sequence = first + k as u64;
        let ev = wire::ObservationEvent { sequence, host: other, kind: wire::EVENT_WITHDRAW, id, ..Default::default() };
        assert_eq!(events.send_copy(ev).expect("sent"), 1);
        let want = local.apply(&Event::Schedule(id));
        let (a, r) = c.call(|c| c.schedule(id), T).expect("answered");
        assert_eq!((a.sequence, a.host, a.code, a.flags), (sequence, c.host_id(), want.code, 0), "{id}");
        assert_eq!(r.map(|r| ranking_view(&r)), want.ranking, "{id}");
    }
    // the other host got its refusals, each naming the controller
    let mut refused = Vec::new();
    let deadline = std::time::Instant::now() + T;
    while refused.len() < 4 && std::time::Instant::now() < deadline {
        match answers.receive() {
            Ok(Some(a)) if a.host == other => refused.push(*a.payload()),
            Ok(Some(_)) => {}
            _ => std::thread::sleep(std::time::Duration::from_millis(5)),
        }
    }
    assert_eq!(refused.len(), 4, "{refused:?}");
    for a in &refused {
        assert_eq!((a.code, a.holder, a.field_name_str()), (wire::ERR_NOT_CONTROLLER, c.host_id(), "host"));
    }
    // nothing of the other host's was applied: 5..8 are pending, none withdrawn
    let full = c.full_ranking(T).expect("full");
    assert_eq!(ranking_view(&full), local.full());
}

#[path = "../examples/host.rs"]
mod host_example_file;

/// The Rust host example of `examples/host.rs` runs against a live service.
#[test]
fn the_rust_host_example_runs() {
    common::pin_host();
    let svc = ServiceProcess::start("example", K);
    let scheduled = host_example_file::run(&svc.prefix).expect("the example host runs");
    assert_eq!(scheduled.len(), 1);
    // its effect is visible to the next host (the example released control when it finished)
    let mut c = svc.client();
    let full = c.full_ranking(T).expect("full ranking");
    assert!(full.pending.iter().any(|e| e.id == scheduled[0]), "{:?}", full.pending);
    assert!(full.requested.iter().chain(&full.pending).any(|e| e.id == 900), "900 was added");
}

/// `covrank watch` as a process: it prints the descriptor, then rankings as the controlling host
/// applies events.
#[test]
fn covrank_watch_prints_the_descriptor_and_the_rankings() {
    use std::io::Read;
    common::pin_host();
    let svc = ServiceProcess::start("watch", K);
    let mut c = svc.client();
    let mut watch = std::process::Command::new(env!("CARGO_BIN_EXE_covrank"))
        .args(["watch", "--prefix", &svc.prefix, "--count", "3", "--connect-timeout", "30"])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("covrank watch starts");
    let mut ids = [5u32, 6, 7, 8].into_iter().cycle();
    let deadline = std::time::Instant::now() + T;
    let status = loop {
        if let Some(s) = watch.try_wait().expect("wait") {
            break s;
        }
        assert!(std::time::Instant::now() < deadline, "covrank watch did not finish");
        let id = ids.next().unwrap_or(5);
        let _ = c.call(|c| c.schedule(id), T);
        let _ = c.call(|c| c.unschedule(id), T);
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let mut out = String::new();
    watch.stdout.take().expect("stdout").read_to_string(&mut out).expect("read");
    assert!(status.success(), "{out}");
    assert!(out.starts_with("descriptor: covrank "), "{out}");
    assert!(out.contains(&format!("wire v{}", wire::WIRE_VERSION)), "{out}");
    assert!(out.contains("instrument 0 \"navcam\""), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("ranking ")).count(), 3, "{out}");
    assert!(out.contains("bound"), "{out}");
}

/// The C header alone says how to attach: this host builds every service name, the iceoryx2
/// global prefix and the QoS it requires from `covrank_ipc.h`'s `#define`s (no covrank code but
/// the message structs), opens every service of a live instance with those requirements (iceoryx2
/// refuses an open whose requirements the service does not meet), reads the descriptor and claims
/// control.
#[test]
fn a_host_attaches_from_the_c_header_alone() {
    use iceoryx2::prelude::*;
    common::pin_host();
    let svc = ServiceProcess::start("cheader", K);
    let header = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/ipc_types/include/covrank_ipc.h"))
        .expect("the C header");
    let defines: std::collections::HashMap<&str, &str> = header
        .lines()
        .filter_map(|l| l.strip_prefix("#define COVRANK_"))
        .filter_map(|l| l.split_once(' '))
        .map(|(k, v)| (k, v.trim()))
        .collect();
    let text = |k: &str| defines.get(k).map(|v| v.trim_matches('"').to_owned()).unwrap_or_else(|| panic!("no {k}"));
    let num = |k: &str| text(k).parse::<usize>().unwrap_or_else(|_| panic!("{k} is not a number"));
    let p = &svc.prefix;
    let name = |stream: &str| {
        ServiceName::new(&format!("{}/{p}/{}", text("SERVICE_ROOT"), text(stream))).expect("service name")
    };
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(format!("{}{p}{}", text("GLOBAL_PREFIX_HEAD"), text("GLOBAL_PREFIX_TAIL")).as_bytes())
            .expect("prefix");
    let node = NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node");
    let (slots, monitors, borrowed) = (num("HOST_SLOTS"), num("DEFAULT_MAX_MONITORS"), num("MAX_BORROWED_SAMPLES"));
    let to_service_overflow = num("HOST_STREAMS_SAFE_OVERFLOW") == 1;
    let to_host_overflow = num("SERVICE_STREAMS_SAFE_OVERFLOW") == 1;
    let nodes = num("SERVICE_NODES") + slots + monitors;
    macro_rules! open {
        ($stream:literal, $p:ty, $h:ty, $buffer:literal, $history:expr, $to_service:expr) => {{ open!($stream, $p, $h, $buffer, $history, $to_service, borrowed) }};
        ($stream:literal, $p:ty, $h:ty, $buffer:literal, $history:expr, $to_service:expr, $borrowed:expr) => {{
            let (publishers, subscribers, overflow) =
                if $to_service { (slots, 1, to_service_overflow) } else { (1, slots + monitors, to_host_overflow) };
            node.service_builder(&name($stream))
                .publish_subscribe::<$p>()
                .user_header::<$h>()
                .max_publishers(publishers)
                .max_subscribers(subscribers)
                .max_nodes(nodes)
                .history_size($history)
                .subscriber_max_buffer_size(num($buffer))
                .subscriber_max_borrowed_samples($borrowed)
                .enable_safe_overflow(overflow)
                .open()
                .unwrap_or_else(|e| panic!("{}: {e:?}", $stream))
        }};
    }
    let history = num("STREAM_HISTORY");
    // the service creates its services: wait for them
    let deadline = std::time::Instant::now() + T;
    while node.service_builder(&name("SERVICE_WAKE_HOST")).event().open().is_err() {
        assert!(std::time::Instant::now() < deadline, "the service did not come up");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let descriptor = open!("SERVICE_DESCRIPTOR", wire::Descriptor, (), "DESCRIPTOR_BUFFER", history, false);
    let _events = open!("SERVICE_EVENTS", wire::ObservationEvent, (), "EVENT_BUFFER", 0, true);
    let _grids = open!("SERVICE_GRIDS", [f32], wire::GridHeader, "GRID_BUFFER", 0, true);
    let requests = open!("SERVICE_REQUESTS", wire::Request, (), "REQUEST_BUFFER", 0, true);
    let answers = open!("SERVICE_ANSWERS", wire::Answer, (), "ANSWER_BUFFER", 0, false);
    let _rankings = open!(
        "SERVICE_RANKINGS",
        [wire::RankEntry],
        wire::RankingHeader,
        "RANKING_BUFFER",
        num("RANKING_HISTORY"),
        false,
        num("RANKING_BORROWED_SAMPLES")
    );
    let _e = open!("SERVICE_EXECUTED", [f32], wire::CoverageHeader, "KEYFRAME_BUFFER", history, false);
    let _p = open!("SERVICE_PENDING", [f32], wire::CoverageHeader, "KEYFRAME_BUFFER", history, false);
    for stream in ["SERVICE_WAKE_SERVICE", "SERVICE_WAKE_HOST"] {
        node.service_builder(&name(stream))
            .event()
            .event_id_max_value(num("WAKE_MAX_EVENT_ID"))
            .open()
            .unwrap_or_else(|e| panic!("{stream}: {e:?}"));
    }
    // the type names iceoryx2 compared are the header's
    // SAFETY: `type_name` is only unsafe to implement; calling it reads a static string.
    let names =
        unsafe { [<wire::Descriptor as ZeroCopySend>::type_name(), <wire::Request as ZeroCopySend>::type_name()] };
    assert_eq!(names, [text("TYPE_NAME_DESCRIPTOR").as_str(), text("TYPE_NAME_REQUEST").as_str()]);
    // the descriptor arrives from history (on the service's next tick)
    let sub = descriptor.subscriber_builder().create().expect("subscriber");
    let deadline = std::time::Instant::now() + T;
    let d = loop {
        if let Ok(Some(d)) = sub.receive() {
            break *d.payload();
        }
        assert!(std::time::Instant::now() < deadline, "no descriptor");
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    assert_eq!(d.wire_version as usize, num("WIRE_VERSION"));
    // claim control with a raw request
    let answers = answers.subscriber_builder().create().expect("answers");
    let publisher = requests.publisher_builder().create().expect("publisher");
    let claim = wire::Request { sequence: 1, host: 77, kind: num("REQUEST_CLAIM") as u16, _pad: [0; 6] };
    assert_eq!(publisher.send_copy(claim).expect("sent"), 1);
    let answer = loop {
        if let Ok(Some(a)) = answers.receive()
            && a.host == 77
        {
            break *a.payload();
        }
        assert!(std::time::Instant::now() < deadline, "no answer to the claim");
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    assert_eq!((answer.code, answer.holder), (wire::OK, 77));
}
