//! What a service may hold: a cap on live observations, a memory budget for them, and the cap
//! on the ranking size K. An add beyond either observation limit is refused with
//! [`ErrorCode::Capacity`] (field `id`) and changes nothing.
//!
//! # The memory estimate
//!
//! An observation costs the engine, from its own structures (`coverage_engine::slots`,
//! `overlay`):
//!
//! * per cell of its block: the overlay's quality and weighted value (2 x f32) and the copy of
//!   the weighted value in the value arena (f32), which may stand as garbage once more until
//!   the arena is compacted: [`BYTES_PER_BLOCK_CELL`] = 16;
//! * per other live observation whose block overlaps its block: an entry (u32) in each of the
//!   two neighbour lists, which a `Vec` may hold at up to twice their length:
//!   [`BYTES_PER_NEIGHBOUR_PAIR`] = 16. This is the term that grows with the square of the
//!   density;
//! * fixed: the hot record (64 B), the kept and cold records (spec, overlay and terrain
//!   dependency headers), the id map and both ranking indexes: [`BYTES_PER_OBSERVATION`] = 512.
//!
//! The service keeps the blocks of the live observations, in a bucket index like the engine's,
//! and the running sum of these costs; a new observation's block is known before it is added
//! (the field-of-view sector's window, which depends on geometry only), so the check is exact
//! with respect to the estimate and costs one index query: the buckets the block spans, not a
//! pass over every live block (at the default cap of 100 000 observations that pass made each
//! add, and a start over a large scenario each of its observations, look at every other).

use std::collections::HashMap;

use covrank_ipc_types::ErrorCode;

use super::adapter::{Event, ObsId, ObservationSpec, RankingEngine, Rejection};
use crate::engine::grid::CellWindow;
use crate::engine::overlay::Overlay;
use crate::engine::spatial_index::BucketIndex;

/// Estimated engine bytes per cell of an observation's block.
pub const BYTES_PER_BLOCK_CELL: usize = 16;
/// Estimated engine bytes per pair of observations whose blocks overlap.
pub const BYTES_PER_NEIGHBOUR_PAIR: usize = 16;
/// Estimated engine bytes per observation besides its block and neighbours.
pub const BYTES_PER_OBSERVATION: usize = 512;
/// Default cap on live observations.
pub const DEFAULT_MAX_OBSERVATIONS: usize = 100_000;
/// Default memory budget of the live observations (1 GiB).
pub const DEFAULT_MAX_STATE_BYTES: usize = 1 << 30;
/// Largest K (requested and pending entries per ranking) a service takes: the rankings stream
/// maps [`ranking_shm_bytes`] of /dev/shm for it.
pub const MAX_TOP_K: usize = 10_000;

/// The rankings publisher's slice limit, in entries: top K of each kind (at least 256 entries)
/// and a changed window of `window_cells` of each matrix after them.
pub fn ranking_slice_limit(top_k: usize, window_cells: usize) -> usize {
    (2 * top_k).max(256) + 2 * covrank_ipc_types::window_entries(window_cells)
}

/// Bytes of /dev/shm the rankings stream maps for a K, a window limit and a monitor count: a
/// slice of [`ranking_slice_limit`] entries of 24 bytes in each of the publisher's samples
/// (every subscriber's buffer and borrowed samples, one more, two loans).
pub fn ranking_shm_bytes(top_k: usize, window_cells: usize, max_monitors: usize) -> u128 {
    use covrank_ipc_types::{RANKING_BORROWED_SAMPLES, RANKING_BUFFER};
    let subscribers = covrank_ipc_types::host_subscribers(max_monitors) as u128;
    let samples = subscribers * (RANKING_BUFFER + RANKING_BORROWED_SAMPLES) as u128 + 1 + 2;
    let entries = ranking_slice_limit(top_k, window_cells) as u128;
    samples * entries * core::mem::size_of::<covrank_ipc_types::RankEntry>() as u128
}

/// Refuses a K above [`MAX_TOP_K`], naming the cap and the memory it would take.
pub fn check_top_k(top_k: usize, window_cells: usize, max_monitors: usize) -> Result<(), String> {
    if top_k <= MAX_TOP_K {
        return Ok(());
    }
    let mb = |b: u128| b as f64 / 1e6;
    Err(format!(
        "--top-k {top_k} is above the cap of {MAX_TOP_K}: its rankings stream would map {:.0} MB of /dev/shm with {max_monitors} monitors ({:.1} MB at the cap); ask for the full ranking instead",
        mb(ranking_shm_bytes(top_k, window_cells, max_monitors)),
        mb(ranking_shm_bytes(MAX_TOP_K, window_cells, max_monitors)),
    ))
}

/// The observation limits of a service and what its live observations take by the estimate.
#[derive(Debug, Clone)]
pub struct Limits {
    /// cap on live observations
    pub max_observations: usize,
    /// budget of the estimate, bytes (`usize::MAX`: none, and no blocks are kept)
    pub max_state_bytes: usize,
    blocks: HashMap<ObsId, CellWindow>,
    /// the same blocks by place
    index: BucketIndex,
    bytes: usize,
}

fn mib(bytes: usize) -> f64 {
    bytes as f64 / f64::from(1u32 << 20)
}

fn cost(block: &CellWindow, overlaps: usize) -> usize {
    BYTES_PER_OBSERVATION + BYTES_PER_BLOCK_CELL * block.len() + BYTES_PER_NEIGHBOUR_PAIR * overlaps
}

impl Limits {
    /// Limits over the observations an engine holds already.
    pub fn new<E: RankingEngine>(max_observations: usize, max_state_bytes: usize, engine: &E) -> Self {
        let index = BucketIndex::for_instruments(engine.geometry(), engine.instruments());
        let mut l = Self { max_observations, max_state_bytes, blocks: HashMap::new(), index, bytes: 0 };
        l.reset(engine);
        l
    }

    /// Recounts from the engine (after it was replaced).
    pub fn reset<E: RankingEngine>(&mut self, engine: &E) {
        self.blocks.clear();
        self.index = BucketIndex::for_instruments(engine.geometry(), engine.instruments());
        self.bytes = 0;
        if self.max_state_bytes == usize::MAX {
            return;
        }
        for id in engine.live_ids() {
            if let Some(b) = engine.block(id) {
                self.insert(id, b);
            }
        }
    }

    /// The estimate of what the live observations take, bytes.
    pub fn state_bytes(&self) -> usize {
        self.bytes
    }

    /// How many kept blocks share a cell with `block`.
    fn overlaps(&self, block: &CellWindow) -> usize {
        let mut found = Vec::new();
        self.index.query(block, &mut found);
        found.len()
    }

    fn insert(&mut self, id: ObsId, block: CellWindow) {
        self.remove(id);
        self.bytes += cost(&block, self.overlaps(&block));
        self.blocks.insert(id, block);
        self.index.insert(id, block);
    }

    /// Forgets a withdrawn observation's block and what it was estimated to take.
    fn withdraw(&mut self, id: ObsId) {
        if let Some(b) = self.remove(id) {
            self.bytes = self.bytes.saturating_sub(cost(&b, self.overlaps(&b)));
        }
    }

    /// Forgets `id`'s block; its block, if it was kept.
    fn remove(&mut self, id: ObsId) -> Option<CellWindow> {
        let b = self.blocks.remove(&id)?;
        self.index.remove(id, b);
        Some(b)
    }

    /// Refuses an add beyond the cap or the budget.
    pub fn check<E: RankingEngine>(&self, event: &Event, engine: &E) -> Result<(), Rejection> {
        let Event::Add(spec) = event else { return Ok(()) };
        let c = engine.counts();
        let live = c.requested + c.pending + c.committed + c.executed;
        if live >= self.max_observations {
            return Err(Rejection {
                code: ErrorCode::Capacity,
                field: "id",
                message: format!(
                    "observation {} refused: the service holds {live} live observations, its cap (--max-observations)",
                    spec.id
                ),
            });
        }
        if self.max_state_bytes == usize::MAX {
            return Ok(());
        }
        let block = prospective_block(spec, engine);
        let overlaps = self.overlaps(&block);
        let need = cost(&block, overlaps);
        if self.bytes.saturating_add(need) > self.max_state_bytes {
            return Err(Rejection {
                code: ErrorCode::Capacity,
                field: "id",
                message: format!(
                    "observation {} refused: it would take about {:.2} MiB ({} block cells, {} overlapping observations) on top of {:.1} MiB, over the memory budget of {:.1} MiB (--max-state-mb)",
                    spec.id,
                    mib(need),
                    block.len(),
                    overlaps,
                    mib(self.bytes),
                    mib(self.max_state_bytes)
                ),
            });
        }
        Ok(())
    }

    /// Notes an applied event (`block` is the observation's block before it, for a withdraw).
    pub fn note<E: RankingEngine>(&mut self, event: &Event, engine: &E) {
        if self.max_state_bytes == usize::MAX {
            return;
        }
        match event {
            Event::Add(s) => {
                if let Some(b) = engine.block(s.id) {
                    self.insert(s.id, b);
                }
            }
            Event::Withdraw(id) => self.withdraw(*id),
            _ => {}
        }
    }
}

/// The block an observation will have: its field-of-view sector's window.
fn prospective_block<E: RankingEngine>(spec: &ObservationSpec, engine: &E) -> CellWindow {
    match engine.instruments().get(usize::from(spec.instrument)) {
        Some(i) => Overlay::sector_block(engine.geometry(), i, &spec.position, spec.azimuth_deg),
        None => CellWindow::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_k_above_the_cap_names_the_cap_and_the_memory() {
        assert!(check_top_k(MAX_TOP_K, 1 << 16, 2).is_ok());
        let e = check_top_k(1_000_000, 1 << 16, 2).expect_err("refused");
        assert!(e.contains("cap of 10000") && e.contains("MB of /dev/shm"), "{e}");
        // 4 subscribers x 5 + 3 samples of 2 000 000 entries and two windows of 1 000 cells
        // (167 entries of 6 values each) x 24 B
        assert_eq!(ranking_shm_bytes(1_000_000, 1000, 2), 27 * (2_000_000 + 2 * 167) * 24);
        // a small K still has room for 256 entries
        assert_eq!(ranking_slice_limit(32, 0), 256);
    }

    /// How many of `blocks` share a cell with `block`, by a pass over all of them: the
    /// reference the index query must match.
    fn overlaps_by_scan(blocks: &HashMap<ObsId, CellWindow>, block: &CellWindow) -> usize {
        blocks.values().filter(|b| b.overlaps(block)).count()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Adds (of absent ids) and withdrawals (of present ones) in any order: the estimate and
        /// every overlap count equal a pass over the kept blocks.
        #[test]
        fn the_estimate_equals_the_one_a_pass_over_every_block_gives(
            bucket in 1usize..40,
            ops in proptest::collection::vec((0u32..30, 0usize..60, 0usize..50, 0usize..25, 1usize..25), 0..120),
            queries in proptest::collection::vec((0usize..60, 0usize..50, 0usize..30, 1usize..30), 1..8),
        ) {
            let g = crate::engine::grid::GridGeometry::new(60, 50, 1.0, 0.0, 0.0)
                .map_err(|e| proptest::test_runner::TestCaseError::fail(format!("geometry: {e:?}")))?;
            let clip = |r: usize, c: usize, h: usize, w: usize| CellWindow { row0: r, col0: c, rows: h.min(60 - r), cols: w.min(50 - c) };
            let mut limits = Limits {
                max_observations: usize::MAX,
                max_state_bytes: usize::MAX - 1,
                blocks: HashMap::new(),
                index: BucketIndex::new(&g, bucket),
                bytes: 0,
            };
            let (mut blocks, mut bytes) = (HashMap::new(), 0usize);
            for (id, r, c, h, w) in ops {
                if let Some(b) = blocks.remove(&id) {
                    bytes = bytes.saturating_sub(cost(&b, overlaps_by_scan(&blocks, &b)));
                    limits.withdraw(id);
                } else {
                    let b = clip(r, c, h, w);
                    bytes += cost(&b, overlaps_by_scan(&blocks, &b));
                    blocks.insert(id, b);
                    limits.insert(id, b);
                }
                proptest::prop_assert_eq!(limits.bytes, bytes);
                for &(r, c, h, w) in &queries {
                    let q = clip(r, c, h, w);
                    proptest::prop_assert_eq!(limits.overlaps(&q), overlaps_by_scan(&blocks, &q));
                }
            }
        }
    }

    #[test]
    fn cost_counts_cells_and_pairs() {
        let w = CellWindow { row0: 0, col0: 0, rows: 10, cols: 10 };
        assert_eq!(cost(&w, 3), 512 + 16 * 100 + 16 * 3);
    }
}
