//! The from-scratch oracle: everything the engine maintains incrementally, recomputed from the
//! observation list, the terrain and the priority with plain loops. Property tests compare the
//! engine with it after random event sequences ([`check_engine`]).
//!
//! The oracle shares only the instrument model (profile, field of view) and the viewshed
//! algorithm (visibility is checked against R3 elsewhere) with the engine; overlays, matrices,
//! scores, contributions, removal losses and rankings are computed here independently, densely
//! over the whole grid. Its overlays run the viewshed over the whole r2 disc's window, not the
//! engine's cropped field-of-view block, and [`check_engine`] compares them cell by cell, so the
//! cropping is proven exact.

use std::collections::BTreeMap;

use super::coverage_engine::{CoverageEngine, ObsId, ObservationSpec};
use super::grid::{CellWindow, Grid};
use super::instrument::Instrument;
use super::lifecycle::ObsState;
use super::math::Real;
use super::ranking::{EngineConfig, RankBy, ShedMode};
use super::visibility::{Viewshed, Visibility};

/// Everything recomputed.
#[derive(Debug, Clone)]
pub struct OracleResult {
    /// E
    pub executed: Grid<f32>,
    /// P
    pub pending: Grid<f32>,
    /// score(E)
    pub executed_score: f64,
    /// score(P)
    pub pending_score: f64,
    /// contribution of every requested (c(o, P)) and pending (c(o, E) or removal loss)
    /// observation
    pub contributions: BTreeMap<ObsId, f64>,
    /// (id, key) of requested observations, highest key first, ties lower id first
    pub requested: Vec<(ObsId, f64)>,
    /// (id, key) of pending observations, lowest key first, ties lower id first
    pub pending_ranking: Vec<(ObsId, f64)>,
    /// per observation: the dense overlay (whole grid, row-major)
    pub overlays: BTreeMap<ObsId, Vec<f32>>,
}

impl OracleResult {
    /// pending_score + the k largest requested contributions.
    pub fn upper_bound(&self, k: usize) -> f64 {
        let mut c: Vec<f64> = self.requested.iter().map(|(id, _)| self.contributions[id]).collect();
        c.sort_by(|a, b| b.total_cmp(a));
        self.pending_score + c.iter().take(k).sum::<f64>()
    }
}

/// The dense (whole-grid) overlay of one observation.
pub fn dense_overlay<V: Viewshed>(
    viewshed: &mut V,
    terrain: &Grid<f32>,
    priority: &Grid<f32>,
    instrument: &Instrument,
    spec: &ObservationSpec,
) -> Vec<f32> {
    let g = *terrain.geometry();
    let mut out = vec![0.0f32; g.len()];
    let r2 = instrument.max_range();
    let Some(window) = g.window_within(&spec.position, r2) else { return out };
    let Ok(req) = instrument.viewshed_request(terrain, &spec.position, window) else { return out };
    let mut vis = vec![0u8; window.len()];
    if viewshed.compute(terrain, &req, &mut vis).is_err() {
        return out;
    }
    for r in 0..g.rows {
        for c in 0..g.cols {
            if !window.contains(r, c)
                || vis[(r - window.row0) * window.cols + (c - window.col0)] != Visibility::Visible.code()
            {
                continue;
            }
            let centre = g.cell_center(r, c);
            let (dx, dy) = (centre.x - spec.position.x, centre.y - spec.position.y);
            let d = (dx * dx + dy * dy).sqrt();
            let q = instrument.profile.quality(d);
            if q <= 0.0 {
                continue;
            }
            let tz = terrain.at(r, c) as Real + instrument.target_height;
            let elevation = (tz - req.origin.z).atan2(d).to_degrees();
            if instrument.fov.contains(&spec.position, &centre, spec.azimuth_deg, elevation) {
                out[g.index(r, c)] = (q as f32) * priority.at(r, c);
            }
        }
    }
    out
}

fn sum(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum()
}

fn gain(ov: &[f32], m: &[f32]) -> f64 {
    ov.iter().zip(m).map(|(&o, &mv)| (o as f64 - mv as f64).max(0.0)).sum()
}

/// Recomputes everything from scratch.
pub fn recompute<V: Viewshed>(
    viewshed: &mut V,
    terrain: &Grid<f32>,
    priority: &Grid<f32>,
    instruments: &[Instrument],
    observations: &[(ObservationSpec, ObsState)],
    config: &EngineConfig,
) -> OracleResult {
    let g = *terrain.geometry();
    let n = g.len();
    let mut overlays = BTreeMap::new();
    for (spec, _) in observations {
        let ins = &instruments[spec.instrument as usize];
        overlays.insert(spec.id, dense_overlay(viewshed, terrain, priority, ins, spec));
    }
    let mut e = vec![0.0f32; n];
    let mut p = vec![0.0f32; n];
    for (spec, state) in observations {
        let ov = &overlays[&spec.id];
        for i in 0..n {
            if *state == ObsState::Executed {
                e[i] = e[i].max(ov[i]);
            }
            if *state != ObsState::Requested {
                p[i] = p[i].max(ov[i]);
            }
        }
    }
    let mut contributions = BTreeMap::new();
    let mut requested = Vec::new();
    let mut pending_ranking = Vec::new();
    let pending_score = sum(&p);
    for (spec, state) in observations {
        let ov = &overlays[&spec.id];
        let c = match state {
            ObsState::Requested => gain(ov, &p),
            ObsState::Pending => match config.shed_mode {
                ShedMode::Contribution => gain(ov, &e),
                ShedMode::RemovalLoss => {
                    let mut without = e.clone();
                    for (other, s) in observations {
                        if other.id != spec.id && s.in_plan() {
                            for (w, &o) in without.iter_mut().zip(&overlays[&other.id]) {
                                *w = w.max(o);
                            }
                        }
                    }
                    pending_score - sum(&without)
                }
            },
            _ => continue,
        };
        contributions.insert(spec.id, c);
        let key = match config.rank_by {
            RankBy::Contribution => c,
            RankBy::PerUnitCost => c / spec.cost,
        };
        if *state == ObsState::Requested {
            requested.push((spec.id, key));
        } else {
            pending_ranking.push((spec.id, key));
        }
    }
    requested.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    pending_ranking.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let executed_score = sum(&e);
    OracleResult {
        executed: Grid::from_vec(g, e).unwrap_or_else(|_| unreachable!("sized from the geometry")),
        pending: Grid::from_vec(g, p).unwrap_or_else(|_| unreachable!("sized from the geometry")),
        executed_score,
        pending_score,
        contributions,
        requested,
        pending_ranking,
        overlays,
    }
}

/// Recomputes the engine's state from scratch with viewshed `viewshed`.
pub fn recompute_engine<V: Viewshed>(viewshed: &mut V, engine: &CoverageEngine) -> OracleResult {
    recompute(
        viewshed,
        engine.terrain(),
        engine.priority(),
        engine.instruments(),
        &engine.observations(),
        engine.config(),
    )
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}

/// Compares the engine with a from-scratch result: matrices exactly, scores, contributions and
/// upper bounds to `rel` (relative, with an absolute floor of `rel`), both rankings as orders
/// (each position's key equals the oracle's key at that position, so only ties may differ).
pub fn check_engine(engine: &CoverageEngine, o: &OracleResult, rel: f64) -> Result<(), String> {
    if engine.executed_matrix().data() != o.executed.data() {
        return Err("E differs from the from-scratch E".into());
    }
    if engine.pending_matrix().data() != o.pending.data() {
        return Err("P differs from the from-scratch P".into());
    }
    for id in o.overlays.keys() {
        let Some(ov) = engine.overlay(*id) else { return Err(format!("observation {id} missing")) };
        let g = engine.geometry();
        let dense = &o.overlays[id];
        let w: CellWindow = ov.window;
        // Cell by cell: the engine's (cropped) block holds exactly the full-disc values, and
        // every cell outside it is 0 in the full-disc overlay.
        for r in 0..g.rows {
            for c in 0..g.cols {
                let want = dense[g.index(r, c)];
                let got = if w.contains(r, c) { ov.value[(r - w.row0) * w.cols + (c - w.col0)] } else { 0.0 };
                if got.to_bits() != want.to_bits() && !(got == 0.0 && want == 0.0) {
                    return Err(format!(
                        "overlay of {id}: cell ({r}, {c}) is {got} in the engine (block {w:?}) but {want} from scratch"
                    ));
                }
            }
        }
        if !close(ov.total(), sum(dense), rel) {
            return Err(format!("overlay of {id}: engine total {} vs oracle {}", ov.total(), sum(dense)));
        }
    }
    if !close(engine.executed_score(), o.executed_score, rel) {
        return Err(format!("executed score {} vs oracle {}", engine.executed_score(), o.executed_score));
    }
    if !close(engine.pending_score(), o.pending_score, rel) {
        return Err(format!("pending score {} vs oracle {}", engine.pending_score(), o.pending_score));
    }
    for (name, ranking, want) in [
        ("requested", engine.requested_ranking().collect::<Vec<_>>(), &o.requested),
        ("pending", engine.pending_ranking().collect::<Vec<_>>(), &o.pending_ranking),
    ] {
        if ranking.len() != want.len() {
            return Err(format!("{name} ranking has {} entries, oracle {}", ranking.len(), want.len()));
        }
        for (i, (e, (_, wkey))) in ranking.iter().zip(want.iter()).enumerate() {
            let Some(&c) = o.contributions.get(&e.id) else {
                return Err(format!("{name} ranking: {} should not be ranked", e.id));
            };
            if e.contribution < 0.0 {
                return Err(format!("{name} ranking: {} has negative contribution {}", e.id, e.contribution));
            }
            if !close(e.contribution, c, rel) {
                return Err(format!("{name} ranking: contribution of {} is {} vs oracle {c}", e.id, e.contribution));
            }
            let key = match engine.config().rank_by {
                RankBy::Contribution => c,
                RankBy::PerUnitCost => c / e.cost,
            };
            if !close(key, *wkey, rel) {
                return Err(format!("{name} ranking position {i}: {} has key {key} but the oracle's is {wkey}", e.id));
            }
        }
    }
    for k in [0, 1, 3] {
        if !close(engine.upper_bound(k), o.upper_bound(k), rel) {
            return Err(format!("upper_bound({k}) {} vs oracle {}", engine.upper_bound(k), o.upper_bound(k)));
        }
    }
    Ok(())
}
