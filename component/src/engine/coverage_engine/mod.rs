//! The coverage engine façade: observations, their lifecycle, overlays, the coverage matrices
//! E and P, scores, contributions and both rankings, all kept up to date incrementally. What
//! each piece means is in the module that owns it: the instrument model in
//! [`instrument`](super::instrument), overlays in [`overlay`](super::overlay), keys, ties and
//! picks in [`ranking`](super::ranking), validation and terrain patches in `events`.
//!
//! * **Unknown terrain.** Unknown target cells are hidden (as in
//!   [`visibility`](super::visibility)), so they never earn coverage; an observation cannot be
//!   added on unknown ground, and one whose ground a patch makes unknown covers nothing until it
//!   is known again.
//! * **Upper bound.** [`CoverageEngine::upper_bound`]`(k)` = score(P) + the k largest raw
//!   requested contributions c(o, P): valid by submodularity whatever the ranking key.
//! * **Matrices.** E and P are row-major `Grid<f32>`s over the working grid, served as they are
//!   by [`CoverageEngine::executed_matrix`] and [`CoverageEngine::pending_matrix`].
//!
//! # Incremental updates
//!
//! Every event touches only the observations whose blocks overlap the region it changes, found
//! through a [`BucketIndex`] over overlay blocks (or, for an event around an observation's own
//! block, the neighbour list that observation keeps):
//!
//! | event | matrices | re-scored |
//! |---|---|---|
//! | add | none | the new observation |
//! | schedule | P = max(P, o) over o's block | requested overlapping o (and pending, removal-loss mode) |
//! | unschedule, rescind, withdraw (planned) | P rebuilt over o's block from E and the overlapping planned overlays | as schedule |
//! | commit | none (o stays in P) | o leaves the pending ranking |
//! | execute | E = max(E, o) over o's block; P unchanged (it already held o) | pending overlapping o |
//! | terrain patch | overlays whose terrain dependency window meets the patch recomputed; E and P rebuilt over their blocks | everything overlapping those blocks |
//! | priority patch | overlays overlapping the patch re-weighted (no visibility); E and P rebuilt over the patch | everything overlapping the patch |
//!
//! The rankings are ordered sets (`RankIndex`) keyed by (key, id) and updated for the
//! re-scored entries only. Scores are kept as f64 running sums of exact per-cell changes.
//! `oracle.rs` recomputes everything from scratch; property tests compare the two after random
//! event sequences.
//!
//! # Modules
//!
//! * `slots`: the per-observation records and the `SlotStore` that owns them, the value
//!   arena and the neighbour lists;
//! * `rankings`: the requested and pending rankings over the hot records;
//! * `events`: validation and the path of each event;
//! * `rescore`: delta re-scoring, full re-scores and the rebuilds of E and P;
//! * `batch`: the bulk work on the engine's workers (batched adds, pipelined: a segment's
//!   overlays computed while the segment before it is applied; the overlays of a terrain
//!   patch), bit-identical to the serial path on any thread count and segment size;
//! * `prefetch_pass`: the passes that start fetching what a schedule or a rebuild reads.

use std::cmp::Reverse;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::error::BuildError;
use super::grid::{CellWindow, Grid, GridGeometry};
use super::instrument::Instrument;
use super::lifecycle::{ObsState, Transition};
use super::math::Real;
use super::overlay::{Overlay, OverlayBuilder};
use super::parallel::{Threads, Workers};
use super::prefetch::prefetch;
use super::priority::first_bad_weight;
use super::ranking::{EngineConfig, Key, RankEntry, pick_add_in_runs, pick_shed_in_runs};
use super::spatial_index::BucketIndex;
use super::visibility::{ProductionViewshed, ReferenceR3, Viewshed, ViewshedRequest, VisibilityError};

pub use super::error::EventError;
pub use super::event::{EngineSnapshot, Event, InstrumentId, ObsId, ObservationSpec, StateCounts, WorkCounters};

mod batch;
mod events;
#[cfg(test)]
mod parallel_tests;
mod prefetch_pass;
mod rankings;
mod rescore;
mod slots;
#[cfg(test)]
mod tests;

pub use batch::BatchError;
use rankings::Rankings;
use slots::SlotStore;

/// The viewshed an engine computes overlays with: the production sweep (the default), or the
/// R3 definition (slow; for tests that need each cell's answer independent of the requested
/// window, since the sweep's tolerance can depend on it in rare cases on rugged terrain).
#[derive(Debug, Clone)]
pub enum EngineViewshed {
    /// [`ProductionViewshed`] (boxed: its scratch makes it much larger than the R3 variant)
    Sweep(Box<ProductionViewshed>),
    /// [`ReferenceR3`]
    Reference(ReferenceR3),
}

impl Viewshed for EngineViewshed {
    fn name(&self) -> &'static str {
        match self {
            Self::Sweep(v) => v.name(),
            Self::Reference(v) => v.name(),
        }
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        match self {
            Self::Sweep(v) => v.compute(terrain, req, out),
            Self::Reference(v) => v.compute(terrain, req, out),
        }
    }
}

/// Buffers the event paths reuse (taken and put back, so an event allocates nothing once
/// they have grown).
#[derive(Debug, Default)]
struct Scratch {
    /// slots found by an index query or a neighbour list
    slots: Vec<u32>,
    /// E (or a copy of it) over a window
    executed: Vec<f32>,
    /// P over a window
    pending: Vec<f32>,
    /// E or P over a window before it changed (for delta re-scoring)
    old: Vec<f32>,
    /// per row of the window of the last matrix change: the changed columns [lo, hi)
    spans: Vec<(usize, usize)>,
    /// a pick's running sums at the ends of the ranking's runs
    pick_ends: Vec<f64>,
}

/// The coverage engine.
#[derive(Debug)]
pub struct CoverageEngine {
    /// shared (not copied) with the workers computing a batch's overlays while the calling
    /// thread applies the events before them; a patch writes it when no batch holds it
    terrain: Arc<Grid<f32>>,
    priority: Arc<Grid<f32>>,
    instruments: Arc<[Instrument]>,
    config: EngineConfig,
    executed: Grid<f32>,
    pending: Grid<f32>,
    executed_score: f64,
    pending_score: f64,
    /// how many writes changed E, and P (see [`Self::executed_version`])
    executed_version: u64,
    pending_version: u64,
    /// the observations: slots, records, value arena, neighbour lists
    store: SlotStore,
    /// slots by block
    index: BucketIndex,
    rankings: Rankings,
    counts: StateCounts,
    builder: OverlayBuilder<EngineViewshed>,
    rng: ChaCha8Rng,
    scratch: Scratch,
    /// how many schedules ran the schedule prefetch pass (for its test)
    prefetch_passes: u64,
    /// arena bytes from which a schedule runs the prefetch pass (`PREFETCH_ABOVE_BYTES`; tests
    /// set 0 or `usize::MAX`)
    prefetch_above: usize,
    /// rebuild P over the whole block of an observation leaving the plan, not only where it held
    /// P's value (the reference the held window is tested against; false)
    rebuild_whole_block: bool,
    work: WorkCounters,
    /// the farthest any observation's terrain dependency window has reached beyond its block,
    /// cells (never decreases; the margin of the index query of a terrain patch)
    dep_reach: usize,
    /// where bulk work runs ([`Self::with_threads`])
    workers: Workers,
    /// fewest overlays, and cells of full re-scores, computed on the workers rather than on the
    /// calling thread (`batch::PARALLEL_OVERLAYS_FROM`, `rescore::PARALLEL_RESCORE_CELLS`;
    /// tests set 0 to run every bulk path on the workers)
    parallel_from: (usize, usize),
    /// adds per segment of a pipelined batch (`batch::SEGMENT_ADDS`; tests set small ones to
    /// put segment boundaries everywhere)
    segment_adds: usize,
    /// the block of the observation the last event was about ([`Self::last_event_block`])
    last_block: Option<CellWindow>,
    /// E's and P's changed cells' bounding box after the last event, where the engine compared
    /// the cells ([`Self::last_event_windows`])
    last_changed: [Option<CellWindow>; 2],
}

/// Arena size (bytes of overlay values) from which a schedule first prefetches what it will
/// read. The pass pays when an event's data come from memory rather than from a cache (a
/// state of tens of MB) and costs its instructions when they are in L2 already; the threshold
/// sits between the two (BENCHMARKS.md, engine section). It changes no result, only when
/// lines are requested.
const PREFETCH_ABOVE_BYTES: usize = 8 << 20;

impl CoverageEngine {
    /// A new engine over a working grid's terrain and priority (same geometry) and instruments.
    pub fn new(
        terrain: Grid<f32>,
        priority: Grid<f32>,
        instruments: Vec<Instrument>,
        config: EngineConfig,
    ) -> Result<Self, BuildError> {
        let g = *terrain.geometry();
        let pg = priority.geometry();
        if pg.rows != g.rows || pg.cols != g.cols || (pg.cell_size - g.cell_size).abs() > 1e-9 * g.cell_size {
            return Err(BuildError::PriorityGeometry {
                rows: pg.rows,
                cols: pg.cols,
                cell: pg.cell_size,
                terrain_rows: g.rows,
                terrain_cols: g.cols,
                terrain_cell: g.cell_size,
            });
        }
        if let Some((index, value)) = first_bad_weight(priority.data()) {
            return Err(BuildError::PriorityOutOfRange { index, value });
        }
        if let Some(v) = terrain.data().iter().find(|v| v.is_infinite()) {
            return Err(BuildError::InfiniteTerrain { value: *v as Real });
        }
        if u32::try_from(g.rows).is_err() || u32::try_from(g.cols).is_err() {
            return Err(BuildError::GridTooLarge { rows: g.rows, cols: g.cols });
        }
        if instruments.len() > InstrumentId::MAX as usize + 1 {
            return Err(BuildError::TooManyInstruments);
        }
        for (i, ins) in instruments.iter().enumerate() {
            if instruments[..i].iter().any(|o| o.name == ins.name) {
                return Err(BuildError::DuplicateInstrument { name: ins.name.clone() });
            }
            let ok = ins.mast_height.is_finite()
                && ins.mast_height >= 0.0
                && ins.target_height.is_finite()
                && ins.target_height >= 0.0
                && ins.fov.width_deg > 0.0
                && ins.fov.width_deg <= 360.0;
            if !ok {
                return Err(BuildError::BadInstrument { name: ins.name.clone() });
            }
        }
        // The priority takes the terrain's origin (the geometry is the working grid's).
        let (rows, cols, cell) = (pg.rows, pg.cols, pg.cell_size);
        let priority = Grid::from_vec(g, priority.into_vec()).map_err(|_| BuildError::PriorityGeometry {
            rows,
            cols,
            cell,
            terrain_rows: g.rows,
            terrain_cols: g.cols,
            terrain_cell: g.cell_size,
        })?;
        Ok(Self {
            executed: Grid::filled(g, 0.0),
            pending: Grid::filled(g, 0.0),
            executed_score: 0.0,
            pending_score: 0.0,
            executed_version: 0,
            pending_version: 0,
            store: SlotStore::default(),
            index: BucketIndex::for_instruments(&g, &instruments),
            rankings: Rankings::new(config.rank_by),
            counts: StateCounts::default(),
            builder: OverlayBuilder::new(EngineViewshed::Sweep(Box::default())),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            scratch: Scratch::default(),
            prefetch_passes: 0,
            prefetch_above: PREFETCH_ABOVE_BYTES,
            rebuild_whole_block: false,
            work: WorkCounters::default(),
            dep_reach: 0,
            workers: Workers::default(),
            parallel_from: (batch::PARALLEL_OVERLAYS_FROM, rescore::PARALLEL_RESCORE_CELLS),
            segment_adds: batch::SEGMENT_ADDS,
            last_block: None,
            last_changed: [None; 2],
            terrain: Arc::new(terrain),
            priority: Arc::new(priority),
            instruments: instruments.into(),
            config,
        })
    }

    /// The engine computing its overlays with `viewshed` instead of the default sweep. Call it
    /// before adding observations (overlays already computed are not redone).
    pub fn with_viewshed(mut self, viewshed: EngineViewshed) -> Self {
        self.builder = OverlayBuilder::new(viewshed);
        self
    }

    /// The engine running its bulk work (the overlays of [`Self::apply_batch`] and of terrain
    /// patches, the re-scores of patches) on `threads` threads: every core by default, 1 for
    /// the serial path (no pool). The answers are the same bit for bit on any count.
    pub fn with_threads(self, threads: Threads) -> Self {
        self.with_workers(Workers::new(threads))
    }

    /// The engine running its bulk work on `workers` (a pool shared with other work).
    pub fn with_workers(mut self, workers: Workers) -> Self {
        self.workers = workers;
        self
    }

    /// Where the engine runs its bulk work.
    pub fn workers(&self) -> &Workers {
        &self.workers
    }

    /// Applies one event. Atomic: on `Err` nothing changed.
    pub fn apply(&mut self, event: &Event) -> Result<(), EventError> {
        self.last_block = None;
        self.last_changed = [None; 2];
        match event {
            Event::Add(spec) => self.add(spec),
            Event::Schedule(id) => self.transition(*id, Transition::Schedule),
            Event::Unschedule(id) => self.transition(*id, Transition::Unschedule),
            Event::Commit(id) => self.transition(*id, Transition::Commit),
            Event::Execute(id) => self.transition(*id, Transition::Execute),
            Event::Rescind(id) => self.transition(*id, Transition::Rescind),
            Event::Withdraw(id) => self.transition(*id, Transition::Withdraw),
            Event::TerrainPatch(p) => self.terrain_patch(p),
            Event::PriorityPatch(p) => self.priority_patch(p),
        }
    }

    fn entry(&self, id: ObsId) -> Option<RankEntry> {
        self.store.slot(id).map(|s| {
            let h = &self.store.hot[s];
            RankEntry { id, contribution: h.contribution, state: h.state, cost: self.store.kept[s].cost }
        })
    }

    // ----- queries -----

    /// After an observation event applied: the block of that observation (for a withdraw, the
    /// block it had), the only window where the event may have changed E and P. `None` after a
    /// patch (which may change them anywhere) or an event that was refused.
    pub fn last_event_block(&self) -> Option<CellWindow> {
        self.last_block
    }

    /// After an observation event applied: for E and for P, a window that holds every cell of
    /// the matrix whose bits the event changed. Where the event rewrote a matrix cell by cell
    /// (P on a schedule, an unschedule, a rescind or a withdraw from the plan; E on an execute
    /// in the contribution shed mode) it is the smallest one, the bounding box of the changed
    /// cells; otherwise it is the observation's block ([`Self::last_event_block`]). `None`
    /// after a patch or a refused event, as the block.
    pub fn last_event_windows(&self) -> [Option<CellWindow>; 2] {
        self.last_changed.map(|w| w.or(self.last_block))
    }

    /// The version of E: how many of the engine's writes have changed E (at least one cell's
    /// bits) since it was made. It moves on with every event that changes E and with no other,
    /// so a host or a service can tell whether E needs to be read or sent again.
    pub fn executed_version(&self) -> u64 {
        self.executed_version
    }

    /// The version of P, as [`Self::executed_version`] is E's.
    pub fn pending_version(&self) -> u64 {
        self.pending_version
    }

    /// score(E).
    pub fn executed_score(&self) -> f64 {
        self.executed_score
    }

    /// score(P).
    pub fn pending_score(&self) -> f64 {
        self.pending_score
    }

    /// Requested observations by c(o, P), highest first (ties: lower id first); the ranking key
    /// is contribution per unit cost under [`super::RankBy::PerUnitCost`].
    pub fn requested_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.rankings.requested_ids().filter_map(|id| self.entry(id))
    }

    /// Pending (not committed) observations by c(o, E) (or removal loss), lowest first (ties:
    /// lower id first); per unit cost under [`super::RankBy::PerUnitCost`].
    pub fn pending_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.rankings.pending_ids().filter_map(|id| self.entry(id))
    }

    /// The first `k` entries of [`Self::requested_ranking`], then the first `k` of
    /// [`Self::pending_ranking`], each given to `put`; returns how many are requested. The same
    /// entries as those iterators give (tested), read in batches: a batch's records are asked
    /// for (prefetched) before any is read, so that when an event has pushed them out of the
    /// caches their misses overlap instead of following one another (about half the time of the
    /// iterators' reading at 1 000 observations).
    pub fn ranked_entries(&self, k: usize, mut put: impl FnMut(RankEntry)) -> usize {
        let requested = self.entries_of(self.rankings.requested_ids(), k, &mut put);
        self.entries_of(self.rankings.pending_ids(), k, &mut put);
        requested
    }

    /// The records of the first `k` of `ids` that have one, to `put` (see
    /// [`Self::ranked_entries`]); returns how many.
    fn entries_of(&self, mut ids: impl Iterator<Item = ObsId>, k: usize, put: &mut impl FnMut(RankEntry)) -> usize {
        const BATCH: usize = 16;
        let mut batch = [(0, 0); BATCH];
        let mut taken = 0;
        while taken < k {
            let want = BATCH.min(k - taken);
            let mut n = 0;
            for id in ids.by_ref() {
                let Some(s) = self.store.slot(id) else { continue };
                prefetch(&self.store.hot[s]);
                prefetch(&self.store.kept[s]);
                batch[n] = (id, s);
                n += 1;
                if n == want {
                    break;
                }
            }
            for &(id, s) in &batch[..n] {
                let h = &self.store.hot[s];
                put(RankEntry { id, contribution: h.contribution, state: h.state, cost: self.store.kept[s].cost });
            }
            taken += n;
            if n < want {
                break; // (the ids ran out)
            }
        }
        taken
    }

    /// pending_score + the sum of the k largest requested contributions c(o, P): no set of k
    /// more observations can raise score(P) above this (monotone submodularity).
    pub fn upper_bound(&self, k: usize) -> f64 {
        self.pending_score + self.rankings.top_requested_sum(k)
    }

    /// A seeded probabilistic pick among the requested observations (formula in
    /// [`super::ranking`]); `None` when there is none.
    pub fn suggest_add(&mut self) -> Option<ObsId> {
        if self.rankings.no_requested() {
            return None;
        }
        let u: f64 = self.rng.random();
        let key = |&(Reverse(k), _): &(Reverse<Key>, ObsId)| k.0;
        pick_add_in_runs(self.rankings.requested_runs(), key, u, &mut self.scratch.pick_ends).map(|&(_, id)| id)
    }

    /// A seeded probabilistic pick among the pending (not committed) observations, favouring
    /// small contributions (formula in [`super::ranking`]); `None` when there is none.
    pub fn suggest_shed(&mut self) -> Option<ObsId> {
        if self.rankings.no_pending() {
            return None;
        }
        let u: f64 = self.rng.random();
        let (n, ends) = (self.rankings.pending_len(), &mut self.scratch.pick_ends);
        pick_shed_in_runs(self.rankings.pending_runs(), |&(k, _): &(Key, ObsId)| k.0, n, u, ends).map(|&(_, id)| id)
    }

    /// E.
    pub fn executed_matrix(&self) -> &Grid<f32> {
        &self.executed
    }
    /// P.
    pub fn pending_matrix(&self) -> &Grid<f32> {
        &self.pending
    }
    /// The working grid's terrain.
    pub fn terrain(&self) -> &Grid<f32> {
        &self.terrain
    }
    /// The priority weights.
    pub fn priority(&self) -> &Grid<f32> {
        &self.priority
    }
    /// The working grid's geometry.
    pub fn geometry(&self) -> &GridGeometry {
        self.terrain.geometry()
    }
    /// The instruments (indexed by [`InstrumentId`]).
    pub fn instruments(&self) -> &[Instrument] {
        &self.instruments
    }
    /// The index of the instrument named `name`.
    pub fn instrument_id(&self, name: &str) -> Option<InstrumentId> {
        self.instruments.iter().position(|i| i.name == name).map(|i| i as InstrumentId)
    }
    /// The state of an observation.
    pub fn state(&self, id: ObsId) -> Option<ObsState> {
        self.store.slot(id).map(|s| self.store.hot[s].state)
    }
    /// An observation's spec.
    pub fn observation(&self, id: ObsId) -> Option<&ObservationSpec> {
        self.store.slot(id).and_then(|s| self.store.cold(s)).map(|c| &c.spec)
    }
    /// An observation's overlay.
    pub fn overlay(&self, id: ObsId) -> Option<&Overlay> {
        self.store.slot(id).and_then(|s| self.store.cold(s)).map(|c| c.overlay())
    }
    /// An observation's current contribution (c(o, P) when requested; c(o, E) or the removal
    /// loss when pending; 0 when committed or executed).
    pub fn contribution(&self, id: ObsId) -> Option<f64> {
        self.store.slot(id).map(|s| self.store.hot[s].contribution)
    }
    /// Cumulative work of incremental updates since construction.
    pub fn work(&self) -> WorkCounters {
        self.work
    }
    /// Number of observations per state.
    pub fn counts(&self) -> StateCounts {
        self.counts
    }
    /// The configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }
    /// Every observation with its state, by id.
    pub fn observations(&self) -> Vec<(ObservationSpec, ObsState)> {
        let mut v: Vec<_> = self.store.live().map(|(h, c)| (c.spec.clone(), h.state)).collect();
        v.sort_by_key(|(s, _)| s.id);
        v
    }
    /// A comparable picture of the whole state.
    pub fn snapshot(&self) -> EngineSnapshot {
        let mut observations: Vec<_> =
            self.store.live().map(|(h, c)| (c.spec.clone(), h.state, h.contribution, c.overlay().clone())).collect();
        observations.sort_by_key(|(s, ..)| s.id);
        EngineSnapshot {
            terrain: Grid::clone(&self.terrain),
            priority: Grid::clone(&self.priority),
            executed: self.executed.clone(),
            pending: self.pending.clone(),
            executed_score: self.executed_score,
            pending_score: self.pending_score,
            observations,
            requested: self.requested_ranking().collect(),
            pending_ranking: self.pending_ranking().collect(),
        }
    }
}
