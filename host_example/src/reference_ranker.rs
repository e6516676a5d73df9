//! [`ReferenceRanker`]: a small from-scratch coverage ranker (R3 visibility, paper section IV)
//! used by the host's own tests and as a stand-in when the engine is not available. It recomputes
//! everything on every event, so it is slow but obviously right; the real engine is incremental.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use covrank_component::engine::math::bearing_deg;
use covrank_component::engine::math::bearing_difference_deg;
use covrank_component::engine::visibility::SightOrigin;
use covrank_component::engine::visibility::reference::visible_r3;

use crate::contract::{CellWindow, Event, Grid, GridGeometry, ObsId, ObsState, ObservationSpec, RankEntry};
use crate::instrument::InstrumentModel;
use crate::ranker::{CoverageRanker, RankerError, RankingView};

#[derive(Debug, Clone)]
struct Obs {
    spec: ObservationSpec,
    state: ObsState,
    window: CellWindow,
    /// quality * fov * visible (unweighted), over `window`
    quality: Vec<f32>,
}

/// From-scratch ranker over a terrain grid, a priority grid and instrument models.
#[derive(Debug)]
pub struct ReferenceRanker {
    terrain: Grid<f32>,
    priority: Grid<f32>,
    instruments: Vec<InstrumentModel>,
    obs: Vec<Obs>,
    executed: Grid<f32>,
    pending: Grid<f32>,
    rng: ChaCha8Rng,
    view: RankingView,
    bound_k: usize,
}

fn rejected(code: u16, field: &str, message: impl Into<String>) -> RankerError {
    RankerError::Rejected { code, field: field.into(), message: message.into() }
}

impl ReferenceRanker {
    /// A ranker over `terrain` with `priority` weights (same geometry).
    pub fn new(
        terrain: Grid<f32>,
        priority: Grid<f32>,
        instruments: Vec<InstrumentModel>,
        seed: u64,
        bound_k: usize,
    ) -> Result<Self, RankerError> {
        if terrain.geometry() != priority.geometry() {
            return Err(rejected(99, "priority", "priority grid geometry differs from the terrain's"));
        }
        let g = *terrain.geometry();
        let mut r = Self {
            terrain,
            priority,
            instruments,
            obs: Vec::new(),
            executed: Grid::filled(g, 0.0),
            pending: Grid::filled(g, 0.0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            view: RankingView::default(),
            bound_k,
        };
        r.refresh();
        Ok(r)
    }

    fn overlay(&self, spec: &ObservationSpec) -> Result<(CellWindow, Vec<f32>), RankerError> {
        let ins = self
            .instruments
            .get(spec.instrument as usize)
            .ok_or_else(|| rejected(4, "instrument", format!("unknown instrument {}", spec.instrument)))?;
        let g = *self.terrain.geometry();
        let origin = SightOrigin::standing_at(&self.terrain, &spec.position, ins.mast_height)
            .map_err(|e| rejected(6, "x", e.to_string()))?;
        let Some(w) = g.window_within(&spec.position, ins.r2) else {
            return Ok((CellWindow { row0: 0, col0: 0, rows: 0, cols: 0 }, Vec::new()));
        };
        let mut q = vec![0.0f32; w.len()];
        for r in w.row0..w.row_end() {
            for c in w.col0..w.col_end() {
                let p = g.cell_center(r, c);
                let d = (p - spec.position).norm();
                let mut v = ins.quality(d);
                if v > 0.0 && ins.fov_deg < 360.0 {
                    let b = bearing_deg(&spec.position, &p);
                    if bearing_difference_deg(b, spec.azimuth_deg) > ins.fov_deg / 2.0 {
                        v = 0.0;
                    }
                }
                let tz = self.terrain.at(r, c);
                if v > 0.0 && (tz.is_nan() || !visible_r3(&self.terrain, &origin, r, c, tz as f64)) {
                    v = 0.0;
                }
                q[(r - w.row0) * w.cols + (c - w.col0)] = v as f32;
            }
        }
        Ok((w, q))
    }

    fn weighted(&self, o: &Obs, r: usize, c: usize) -> f32 {
        o.quality[(r - o.window.row0) * o.window.cols + (c - o.window.col0)] * self.priority.at(r, c)
    }

    fn contribution(&self, o: &Obs, m: &Grid<f32>) -> f64 {
        let mut s = 0.0f64;
        for r in o.window.row0..o.window.row_end() {
            for c in o.window.col0..o.window.col_end() {
                s += (self.weighted(o, r, c) - m.at(r, c)).max(0.0) as f64;
            }
        }
        s
    }

    fn refresh(&mut self) {
        let g = *self.terrain.geometry();
        let mut e = Grid::filled(g, 0.0f32);
        for o in self.obs.iter().filter(|o| o.state == ObsState::Executed) {
            for r in o.window.row0..o.window.row_end() {
                for c in o.window.col0..o.window.col_end() {
                    let v = self.weighted(o, r, c).max(e.at(r, c));
                    e.set(r, c, v);
                }
            }
        }
        let mut p = e.clone();
        for o in self.obs.iter().filter(|o| matches!(o.state, ObsState::Pending | ObsState::Committed)) {
            for r in o.window.row0..o.window.row_end() {
                for c in o.window.col0..o.window.col_end() {
                    let v = self.weighted(o, r, c).max(p.at(r, c));
                    p.set(r, c, v);
                }
            }
        }
        let entry = |o: &Obs, m: &Grid<f32>| RankEntry {
            id: o.spec.id,
            contribution: self.contribution(o, m),
            state: o.state,
            cost: o.spec.cost,
        };
        let mut requested: Vec<RankEntry> =
            self.obs.iter().filter(|o| o.state == ObsState::Requested).map(|o| entry(o, &p)).collect();
        requested.sort_by(|a, b| b.contribution.total_cmp(&a.contribution).then(a.id.cmp(&b.id)));
        let mut pending: Vec<RankEntry> =
            self.obs.iter().filter(|o| o.state == ObsState::Pending).map(|o| entry(o, &e)).collect();
        pending.sort_by(|a, b| a.contribution.total_cmp(&b.contribution).then(a.id.cmp(&b.id)));
        let sum = |m: &Grid<f32>| m.data().iter().map(|&v| v as f64).sum::<f64>();
        let (es, ps) = (sum(&e), sum(&p));
        let bound = ps + requested.iter().take(self.bound_k).map(|r| r.contribution).sum::<f64>();
        let suggested_add = pick(&mut self.rng, &requested, |c, _| c);
        let suggested_shed = pick(&mut self.rng, &pending, |c, max| (max - c) + 0.05 * max + 1e-9);
        self.executed = e;
        self.pending = p;
        self.view = RankingView {
            applied: self.view.applied,
            executed_score: es,
            pending_score: ps,
            upper_bound: bound,
            suggested_add,
            suggested_shed,
            requested,
            pending,
        };
    }

    fn find(&self, id: ObsId) -> Result<usize, RankerError> {
        self.obs.iter().position(|o| o.spec.id == id).ok_or_else(|| rejected(2, "id", format!("unknown id {id}")))
    }

    fn transition(&mut self, id: ObsId, from: &[ObsState], to: Option<ObsState>) -> Result<(), RankerError> {
        let i = self.find(id)?;
        if !from.contains(&self.obs[i].state) {
            return Err(rejected(3, "id", format!("observation {id} is {:?}", self.obs[i].state)));
        }
        match to {
            Some(s) => self.obs[i].state = s,
            None => {
                self.obs.remove(i);
            }
        }
        Ok(())
    }
}

/// Seeded pick with probability proportional to `weight(contribution, max contribution)`.
fn pick(rng: &mut ChaCha8Rng, entries: &[RankEntry], weight: impl Fn(f64, f64) -> f64) -> Option<ObsId> {
    let max = entries.iter().map(|e| e.contribution).fold(0.0, f64::max);
    let w: Vec<f64> = entries.iter().map(|e| weight(e.contribution, max).max(0.0)).collect();
    let total: f64 = w.iter().sum();
    if entries.is_empty() {
        return None;
    }
    if total <= 0.0 {
        return Some(entries[0].id);
    }
    let mut x = rng.random::<f64>() * total;
    for (e, wi) in entries.iter().zip(&w) {
        if x < *wi {
            return Some(e.id);
        }
        x -= wi;
    }
    entries.last().map(|e| e.id)
}

impl CoverageRanker for ReferenceRanker {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn send(&mut self, event: &Event) -> Result<(), RankerError> {
        use ObsState::*;
        match event {
            Event::Add(spec) => {
                if self.obs.iter().any(|o| o.spec.id == spec.id) {
                    return Err(rejected(1, "id", format!("duplicate id {}", spec.id)));
                }
                let (window, quality) = self.overlay(spec)?;
                self.obs.push(Obs { spec: spec.clone(), state: Requested, window, quality });
            }
            Event::Schedule(id) => self.transition(*id, &[Requested], Some(Pending))?,
            Event::Unschedule(id) => self.transition(*id, &[Pending], Some(Requested))?,
            Event::Commit(id) => self.transition(*id, &[Pending], Some(Committed))?,
            Event::Execute(id) => self.transition(*id, &[Committed], Some(Executed))?,
            Event::Rescind(id) => self.transition(*id, &[Committed], Some(Requested))?,
            Event::Withdraw(id) => self.transition(*id, &[Requested, Pending, Committed], None)?,
            Event::TerrainPatch(p) => {
                let mut t = self.terrain.clone();
                t.write_patch(p).map_err(|e| rejected(7, "rows", e.to_string()))?;
                let old = std::mem::replace(&mut self.terrain, t);
                let specs: Vec<ObservationSpec> = self.obs.iter().map(|o| o.spec.clone()).collect();
                let mut recomputed = Vec::with_capacity(specs.len());
                for s in &specs {
                    match self.overlay(s) {
                        Ok(x) => recomputed.push(x),
                        Err(e) => {
                            self.terrain = old;
                            return Err(e);
                        }
                    }
                }
                for (o, (w, q)) in self.obs.iter_mut().zip(recomputed) {
                    o.window = w;
                    o.quality = q;
                }
            }
            Event::PriorityPatch(p) => {
                if p.values.iter().any(|v| !(0.0..=1.0).contains(v)) {
                    return Err(rejected(9, "values", "priority outside [0, 1]"));
                }
                self.priority.write_patch(p).map_err(|e| rejected(7, "rows", e.to_string()))?;
            }
        }
        self.view.applied += 1;
        self.refresh();
        Ok(())
    }

    fn view(&self) -> &RankingView {
        &self.view
    }

    fn geometry(&self) -> GridGeometry {
        *self.terrain.geometry()
    }

    fn executed_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        Ok(self.executed.clone())
    }

    fn pending_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        Ok(self.pending.clone())
    }

    fn state(&self, id: ObsId) -> Option<ObsState> {
        self.obs.iter().find(|o| o.spec.id == id).map(|o| o.state)
    }
}
