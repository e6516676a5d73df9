//! The coverage engine façade (the contract of `engine_api.md`): observations, their lifecycle,
//! overlays, the coverage matrices E and P, scores, contributions and both rankings, all kept
//! up to date incrementally.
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
//! The rankings are ordered sets ([`RankIndex`]) keyed by (key, id) and updated for the
//! re-scored entries only. The state layout (slots, hot and cold records, the value arena) is
//! described in ARCHITECTURE.md.
//! Scores are kept as f64 running sums of exact per-cell changes. `oracle.rs` recomputes
//! everything from scratch; property tests compare the two after random event sequences.

use std::cmp::Reverse;
use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::coverage::{contribution_of, delta_run, max_into_of, max_into_window_of, write_window_changed};
use super::error::EngineError;
use super::grid::{CellWindow, Grid, GridError, GridGeometry, GridPatch};
use super::instrument::Instrument;
use super::lifecycle::{ObsState, Transition};
use super::math::{Point2, Real};
use super::overlay::{Overlay, OverlayBuilder};
use super::prefetch::{prefetch, prefetch_run};
use super::priority::first_bad_weight;
use super::ranking::{EngineConfig, Key, Place, RankBy, RankEntry, RankIndex, ShedMode, key_of, pick_add, pick_shed};
use super::spatial_index::BucketIndex;
use super::visibility::{ReferenceR3, SweepViewshed, Viewshed, ViewshedRequest, VisibilityError};

/// The viewshed an engine computes overlays with: the production sweep (the default), or the
/// R3 definition (slow; for tests that need each cell's answer independent of the requested
/// window, since the sweep's tolerance can depend on it in rare cases on rugged terrain).
#[derive(Debug, Clone)]
pub enum EngineViewshed {
    /// [`SweepViewshed`] (boxed: its scratch makes it much larger than the R3 variant)
    Sweep(Box<SweepViewshed>),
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

/// Observation id (host-chosen, unique).
pub type ObsId = u32;
/// Index into the engine's instrument list.
pub type InstrumentId = u16;

/// A new observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSpec {
    /// unique id
    pub id: ObsId,
    /// index into [`CoverageEngine::instruments`]
    pub instrument: InstrumentId,
    /// map frame (x east, y north), metres
    pub position: Point2,
    /// FOV centre, degrees clockwise from north
    pub azimuth_deg: Real,
    /// > 0 and finite; 1.0 when the host gives none
    pub cost: Real,
}

/// What the host tells the engine.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// new observation, state requested
    Add(ObservationSpec),
    /// requested -> pending
    Schedule(ObsId),
    /// pending -> requested
    Unschedule(ObsId),
    /// pending -> committed
    Commit(ObsId),
    /// committed -> executed
    Execute(ObsId),
    /// committed -> requested
    Rescind(ObsId),
    /// any state but executed -> gone
    Withdraw(ObsId),
    /// new working-grid elevations (NaN allowed = unknown; infinities refused)
    TerrainPatch(GridPatch<f32>),
    /// new weights, each in [0, 1]
    PriorityPatch(GridPatch<f32>),
}

/// Cumulative work done by incremental updates (for benchmarks and tests: the work of an event
/// must not grow with the number of observations at constant overlap density).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WorkCounters {
    /// contributions computed in full (a sum over the whole block)
    pub full_rescores: u64,
    /// contributions moved by a delta over an intersection
    pub delta_rescores: u64,
    /// cells read by those computations
    pub cells: u64,
}

/// Number of observations per state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StateCounts {
    /// requested
    pub requested: usize,
    /// pending
    pub pending: usize,
    /// committed
    pub committed: usize,
    /// executed
    pub executed: usize,
}

/// What the incremental updates read of an observation, dense by slot: an event reads the
/// first cache line of this record, never [`Cold`], for each overlapping observation.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Hot {
    /// the overlay's block
    window: CellWindow,
    /// where the overlay's weighted values start in the engine's value arena
    off: usize,
    /// c(o, P) when requested, c(o, E) or removal loss when pending, 0 otherwise
    contribution: f64,
    /// the observation's id
    id: ObsId,
    /// delta updates since the last full computation of `contribution` (at most
    /// [`REFRESH_AFTER_DELTAS`])
    deltas: u8,
    state: ObsState,
    /// where its ranking entry was when last placed, chunk and index in the chunk (a search
    /// hint, [`Place`]: a stale one costs the search a few steps, never a wrong answer)
    rank_chunk: u16,
    rank_pos: u8,
}

/// What an event reads of an observation besides its [`Hot`] record, dense by slot: an
/// event reads it for its own observation (and an execute for its neighbours).
#[derive(Debug, Clone, Copy)]
struct Kept {
    /// c(o, E) now, or NaN when unknown (contribution shed mode only): what the pending
    /// ranking needs when the observation is scheduled, without a read of E. Set when computed
    /// in full; moved by the exact per-cell change when an execute raises E over the block
    /// (like a delta re-score, [`CoverageEngine::delta_rescore`]); NaN once it took
    /// [`REFRESH_AFTER_DELTAS`] such moves, and whenever a rebuild changes E or the overlay
    /// changes (terrain and priority patches).
    exec: f64,
    /// the spec's cost (for per-unit-cost keys)
    cost: f64,
    /// the moves `exec` took since its full computation
    exec_deltas: u8,
}

// What an event reads of a neighbour's record is one cache line.
const _: () = assert!(std::mem::size_of::<Hot>() == 64);

/// The rest of an observation (read by queries, terrain and priority patches).
#[derive(Debug, Clone)]
struct Cold {
    spec: ObservationSpec,
    /// the overlay (its `value` is also copied in the arena at `Hot::off`)
    overlay: Overlay,
    /// cells whose terrain can change the overlay
    dep: CellWindow,
}

/// Which matrix changed (for delta re-scoring).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Matrix {
    /// P changed: requested contributions c(o, P) move
    Pending,
    /// E changed: pending contributions c(o, E) move
    Executed,
}

/// Which observations an update visits.
#[derive(Debug, Clone, Copy)]
enum Near {
    /// those whose blocks overlap this window (an index query)
    Window(CellWindow),
    /// those whose blocks overlap this slot's block, itself excluded (its neighbour list)
    Of(usize),
    /// those of [`Near::Of`] whose ranges are not apart from this slot's ([`Nbr::apart`]):
    /// the only ones with a value where this slot's overlay has one
    Reaching(usize),
}

/// An entry of a neighbour list: the slot of an observation whose block overlaps the owner's,
/// and whether their ranges are apart.
///
/// Apart means the two positions lie farther apart than the sum of the two r2 (with a rounding
/// margin). An overlay's value is 0 at every cell whose centre lies beyond r2 of its position
/// (the quality is 0 there), so by the triangle inequality no cell has a non-zero value in
/// both. Everything an event of one of them changes in E or P lies where its own value is
/// non-zero, so a neighbour apart from it keeps its contribution exactly: its delta re-score
/// would read its values and add zeros. About a fifth of the block neighbours are apart
/// (two discs in overlapping square blocks); skipping them saves their records and values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Nbr(u32);

impl Nbr {
    const APART: u32 = 1 << 31;

    /// The entry of `slot` (below 2^31, [`CoverageEngine::check_spec`]).
    fn new(slot: u32, apart: bool) -> Self {
        Nbr(slot | if apart { Self::APART } else { 0 })
    }

    fn slot(self) -> u32 {
        self.0 & !Self::APART
    }

    fn apart(self) -> bool {
        self.0 & Self::APART != 0
    }
}

/// Are ranges r2 `ra` and `rb` around `a` and `b` apart (no point within both)? With a margin
/// well above the rounding of the distances an overlay computes per cell.
fn ranges_apart(a: &Point2, ra: Real, b: &Point2, rb: Real) -> bool {
    (a - b).norm() > (ra + rb) * (1.0 + 1e-9) + 1e-6
}

/// Does a delta re-score for a change of E or P move the observation of record `h`: its
/// contribution (state `want`: requested for P, pending for E) or, when `keeps_exec` (E rose,
/// contribution mode), its kept c(o, E) (`kept`, read only then)?
#[inline]
fn moves(h: &Hot, kept: &Kept, want: ObsState, keeps_exec: bool) -> bool {
    h.state == want || (keeps_exec && !kept.exec.is_nan() && h.state != ObsState::Executed)
}

/// A contribution is recomputed in full after this many delta updates, which bounds the
/// rounding drift of the running sums (each delta is exact per cell; only the order of f64
/// additions differs from a full sum).
const REFRESH_AFTER_DELTAS: u8 = 32;

/// Hashing for u32 ids: a multiplicative (Fibonacci) hash. Ids come from the host, but the
/// engine's map only needs speed, not resistance to adversarial collisions (a host that wanted
/// to slow the service could simply send more events).
#[derive(Debug, Clone, Copy, Default)]
struct IdHash;

#[derive(Debug, Default)]
struct IdHasher(u64);

impl std::hash::Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, v: u32) {
        self.0 = (v as u64 ^ self.0).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

impl std::hash::BuildHasher for IdHash {
    type Hasher = IdHasher;
    fn build_hasher(&self) -> IdHasher {
        IdHasher(0)
    }
}

/// A comparable picture of the whole engine state (for tests and debugging). Equality compares
/// grids bit for bit, so unknown (NaN) terrain cells compare equal to themselves.
#[derive(Debug, Clone)]
pub struct EngineSnapshot {
    /// terrain
    pub terrain: Grid<f32>,
    /// priority
    pub priority: Grid<f32>,
    /// E
    pub executed: Grid<f32>,
    /// P
    pub pending: Grid<f32>,
    /// score(E)
    pub executed_score: f64,
    /// score(P)
    pub pending_score: f64,
    /// (spec, state, contribution, overlay), by id
    pub observations: Vec<(ObservationSpec, ObsState, f64, Overlay)>,
    /// requested ranking
    pub requested: Vec<RankEntry>,
    /// pending ranking
    pub pending_ranking: Vec<RankEntry>,
}

fn same_bits(a: &Grid<f32>, b: &Grid<f32>) -> bool {
    a.geometry() == b.geometry() && a.data().iter().zip(b.data()).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl PartialEq for EngineSnapshot {
    fn eq(&self, o: &Self) -> bool {
        same_bits(&self.terrain, &o.terrain)
            && same_bits(&self.priority, &o.priority)
            && same_bits(&self.executed, &o.executed)
            && same_bits(&self.pending, &o.pending)
            && self.executed_score.to_bits() == o.executed_score.to_bits()
            && self.pending_score.to_bits() == o.pending_score.to_bits()
            && self.observations == o.observations
            && self.requested == o.requested
            && self.pending_ranking == o.pending_ranking
    }
}

/// The coverage engine.
#[derive(Debug)]
pub struct CoverageEngine {
    terrain: Grid<f32>,
    priority: Grid<f32>,
    instruments: Vec<Instrument>,
    config: EngineConfig,
    executed: Grid<f32>,
    pending: Grid<f32>,
    executed_score: f64,
    pending_score: f64,
    /// how many writes changed E, and P (see [`Self::executed_version`])
    executed_version: u64,
    pending_version: u64,
    /// id -> slot (the index into `hot` and `cold`)
    slots: HashMap<ObsId, u32, IdHash>,
    /// per slot; a free slot's entry is stale
    hot: Vec<Hot>,
    /// by slot: the kept c(o, E) and the cost
    kept: Vec<Kept>,
    /// per slot; `None` when free
    cold: Vec<Option<Cold>>,
    free: Vec<u32>,
    /// per slot, the slots of the other observations whose blocks overlap its block (the
    /// index query of an event around its own block, kept: a few contiguous bytes instead of
    /// the index's buckets)
    nbrs: Vec<Vec<Nbr>>,
    /// the overlays' weighted values, each row-major over its block at `Hot::off`: the values
    /// an event reads are in one allocation, reached from the hot record without a pointer
    values: Vec<f32>,
    /// arena values of removed observations (compacted away once they are half the arena)
    garbage: usize,
    /// slots by block
    index: BucketIndex,
    requested_rank: RankIndex<(Reverse<Key>, ObsId)>,
    /// requested by raw contribution, kept only under RankBy::PerUnitCost (for upper_bound)
    requested_raw: RankIndex<(Reverse<Key>, ObsId)>,
    pending_rank: RankIndex<(Key, ObsId)>,
    counts: StateCounts,
    builder: OverlayBuilder<EngineViewshed>,
    rng: ChaCha8Rng,
    scratch_ids: Vec<ObsId>,
    scratch_e: Vec<f32>,
    scratch_p: Vec<f32>,
    scratch_old: Vec<f32>,
    /// per row of the window of the last matrix change: the changed columns [lo, hi)
    scratch_spans: Vec<(usize, usize)>,
    /// how many schedules ran [`Self::prefetch_schedule`] (for its test)
    prefetch_passes: u64,
    /// arena bytes from which a schedule runs [`Self::prefetch_schedule`] (`PREFETCH_ABOVE_BYTES`;
    /// tests set 0 or `usize::MAX`)
    prefetch_above: usize,
    work: WorkCounters,
    /// the farthest any observation's terrain dependency window has reached beyond its block,
    /// cells (never decreases; the margin of the index query of a terrain patch)
    dep_reach: usize,
}

/// Arena size (bytes of overlay values) from which a schedule first prefetches what it will
/// read ([`CoverageEngine::prefetch_schedule`]). The pass pays when an event's data come from
/// memory rather than from a cache: measured on the machine of BENCHMARKS.md (2 MiB L2 per
/// core, a large shared L3), with 14 to 54 MiB of arena it saves several µs per event; with
/// 0.14 MiB (n = 100 at 1 m) it cost 0.45 µs of 3.8, the data being in L2 already and the
/// pass adding only its instructions. An empirical threshold between the two, for that
/// machine; it changes no result, only when lines are requested.
const PREFETCH_ABOVE_BYTES: usize = 8 << 20;

/// Largest block side a bucket of the spatial index may take, cells.
const MAX_BUCKET: usize = 256;

fn patch_error(e: GridError, g: &GridGeometry) -> EngineError {
    match e {
        GridError::PatchOutside { row0, row_end, col0, col_end, rows, cols } => {
            let window = CellWindow { row0, col0, rows: row_end - row0, cols: col_end - col0 };
            let field = if window.rows == 0 {
                "rows"
            } else if window.cols == 0 {
                "cols"
            } else if row0 >= g.rows {
                "row0"
            } else if row_end > g.rows {
                "rows"
            } else if col0 >= g.cols {
                "col0"
            } else {
                "cols"
            };
            EngineError::PatchOutside { field, window, rows, cols }
        }
        GridError::LengthMismatch { rows, cols, expected, actual } => {
            EngineError::PatchLength { rows, cols, expected, actual }
        }
        other => EngineError::Other { field: "window", reason: other.to_string() },
    }
}

impl CoverageEngine {
    /// A new engine over a working grid's terrain and priority (same geometry) and instruments.
    pub fn new(
        terrain: Grid<f32>,
        priority: Grid<f32>,
        instruments: Vec<Instrument>,
        config: EngineConfig,
    ) -> Result<Self, EngineError> {
        let g = *terrain.geometry();
        let pg = priority.geometry();
        if pg.rows != g.rows || pg.cols != g.cols || (pg.cell_size - g.cell_size).abs() > 1e-9 * g.cell_size {
            return Err(EngineError::Other {
                field: "priority",
                reason: format!(
                    "priority grid is {} x {} (cell {}) but the terrain is {} x {} (cell {})",
                    pg.rows, pg.cols, pg.cell_size, g.rows, g.cols, g.cell_size
                ),
            });
        }
        if let Some((index, value)) = first_bad_weight(priority.data()) {
            return Err(EngineError::PriorityOutOfRange { index, value });
        }
        if let Some(v) = terrain.data().iter().find(|v| v.is_infinite()) {
            return Err(EngineError::NonFinite { field: "terrain", value: *v as Real });
        }
        if u32::try_from(g.rows).is_err() || u32::try_from(g.cols).is_err() {
            return Err(EngineError::Other {
                field: "terrain",
                reason: format!("the grid is {} x {}; at most {} rows and columns", g.rows, g.cols, u32::MAX),
            });
        }
        if instruments.len() > InstrumentId::MAX as usize + 1 {
            return Err(EngineError::Other { field: "instrument", reason: "more than 65536 instruments".into() });
        }
        for (i, ins) in instruments.iter().enumerate() {
            if instruments[..i].iter().any(|o| o.name == ins.name) {
                return Err(EngineError::Other {
                    field: "instrument",
                    reason: format!("instrument name {:?} appears twice", ins.name),
                });
            }
            let ok = ins.mast_height.is_finite()
                && ins.mast_height >= 0.0
                && ins.target_height.is_finite()
                && ins.target_height >= 0.0
                && ins.fov.width_deg > 0.0
                && ins.fov.width_deg <= 360.0;
            if !ok {
                return Err(EngineError::Other {
                    field: "instrument",
                    reason: format!("instrument {:?} has a bad mast height, target height or fov", ins.name),
                });
            }
        }
        let bucket = if instruments.is_empty() {
            32
        } else {
            let mean: Real = instruments.iter().map(|i| 2.0 * i.max_range() / g.cell_size + 1.0).sum::<Real>()
                / instruments.len() as Real;
            (mean.ceil() as usize).clamp(8, MAX_BUCKET)
        };
        // The priority takes the terrain's origin (the geometry is the working grid's).
        let priority = Grid::from_vec(g, priority.into_vec())
            .map_err(|e| EngineError::Other { field: "priority", reason: e.to_string() })?;
        Ok(Self {
            executed: Grid::filled(g, 0.0),
            pending: Grid::filled(g, 0.0),
            executed_score: 0.0,
            pending_score: 0.0,
            executed_version: 0,
            pending_version: 0,
            slots: HashMap::with_hasher(IdHash),
            hot: Vec::new(),
            kept: Vec::new(),
            cold: Vec::new(),
            free: Vec::new(),
            nbrs: Vec::new(),
            values: Vec::new(),
            garbage: 0,
            scratch_spans: Vec::new(),
            prefetch_passes: 0,
            prefetch_above: PREFETCH_ABOVE_BYTES,
            index: BucketIndex::new(&g, bucket),
            requested_rank: RankIndex::new(),
            requested_raw: RankIndex::new(),
            pending_rank: RankIndex::new(),
            counts: StateCounts::default(),
            builder: OverlayBuilder::new(EngineViewshed::Sweep(Box::default())),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            scratch_ids: Vec::new(),
            scratch_e: Vec::new(),
            scratch_p: Vec::new(),
            scratch_old: Vec::new(),
            work: WorkCounters::default(),
            dep_reach: 0,
            terrain,
            priority,
            instruments,
            config,
        })
    }

    /// The engine computing its overlays with `viewshed` instead of the default sweep. Call it
    /// before adding observations (overlays already computed are not redone).
    pub fn with_viewshed(mut self, viewshed: EngineViewshed) -> Self {
        self.builder = OverlayBuilder::new(viewshed);
        self
    }

    /// Applies one event. Atomic: on `Err` nothing changed.
    pub fn apply(&mut self, event: &Event) -> Result<(), EngineError> {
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

    // ----- validation -----

    fn check_spec(&self, spec: &ObservationSpec) -> Result<(), EngineError> {
        if self.slots.contains_key(&spec.id) {
            return Err(EngineError::DuplicateId { id: spec.id });
        }
        if spec.instrument as usize >= self.instruments.len() {
            return Err(EngineError::UnknownInstrument { instrument: spec.instrument, count: self.instruments.len() });
        }
        let p = spec.position;
        for (field, value) in [("x", p.x), ("y", p.y), ("azimuth_deg", spec.azimuth_deg), ("cost", spec.cost)] {
            if !value.is_finite() {
                return Err(EngineError::NonFinite { field, value });
            }
        }
        if spec.cost <= 0.0 {
            return Err(EngineError::BadCost { cost: spec.cost });
        }
        let g = self.terrain.geometry();
        let Some((r, c)) = g.cell_of(&p) else {
            let x_out = p.x < g.origin_x || p.x >= g.origin_x + g.cols as Real * g.cell_size;
            return Err(EngineError::OutsideGrid { field: if x_out { "x" } else { "y" }, x: p.x, y: p.y });
        };
        if self.terrain.at(r, c).is_nan() {
            return Err(EngineError::UnknownGround { x: p.x, y: p.y });
        }
        if self.free.is_empty() && self.hot.len() >= Nbr::APART as usize {
            return Err(EngineError::Other {
                field: "id",
                reason: format!("more than {} observations", Nbr::APART - 1),
            });
        }
        Ok(())
    }

    // ----- slots -----

    /// The slot of `id`.
    fn slot(&self, id: ObsId) -> Option<usize> {
        self.slots.get(&id).map(|&s| s as usize)
    }

    /// The arena values of slot `s`.
    fn values_of(&self, s: usize) -> &[f32] {
        let h = &self.hot[s];
        &self.values[h.off..h.off + h.window.len()]
    }

    /// Removes slot `s` from its neighbours' lists (its own list stays until it is freed).
    fn detach(&mut self, s: usize) {
        let near = std::mem::take(&mut self.nbrs[s]);
        for x in &near {
            let l = &mut self.nbrs[x.slot() as usize];
            if let Some(p) = l.iter().position(|y| y.slot() as usize == s) {
                l.swap_remove(p);
            }
        }
        self.nbrs[s] = near;
    }

    /// Appends the slots `near` names to `out`.
    fn near(&self, near: Near, out: &mut Vec<u32>) {
        match near {
            Near::Window(w) => self.index.query(&w, out),
            Near::Of(s) => out.extend(self.nbrs[s].iter().map(|n| n.slot())),
            Near::Reaching(s) => out.extend(self.nbrs[s].iter().filter(|n| !n.apart()).map(|n| n.slot())),
        }
    }

    /// Frees slot `s`, detached and out of the index (its values become garbage until the next
    /// compaction).
    fn free_slot(&mut self, s: usize) {
        if let Some(c) = self.cold[s].take() {
            self.slots.remove(&c.spec.id);
        }
        self.nbrs[s].clear();
        self.garbage += self.hot[s].window.len();
        self.hot[s].window = CellWindow::default();
        self.free.push(s as u32);
    }

    /// Copies `value` (the overlay of slot `s`, over `window`) into the arena: in place when the
    /// block keeps its size, else at the end (the old values become garbage).
    fn store_values(&mut self, s: usize, window: CellWindow, value: &[f32]) {
        let h = &mut self.hot[s];
        if h.window.len() == value.len() {
            self.values[h.off..h.off + value.len()].copy_from_slice(value);
        } else {
            self.garbage += h.window.len();
            h.off = self.values.len();
            self.values.extend_from_slice(value);
        }
        h.window = window;
    }

    /// Drops the garbage from the arena once it is at least half of it (amortised O(1) per
    /// removed value).
    fn maybe_compact(&mut self) {
        if self.garbage == 0 || self.garbage * 2 < self.values.len() {
            return;
        }
        let mut packed = Vec::with_capacity(self.values.len() - self.garbage);
        for (h, c) in self.hot.iter_mut().zip(&self.cold) {
            if c.is_some() {
                let n = h.window.len();
                packed.extend_from_slice(&self.values[h.off..h.off + n]);
                h.off = packed.len() - n;
            }
        }
        tracing::trace!(from = self.values.len(), to = packed.len(), "value arena compacted");
        self.values = packed;
        self.garbage = 0;
    }

    // ----- events -----

    fn add(&mut self, spec: &ObservationSpec) -> Result<(), EngineError> {
        self.check_spec(spec)?;
        let ins = &self.instruments[spec.instrument as usize];
        let overlay = self.builder.compute(&self.terrain, &self.priority, ins, &spec.position, spec.azimuth_deg);
        let block = overlay.window;
        let dep = Overlay::terrain_dependency(self.terrain.geometry(), &spec.position, &block);
        if !block.is_empty() {
            let reach = (block.row0 - dep.row0)
                .max(dep.row_end() - block.row_end())
                .max(block.col0 - dep.col0)
                .max(dep.col_end() - block.col_end());
            self.dep_reach = self.dep_reach.max(reach);
        }
        let hot = Hot {
            window: block,
            off: self.values.len(),
            contribution: 0.0,
            id: spec.id,
            deltas: 0,
            state: ObsState::Requested,
            rank_chunk: 0,
            rank_pos: 0,
        };
        let kept = Kept { exec: f64::NAN, cost: spec.cost, exec_deltas: 0 };
        self.values.extend_from_slice(&overlay.value);
        let cold = Cold { spec: spec.clone(), overlay, dep };
        // check_spec made sure a new slot number is below 2^31 (see `Nbr`).
        let s = match self.free.pop() {
            Some(s) => {
                self.hot[s as usize] = hot;
                self.kept[s as usize] = kept;
                self.cold[s as usize] = Some(cold);
                s
            }
            None => {
                self.hot.push(hot);
                self.kept.push(kept);
                self.cold.push(Some(cold));
                self.nbrs.push(Vec::new());
                (self.hot.len() - 1) as u32
            }
        };
        let mut found = std::mem::take(&mut self.scratch_ids);
        found.clear();
        self.index.query(&block, &mut found);
        let mut near = std::mem::take(&mut self.nbrs[s as usize]);
        near.clear();
        let r2 = self.instruments[spec.instrument as usize].max_range();
        for &x in &found {
            let apart = self.cold[x as usize].as_ref().is_some_and(|c| {
                ranges_apart(
                    &spec.position,
                    r2,
                    &c.spec.position,
                    self.instruments[c.spec.instrument as usize].max_range(),
                )
            });
            near.push(Nbr::new(x, apart));
            self.nbrs[x as usize].push(Nbr::new(s, apart));
        }
        found.clear();
        self.scratch_ids = found;
        self.nbrs[s as usize] = near;
        self.slots.insert(spec.id, s);
        self.index.insert(s, block);
        self.counts.requested += 1;
        self.rank(s as usize);
        if self.config.shed_mode == ShedMode::Contribution {
            let s = s as usize;
            self.kept[s].exec = contribution_of(&block, self.values_of(s), &self.executed);
            self.kept[s].exec_deltas = 0;
            self.work.cells += block.len() as u64;
        }
        tracing::trace!(id = spec.id, "observation added");
        Ok(())
    }

    fn transition(&mut self, id: ObsId, t: Transition) -> Result<(), EngineError> {
        let s = self.slot(id).ok_or(EngineError::UnknownId { id })?;
        let from = self.hot[s].state;
        let to = t.apply(from).map_err(|()| EngineError::InvalidTransition { id, state: from, event: t.name() })?;
        let block = self.hot[s].window;
        let removal = self.config.shed_mode == ShedMode::RemovalLoss;
        let ahead = self.values.len() * std::mem::size_of::<f32>() >= self.prefetch_above;
        if ahead && (from, to) == (ObsState::Requested, Some(ObsState::Pending)) {
            self.prefetch_schedule(s);
        }
        self.unrank(s);
        self.count(from, false);
        match to {
            None => {
                self.index.remove(s as u32, block);
                self.detach(s);
            }
            Some(st) => {
                self.count(st, true);
                self.hot[s].state = st;
            }
        }
        match (from, to) {
            (ObsState::Requested, Some(ObsState::Pending)) => {
                self.save_old(&block, Matrix::Pending);
                let h = &self.hot[s];
                let d = max_into_of(&mut self.pending, &block, &self.values[h.off..h.off + block.len()]);
                // a cell that rose adds a positive amount: d is 0 exactly when none did
                self.pending_version += u64::from(d != 0.0);
                self.pending_score += d;
                self.delta_rescore(&block, s, Matrix::Pending, ahead);
                if removal {
                    self.rescore_window(&block, false, true);
                }
            }
            (ObsState::Pending, Some(ObsState::Committed)) => {}
            (ObsState::Committed, Some(ObsState::Executed)) => {
                // E changes over the block: every overlapping c(o, E) may move. The delta
                // re-score below moves the kept ones (only the contribution mode keeps any);
                // its own is no longer needed.
                self.kept[s].exec = f64::NAN;
                self.save_old(&block, Matrix::Executed);
                let h = &self.hot[s];
                let d = max_into_of(&mut self.executed, &block, &self.values[h.off..h.off + block.len()]);
                self.executed_version += u64::from(d != 0.0);
                self.executed_score += d;
                if removal {
                    self.rescore_window(&block, false, true);
                } else {
                    self.delta_rescore(&block, s, Matrix::Executed, ahead);
                }
            }
            (ObsState::Requested, None) => {}
            // Leaving the plan: pending/committed -> requested or gone.
            _ => {
                if ahead {
                    self.prefetch_rebuild(s);
                }
                self.save_old(&block, Matrix::Pending);
                // The planned overlays over the block are its neighbours' (it left the plan).
                self.rebuild(&block, Near::Of(s));
                self.delta_rescore(&block, s, Matrix::Pending, ahead);
                if removal {
                    self.rescore_window(&block, false, true);
                }
            }
        }
        if to.is_some() {
            if removal {
                // The removal-loss re-scores above may have ranked it already.
                self.rescore(s);
            } else {
                // Unranked at the start, and the delta re-scores skip it.
                self.rank(s);
            }
        } else {
            self.free_slot(s);
            self.maybe_compact();
        }
        tracing::trace!(id, event = t.name(), "transition applied");
        Ok(())
    }

    fn terrain_patch(&mut self, patch: &GridPatch<f32>) -> Result<(), EngineError> {
        let g = *self.terrain.geometry();
        patch.check_against(&g).map_err(|e| patch_error(e, &g))?;
        if let Some(v) = patch.values.iter().find(|v| v.is_infinite()) {
            return Err(EngineError::NonFinite { field: "values", value: *v as Real });
        }
        self.terrain.write_patch(patch).map_err(|e| patch_error(e, &g))?;
        let pw = patch.window;
        // Every dependency window lies within `dep_reach` cells of its (indexed) block.
        let m = self.dep_reach;
        let query = CellWindow {
            row0: pw.row0.saturating_sub(m),
            col0: pw.col0.saturating_sub(m),
            rows: (pw.row_end() + m).min(g.rows) - pw.row0.saturating_sub(m),
            cols: (pw.col_end() + m).min(g.cols) - pw.col0.saturating_sub(m),
        };
        let mut slots = std::mem::take(&mut self.scratch_ids);
        slots.clear();
        self.index.query(&query, &mut slots);
        slots.retain(|&s| self.cold[s as usize].as_ref().is_some_and(|c| c.dep.overlaps(&pw)));
        // By id, as the observations are recomputed in that order.
        slots.sort_unstable_by_key(|&s| self.hot[s as usize].id);
        let mut blocks = Vec::with_capacity(slots.len());
        for &s in &slots {
            let s = s as usize;
            let Some(c) = &self.cold[s] else { continue };
            let ins = &self.instruments[c.spec.instrument as usize];
            let ov = self.builder.compute(&self.terrain, &self.priority, ins, &c.spec.position, c.spec.azimuth_deg);
            // The block depends on the geometry and the spec only, so the index entry holds.
            debug_assert_eq!(ov.window, self.hot[s].window, "a terrain patch moved a block");
            self.store_values(s, ov.window, &ov.value);
            self.kept[s].exec = f64::NAN;
            blocks.push((ov.window, self.hot[s].state));
            if let Some(c) = &mut self.cold[s] {
                c.overlay = ov;
            }
        }
        for (b, state) in &blocks {
            if *state != ObsState::Requested {
                self.rebuild(b, Near::Window(*b));
            }
        }
        let mut touched = slots.clone();
        for (b, _) in &blocks {
            self.index.query(b, &mut touched);
        }
        touched.sort_unstable_by_key(|&s| self.hot[s as usize].id);
        touched.dedup();
        for &s in &touched {
            self.rescore(s as usize);
        }
        self.scratch_ids = slots;
        self.maybe_compact();
        tracing::debug!(window = ?pw, recomputed = blocks.len(), rescored = touched.len(), "terrain patch applied");
        Ok(())
    }

    fn priority_patch(&mut self, patch: &GridPatch<f32>) -> Result<(), EngineError> {
        let g = *self.priority.geometry();
        patch.check_against(&g).map_err(|e| patch_error(e, &g))?;
        if let Some((index, value)) = first_bad_weight(&patch.values) {
            return Err(EngineError::PriorityOutOfRange { index, value });
        }
        self.priority.write_patch(patch).map_err(|e| patch_error(e, &g))?;
        let pw = patch.window;
        let mut slots = std::mem::take(&mut self.scratch_ids);
        slots.clear();
        self.index.query(&pw, &mut slots);
        for &s in &slots {
            let s = s as usize;
            if let Some(c) = &mut self.cold[s] {
                c.overlay.reweight(&self.priority, &pw);
                self.kept[s].exec = f64::NAN;
                let h = &self.hot[s];
                self.values[h.off..h.off + h.window.len()].copy_from_slice(&c.overlay.value);
            }
        }
        self.rebuild(&pw, Near::Window(pw));
        for &s in &slots {
            self.rescore(s as usize);
        }
        tracing::debug!(window = ?pw, reweighted = slots.len(), "priority patch applied");
        self.scratch_ids = slots;
        Ok(())
    }

    // ----- internals -----

    fn count(&mut self, s: ObsState, add: bool) {
        let c = match s {
            ObsState::Requested => &mut self.counts.requested,
            ObsState::Pending => &mut self.counts.pending,
            ObsState::Committed => &mut self.counts.committed,
            ObsState::Executed => &mut self.counts.executed,
        };
        if add {
            *c += 1;
        } else {
            *c -= 1;
        }
    }

    /// Rebuilds E and P over window `w` from the overlays of the executed and planned
    /// observations among `near` (which holds every one of them that overlaps `w`).
    fn rebuild(&mut self, w: &CellWindow, near: Near) {
        if w.is_empty() {
            return;
        }
        let mut slots = std::mem::take(&mut self.scratch_ids);
        let start = slots.len();
        self.near(near, &mut slots);
        let mut e = std::mem::take(&mut self.scratch_e);
        let mut p = std::mem::take(&mut self.scratch_p);
        e.clear();
        e.resize(w.len(), 0.0);
        p.clear();
        p.resize(w.len(), 0.0);
        for &s in &slots[start..] {
            let h = &self.hot[s as usize];
            let v = &self.values[h.off..h.off + h.window.len()];
            match h.state {
                ObsState::Executed => max_into_window_of(&mut e, w, &h.window, v),
                ObsState::Pending | ObsState::Committed => max_into_window_of(&mut p, w, &h.window, v),
                ObsState::Requested => {}
            }
        }
        for (pv, &ev) in p.iter_mut().zip(&e) {
            if ev > *pv {
                *pv = ev;
            }
        }
        let (de, changed) = write_window_changed(&mut self.executed, w, &e);
        self.executed_score += de;
        self.executed_version += u64::from(changed);
        let (dp, p_changed) = write_window_changed(&mut self.pending, w, &p);
        self.pending_score += dp;
        self.pending_version += u64::from(p_changed);
        if changed {
            for &s in &slots[start..] {
                self.kept[s as usize].exec = f64::NAN;
            }
        }
        slots.truncate(start);
        self.scratch_ids = slots;
        self.scratch_e = e;
        self.scratch_p = p;
    }

    /// Copies E or P over `w` into `scratch_old` (before the matrix changes there).
    fn save_old(&mut self, w: &CellWindow, which: Matrix) {
        let m = match which {
            Matrix::Pending => &self.pending,
            Matrix::Executed => &self.executed,
        };
        self.scratch_old.clear();
        for r in w.row0..w.row_end() {
            self.scratch_old.extend_from_slice(&m.row(r)[w.col0..w.col_end()]);
        }
    }

    /// After E or P changed inside `w` only (its old values in `scratch_old`), moves the
    /// contributions that depend on it by the exact per-cell change over each block's
    /// intersection with `w`: requested ones for P, pending ones for E (contribution mode).
    /// `skip` (the slot whose event this is) is re-scored in full by the caller.
    ///
    /// Only the cells that changed can move a contribution, so each row of `w` first gets its
    /// span of changed columns, and a block reads its values over the spans only. The sum
    /// visits the changed cells in the same order as a sweep over the whole intersection that
    /// skips unchanged cells, so the result is the same to the bit.
    fn delta_rescore(&mut self, w: &CellWindow, skip: usize, which: Matrix, ahead: bool) {
        let mut slots = std::mem::take(&mut self.scratch_ids);
        let start = slots.len();
        // `w` is the block of `skip`, and E or P changed only where its overlay is non-zero:
        // the neighbours whose ranges reach its range are the ones that can move.
        self.near(Near::Reaching(skip), &mut slots);
        let old = std::mem::take(&mut self.scratch_old);
        let mut spans = std::mem::take(&mut self.scratch_spans);
        let want = match which {
            Matrix::Pending => ObsState::Requested,
            Matrix::Executed => ObsState::Pending,
        };
        // E rising also moves the kept c(o, E) of the observations that keep one.
        let keeps_exec = which == Matrix::Executed && self.config.shed_mode == ShedMode::Contribution;
        // Changed columns per row of w, and the rows [first, last) holding any.
        spans.clear();
        let (mut first, mut last) = (w.row_end(), w.row0);
        let (mut col_lo, mut col_hi) = (w.col_end(), w.col0);
        {
            let m = self.matrix(which);
            for (i, r) in (w.row0..w.row_end()).enumerate() {
                let news = &m.row(r)[w.col0..w.col_end()];
                let olds = &old[i * w.cols..(i + 1) * w.cols];
                let lo = news.iter().zip(olds).position(|(n, o)| n != o);
                let span = match lo {
                    Some(lo) => {
                        let hi = news.iter().zip(olds).rposition(|(n, o)| n != o).map_or(lo, |h| h + 1);
                        first = first.min(r);
                        last = r + 1;
                        col_lo = col_lo.min(w.col0 + lo);
                        col_hi = col_hi.max(w.col0 + hi);
                        (w.col0 + lo, w.col0 + hi)
                    }
                    None => (w.col0, w.col0),
                };
                spans.push(span);
            }
        }
        if ahead && first < last {
            // What the loop below reads: each neighbour's values over the changed rows and
            // columns (prefetched here, once the changes are known, so no line outside them).
            let changed = CellWindow { row0: first, col0: col_lo, rows: last - first, cols: col_hi - col_lo };
            for &x in &slots[start..] {
                let x = x as usize;
                let h = &self.hot[x];
                if x == skip || !moves(h, &self.kept[x], want, keeps_exec) {
                    continue;
                }
                if h.state == want && h.deltas >= REFRESH_AFTER_DELTAS {
                    // due for a full re-score: all its values and the matrix over its block
                    let (ow, m) = (h.window, self.matrix(which));
                    prefetch_run(&self.values, h.off, h.off + ow.len());
                    for r in ow.row0..ow.row_end() {
                        let a = r * m.cols() + ow.col0;
                        prefetch_run(m.data(), a, a + ow.cols);
                    }
                } else {
                    self.prefetch_values(x, &changed);
                    if h.state == want {
                        // its ranking entry, which a non-zero delta moves
                        self.prefetch_rank(x);
                    }
                }
            }
        }
        for &s in &slots[start..] {
            let s = s as usize;
            let h = self.hot[s];
            if s == skip || !moves(&h, &self.kept[s], want, keeps_exec) {
                continue;
            }
            let moves_exec = keeps_exec && !self.kept[s].exec.is_nan();
            let moves_contribution = h.state == want;
            if moves_contribution && h.deltas >= REFRESH_AFTER_DELTAS {
                if keeps_exec {
                    // the kept c(o, E) has not moved yet: sum it over the new E
                    self.kept[s].exec = f64::NAN;
                }
                self.rescore(s);
                continue;
            }
            let ow = h.window;
            let Some(i) = ow.intersection(w) else { continue };
            self.work.delta_rescores += 1;
            let m = self.matrix(which);
            let value = &self.values[h.off..h.off + ow.len()];
            let mut d = 0.0f64;
            let mut cells = 0usize;
            for r in i.row0.max(first)..i.row_end().min(last) {
                let (lo, hi) = spans[r - w.row0];
                let (c0, c1) = (lo.max(i.col0), hi.min(i.col_end()));
                if c0 >= c1 {
                    continue;
                }
                cells += c1 - c0;
                let ob = (r - ow.row0) * ow.cols + (c0 - ow.col0);
                let wb = (r - w.row0) * w.cols + (c0 - w.col0);
                let vals = &value[ob..ob + (c1 - c0)];
                let olds = &old[wb..wb + (c1 - c0)];
                let news = &m.row(r)[c0..c1];
                d = delta_run(d, vals, olds, news);
            }
            self.work.cells += cells as u64;
            if d == 0.0 {
                continue;
            }
            if moves_exec {
                let hs = &mut self.kept[s];
                hs.exec_deltas += 1;
                // moved, or dropped once it took its last move: the next use sums it in full
                hs.exec = if hs.exec_deltas < REFRESH_AFTER_DELTAS { (hs.exec + d).max(0.0) } else { f64::NAN };
            }
            if moves_contribution {
                let c = (h.contribution + d).max(0.0);
                self.rerank(s, c);
                self.hot[s].deltas += 1;
            }
        }
        slots.truncate(start);
        self.scratch_ids = slots;
        self.scratch_old = old;
        self.scratch_spans = spans;
    }

    /// Prefetches, ahead of the schedule of slot `s`, what the event reads first: P over its
    /// block, its own values, and the hot records of its reaching neighbours. [`Self::delta_rescore`]
    /// prefetches the neighbours' values once it knows which rows and columns changed. Without
    /// this, each neighbour's work (a long run of instructions) starts with two dependent
    /// misses (its record, then its values at the record's offset), and the misses of one
    /// neighbour wait behind the work on the previous one. Prefetches retire without waiting
    /// for their lines, so the lines arrive while the event works. (Measured alternatives:
    /// prefetching each neighbour's values a few neighbours ahead inside the re-score loop was
    /// slower, 8.1-8.5 against 7.9 µs at n = 10 000; prefetching all shared rows here, before
    /// the changes are known, 2-4 % slower than only the changed ones.) Changes nothing (a
    /// test compares the states an engine reaches with and without it).
    fn prefetch_schedule(&mut self, s: usize) {
        let w = self.hot[s].window;
        if w.is_empty() {
            // No cell to read (and no neighbour: an empty block is not indexed).
            return;
        }
        self.prefetch_passes += 1;
        // its ranking entries: the requested one it leaves and the pending one it takes (when
        // its key, the kept c(o, E), is known)
        let h = &self.hot[s];
        self.requested_rank.prefetch_remove(self.rank_place(s));
        let exec = self.kept[s].exec;
        if self.config.shed_mode == ShedMode::Contribution && !exec.is_nan() {
            self.pending_rank.prefetch_insert(&(self.key(s, exec), h.id));
        }
        // in the order the event reads them: P over the block and its own values (saving P and
        // raising it), then the neighbours' records (the re-scores)
        let (p, cols) = (self.pending.data(), self.pending.cols());
        for r in w.row0..w.row_end() {
            let a = r * cols + w.col0;
            prefetch_run(p, a, a + w.cols);
        }
        let off = self.hot[s].off;
        prefetch_run(&self.values, off, off + w.len());
        if self.kept[s].exec.is_nan() && self.config.shed_mode == ShedMode::Contribution {
            // no kept c(o, E): ranking it as pending sums its values over E
            let e = self.executed.data();
            for r in w.row0..w.row_end() {
                let a = r * cols + w.col0;
                prefetch_run(e, a, a + w.cols);
            }
        }
        for x in self.nbrs[s].iter().filter(|x| !x.apart()) {
            prefetch(&self.hot[x.slot() as usize]);
        }
    }

    /// Prefetches what the rebuild of slot `s`'s block reads when it leaves the plan: the hot
    /// records of all its block neighbours, E and P over the block, and the values of the
    /// planned and executed neighbours over it (see [`Self::prefetch_schedule`]).
    fn prefetch_rebuild(&self, s: usize) {
        let w = self.hot[s].window;
        for x in &self.nbrs[s] {
            prefetch(&self.hot[x.slot() as usize]);
        }
        for m in [&self.pending, &self.executed] {
            for r in w.row0..w.row_end() {
                let a = r * m.cols() + w.col0;
                prefetch_run(m.data(), a, a + w.cols);
            }
        }
        for x in &self.nbrs[s] {
            let h = &self.hot[x.slot() as usize];
            if h.state != ObsState::Requested {
                self.prefetch_values(x.slot() as usize, &w);
            }
        }
    }

    /// E or P.
    fn matrix(&self, which: Matrix) -> &Grid<f32> {
        match which {
            Matrix::Pending => &self.pending,
            Matrix::Executed => &self.executed,
        }
    }

    /// Prefetches the values of slot `x` over the rows its block shares with `w`.
    #[inline]
    fn prefetch_values(&self, x: usize, w: &CellWindow) {
        let h = &self.hot[x];
        let ow = h.window;
        let (r0, r1) = (ow.row0.max(w.row0), ow.row_end().min(w.row_end()));
        let (c0, c1) = (ow.col0.max(w.col0), ow.col_end().min(w.col_end()));
        if r0 < r1 && c0 < c1 {
            // Rows r0..r1 of the block are contiguous in the arena: one run from the first
            // shared cell to the last (a few lines more than the shared columns alone).
            let a = h.off + (r0 - ow.row0) * ow.cols + (c0 - ow.col0);
            let b = h.off + (r1 - 1 - ow.row0) * ow.cols + (c1 - ow.col0);
            prefetch_run(&self.values, a, b);
        }
    }

    /// Re-scores the requested (and/or pending) observations whose blocks overlap `w`.
    fn rescore_window(&mut self, w: &CellWindow, requested: bool, pending: bool) {
        let mut slots = std::mem::take(&mut self.scratch_ids);
        let start = slots.len();
        self.index.query(w, &mut slots);
        for &s in &slots[start..] {
            let go = match self.hot[s as usize].state {
                ObsState::Requested => requested,
                ObsState::Pending => pending,
                _ => false,
            };
            if go {
                self.rescore(s as usize);
            }
        }
        slots.truncate(start);
        self.scratch_ids = slots;
    }

    /// The ranking key of contribution `c` for slot `s` (its cost, in [`Kept`], is read only
    /// for per-unit-cost keys).
    #[inline]
    fn key(&self, s: usize, c: f64) -> Key {
        Key::new(match self.config.rank_by {
            RankBy::Contribution => c,
            RankBy::PerUnitCost => key_of(RankBy::PerUnitCost, c, self.kept[s].cost),
        })
    }

    /// Where slot `s`'s ranking entry was last placed (the search hint).
    fn rank_place(&self, s: usize) -> Place {
        let h = &self.hot[s];
        Place { chunk: usize::from(h.rank_chunk), pos: usize::from(h.rank_pos) }
    }

    /// Removes slot `s` from the ranking of its state.
    fn unrank(&mut self, s: usize) {
        let hint = Some(self.rank_place(s));
        let h = &self.hot[s];
        let k = self.key(s, h.contribution);
        match h.state {
            ObsState::Requested => {
                self.requested_rank.remove_near(&(Reverse(k), h.id), hint);
                if self.config.rank_by != RankBy::Contribution {
                    self.requested_raw.remove(&(Reverse(Key::new(h.contribution)), h.id));
                }
            }
            ObsState::Pending => {
                self.pending_rank.remove_near(&(k, h.id), hint);
            }
            _ => {}
        }
    }

    /// Sets the contribution of ranked slot `s` to `c`, moving its ranking entry.
    fn rerank(&mut self, s: usize, c: f64) {
        let hint = Some(self.rank_place(s));
        let h = &self.hot[s];
        let (old, id, state) = (h.contribution, h.id, h.state);
        let (ko, kn) = (self.key(s, old), self.key(s, c));
        self.hot[s].contribution = c;
        let placed = match state {
            ObsState::Requested => {
                let placed = self.requested_rank.replace_near(&(Reverse(ko), id), (Reverse(kn), id), hint);
                if self.config.rank_by != RankBy::Contribution {
                    self.requested_raw.replace(&(Reverse(Key::new(old)), id), (Reverse(Key::new(c)), id));
                }
                placed
            }
            ObsState::Pending => self.pending_rank.replace_near(&(ko, id), (kn, id), hint),
            _ => None,
        };
        self.set_rank_place(s, placed);
    }

    /// Keeps the place a ranking call put slot `s`'s entry at, as the hint for the next.
    fn set_rank_place(&mut self, s: usize, placed: Option<Place>) {
        if let Some(p) = placed {
            let h = &mut self.hot[s];
            h.rank_chunk = u16::try_from(p.chunk).unwrap_or(u16::MAX);
            h.rank_pos = u8::try_from(p.pos).unwrap_or(u8::MAX);
        }
    }

    /// Starts fetching slot `s`'s ranking entry (where it was last placed) ahead of a
    /// [`Self::rerank`].
    #[inline]
    fn prefetch_rank(&self, s: usize) {
        let place = self.rank_place(s);
        match self.hot[s].state {
            ObsState::Requested => self.requested_rank.prefetch(place),
            ObsState::Pending => self.pending_rank.prefetch(place),
            _ => {}
        }
    }

    /// Inserts slot `s` into the ranking of its state with its stored contribution.
    fn insert_rank(&mut self, s: usize) {
        let h = &self.hot[s];
        let k = self.key(s, h.contribution);
        let placed = match h.state {
            ObsState::Requested => {
                let placed = self.requested_rank.insert_near((Reverse(k), h.id), None);
                if self.config.rank_by != RankBy::Contribution {
                    self.requested_raw.insert((Reverse(Key::new(h.contribution)), h.id));
                }
                placed
            }
            ObsState::Pending => self.pending_rank.insert_near((k, h.id), None),
            _ => None,
        };
        self.set_rank_place(s, placed);
    }

    /// Computes the contribution of slot `s` in its current state and ranks it (it must not be
    /// ranked yet).
    fn rank(&mut self, s: usize) {
        let (c, cells, deltas) = self.compute_contribution(s);
        let h = &mut self.hot[s];
        h.contribution = c;
        h.deltas = deltas;
        self.work.full_rescores += 1;
        self.work.cells += cells as u64;
        self.insert_rank(s);
    }

    /// Re-scores a ranked observation.
    fn rescore(&mut self, s: usize) {
        self.unrank(s);
        self.rank(s);
    }

    /// The contribution of slot `s` in its state, the cells read for it, and the delta moves
    /// it carries (those of a kept c(o, E); 0 for a full sum).
    fn compute_contribution(&mut self, s: usize) -> (f64, usize, u8) {
        let h = &self.hot[s];
        let n = h.window.len();
        match h.state {
            ObsState::Requested => (contribution_of(&h.window, self.values_of(s), &self.pending), n, 0),
            ObsState::Pending => match self.config.shed_mode {
                // The kept c(o, E): the full sum, moved by the exact change of each execute
                // since (fewer than REFRESH_AFTER_DELTAS of them).
                ShedMode::Contribution if !self.kept[s].exec.is_nan() => {
                    let k = &self.kept[s];
                    (k.exec, 0, k.exec_deltas)
                }
                ShedMode::Contribution => {
                    let c = contribution_of(&h.window, self.values_of(s), &self.executed);
                    let k = &mut self.kept[s];
                    k.exec = c;
                    k.exec_deltas = 0;
                    (c, n, 0)
                }
                ShedMode::RemovalLoss => (self.removal_loss(s), n, 0),
            },
            ObsState::Committed | ObsState::Executed => (0.0, n, 0),
        }
    }

    /// score(P) - score(P without slot `s`), over its block.
    fn removal_loss(&mut self, s: usize) -> f64 {
        let w = self.hot[s].window;
        if w.is_empty() {
            return 0.0;
        }
        let mut slots = std::mem::take(&mut self.scratch_ids);
        let start = slots.len();
        self.near(Near::Of(s), &mut slots);
        let mut buf = std::mem::take(&mut self.scratch_e);
        buf.clear();
        for r in w.row0..w.row_end() {
            buf.extend_from_slice(&self.executed.row(r)[w.col0..w.col_end()]);
        }
        for &other in &slots[start..] {
            let other = other as usize;
            let x = &self.hot[other];
            if other != s && x.state.in_plan() {
                max_into_window_of(&mut buf, &w, &x.window, &self.values[x.off..x.off + x.window.len()]);
            }
        }
        let mut loss = 0.0f64;
        for (i, r) in (w.row0..w.row_end()).enumerate() {
            let prow = &self.pending.row(r)[w.col0..w.col_end()];
            for (&pv, &bv) in prow.iter().zip(&buf[i * w.cols..(i + 1) * w.cols]) {
                if pv > bv {
                    loss += pv as f64 - bv as f64;
                }
            }
        }
        slots.truncate(start);
        self.scratch_ids = slots;
        self.scratch_e = buf;
        loss
    }

    fn entry(&self, id: ObsId) -> Option<RankEntry> {
        self.slot(id).map(|s| {
            let h = &self.hot[s];
            RankEntry { id, contribution: h.contribution, state: h.state, cost: self.kept[s].cost }
        })
    }

    // ----- queries -----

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
    /// is contribution per unit cost under [`RankBy::PerUnitCost`].
    pub fn requested_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.requested_rank.iter().filter_map(|(_, id)| self.entry(*id))
    }

    /// Pending (not committed) observations by c(o, E) (or removal loss), lowest first (ties:
    /// lower id first); per unit cost under [`RankBy::PerUnitCost`].
    pub fn pending_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        self.pending_rank.iter().filter_map(|(_, id)| self.entry(*id))
    }

    /// pending_score + the sum of the k largest requested contributions c(o, P): no set of k
    /// more observations can raise score(P) above this (monotone submodularity).
    pub fn upper_bound(&self, k: usize) -> f64 {
        // Under RankBy::Contribution the ranking itself is ordered by raw contribution.
        let raw = match self.config.rank_by {
            RankBy::Contribution => &self.requested_rank,
            RankBy::PerUnitCost => &self.requested_raw,
        };
        self.pending_score + raw.iter().take(k).map(|(Reverse(c), _)| c.0).sum::<f64>()
    }

    /// A seeded probabilistic pick among the requested observations (formula in
    /// [`super::ranking`]); `None` when there is none.
    pub fn suggest_add(&mut self) -> Option<ObsId> {
        if self.requested_rank.is_empty() {
            return None;
        }
        let keys: Vec<f64> = self.requested_rank.iter().map(|(Reverse(k), _)| k.0).collect();
        let u: f64 = self.rng.random();
        let i = pick_add(&keys, u)?;
        self.requested_rank.iter().nth(i).map(|(_, id)| *id)
    }

    /// A seeded probabilistic pick among the pending (not committed) observations, favouring
    /// small contributions (formula in [`super::ranking`]); `None` when there is none.
    pub fn suggest_shed(&mut self) -> Option<ObsId> {
        if self.pending_rank.is_empty() {
            return None;
        }
        let keys: Vec<f64> = self.pending_rank.iter().map(|(k, _)| k.0).collect();
        let u: f64 = self.rng.random();
        let i = pick_shed(&keys, u)?;
        self.pending_rank.iter().nth(i).map(|(_, id)| *id)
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
        self.slot(id).map(|s| self.hot[s].state)
    }
    /// An observation's spec.
    pub fn observation(&self, id: ObsId) -> Option<&ObservationSpec> {
        self.slot(id).and_then(|s| self.cold[s].as_ref()).map(|c| &c.spec)
    }
    /// An observation's overlay.
    pub fn overlay(&self, id: ObsId) -> Option<&Overlay> {
        self.slot(id).and_then(|s| self.cold[s].as_ref()).map(|c| &c.overlay)
    }
    /// An observation's current contribution (c(o, P) when requested; c(o, E) or the removal
    /// loss when pending; 0 when committed or executed).
    pub fn contribution(&self, id: ObsId) -> Option<f64> {
        self.slot(id).map(|s| self.hot[s].contribution)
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
        let mut v: Vec<_> = self.live().map(|(h, c)| (c.spec.clone(), h.state)).collect();
        v.sort_by_key(|(s, _)| s.id);
        v
    }
    /// The live observations' records, by slot.
    fn live(&self) -> impl Iterator<Item = (&Hot, &Cold)> {
        self.hot.iter().zip(&self.cold).filter_map(|(h, c)| c.as_ref().map(|c| (h, c)))
    }
    /// A comparable picture of the whole state.
    pub fn snapshot(&self) -> EngineSnapshot {
        let mut observations: Vec<_> =
            self.live().map(|(h, c)| (c.spec.clone(), h.state, h.contribution, c.overlay.clone())).collect();
        observations.sort_by_key(|(s, ..)| s.id);
        EngineSnapshot {
            terrain: self.terrain.clone(),
            priority: self.priority.clone(),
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

impl RankBy {
    /// The name as used on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            RankBy::Contribution => "contribution",
            RankBy::PerUnitCost => "per_unit_cost",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::coverage::contribution;

    fn flat(n: usize) -> CoverageEngine {
        let g = GridGeometry::new(n, n, 0.5, 0.0, n as Real * 0.5).expect("valid");
        CoverageEngine::new(
            Grid::filled(g, 0.0),
            Grid::filled(g, 1.0),
            vec![Instrument::navcam()],
            EngineConfig::default(),
        )
        .expect("engine")
    }

    fn at(id: ObsId, x: Real, y: Real) -> Event {
        Event::Add(ObservationSpec { id, instrument: 0, position: Point2::new(x, y), azimuth_deg: 0.0, cost: 1.0 })
    }

    #[test]
    fn identical_observations_add_nothing_to_each_other() {
        let mut e = flat(48);
        e.apply(&at(1, 12.1, 12.1)).expect("add");
        e.apply(&at(2, 12.1, 12.1)).expect("add");
        let total = e.overlay(1).expect("exists").total();
        assert!(total > 0.0);
        assert_eq!(e.contribution(1), Some(total));
        e.apply(&Event::Schedule(1)).expect("schedule");
        assert!((e.pending_score() - total).abs() < 1e-9);
        assert_eq!(e.contribution(2), Some(0.0), "a copy of a planned panorama adds nothing");
        assert_eq!(e.contribution(1), Some(total), "c(o, E) with E empty");
        assert_eq!(e.upper_bound(5), e.pending_score());
        e.apply(&Event::Commit(1)).expect("commit");
        assert_eq!(e.pending_ranking().count(), 0, "committed observations are not offered for shedding");
        e.apply(&Event::Execute(1)).expect("execute");
        assert_eq!(e.executed_score(), e.pending_score());
        e.apply(&Event::Withdraw(2)).expect("withdraw");
        assert_eq!(e.counts(), StateCounts { requested: 0, pending: 0, committed: 0, executed: 1 });
    }

    #[test]
    fn the_matrix_versions_move_exactly_when_the_matrices_change() {
        let mut e = flat(48);
        let versions = |e: &CoverageEngine| (e.executed_version(), e.pending_version());
        let (mut last_e, mut last_p) = (e.executed_matrix().clone(), e.pending_matrix().clone());
        let mut last = versions(&e);
        let events = [
            at(1, 12.1, 12.1),
            at(2, 12.1, 12.1),
            at(3, 14.6, 12.1),
            Event::Schedule(1),
            // a copy of a planned panorama raises no cell of P
            Event::Schedule(2),
            Event::Commit(1),
            Event::Execute(1),
            Event::Schedule(3),
            Event::Unschedule(3),
            // P keeps 1's cells through 2 (and E): no cell of P falls
            Event::Unschedule(2),
            Event::TerrainPatch(GridPatch {
                window: CellWindow { row0: 20, col0: 30, rows: 3, cols: 3 },
                values: vec![1.5; 9],
            }),
            Event::PriorityPatch(GridPatch {
                window: CellWindow { row0: 20, col0: 20, rows: 2, cols: 2 },
                values: vec![0.5; 4],
            }),
        ];
        let mut moved = (0, 0);
        for ev in &events {
            e.apply(ev).expect("valid");
            let now = versions(&e);
            let (e_changed, p_changed) =
                (!same_bits(&last_e, e.executed_matrix()), !same_bits(&last_p, e.pending_matrix()));
            assert_eq!(now.0 > last.0, e_changed, "E version after {ev:?}");
            assert_eq!(now.1 > last.1, p_changed, "P version after {ev:?}");
            assert!(now.0 >= last.0 && now.1 >= last.1, "versions never fall");
            moved = (moved.0 + usize::from(e_changed), moved.1 + usize::from(p_changed));
            (last_e, last_p, last) = (e.executed_matrix().clone(), e.pending_matrix().clone(), now);
        }
        assert!(moved.0 >= 2 && moved.1 >= 3, "the sequence changes E and P several times ({moved:?})");
        assert!(moved.1 < events.len(), "and leaves P alone on some events");
    }

    #[test]
    fn a_terrain_patch_under_the_observer_changes_its_own_ground() {
        let mut e = flat(48);
        e.apply(&at(1, 12.1, 12.1)).expect("add");
        e.apply(&Event::Schedule(1)).expect("schedule");
        let before = e.pending_score();
        let (r, c) = e.geometry().cell_of(&Point2::new(12.1, 12.1)).expect("inside");
        let w = CellWindow { row0: r, col0: c, rows: 1, cols: 1 };
        e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![f32::NAN] })).expect("unknown is allowed");
        assert_eq!(e.pending_score(), 0.0, "no ground, no eye, no coverage");
        e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![-3.0] })).expect("a pit");
        assert!(e.pending_score() < before, "an eye 3 m lower sees less");
        e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![0.0] })).expect("restored");
        assert!((e.pending_score() - before).abs() < 1e-6 * before);
    }

    #[test]
    fn a_priority_patch_reweights_the_stored_quality() {
        let mut e = flat(48);
        e.apply(&at(1, 12.1, 12.1)).expect("add");
        let q = e.overlay(1).expect("exists").quality.clone();
        let w = e.overlay(1).expect("exists").window;
        let patch = GridPatch { window: w, values: vec![0.25; w.len()] };
        e.apply(&Event::PriorityPatch(patch)).expect("valid weights");
        let ov = e.overlay(1).expect("exists");
        assert_eq!(ov.quality, q, "visibility and quality are kept");
        assert!(ov.value.iter().zip(&q).all(|(v, q)| *v == q * 0.25));
        assert!((e.contribution(1).expect("exists") - ov.total()).abs() < 1e-9);
    }

    #[test]
    fn removal_loss_counts_only_what_nobody_else_covers() {
        let g = GridGeometry::new(48, 48, 0.5, 0.0, 24.0).expect("valid");
        let config = EngineConfig { shed_mode: ShedMode::RemovalLoss, ..EngineConfig::default() };
        let mut e = CoverageEngine::new(Grid::filled(g, 0.0), Grid::filled(g, 1.0), vec![Instrument::navcam()], config)
            .expect("engine");
        e.apply(&at(1, 12.1, 12.1)).expect("add");
        e.apply(&at(2, 12.1, 12.1)).expect("add");
        e.apply(&Event::Schedule(1)).expect("schedule");
        let alone = e.contribution(1).expect("exists");
        assert!(alone > 0.0);
        e.apply(&Event::Schedule(2)).expect("schedule");
        assert_eq!(e.contribution(1), Some(0.0), "its twin covers everything");
        assert_eq!(e.contribution(2), Some(0.0));
        e.apply(&Event::Withdraw(2)).expect("withdraw");
        assert_eq!(e.contribution(1), Some(alone));
    }

    #[test]
    fn delta_updates_stay_equal_to_full_sums_past_the_refresh() {
        let mut e = flat(48);
        e.apply(&at(1, 12.1, 12.1)).expect("add");
        e.apply(&at(2, 14.3, 11.2)).expect("add");
        e.apply(&at(3, 9.7, 13.9)).expect("add");
        e.apply(&Event::Schedule(3)).expect("schedule");
        for i in 0..3 * REFRESH_AFTER_DELTAS + 5 {
            e.apply(&Event::Schedule(2)).expect("schedule");
            let full = contribution(e.overlay(1).expect("exists"), e.pending_matrix());
            let kept = e.contribution(1).expect("exists");
            assert!((kept - full).abs() <= 1e-9 * full.max(1.0), "step {i}: kept {kept} vs full {full}");
            e.apply(&Event::Unschedule(2)).expect("unschedule");
        }
        let deltas = e.slot(1).map(|s| e.hot[s].deltas).expect("exists");
        assert!(deltas < REFRESH_AFTER_DELTAS, "the running sum was refreshed ({deltas} deltas pending)");
    }

    /// Executes move the kept c(o, E) of their neighbours by the exact change (whatever their
    /// state), drop it once it took REFRESH_AFTER_DELTAS moves, and the pending ranking reads
    /// it: scheduling the observation at any point ranks it by the full c(o, E).
    #[test]
    fn kept_exec_contributions_follow_executes_and_are_dropped_past_the_refresh() {
        let mut e = flat(64);
        e.apply(&at(1, 16.1, 15.9)).expect("add");
        let s1 = e.slot(1).expect("exists");
        let (mut moved, mut dropped) = (0usize, false);
        for k in 0..2 * REFRESH_AFTER_DELTAS as u32 + 8 {
            let a = (k as Real * 7.3).to_radians();
            let id = 100 + k;
            e.apply(&at(id, 16.0 + 10.0 * a.cos(), 16.0 + 10.0 * a.sin())).expect("add");
            for ev in [Event::Schedule(id), Event::Commit(id), Event::Execute(id)] {
                e.apply(&ev).expect("lifecycle");
            }
            let h = e.kept[s1];
            let full = contribution(e.overlay(1).expect("exists"), e.executed_matrix());
            if h.exec.is_nan() {
                dropped = true;
            } else {
                assert!(h.exec_deltas < REFRESH_AFTER_DELTAS, "step {k}: {} moves", h.exec_deltas);
                assert!((h.exec - full).abs() <= 1e-12 * full.max(1.0), "step {k}: kept {} vs {full}", h.exec);
                moved = moved.max(usize::from(h.exec_deltas));
            }
            if k % 9 == 4 {
                // ranked as pending by c(o, E), then back
                e.apply(&Event::Schedule(1)).expect("schedule");
                let got = e.pending_ranking().find(|r| r.id == 1).expect("ranked").contribution;
                assert!((got - full).abs() <= 1e-12 * full.max(1.0), "step {k}: ranked {got} vs {full}");
                e.apply(&Event::Unschedule(1)).expect("unschedule");
            }
        }
        assert!(moved > 4, "executes moved the kept c(o, E) ({moved} moves at most)");
        assert!(dropped, "the kept c(o, E) was dropped past the refresh");
        e.apply(&Event::Schedule(1)).expect("schedule");
        assert!(!e.kept[s1].exec.is_nan(), "summed again when needed");
    }

    /// The arena copy of every live overlay equals the overlay and every neighbour list equals
    /// the index query around the block, through withdrawals (freed
    /// slots reused, the arena compacted), terrain and priority patches.
    #[test]
    fn the_value_arena_and_the_neighbour_lists_follow_the_overlays() {
        let apart = std::cell::Cell::new(0usize);
        let check = |e: &CoverageEngine| {
            for (h, c) in e.live() {
                assert_eq!(h.window, c.overlay.window, "observation {}", h.id);
                let v = &e.values[h.off..h.off + h.window.len()];
                assert!(
                    v.iter().zip(&c.overlay.value).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "observation {}",
                    h.id
                );
                let s = e.slot(h.id).expect("live");
                assert_eq!(e.hot[s].id, h.id);
                let mut want = Vec::new();
                e.index.query(&h.window, &mut want);
                want.retain(|&x| x as usize != s);
                want.sort_unstable();
                let mut got: Vec<u32> = e.nbrs[s].iter().map(|n| n.slot()).collect();
                got.sort_unstable();
                assert_eq!(got, want, "neighbours of observation {}", h.id);
                for n in &e.nbrs[s] {
                    let x = n.slot() as usize;
                    assert!(e.nbrs[x].contains(&Nbr::new(s as u32, n.apart())), "symmetric lists");
                    if n.apart() {
                        apart.set(apart.get() + 1);
                        // no cell has a non-zero value in both overlays
                        let (hx, vx) = (&e.hot[x], e.values_of(x));
                        let i = h.window.intersection(&hx.window).expect("block neighbours overlap");
                        for r in i.row0..i.row_end() {
                            for col in i.col0..i.col_end() {
                                let a = v[(r - h.window.row0) * h.window.cols + col - h.window.col0];
                                let b = vx[(r - hx.window.row0) * hx.window.cols + col - hx.window.col0];
                                assert!(a == 0.0 || b == 0.0, "observations {} and {} apart", h.id, hx.id);
                            }
                        }
                    }
                }
                let k = e.kept[s];
                assert_eq!(k.cost.to_bits(), c.spec.cost.to_bits(), "cost of observation {}", h.id);
                if !k.exec.is_nan() {
                    // to the bit as summed, and within rounding once moved by executes
                    let full = contribution_of(&h.window, v, e.executed_matrix());
                    assert!(k.exec_deltas < REFRESH_AFTER_DELTAS, "kept c(o, E) of {} refreshed", h.id);
                    if k.exec_deltas == 0 {
                        assert_eq!(k.exec.to_bits(), full.to_bits(), "kept c(o, E) of observation {}", h.id);
                    } else {
                        let tol = 1e-12 * full.abs().max(1.0);
                        assert!((k.exec - full).abs() <= tol, "kept c(o, E) of {}: {} vs {}", h.id, k.exec, full);
                    }
                }
            }
            assert!(e.garbage * 2 < e.values.len().max(1), "compacted: {} of {}", e.garbage, e.values.len());
        };
        let mut e = flat(64);
        for id in 0..12u32 {
            e.apply(&at(id, 3.1 + 2.3 * id as Real, 5.2 + 1.7 * id as Real)).expect("add");
        }
        for id in [1, 4, 7, 9, 10] {
            e.apply(&Event::Schedule(id)).expect("schedule");
        }
        check(&e);
        for ev in [Event::Commit(9), Event::Execute(9), Event::Unschedule(4), Event::Schedule(4)] {
            e.apply(&ev).expect("lifecycle");
            check(&e);
        }
        let kept = |e: &CoverageEngine| e.live().map(|(h, _)| e.kept[e.slot(h.id).expect("live")]).collect::<Vec<_>>();
        assert!(kept(&e).iter().any(|k| !k.exec.is_nan()), "some c(o, E) is kept");
        assert!(kept(&e).iter().any(|k| !k.exec.is_nan() && k.exec_deltas > 0), "an execute moved a kept c(o, E)");
        for id in [0, 1, 2, 3, 5, 6, 8] {
            e.apply(&Event::Withdraw(id)).expect("withdraw");
            check(&e);
        }
        assert!(e.values.len() < 12 * e.overlay(4).expect("exists").window.len(), "the arena shrank");
        for id in 20..26u32 {
            e.apply(&at(id, 4.4 + 3.1 * (id - 20) as Real, 20.3)).expect("add");
        }
        assert_eq!(e.hot.len(), 12, "freed slots are reused");
        let w = CellWindow { row0: 20, col0: 10, rows: 6, cols: 5 };
        e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![0.9; w.len()] })).expect("patch");
        e.apply(&Event::PriorityPatch(GridPatch { window: w, values: vec![0.5; w.len()] })).expect("patch");
        check(&e);
        // A rock 2 m south of the executed observation 9 (at 23.8, 20.5): its overlay and E
        // change in the rock's shadow, which observation 30's block reaches although the rock
        // is outside 30's terrain dependency (its overlay is not recomputed; only the rebuild
        // of E can tell it that its c(o, E) moved).
        e.apply(&at(30, 31.5, 3.0)).expect("add");
        let executed = e.executed_score();
        let w = CellWindow { row0: 26, col0: 46, rows: 3, cols: 3 };
        e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![2.0; w.len()] })).expect("patch");
        assert_ne!(e.executed_score(), executed, "the patch changed E");
        check(&e);
        for (h, c) in e.live() {
            if h.state == ObsState::Requested {
                let full = contribution(&c.overlay, e.pending_matrix());
                assert!((h.contribution - full).abs() <= 1e-9 * full.max(1.0), "observation {}", h.id);
            }
        }
        assert!(apart.get() > 0, "some block neighbours have ranges apart");
    }

    #[test]
    fn loading_ahead_of_a_schedule_changes_nothing() {
        // The same events on an engine that always runs prefetch_schedule and on one that never
        // does: the states are equal to the bit after every event.
        let (mut with, mut without) = (flat(64), flat(64));
        with.prefetch_above = 0;
        without.prefetch_above = usize::MAX;
        let mut events = Vec::new();
        for id in 0..16u32 {
            events.push(at(id, 3.1 + 1.9 * id as Real, 5.2 + 1.3 * (id % 5) as Real));
        }
        for id in [1, 4, 7, 9, 10, 12] {
            events.push(Event::Schedule(id));
        }
        events.extend([Event::Commit(9), Event::Execute(9), Event::Unschedule(4), Event::Schedule(4)]);
        events.extend([Event::Schedule(3), Event::Schedule(5), Event::Withdraw(7), Event::Rescind(9)]);
        events.extend([Event::Commit(10), Event::Rescind(10), Event::Schedule(2), Event::Unschedule(1)]);
        // enough schedules around the same neighbours for their delta counts to reach a refresh
        for _ in 0..REFRESH_AFTER_DELTAS {
            events.extend([Event::Schedule(6), Event::Unschedule(6)]);
        }
        for ev in &events {
            assert_eq!(with.apply(ev).is_ok(), without.apply(ev).is_ok(), "{ev:?}");
            assert!(with.snapshot() == without.snapshot(), "after {ev:?}");
        }
        // every event ranks at most one observation of its own: the rest are refreshes
        assert!(with.work().full_rescores > events.len() as u64, "neighbours reached a refresh");
        assert_eq!(without.prefetch_passes, 0);
        assert!(with.prefetch_passes >= 6, "the pass ran on the schedules ({})", with.prefetch_passes);
    }

    #[test]
    fn ties_rank_lower_ids_first_and_picks_replay_from_the_seed() {
        let mut e = flat(64);
        for (id, x, y) in [(5, 10.1, 10.1), (3, 10.1, 10.1), (9, 0.6, 0.6), (7, 25.3, 25.3)] {
            e.apply(&at(id, x, y)).expect("add");
        }
        let order: Vec<ObsId> = e.requested_ranking().map(|r| r.id).collect();
        assert_eq!(&order[..2], &[3, 5], "equal contributions: lower id first");
        let picks = |e: &mut CoverageEngine| (0..50).map(|_| e.suggest_add().expect("candidates")).collect::<Vec<_>>();
        let mut twin = flat(64);
        for (id, x, y) in [(5, 10.1, 10.1), (3, 10.1, 10.1), (9, 0.6, 0.6), (7, 25.3, 25.3)] {
            twin.apply(&at(id, x, y)).expect("add");
        }
        assert_eq!(picks(&mut e), picks(&mut twin), "same seed, same picks");
        // Schedule 3: its twin 5 now adds nothing and must never be suggested for adding.
        e.apply(&Event::Schedule(3)).expect("schedule");
        assert_eq!(e.contribution(5), Some(0.0));
        assert!((0..200).all(|_| e.suggest_add() != Some(5)));
        e.apply(&Event::Schedule(5)).expect("schedule");
        e.apply(&Event::Schedule(9)).expect("schedule");
        // Pending by c(o, E) with E empty: 9 sits in the corner (a clipped block, a quarter of
        // the others' coverage); the shed pick favours it.
        let smallest = e.pending_ranking().next().expect("pending").id;
        assert_eq!(smallest, 9);
        let largest = e.pending_ranking().last().expect("pending").id;
        let n = 3000;
        let (mut lo, mut hi) = (0, 0);
        for _ in 0..n {
            match e.suggest_shed() {
                Some(id) if id == smallest => lo += 1,
                Some(id) if id == largest => hi += 1,
                _ => {}
            }
        }
        // The smallest key contributes a quarter of the largest: w = 1 / c gives it 4x the odds.
        assert!(lo > 2 * hi, "shed weight decreases with contribution: {lo} vs {hi}");
    }
}
