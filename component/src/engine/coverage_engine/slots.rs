//! Where the engine keeps its observations: a slot per observation, its records ([`Hot`],
//! [`Kept`], [`Cold`]), the value arena and the neighbour lists, all owned by [`SlotStore`].
//!
//! The store keeps these invariants (a test checks them after every kind of event):
//! * every live slot's arena values (`values(s)`) equal its overlay's weighted values, bit for
//!   bit, over its block (`Hot::window`);
//! * neighbour lists are symmetric, and a slot's list holds exactly the other live slots whose
//!   blocks overlap its block, each marked apart when their ranges share no point;
//! * `garbage` counts the arena values no live slot owns, and stays under half the arena
//!   after [`SlotStore::compact_if_due`];
//! * a freed slot is on the free list, no id maps to it, and it has no neighbours and an empty
//!   block;
//! * only the store moves a block or an arena offset (`Hot`'s fields for them are private here).
//!
//! # Layout
//!
//! The layout is chosen so that an event reads few cache lines per overlapping observation, in
//! a state far larger than a core's L2. An id maps to a slot once per event (a `HashMap` with a
//! multiplicative hash); per slot a [`Hot`] record (block, arena offset, contribution, id, delta
//! count, state, ranking place: one 64-byte line) in a dense `Vec`, a [`Kept`] record (the kept
//! c(o, E), its move count, the cost: read for the event's own observation, by executes for
//! their neighbours, and for per-unit-cost keys) in another, and a [`Cold`] record (spec, the
//! overlay served by `CoverageEngine::overlay`, terrain dependency) read only by queries and
//! patches. Every overlay's weighted values are also copied into one arena, row-major per block
//! at the hot record's offset, which events read instead of the overlay; withdrawn values stay
//! as garbage until they are half the arena, then it is compacted (amortised O(1)); freed slots
//! are reused.
//!
//! Each slot keeps the list of the slots whose blocks overlap its block (kept on add and
//! withdraw, 4 bytes per overlapping pair), which schedule, execute and leaving the plan use
//! instead of an index query around their own block. Each entry also says whether the two
//! ranges are apart ([`Neighbour`]): delta re-scores and the prefetch skip such neighbours,
//! while rebuilds, which recompute whole blocks, still visit every block neighbour. The apart
//! flag takes the top bit, so slots stay below 2^31.
//!
//! In the contribution shed mode each observation keeps c(o, E) in its [`Kept`] record, so a
//! schedule ranks the new pending entry without reading E: computed in full at add, moved by an
//! execute by the exact per-cell change over the changed cells (as a delta re-score does,
//! whatever the neighbour's state), and dropped after `REFRESH_AFTER_DELTAS` moves, when a
//! rebuild changes E and when the overlay changes. The tests check that it has the bits of a
//! fresh sum until it moves and stays within 1e-12 relative after.

use std::collections::HashMap;

use super::super::event::{ObsId, ObservationSpec};
use super::super::grid::{CellWindow, Grid};
use super::super::lifecycle::ObsState;
use super::super::math::{Point2, Real};
use super::super::overlay::Overlay;
use super::super::rank_index::Place;

/// What the incremental updates read of an observation, dense by slot: an event reads the
/// first cache line of this record, never [`Cold`], for each overlapping observation.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(super) struct Hot {
    /// the overlay's block (set by the store with the arena values)
    window: CellWindow,
    /// where the overlay's weighted values start in the store's value arena
    arena_offset: usize,
    /// c(o, P) when requested, c(o, E) or removal loss when pending, 0 otherwise
    pub(super) contribution: f64,
    /// the observation's id
    pub(super) id: ObsId,
    /// delta updates since the last full computation of `contribution` (at most
    /// [`super::rescore::REFRESH_AFTER_DELTAS`])
    pub(super) deltas: u8,
    pub(super) state: ObsState,
    /// where its ranking entry was when last placed, chunk and index in the chunk (a search
    /// hint, [`Place`]: a stale one costs the search a few steps, never a wrong answer)
    rank_chunk: u16,
    rank_pos: u8,
}

// What an event reads of a neighbour's record is one cache line.
const _: () = assert!(std::mem::size_of::<Hot>() == 64);

impl Hot {
    /// A requested observation of `id` (its block and values are set by [`SlotStore::insert`]).
    pub(super) fn requested(id: ObsId) -> Self {
        Hot {
            window: CellWindow::default(),
            arena_offset: 0,
            contribution: 0.0,
            id,
            deltas: 0,
            state: ObsState::Requested,
            rank_chunk: 0,
            rank_pos: 0,
        }
    }

    /// The overlay's block.
    #[inline]
    pub(super) fn window(&self) -> CellWindow {
        self.window
    }

    /// Where the overlay's values start in the arena ([`SlotStore::arena`]).
    #[inline]
    pub(super) fn arena_offset(&self) -> usize {
        self.arena_offset
    }

    /// Where the ranking entry was last placed (the search hint).
    #[inline]
    pub(super) fn rank_place(&self) -> Place {
        Place { chunk: usize::from(self.rank_chunk), pos: usize::from(self.rank_pos) }
    }

    /// Keeps the place a ranking call put the entry at, as the hint for the next.
    #[inline]
    pub(super) fn set_rank_place(&mut self, placed: Option<Place>) {
        if let Some(p) = placed {
            self.rank_chunk = u16::try_from(p.chunk).unwrap_or(u16::MAX);
            self.rank_pos = u8::try_from(p.pos).unwrap_or(u8::MAX);
        }
    }
}

/// What an event reads of an observation besides its [`Hot`] record, dense by slot: an
/// event reads it for its own observation (and an execute for its neighbours).
#[derive(Debug, Clone, Copy)]
pub(super) struct Kept {
    /// c(o, E) now, or NaN when unknown (contribution shed mode only): what the pending
    /// ranking needs when the observation is scheduled, without a read of E. Set when computed
    /// in full; moved by the exact per-cell change when an execute raises E over the block
    /// (like a delta re-score); NaN once it took
    /// [`super::rescore::REFRESH_AFTER_DELTAS`] such moves, and whenever a rebuild changes E
    /// or the overlay changes (terrain and priority patches).
    pub(super) executed_contribution: f64,
    /// the spec's cost (for per-unit-cost keys)
    pub(super) cost: f64,
    /// the moves `executed_contribution` took since its full computation
    pub(super) executed_moves: u8,
}

impl Kept {
    /// The record of a new observation of cost `cost` (no c(o, E) known yet).
    pub(super) fn new(cost: f64) -> Self {
        Kept { executed_contribution: f64::NAN, cost, executed_moves: 0 }
    }

    /// Is c(o, E) kept?
    #[inline]
    pub(super) fn knows_executed(&self) -> bool {
        !self.executed_contribution.is_nan()
    }

    /// Keeps `c`, just summed in full, as c(o, E).
    #[inline]
    pub(super) fn set_executed(&mut self, c: f64) {
        self.executed_contribution = c;
        self.executed_moves = 0;
    }

    /// Forgets c(o, E) (the next use sums it in full).
    #[inline]
    pub(super) fn forget_executed(&mut self) {
        self.executed_contribution = f64::NAN;
    }
}

/// The rest of an observation (read by queries, terrain and priority patches).
#[derive(Debug, Clone)]
pub(super) struct Cold {
    pub(super) spec: ObservationSpec,
    /// the overlay (its `value` is also copied in the arena at `Hot::arena_offset`)
    overlay: Overlay,
    /// cells whose terrain can change the overlay
    pub(super) terrain_dependency: CellWindow,
}

impl Cold {
    /// The overlay.
    pub(super) fn overlay(&self) -> &Overlay {
        &self.overlay
    }
}

/// An entry of a neighbour list: the slot of an observation whose block overlaps the owner's,
/// and whether their ranges are apart.
///
/// Apart means the two positions lie farther apart than the sum of the two r2 (with a rounding
/// margin). An overlay's value is 0 at every cell whose centre lies beyond r2 of its position
/// (the quality is 0 there), so by the triangle inequality no cell has a non-zero value in
/// both. Everything an event of one of them changes in E or P lies where its own value is
/// non-zero, so a neighbour apart from it keeps its contribution exactly: its delta re-score
/// would read its values and add zeros. Two discs in overlapping square blocks are often
/// apart; skipping them saves reading their records and values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Neighbour(u32);

impl Neighbour {
    const APART: u32 = 1 << 31;
    /// Slot numbers stay below this (the top bit marks apart).
    pub(super) const SLOT_LIMIT: u32 = Self::APART;

    /// The entry of `slot` (below [`Self::SLOT_LIMIT`]).
    pub(super) fn new(slot: u32, apart: bool) -> Self {
        Neighbour(slot | if apart { Self::APART } else { 0 })
    }

    #[inline]
    pub(super) fn slot(self) -> u32 {
        self.0 & !Self::APART
    }

    #[inline]
    pub(super) fn apart(self) -> bool {
        self.0 & Self::APART != 0
    }
}

/// Are ranges r2 `ra` and `rb` around `a` and `b` apart (no point within both)? With a margin
/// well above the rounding of the distances an overlay computes per cell.
pub(super) fn ranges_apart(a: &Point2, ra: Real, b: &Point2, rb: Real) -> bool {
    (a - b).norm() > (ra + rb) * (1.0 + 1e-9) + 1e-6
}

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

/// The observations' slots and everything stored per slot.
///
/// An id maps to a slot once per event; per slot a [`Hot`] record in a dense `Vec` (one cache
/// line), a [`Kept`] record in another, a [`Cold`] record read only by queries and patches,
/// and a neighbour list. Every overlay's weighted values are also copied into one arena
/// (`Vec<f32>`, row-major per block at the hot record's offset), which events read instead of
/// the overlay; withdrawn values stay as garbage until they are half the arena, then it is
/// compacted (amortised O(1)); freed slots are reused.
#[derive(Debug, Default)]
pub(super) struct SlotStore {
    /// id -> slot
    slots: HashMap<ObsId, u32, IdHash>,
    /// per slot; a free slot's entry is stale
    pub(super) hot: Vec<Hot>,
    /// per slot: the kept c(o, E) and the cost
    pub(super) kept: Vec<Kept>,
    /// per slot; `None` when free
    cold: Vec<Option<Cold>>,
    free: Vec<u32>,
    /// per slot, the slots of the other observations whose blocks overlap its block (the
    /// index query of an event around its own block, kept: a few contiguous bytes instead of
    /// the index's buckets)
    neighbours: Vec<Vec<Neighbour>>,
    /// the overlays' weighted values, each row-major over its block at `Hot::arena_offset`:
    /// the values an event reads are in one allocation, reached from the hot record without a
    /// pointer
    values: Vec<f32>,
    /// arena values of removed observations (compacted away once they are half the arena)
    garbage: usize,
}

impl SlotStore {
    /// The slot of `id`.
    #[inline]
    pub(super) fn slot(&self, id: ObsId) -> Option<usize> {
        self.slots.get(&id).map(|&s| s as usize)
    }

    /// Does an observation have id `id`?
    pub(super) fn contains(&self, id: ObsId) -> bool {
        self.slots.contains_key(&id)
    }

    /// Is there no slot left for another observation?
    pub(super) fn is_full(&self) -> bool {
        self.free.is_empty() && self.hot.len() >= Neighbour::SLOT_LIMIT as usize
    }

    /// The cold record of slot `s` (`None` when free).
    #[inline]
    pub(super) fn cold(&self, s: usize) -> Option<&Cold> {
        self.cold[s].as_ref()
    }

    /// The arena values of slot `s`.
    #[inline]
    pub(super) fn values(&self, s: usize) -> &[f32] {
        let h = &self.hot[s];
        &self.values[h.arena_offset..h.arena_offset + h.window.len()]
    }

    /// The whole value arena (for prefetch runs at [`Hot::arena_offset`]).
    #[inline]
    pub(super) fn arena(&self) -> &[f32] {
        &self.values
    }

    /// The neighbour list of slot `s`.
    #[inline]
    pub(super) fn neighbours(&self, s: usize) -> &[Neighbour] {
        &self.neighbours[s]
    }

    /// The live observations' records, by slot.
    pub(super) fn live(&self) -> impl Iterator<Item = (&Hot, &Cold)> {
        self.hot.iter().zip(&self.cold).filter_map(|(h, c)| c.as_ref().map(|c| (h, c)))
    }

    /// Stores a new (requested) observation of `spec` in a free slot (or a new one): its
    /// records, its overlay's values in the arena, and a neighbour list naming each slot of
    /// `overlapping` (the live slots whose blocks overlap its block), marked apart where
    /// `apart` says so; each of them lists the new slot in turn. The id is mapped last.
    /// Returns the slot.
    pub(super) fn insert(
        &mut self,
        spec: &ObservationSpec,
        overlay: Overlay,
        terrain_dependency: CellWindow,
        overlapping: &[u32],
        apart: impl Fn(&Cold) -> bool,
    ) -> usize {
        let kept = Kept::new(spec.cost);
        let mut hot = Hot::requested(spec.id);
        hot.window = overlay.window;
        hot.arena_offset = self.values.len();
        self.values.extend_from_slice(&overlay.value);
        let cold = Cold { spec: spec.clone(), overlay, terrain_dependency };
        // `is_full` was false: a new slot number is below Neighbour::SLOT_LIMIT.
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
                self.neighbours.push(Vec::new());
                (self.hot.len() - 1) as u32
            }
        };
        let mut near = std::mem::take(&mut self.neighbours[s as usize]);
        near.clear();
        for &x in overlapping {
            let apart = self.cold[x as usize].as_ref().is_some_and(&apart);
            near.push(Neighbour::new(x, apart));
            self.neighbours[x as usize].push(Neighbour::new(s, apart));
        }
        self.neighbours[s as usize] = near;
        self.slots.insert(spec.id, s);
        s as usize
    }

    /// Removes slot `s` from its neighbours' lists (its own list stays until it is freed).
    pub(super) fn detach(&mut self, s: usize) {
        let near = std::mem::take(&mut self.neighbours[s]);
        for x in &near {
            let l = &mut self.neighbours[x.slot() as usize];
            if let Some(p) = l.iter().position(|y| y.slot() as usize == s) {
                l.swap_remove(p);
            }
        }
        self.neighbours[s] = near;
    }

    /// Frees slot `s`, detached (its values become garbage until the next compaction).
    pub(super) fn free(&mut self, s: usize) {
        if let Some(c) = self.cold[s].take() {
            self.slots.remove(&c.spec.id);
        }
        self.neighbours[s].clear();
        self.garbage += self.hot[s].window.len();
        self.hot[s].window = CellWindow::default();
        self.free.push(s as u32);
    }

    /// Replaces the overlay of slot `s` by `overlay` (recomputed over the same block) and
    /// copies its values into the arena.
    pub(super) fn replace_overlay(&mut self, s: usize, overlay: Overlay) {
        let h = &mut self.hot[s];
        let value = &overlay.value;
        if h.window.len() == value.len() {
            self.values[h.arena_offset..h.arena_offset + value.len()].copy_from_slice(value);
        } else {
            self.garbage += h.window.len();
            h.arena_offset = self.values.len();
            self.values.extend_from_slice(value);
        }
        h.window = overlay.window;
        if let Some(c) = &mut self.cold[s] {
            c.overlay = overlay;
        }
    }

    /// Re-weights the overlay of slot `s` by `priority` over `window`, arena values included;
    /// false when the slot is free.
    pub(super) fn reweight(&mut self, s: usize, priority: &Grid<f32>, window: &CellWindow) -> bool {
        let Some(c) = &mut self.cold[s] else { return false };
        c.overlay.reweight(priority, window);
        let h = &self.hot[s];
        self.values[h.arena_offset..h.arena_offset + h.window.len()].copy_from_slice(&c.overlay.value);
        true
    }

    /// Drops the garbage from the arena once it is at least half of it (amortised O(1) per
    /// removed value).
    pub(super) fn compact_if_due(&mut self) {
        if self.garbage == 0 || self.garbage * 2 < self.values.len() {
            return;
        }
        let mut packed = Vec::with_capacity(self.values.len() - self.garbage);
        for (h, c) in self.hot.iter_mut().zip(&self.cold) {
            if c.is_some() {
                let n = h.window.len();
                packed.extend_from_slice(&self.values[h.arena_offset..h.arena_offset + n]);
                h.arena_offset = packed.len() - n;
            }
        }
        tracing::trace!(from = self.values.len(), to = packed.len(), "value arena compacted");
        self.values = packed;
        self.garbage = 0;
    }

    /// Arena values no live slot owns (for the store's test).
    #[cfg(test)]
    pub(super) fn garbage(&self) -> usize {
        self.garbage
    }
}
