//! Fig. 11 (b) and (c): random problem sets (planned observations that make P, requested ones to
//! rank), each ranked at one resolution by the engine and by the paper's Fig. 10 loop.

use std::hint::black_box;
use std::time::Instant;

use anyhow::{Context, bail};
use covrank_component::engine::coverage::contribution;
use covrank_component::engine::overlay::Overlay;
use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Grid, ObsId, ObservationSpec, Point2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::plan::{Plan, instruments};
use super::timing::measure;

/// One random observation.
#[derive(Debug, Clone)]
pub(super) struct Obs {
    pub(super) instrument: u16,
    pub(super) position: Point2,
    pub(super) azimuth_deg: f64,
}

/// One problem set: planned observations (they make P) and requested ones (ranked).
#[derive(Debug, Clone)]
pub(super) struct ProblemSet {
    pub(super) planned: Vec<Obs>,
    pub(super) requested: Vec<Obs>,
}

pub(super) fn problem_sets(plan: &Plan) -> Vec<ProblemSet> {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed ^ 0xC11C);
    let n_ins = instruments().len() as u16;
    let side = plan.side_m();
    let obs = |rng: &mut ChaCha8Rng| Obs {
        instrument: rng.random_range(0..n_ins),
        // a metre away from the edges: the observer's cell exists at every k
        position: Point2::new(rng.random_range(1.0..side - 1.0), rng.random_range(1.0..side - 1.0)),
        azimuth_deg: rng.random_range(0.0..360.0),
    };
    (0..plan.sets)
        .map(|_| ProblemSet {
            planned: (0..plan.planned).map(|_| obs(&mut rng)).collect(),
            requested: (0..plan.observations).map(|_| obs(&mut rng)).collect(),
        })
        .collect()
}

/// Id of planned observation i (requested ones are 0 .. M).
pub(super) const PLANNED_ID0: ObsId = 1_000_000;

pub(super) fn spec(id: ObsId, o: &Obs) -> Event {
    Event::Add(ObservationSpec {
        id,
        instrument: o.instrument,
        position: o.position,
        azimuth_deg: o.azimuth_deg,
        cost: 1.0,
    })
}

/// The engine of one set at one resolution: planned observations added and scheduled, requested
/// ones added, in one batch whose overlays are computed on the plan's workers (the same engine
/// on any thread count).
pub(super) fn build(plan: &Plan, terrain: &Grid<f32>, set: &ProblemSet) -> anyhow::Result<CoverageEngine> {
    let priority = Grid::filled(*terrain.geometry(), 1.0f32);
    let mut e = CoverageEngine::new(terrain.clone(), priority, instruments(), EngineConfig::default())?
        .with_workers(plan.workers.clone());
    let mut events = Vec::with_capacity(2 * set.planned.len() + set.requested.len());
    for (i, o) in set.planned.iter().enumerate() {
        let id = PLANNED_ID0 + i as ObsId;
        events.push(spec(id, o));
        events.push(Event::Schedule(id));
    }
    events.extend(set.requested.iter().enumerate().map(|(i, o)| spec(i as ObsId, o)));
    e.apply_batch(&events)?;
    Ok(e)
}

/// The paper's Fig. 10 on given overlays: c(o, P) for each requested observation, sorted
/// highest first (ties by id).
pub(super) fn rank(overlays: &[Overlay], p: &Grid<f32>) -> Vec<(f64, usize)> {
    let mut v: Vec<(f64, usize)> = overlays.iter().enumerate().map(|(i, o)| (contribution(o, p), i)).collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    v
}

/// One set ranked at one k.
#[derive(Debug, Clone)]
pub(super) struct SetResult {
    /// c(o, P) of requested observation i
    pub(super) contributions: Vec<f64>,
    pub(super) top: ObsId,
    pub(super) build_s: f64,
    pub(super) rank_s: f64,
}

pub(super) fn run_set(plan: &Plan, terrain: &Grid<f32>, set: &ProblemSet) -> anyhow::Result<SetResult> {
    let t = Instant::now();
    let engine = build(plan, terrain, set)?;
    let top = engine.requested_ranking().next().map(|e| e.id).context("the ranking is empty")?;
    let build_s = t.elapsed().as_secs_f64();
    let mut contributions = vec![f64::NAN; set.requested.len()];
    let mut overlays = Vec::with_capacity(set.requested.len());
    for (i, c) in contributions.iter_mut().enumerate() {
        *c = engine.contribution(i as ObsId).context("a requested observation is missing")?;
        overlays.push(engine.overlay(i as ObsId).context("a requested observation is missing")?.clone());
    }
    // the engine's ranking and the Fig. 10 loop agree (same contributions, same order)
    let fig10 = rank(&overlays, engine.pending_matrix());
    if fig10.first().map(|x| x.1 as ObsId) != Some(top) {
        bail!("the engine's top pick {top} differs from a direct ranking's {:?}", fig10.first());
    }
    let (rank_s, _) = measure(plan.budget / 4, plan.min_samples, |_| {
        black_box(rank(&overlays, engine.pending_matrix()));
    });
    Ok(SetResult { contributions, top, build_s, rank_s })
}
