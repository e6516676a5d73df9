//! In-process tests of the event loop (service in a thread, client in the test) with a tiny
//! single-cell engine, so the transport, sequencing and answers are tested without the real
//! engine. The multi-process tests in the root `tests/` run the real engine through the binary.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use covrank_ipc_types::{self as wire, GridKind, GridScope};

use super::adapter::*;
use super::*;
use crate::client::{Client, ClientConfig, ClientError, Observation};
use crate::engine::grid::{CellWindow, Grid, GridGeometry};
use crate::engine::{FieldOfView, QualityProfile};

/// Each observation covers only its own cell with that cell's priority.
struct CellEngine {
    terrain: Grid<f32>,
    priority: Grid<f32>,
    executed: Grid<f32>,
    pending: Grid<f32>,
    obs: BTreeMap<ObsId, (ObservationSpec, ObsState)>,
    /// how many recomputations changed E, and P
    versions: (u64, u64),
    instruments: Vec<Instrument>,
    /// the cell of the observation the last event was about
    last_block: Option<CellWindow>,
}

impl CellEngine {
    fn new() -> Self {
        let g = GridGeometry::new(8, 8, 1.0, 0.0, 8.0).expect("geometry");
        Self {
            terrain: Grid::filled(g, 0.0),
            priority: Grid::filled(g, 1.0),
            executed: Grid::filled(g, 0.0),
            pending: Grid::filled(g, 0.0),
            obs: BTreeMap::new(),
            versions: (0, 0),
            last_block: None,
            instruments: ["navcam", "pancam"]
                .map(|name| Instrument {
                    name: name.to_owned(),
                    mast_height: 1.5,
                    target_height: 0.0,
                    fov: FieldOfView { width_deg: 360.0, min_elevation_deg: None, max_elevation_deg: Some(10.0) },
                    profile: QualityProfile::paper(0.5, 4.0, 0.5, 6.0, 0.2).expect("profile"),
                })
                .into(),
        }
    }
    fn cell(&self, spec: &ObservationSpec) -> (usize, usize) {
        self.terrain.geometry().cell_of(&spec.position).unwrap_or((0, 0))
    }
    fn recompute(&mut self) {
        let (e0, p0) = (self.executed.data().to_vec(), self.pending.data().to_vec());
        self.recompute_grids();
        self.versions.0 += u64::from(e0 != self.executed.data());
        self.versions.1 += u64::from(p0 != self.pending.data());
    }
    fn recompute_grids(&mut self) {
        self.executed.data_mut().fill(0.0);
        self.pending.data_mut().fill(0.0);
        for (spec, state) in self.obs.values() {
            let (r, c) = self.terrain.geometry().cell_of(&spec.position).unwrap_or((0, 0));
            let v = self.priority.at(r, c);
            if *state == ObsState::Executed {
                self.executed.set(r, c, self.executed.at(r, c).max(v));
            }
            if *state != ObsState::Requested {
                self.pending.set(r, c, self.pending.at(r, c).max(v));
            }
        }
    }
    fn contribution(&self, spec: &ObservationSpec, m: &Grid<f32>) -> f64 {
        let (r, c) = self.cell(spec);
        f64::from((self.priority.at(r, c) - m.at(r, c)).max(0.0))
    }
    fn ranked(&self, state: ObsState, m: &Grid<f32>, desc: bool) -> Vec<RankEntry> {
        let mut v: Vec<RankEntry> = self
            .obs
            .values()
            .filter(|(_, s)| *s == state)
            .map(|(spec, s)| RankEntry {
                id: spec.id,
                contribution: self.contribution(spec, m),
                state: *s,
                cost: spec.cost,
            })
            .collect();
        v.sort_by(|a, b| {
            let o = a.contribution.total_cmp(&b.contribution);
            (if desc { o.reverse() } else { o }).then(a.id.cmp(&b.id))
        });
        v
    }
}

fn rej(code: u16, field: &'static str) -> Rejection {
    let code = wire::ErrorCode::try_from(code).unwrap_or(wire::ErrorCode::Other);
    Rejection { code, field, message: String::new() }
}

impl RankingEngine for CellEngine {
    fn apply(&mut self, event: &Event) -> Result<(), Rejection> {
        use ObsState::*;
        self.last_block = None;
        let id = match event {
            Event::Add(spec) => Some(spec.id),
            Event::Schedule(id)
            | Event::Unschedule(id)
            | Event::Commit(id)
            | Event::Execute(id)
            | Event::Rescind(id)
            | Event::Withdraw(id) => Some(*id),
            Event::TerrainPatch(_) | Event::PriorityPatch(_) => None,
        };
        // (a withdrawn observation's cell is the one it had)
        let before = id.and_then(|i| self.block(i));
        let transition = |obs: &mut BTreeMap<ObsId, (ObservationSpec, ObsState)>, id: ObsId, from: &[ObsState], to| {
            let (_, s) = obs.get_mut(&id).ok_or(rej(2, "id"))?;
            if !from.contains(s) {
                return Err(rej(3, "id"));
            }
            *s = to;
            Ok(())
        };
        match event {
            Event::Add(spec) => {
                if self.obs.contains_key(&spec.id) {
                    return Err(rej(1, "id"));
                }
                if self.terrain.geometry().cell_of(&spec.position).is_none() {
                    return Err(rej(6, "x"));
                }
                self.obs.insert(spec.id, (spec.clone(), Requested));
            }
            Event::Schedule(id) => transition(&mut self.obs, *id, &[Requested], Pending)?,
            Event::Unschedule(id) => transition(&mut self.obs, *id, &[Pending], Requested)?,
            Event::Commit(id) => transition(&mut self.obs, *id, &[Pending], Committed)?,
            Event::Execute(id) => transition(&mut self.obs, *id, &[Committed], Executed)?,
            Event::Rescind(id) => transition(&mut self.obs, *id, &[Committed], Requested)?,
            Event::Withdraw(id) => {
                match self.obs.get(id) {
                    None => return Err(rej(2, "id")),
                    Some((_, Executed)) => return Err(rej(3, "id")),
                    Some(_) => {}
                }
                self.obs.remove(id);
            }
            Event::TerrainPatch(p) => self.terrain.write_patch(p).map_err(|_| rej(7, "row0"))?,
            Event::PriorityPatch(p) => self.priority.write_patch(p).map_err(|_| rej(7, "row0"))?,
        }
        self.recompute();
        self.last_block = before.or_else(|| id.and_then(|i| self.block(i)));
        Ok(())
    }
    fn last_event_windows(&self) -> [Option<CellWindow>; 2] {
        [self.last_block; 2]
    }
    fn executed_score(&self) -> f64 {
        self.executed.data().iter().map(|v| f64::from(*v)).sum()
    }
    fn pending_score(&self) -> f64 {
        self.pending.data().iter().map(|v| f64::from(*v)).sum()
    }
    fn executed_version(&self) -> u64 {
        self.versions.0
    }
    fn pending_version(&self) -> u64 {
        self.versions.1
    }
    fn requested_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.ranked(ObsState::Requested, &self.pending, true).into_iter()
    }
    fn pending_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.ranked(ObsState::Pending, &self.executed, false).into_iter()
    }
    fn upper_bound(&self, k: usize) -> f64 {
        self.pending_score() + self.requested_ranking().take(k).map(|e| e.contribution).sum::<f64>()
    }
    fn suggest_add(&mut self) -> Option<ObsId> {
        self.requested_ranking().next().map(|e| e.id)
    }
    fn suggest_shed(&mut self) -> Option<ObsId> {
        self.pending_ranking().next().map(|e| e.id)
    }
    fn executed_matrix(&self) -> &Grid<f32> {
        &self.executed
    }
    fn pending_matrix(&self) -> &Grid<f32> {
        &self.pending
    }
    fn geometry(&self) -> &GridGeometry {
        self.terrain.geometry()
    }
    fn instruments(&self) -> &[Instrument] {
        &self.instruments
    }
    fn block(&self, id: ObsId) -> Option<CellWindow> {
        let (spec, _) = self.obs.get(&id)?;
        let (row0, col0) = self.cell(spec);
        Some(CellWindow { row0, col0, rows: 1, cols: 1 })
    }
    fn counts(&self) -> StateCounts {
        let mut c = StateCounts::default();
        for (_, s) in self.obs.values() {
            match s {
                ObsState::Requested => c.requested += 1,
                ObsState::Pending => c.pending += 1,
                ObsState::Committed => c.committed += 1,
                ObsState::Executed => c.executed += 1,
            }
        }
        c
    }
    fn live_ids(&self) -> Vec<ObsId> {
        self.obs.keys().copied().collect()
    }
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A service thread on a unique instance; stopped and joined on drop.
struct Running {
    instance: String,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// A test instance's unique name.
fn instance_name(name: &str) -> String {
    format!("t{}-{}-{name}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// The configuration of a test service: top K = 3, no signal handling.
fn test_config(instance: &str) -> ServiceConfig {
    let mut cfg = ServiceConfig::new(instance);
    cfg.top_k = 3;
    cfg.handle_signals = false;
    cfg
}

impl Running {
    fn start(name: &str) -> Self {
        Self::start_with(name, |_| {})
    }
    /// [`Running::start`] with the configuration changed by `tweak`.
    fn start_with(name: &str, tweak: impl FnOnce(&mut ServiceConfig) + Send + 'static) -> Self {
        let instance = instance_name(name);
        let stop = Arc::new(AtomicBool::new(false));
        let (stop2, inst2) = (stop.clone(), instance.clone());
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let mut cfg = test_config(&inst2);
            cfg.tick = Duration::from_millis(20);
            tweak(&mut cfg);
            let service = CoverageService::new(CellEngine::new(), cfg).expect("service starts");
            tx.send(()).expect("report start");
            service.run(|| stop2.load(Ordering::Relaxed)).expect("loop runs");
        });
        rx.recv_timeout(Duration::from_secs(20)).expect("service started");
        Self { instance, stop, thread: Some(thread) }
    }
    fn client(&self) -> Client {
        Client::connect(ClientConfig::new(&self.instance)).expect("client connects")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        remove_shm_files(&self.instance);
    }
}

use crate::transport::remove_shm_files;

/// An observation on cell (0, x) of the 8 x 8 test grid (row 0 is y 7..8).
fn obs(id: u32, x: f64) -> Observation {
    Observation { id, instrument: 0, x, y: 7.5, azimuth_deg: 0.0, cost: 0.0 }
}

const T: Duration = Duration::from_secs(10);

#[test]
fn events_are_answered_and_ranked_in_order() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("order");
    let mut c = svc.client();
    let (a, r) = c.call(|c| c.add(&obs(1, 0.5)), T)?;
    assert_eq!(a.code, wire::OK);
    let r = r.ok_or("no ranking")?;
    assert_eq!(r.requested.len(), 1);
    assert_eq!((r.requested[0].id, r.requested[0].contribution), (1, 1.0));
    assert_eq!(r.suggested_add(), Some(1));
    // a burst without waiting: every one answered, in order, the last ranking reflects all
    let mut seqs = Vec::new();
    for id in 2..=6u32 {
        seqs.push(c.add(&obs(id, f64::from(id) + 0.5))?);
    }
    seqs.push(c.schedule(2)?);
    seqs.push(c.schedule(99)?);
    for s in &seqs[..6] {
        assert_eq!(c.wait_answer(*s, T)?.code, wire::OK);
    }
    let bad = c.wait_answer(seqs[6], T)?;
    assert_eq!((bad.code, bad.field_name_str()), (wire::ERR_UNKNOWN_ID, "id"));
    let r = c.wait_ranking(seqs[5], false, T)?;
    assert_eq!(r.header.requested, 5);
    assert_eq!(r.header.pending, 1);
    assert_eq!(r.requested.len(), 3, "top K = 3");
    assert_eq!(r.header.pending_score, 1.0);
    let full = c.full_ranking(T)?;
    assert_eq!(full.requested.len(), 5);
    assert_eq!(full.pending.len(), 1);
    c.wait_coverage(&full.header, T)?;
    let p = c.pending_coverage()?.ok_or("no pending grid")?;
    assert_eq!(p.values().iter().sum::<f32>(), 1.0);
    assert_eq!(p.header().rows, 8);
    Ok(())
}

#[test]
fn an_applied_event_is_answered_by_its_ranking_and_refusals_on_answers() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("fold");
    let mut c = svc.client();
    // a raw subscriber of both streams beside the client
    let names = wire::ServiceNames::new(&svc.instance)?;
    let node = crate::transport::node(&names, "raw-observer", false)?;
    let services = Services::new(&node, &names, Side::Host)?;
    let answers = services.answers.subscriber_builder().create()?;
    let rankings = services.rankings.subscriber_builder().create()?;
    // a burst far longer than the rankings buffer, refusals among the applied events
    let mut sent = Vec::new();
    for id in 1..=40u32 {
        let s = if id % 7 == 0 { c.schedule(1000 + id)? } else { c.add(&obs(id, f64::from(id % 8) + 0.5))? };
        sent.push((s, id % 7 != 0));
    }
    let last_applied = sent.iter().rev().find(|(_, ok)| *ok).map(|(s, _)| *s).ok_or("none applied")?;
    for (s, ok) in &sent {
        let a = c.wait_answer(*s, T)?;
        assert_eq!((a.sequence, a.host, a.epoch), (*s, c.host_id(), c.epoch()));
        if *ok {
            assert_eq!((a.code, a.flags, a.expected_sequence, a.holder), (wire::OK, 0, *s, c.host_id()));
        } else {
            assert_eq!((a.code, a.field_name_str()), (wire::ERR_UNKNOWN_ID, "id"));
        }
    }
    // on the wire: an Answer for each refusal only, the rankings flagged as answers
    let deadline = std::time::Instant::now() + T;
    let (mut refusals, mut flagged_last) = (Vec::new(), false);
    while !flagged_last || refusals.len() < 5 {
        while let Some(a) = answers.receive()? {
            assert_eq!(a.code, wire::ERR_UNKNOWN_ID, "an Answer for an applied event: {:?}", a.payload());
            refusals.push(a.sequence);
        }
        while let Some(r) = rankings.receive()? {
            let h = r.user_header();
            flagged_last |= h.last_sequence == last_applied && h.flags & wire::RANKING_FLAG_ANSWER != 0;
        }
        assert!(std::time::Instant::now() < deadline, "refusals {refusals:?}, last flagged {flagged_last}");
        std::thread::sleep(Duration::from_millis(2));
    }
    let expected: Vec<u64> = sent.iter().filter(|(_, ok)| !ok).map(|(s, _)| *s).collect();
    assert_eq!(refusals, expected);
    Ok(())
}

#[test]
fn an_answering_ranking_carries_the_service_time_of_its_event() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("timing");
    let mut c = svc.client();
    let first = c.full_ranking(T)?;
    assert_eq!((first.header.service_ns, first.header.engine_ns), (0, 0), "a requested ranking answers no event");
    for id in 1..=4u32 {
        let (a, r) = c.call(|c| c.add(&obs(id, f64::from(id) + 0.5)), T)?;
        assert_eq!(a.code, wire::OK);
        let h = r.ok_or("no ranking")?.header;
        assert_ne!(h.flags & wire::RANKING_FLAG_ANSWER, 0);
        // (times are never compared with a bound: only their order)
        assert!(h.engine_ns > 0 && h.service_ns >= h.engine_ns, "{h:?}");
    }
    // a refused event is answered on `answers`; the next ranking, of a request, carries no time
    let (a, _) = c.call(|c| c.schedule(99), T)?;
    assert_eq!(a.code, wire::ERR_UNKNOWN_ID);
    let full = c.full_ranking(T)?;
    assert_eq!((full.header.service_ns, full.header.engine_ns), (0, 0));
    Ok(())
}

#[test]
fn a_skipped_sequence_number_is_never_taken_as_applied() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("skip");
    let mut c = svc.client();
    let s1 = c.add(&obs(1, 0.5))?;
    c.set_next_sequence(s1 + 3);
    let s = c.add(&obs(2, 1.5))?;
    let s2 = c.add(&obs(3, 2.5))?;
    // the message after the gap is answered (gap flagged), the one after it by its ranking
    assert!(matches!(c.wait_answer(s1 + 1, T), Err(ClientError::AnswerLost(n)) if n == s1 + 1));
    let a = c.wait_answer(s, T)?;
    assert_eq!((a.code, a.flags), (wire::OK, wire::ANSWER_FLAG_SEQUENCE_GAP));
    assert_eq!(c.wait_answer(s2, T)?.flags, 0);
    // an answer already taken is not given again
    let again = c.wait_answer(s2, Duration::from_millis(50));
    assert!(matches!(again, Err(ClientError::AnswerLost(_)) | Err(ClientError::Timeout(..))), "{again:?}");
    Ok(())
}

#[test]
fn a_batch_that_ends_in_a_refusal_still_delivers_its_windows() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("refusedlast");
    let mut c = svc.client();
    for id in 1..=3u32 {
        c.apply(|c| c.add(&obs(id, f64::from(id) + 0.5)), T)?;
    }
    // each schedule (which moves P) followed at once by a refused one: a batch that holds both
    // ends in a refusal, and its ranking that answers nothing carries P's window
    let mut sent = Vec::new();
    for id in 1..=3u32 {
        sent.push(c.schedule(id)?);
        sent.push(c.schedule(900 + id)?);
    }
    for (k, s) in sent.iter().enumerate() {
        let a = c.wait_answer(*s, T)?;
        assert_eq!(a.code, if k % 2 == 0 { wire::OK } else { wire::ERR_UNKNOWN_ID });
    }
    let latest = c.latest_ranking()?.ok_or("no ranking")?;
    assert_eq!(latest.header.pending, 3);
    c.wait_coverage(&latest.header, T)?;
    let p = c.pending_coverage()?.ok_or("no pending grid")?;
    assert_eq!(p.header().version, latest.header.pending_version);
    assert_eq!(p.values().iter().sum::<f32>(), 3.0);
    Ok(())
}

#[test]
fn each_grid_is_published_again_only_when_it_changes() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("addcov");
    let mut c = svc.client();
    let (_, r) = c.call(|c| c.add(&obs(1, 0.5)), T)?;
    let r = r.ok_or("no ranking")?;
    c.wait_coverage(&r.header, T)?;
    let versions = |h: &wire::RankingHeader| (h.executed_version, h.pending_version);
    let v0 = versions(&r.header);
    // (the latest sample of each grid: its version and its last sequence number)
    let grids = |c: &mut Client| -> Result<_, Box<dyn std::error::Error>> {
        let e = c.executed_coverage()?.map(|g| (g.header().version, g.header().last_sequence));
        let p = c.pending_coverage()?.map(|g| (g.header().version, g.header().last_sequence));
        Ok((e, p))
    };
    let published = grids(&mut c)?;
    // an add: a requested observation is in neither E nor P
    let (_, r) = c.call(|c| c.add(&obs(2, 1.5)), T)?;
    let r = r.ok_or("no ranking")?;
    assert_eq!(versions(&r.header), v0, "an add changes neither grid");
    assert_eq!(r.header.requested, 2);
    // a schedule moves P on, and only P is sent again
    let (_, r) = c.call(|c| c.schedule(2), T)?;
    let h1 = r.ok_or("no ranking")?.header;
    assert_eq!(versions(&h1), (v0.0, v0.1 + 1));
    c.wait_coverage(&h1, T)?;
    let (e, p) = grids(&mut c)?;
    assert_eq!(e, published.0, "E was not sent again");
    assert_eq!(p.map(|p| p.0), Some(h1.pending_version));
    assert_eq!(c.pending_coverage()?.ok_or("no pending grid")?.values().iter().sum::<f32>(), 1.0);
    // a commit keeps it in the plan: nothing to publish
    let (a, r) = c.call(|c| c.commit(2), T)?;
    assert_eq!(a.code, wire::OK);
    let r = r.ok_or("no ranking")?;
    assert_eq!((versions(&r.header), r.header.committed), (versions(&h1), 1));
    assert_eq!(grids(&mut c)?, (e, p));
    // an execute changes E only (the observation was in P already)
    let (_, r) = c.call(|c| c.execute(2), T)?;
    let h2 = r.ok_or("no ranking")?.header;
    assert_eq!(versions(&h2), (v0.0 + 1, h1.pending_version));
    c.wait_coverage(&h2, T)?;
    let (e2, p2) = grids(&mut c)?;
    assert_eq!(e2.map(|e| e.0), Some(h2.executed_version));
    assert_eq!(p2, p, "P was not sent again");
    assert_eq!(c.executed_coverage()?.ok_or("no executed grid")?.values().iter().sum::<f32>(), 1.0);
    // a resync sends both again, at the same versions
    let r = c.resync(T)?;
    assert_eq!(versions(&r.header), versions(&h2));
    let deadline = std::time::Instant::now() + T;
    loop {
        let (e3, p3) = grids(&mut c)?;
        let fresh = |g: Option<(u64, u64)>, old: Option<(u64, u64)>| g.is_some_and(|g| Some(g) != old);
        if fresh(e3, e2) && fresh(p3, p2) {
            assert_eq!((e3.map(|e| e.0), p3.map(|p| p.0)), (e2.map(|e| e.0), p2.map(|p| p.0)));
            break;
        }
        assert!(std::time::Instant::now() < deadline, "a resync publishes both grids");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    Ok(())
}

/// A message the test host sends about an observation.
type HostMessage = fn(&mut Client, u32) -> Result<u64, ClientError>;

#[test]
fn keyframes_written_between_messages_hold_the_grid_at_their_version() -> Result<(), Box<dyn std::error::Error>> {
    // a keyframe of each changed matrix at every 1 ms tick, written 3 of the 64 cells a step:
    // events arrive while keyframes are partly written
    let svc = Running::start_with("kfsteps", |cfg| {
        cfg.tick = Duration::from_millis(1);
        cfg.keyframe_interval = Duration::from_millis(1);
        cfg.keyframe_step_cells = 3;
    });
    let names = wire::ServiceNames::new(&svc.instance)?;
    let node = transport::node(&names, "keyframe-reader", false)?;
    let services = transport::Services::new(&node, &names, transport::Side::Host)?;
    let keyframes = [
        services.executed.subscriber_builder().create().map_err(|e| format!("{e:?}"))?,
        services.pending.subscriber_builder().create().map_err(|e| format!("{e:?}"))?,
    ];
    let mut c = svc.client();
    // observation id on cell (0, id - 1); the test's own account of each one's state
    let mut state = [ObsState::Requested; 8];
    for id in 1..=8u32 {
        c.apply(|c| c.add(&obs(id, f64::from(id) - 0.5)), T)?;
    }
    // E and P at every version a ranking reported (CellEngine: priority 1 on the cells of the
    // executed observations, and of those not requested)
    let grid = |state: &[ObsState; 8], of: fn(ObsState) -> bool| -> Vec<f32> {
        let mut g = vec![0.0; 64];
        for (k, s) in state.iter().enumerate() {
            if of(*s) {
                g[k] = 1.0;
            }
        }
        g
    };
    let executed = |s: ObsState| s == ObsState::Executed;
    let pending = |s: ObsState| s != ObsState::Requested;
    let mut expected: [BTreeMap<u64, Vec<f32>>; 2] = [BTreeMap::new(), BTreeMap::new()];
    let note = |expected: &mut [BTreeMap<u64, Vec<f32>>; 2], h: &wire::RankingHeader, state: &[ObsState; 8]| {
        expected[0].insert(h.executed_version, grid(state, executed));
        expected[1].insert(h.pending_version, grid(state, pending));
    };
    note(&mut expected, &c.latest_ranking()?.ok_or("no ranking")?.header, &state);
    let mut compared = [0usize; 2];
    let mut read_keyframes = |expected: &[BTreeMap<u64, Vec<f32>>; 2]| -> Result<(), Box<dyn std::error::Error>> {
        for i in 0..2 {
            while let Some(sample) = keyframes[i].receive().map_err(|e| format!("{e:?}"))? {
                let h = *sample.user_header();
                assert!(h.is_full());
                let want = expected[i].get(&h.version).ok_or("a keyframe at a version no ranking reported")?;
                assert_eq!(sample.payload(), &want[..], "keyframe of matrix {i} at version {}", h.version);
                compared[i] += 1;
            }
        }
        Ok(())
    };
    for k in 0..3000usize {
        let i = k * 3 % 8;
        let id = i as u32 + 1;
        let (send, to): (HostMessage, ObsState) = match state[i] {
            ObsState::Requested => (Client::schedule, ObsState::Pending),
            // now and then one goes on to be executed (E changes); the others go back
            ObsState::Pending if k % 500 == 499 => (Client::commit, ObsState::Committed),
            ObsState::Pending => (Client::unschedule, ObsState::Requested),
            ObsState::Committed => (Client::execute, ObsState::Executed),
            _ => continue,
        };
        let (answer, ranking) = c.call(|c| send(c, id), T)?;
        assert_eq!(answer.code, wire::OK);
        state[i] = to;
        note(&mut expected, &ranking.ok_or("no ranking")?.header, &state);
        read_keyframes(&expected)?;
        // the host's own views (full grids and windows in whatever order they came) likewise
        for (i, expected) in expected.iter().enumerate() {
            let view = if i == 0 { c.executed_coverage()? } else { c.pending_coverage()? };
            let view = view.ok_or("no view")?;
            let want = expected.get(&view.header().version).ok_or("a view at a version no ranking reported")?;
            assert_eq!(view.values(), &want[..], "view of matrix {i} at version {}", view.header().version);
        }
    }
    std::thread::sleep(Duration::from_millis(20));
    read_keyframes(&expected)?;
    assert!(compared[0] >= 1 && compared[1] >= 20, "keyframes compared: {compared:?}");
    Ok(())
}

#[test]
fn bad_messages_get_named_errors_and_change_nothing() {
    let svc = Running::start("bad");
    let mut c = svc.client();
    c.call(|c| c.add(&obs(1, 0.5)), T).expect("add");
    let before = c.full_ranking(T).expect("full");
    let unknown_kind = wire::ObservationEvent { kind: 77, id: 1, ..Default::default() };
    let (a, _) = c.call(|c| c.send_event(unknown_kind), T).expect("answer");
    assert_eq!((a.code, a.field, a.field_name_str()), (wire::ERR_UNKNOWN_KIND, wire::FIELD_KIND, "kind"));
    let (a, _) = c.call(|c| c.add(&obs(2, f64::NAN)), T).expect("answer");
    assert_eq!((a.code, a.field_name_str()), (wire::ERR_NON_FINITE, "x"));
    let (a, _) = c.call(|c| c.add(&obs(1, 0.5)), T).expect("answer");
    assert_eq!((a.code, a.field_name_str()), (wire::ERR_DUPLICATE_ID, "id"));
    let hdr =
        wire::GridHeader { rows: 2, cols: 2, kind: wire::GRID_PRIORITY, scope: wire::GRID_PATCH, ..Default::default() };
    let (a, _) = c.call(|c| c.send_grid_raw(hdr, &[0.5; 3]), T).expect("answer");
    assert_eq!((a.code, a.field_name_str()), (wire::ERR_BAD_SLICE_LENGTH, "values"));
    let after = c.full_ranking(T).expect("full");
    assert_eq!(before.requested, after.requested);
    assert_eq!(before.header.pending_score, after.header.pending_score);
}

#[test]
fn priority_patch_changes_the_ranking() {
    let svc = Running::start("prio");
    let mut c = svc.client();
    c.call(|c| c.add(&obs(1, 0.5)), T).expect("add");
    let (a, r) = c
        .call(
            |c| {
                c.send_grid_with(
                    GridKind::Priority,
                    GridScope::Patch,
                    wire::Window { row0: 0, col0: 0, rows: 1, cols: 1 },
                    |_| 0.25,
                )
            },
            T,
        )
        .expect("patch");
    assert_eq!(a.code, wire::OK);
    assert_eq!(r.expect("ranking").requested[0].contribution, 0.25);
    let (rows, cols, _) = c.grid_shape();
    let full = c.full_window();
    let (a, r) = c
        .call(|c| c.send_grid(GridKind::Priority, GridScope::Full, full, &vec![0.5; rows * cols]), T)
        .expect("full grid");
    assert_eq!(a.code, wire::OK);
    assert_eq!(r.expect("ranking").requested[0].contribution, 0.5);
}

#[test]
fn stale_and_gapped_sequence_numbers_are_reported() {
    let svc = Running::start("seq");
    let mut c = svc.client();
    let s1 = c.add(&obs(1, 0.5)).expect("send");
    assert_eq!(c.wait_answer(s1, T).expect("answer").flags, 0);
    // skip two numbers: the service flags the gap but applies the message
    c.set_next_sequence(s1 + 3);
    let s = c.add(&obs(2, 1.5)).expect("send");
    let a = c.wait_answer(s, T).expect("answer");
    assert_eq!((a.code, a.flags, a.expected_sequence), (wire::OK, wire::ANSWER_FLAG_SEQUENCE_GAP, s1 + 1));
    // a number already used is stale: refused, nothing changes
    c.set_next_sequence(s1);
    let s = c.add(&obs(3, 2.5)).expect("send");
    let a = c.wait_answer(s, T).expect("answer");
    assert_eq!((a.code, a.field_name_str()), (wire::ERR_STALE_SEQUENCE, "sequence"));
    c.set_next_sequence(s1 + 4);
    let full = c.full_ranking(T).expect("full");
    assert_eq!(full.requested.iter().map(|e| e.id).collect::<Vec<_>>(), vec![1, 2]);
    // the counter cannot saturate: u64::MAX is refused by the client, and by the service
    c.set_next_sequence(u64::MAX);
    assert!(matches!(c.add(&obs(5, 4.5)), Err(ClientError::SequenceExhausted)));
    c.set_next_sequence(s1 + 5);
    // a second controlling host is refused, naming the prefix and the holder
    let holder = c.host_id();
    match Client::connect(ClientConfig::new(&svc.instance)) {
        Err(ClientError::Claimed { instance, holder: h }) => {
            assert_eq!((instance.as_str(), h), (svc.instance.as_str(), holder));
            let text = ClientError::Claimed { instance, holder: h }.to_string();
            assert!(text.contains(&svc.instance) && text.contains(&format!("{holder:#018x}")), "{text}");
        }
        other => panic!("a second controller was not refused: {other:?}"),
    }
    // once the first host is gone, another claims: its own numbering becomes the baseline
    drop(c);
    let mut other = Client::connect(ClientConfig::new(&svc.instance)).expect("second client");
    let s = other.add(&obs(4, 3.5)).expect("send");
    assert_eq!(other.wait_answer(s, T).expect("answer").flags, 0);
}

#[test]
fn the_service_refuses_the_last_sequence_number() {
    let svc = Running::start("seqmax");
    let c = svc.client();
    // a raw host publisher with the controller's id and the number u64::MAX
    let names = wire::ServiceNames::new(&svc.instance).expect("names");
    let node = crate::transport::node(&names, "raw-host", false).expect("node");
    let services = Services::new(&node, &names, Side::Host).expect("services");
    let events = crate::transport::publisher(&services.events, "raw events").expect("publisher");
    let answers = services.answers.subscriber_builder().create().expect("subscriber");
    let ev = wire::ObservationEvent {
        sequence: u64::MAX,
        host: c.host_id(),
        kind: wire::EVENT_SCHEDULE,
        id: 1,
        ..Default::default()
    };
    assert_eq!(events.send_copy(ev).expect("sent"), 1);
    let deadline = std::time::Instant::now() + T;
    let answer = loop {
        if let Ok(Some(a)) = answers.receive()
            && a.sequence == u64::MAX
        {
            break *a.payload();
        }
        assert!(std::time::Instant::now() < deadline, "no answer");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(
        (answer.code, answer.host, answer.field_name_str()),
        (wire::ERR_SEQUENCE_EXHAUSTED, c.host_id(), "sequence")
    );
}

#[test]
fn a_monitor_reads_the_descriptor_rankings_and_coverage() -> Result<(), Box<dyn std::error::Error>> {
    let svc = Running::start("monitor");
    let mut c = svc.client();
    let mut m = Client::connect(ClientConfig::monitor(&svc.instance))?;
    assert_eq!(m.descriptor().wire_version, wire::WIRE_VERSION);
    assert_eq!(m.instrument("pancam")?, 1);
    assert!(matches!(m.instrument("hazcam"), Err(ClientError::UnknownInstrument(_))));
    let pancam = &m.descriptor().instruments()[1];
    assert_eq!(
        (pancam.name_str(), pancam.knots().len(), pancam.flags),
        ("pancam", 4, wire::INSTRUMENT_FLAG_MAX_ELEVATION)
    );
    assert!(matches!(m.schedule(1), Err(ClientError::ReadOnly)));
    c.apply(|c| c.add(&obs(1, 0.5)), T)?;
    let r = c.apply(|c| c.schedule(1), T)?;
    let seen = m.wait_ranking(r.header.last_sequence, false, T)?;
    assert_eq!(seen.header.pending, 1);
    m.wait_coverage(&seen.header, T)?;
    assert_eq!(m.pending_coverage()?.ok_or("no view")?.values()[0], 1.0);
    // the descriptor names the controller
    let deadline = std::time::Instant::now() + T;
    while m.descriptor().controller != c.host_id() {
        assert!(std::time::Instant::now() < deadline, "controller not in the descriptor");
        let _ = m.latest_ranking()?;
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// The events message of another wire version: the same layout, another type name.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, iceoryx2::prelude::ZeroCopySend)]
#[type_name("covrank::v0::ObservationEvent")]
struct OtherVersionEvent {
    sequence: u64,
    host: u64,
    x: f64,
    y: f64,
    azimuth_deg: f64,
    cost: f64,
    id: u32,
    kind: u16,
    instrument: u16,
}

#[test]
fn a_peer_of_another_wire_version_is_refused_by_name() -> Result<(), Box<dyn std::error::Error>> {
    use iceoryx2::prelude::*;
    assert_eq!(size_of::<OtherVersionEvent>(), size_of::<wire::ObservationEvent>());
    let instance = instance_name("wire");
    let names = wire::ServiceNames::new(&instance)?;
    {
        let config = crate::transport::config_for(&names)?;
        let node = NodeBuilder::new().config(&config).create::<ipc::Service>()?;
        // a host of another version got there first
        let _other = node
            .service_builder(&ServiceName::new(&names.events)?)
            .publish_subscribe::<OtherVersionEvent>()
            .open_or_create()?;
        let Err(err) = Services::new(&node, &names, Side::Service { max_monitors: 2 }) else {
            panic!("opened services of another type")
        };
        assert!(
            matches!(err, TransportError::WireMismatch { context: "events service", wire_version: wire::WIRE_VERSION }),
            "{err:?}"
        );
        // the service itself refuses to start on that instance, naming the problem
        let mut cfg = ServiceConfig::new(&instance);
        cfg.handle_signals = false;
        let Err(err) = CoverageService::new(CellEngine::new(), cfg) else { panic!("the service started") };
        assert!(err.to_string().contains("another wire version"), "{err}");
        // and so does a client
        let mut cfg = ClientConfig::new(&instance);
        cfg.connect_timeout = Duration::from_secs(1);
        let Err(err) = Client::connect(cfg) else { panic!("the client connected") };
        assert!(err.to_string().contains("another wire version"), "{err}");
    }
    remove_shm_files(&instance);
    Ok(())
}

/// What a test tells a service whose event loop it drives by hand.
enum Drive {
    /// run the loop's drains until told otherwise
    Run,
    /// stop draining (messages queue up)
    Pause,
    /// one drain, as after an empty round (`true`) or right after a batch (`false`): reports
    /// how many messages it handled
    DrainOnce(bool),
    Stop,
}

/// A service in a thread whose event loop the test drives ([`Drive`]); dropping it stops the
/// thread and removes the instance's files (also when the test fails).
struct Driven {
    instance: String,
    commands: std::sync::mpsc::Sender<Drive>,
    reports: std::sync::mpsc::Receiver<Result<usize, String>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Driven {
    fn start(name: &str) -> Result<Self, Box<dyn std::error::Error>> {
        let instance = instance_name(name);
        let (commands, to_loop) = std::sync::mpsc::channel::<Drive>();
        let (report, reports) = std::sync::mpsc::channel::<Result<usize, String>>();
        let inst = instance.clone();
        let thread = std::thread::spawn(move || {
            let mut cfg = test_config(&inst);
            // (no interval's full grid: a host whose view fell behind is brought back by the
            // resend it asks for, as the loop answers it)
            cfg.keyframe_interval = Duration::from_secs(3600);
            let mut service = match CoverageService::new(CellEngine::new(), cfg) {
                Ok(s) => s,
                Err(e) => {
                    let _ = report.send(Err(format!("the service did not start: {e}")));
                    return;
                }
            };
            let _ = report.send(Ok(0));
            let mut running = true;
            let (mut last_tick, mut ticks) = (std::time::Instant::now(), 0);
            loop {
                match to_loop.try_recv() {
                    Ok(Drive::Run) => running = true,
                    Ok(Drive::Pause) => {
                        running = false;
                        let _ = report.send(Ok(0));
                    }
                    Ok(Drive::DrainOnce(idle)) => {
                        service.core.idle_since_batch = idle;
                        let _ = report.send(Ok(service.core.drain()));
                    }
                    Ok(Drive::Stop) | Err(std::sync::mpsc::TryRecvError::Disconnected) => break,
                    Err(std::sync::mpsc::TryRecvError::Empty) => {}
                }
                if running {
                    if service.core.drain() == 0 && service.core.keyframe_copying() {
                        service.core.keyframe_step();
                    }
                    if super::take_notifications(&service.listener) {
                        service.core.resend();
                    }
                    // (the housekeeping tick connects late subscribers to the descriptor's history)
                    if last_tick.elapsed() >= Duration::from_millis(2) {
                        last_tick = std::time::Instant::now();
                        ticks += 1;
                        service.core.housekeeping(ticks);
                    }
                }
                std::thread::yield_now();
            }
        });
        let driven = Self { instance, commands, reports, thread: Some(thread) };
        driven.reports.recv_timeout(T)??;
        Ok(driven)
    }

    /// Sends `command`; waits for the loop's report when it gives one.
    fn tell(&self, command: Drive) -> Result<usize, Box<dyn std::error::Error>> {
        let reports = matches!(command, Drive::Pause | Drive::DrainOnce(_));
        self.commands.send(command)?;
        Ok(if reports { self.reports.recv_timeout(T)?? } else { 0 })
    }
}

impl Drop for Driven {
    fn drop(&mut self) {
        let _ = self.commands.send(Drive::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        remove_shm_files(&self.instance);
    }
}

#[test]
fn messages_that_queued_up_are_one_batch_and_a_waiting_hosts_message_is_answered_alone()
-> Result<(), Box<dyn std::error::Error>> {
    let svc = Driven::start("drive")?;
    let mut c = Client::connect(ClientConfig::new(&svc.instance))?;
    for id in 1..=2u32 {
        c.apply(|c| c.add(&obs(id, f64::from(id) + 0.5)), T)?;
    }
    let before = c.latest_ranking()?.ok_or("no ranking")?.header.ranking_number;
    svc.tell(Drive::Pause)?;
    // ten messages wait on the events stream
    let mut sent = Vec::new();
    for k in 0..10 {
        sent.push(if k % 2 == 0 { c.schedule(1)? } else { c.unschedule(1)? });
    }
    // after an empty round (a host that waits for each answer): the first message alone
    assert_eq!(svc.tell(Drive::DrainOnce(true))?, 1);
    // right after that batch: everything that queued up, in one batch
    assert_eq!(svc.tell(Drive::DrainOnce(false))?, 9);
    svc.tell(Drive::Run)?;
    for s in &sent {
        assert_eq!(c.wait_answer(*s, T)?.code, wire::OK);
    }
    // every applied event is answered by its own ranking; the batch's last carries the batch's
    // changed window of P. (Ten rankings overflow the host's buffer: the first window is lost,
    // the host asks for a resend, and its full ranking may be the latest.)
    let r = c.wait_ranking(sent[9], false, T)?;
    let resent = u64::from(r.header.flags & wire::RANKING_FLAG_FULL != 0);
    assert_eq!(r.header.ranking_number, before + 10 + resent);
    assert_eq!(r.header.pending, 0, "the tenth unscheduled again");
    c.wait_coverage(&r.header, T)?;
    let p = c.pending_coverage()?.ok_or("no pending grid")?;
    assert_eq!(p.header().version, r.header.pending_version);
    assert_eq!(p.values().iter().sum::<f32>(), 0.0);
    Ok(())
}
