//! A uniform bucket grid over overlay blocks: which observations' blocks overlap a window?
//!
//! Why buckets and not an R-tree (rstar): every block is the bounding box of one instrument's
//! range disc, so blocks have a few known sizes and live on a bounded grid. A uniform grid with
//! buckets about one block wide gives O(1) insert and remove (no rebalancing, no tree rebuild on
//! terrain or state changes) and a query that touches a constant number of buckets, so the cost
//! of an event does not grow with the number of observations at constant overlap density. Each
//! result is reported exactly once without a de-duplication pass: an entry is reported only from
//! the bucket holding the top-left cell of its intersection with the query window.
//!
//! The engine indexes slots (not observation ids) and picks buckets about one mean block wide,
//! clamped to 8..=256 cells. An entry holds its block's bounds as u32, so the engine refuses
//! grids over `u32::MAX` rows or columns.

use super::grid::{CellWindow, GridGeometry};
use super::instrument::Instrument;
use super::math::Real;

/// Largest bucket side, cells.
const MAX_BUCKET: usize = 256;

/// One indexed block: the id and its window's bounds as u32 (20 bytes, against 40 for an id
/// and a `CellWindow`: a query reads every entry of the buckets it spans, so their size is the
/// query's memory traffic).
#[derive(Debug, Clone, Copy)]
struct Entry {
    id: u32,
    row0: u32,
    col0: u32,
    row_end: u32,
    col_end: u32,
}

/// `v` as u32, saturated (the index is for grids of at most u32::MAX rows and columns, which
/// the engine checks; saturation only keeps an out-of-contract grid from wrapping around).
fn narrow(v: usize) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

/// Observation ids by block, bucketed. For grids of at most `u32::MAX` rows and columns.
#[derive(Debug, Clone)]
pub struct BucketIndex {
    bucket: usize,
    brows: usize,
    bcols: usize,
    buckets: Vec<Vec<Entry>>,
    len: usize,
}

impl BucketIndex {
    /// An empty index over grid `g` with square buckets of `bucket_cells` cells (>= 1).
    pub fn new(g: &GridGeometry, bucket_cells: usize) -> Self {
        let bucket = bucket_cells.max(1);
        let brows = g.rows.div_ceil(bucket);
        let bcols = g.cols.div_ceil(bucket);
        Self { bucket, brows, bcols, buckets: vec![Vec::new(); brows * bcols], len: 0 }
    }

    /// An empty index over grid `g` with buckets about as wide as the mean block of
    /// `instruments` (the bounding box of its range disc), clamped to 8..=256 cells; 32 without
    /// instruments.
    pub fn for_instruments(g: &GridGeometry, instruments: &[Instrument]) -> Self {
        let bucket = if instruments.is_empty() {
            32
        } else {
            let mean: Real = instruments.iter().map(|i| 2.0 * i.max_range() / g.cell_size + 1.0).sum::<Real>()
                / instruments.len() as Real;
            (mean.ceil() as usize).clamp(8, MAX_BUCKET)
        };
        Self::new(g, bucket)
    }

    /// The bucket side in cells.
    pub fn bucket_cells(&self) -> usize {
        self.bucket
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True without entries.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn span(&self, w: &CellWindow) -> (usize, usize, usize, usize) {
        let b = self.bucket;
        let r0 = (w.row0 / b).min(self.brows - 1);
        let r1 = ((w.row_end() - 1) / b).min(self.brows - 1);
        let c0 = (w.col0 / b).min(self.bcols - 1);
        let c1 = ((w.col_end() - 1) / b).min(self.bcols - 1);
        (r0, r1, c0, c1)
    }

    /// Adds `id` with block `w` (an empty block is not indexed: it overlaps nothing).
    pub fn insert(&mut self, id: u32, w: CellWindow) {
        if w.is_empty() {
            return;
        }
        let (r0, r1, c0, c1) = self.span(&w);
        let e = Entry {
            id,
            row0: narrow(w.row0),
            col0: narrow(w.col0),
            row_end: narrow(w.row_end()),
            col_end: narrow(w.col_end()),
        };
        for br in r0..=r1 {
            for bc in c0..=c1 {
                self.buckets[br * self.bcols + bc].push(e);
            }
        }
        self.len += 1;
    }

    /// Removes `id` with block `w` (the block it was inserted with).
    pub fn remove(&mut self, id: u32, w: CellWindow) {
        if w.is_empty() {
            return;
        }
        let (r0, r1, c0, c1) = self.span(&w);
        let mut found = false;
        for br in r0..=r1 {
            for bc in c0..=c1 {
                let b = &mut self.buckets[br * self.bcols + bc];
                if let Some(p) = b.iter().position(|e| e.id == id) {
                    b.swap_remove(p);
                    found = true;
                }
            }
        }
        if found {
            self.len -= 1;
        }
    }

    /// Appends to `out` the id of every entry whose block shares a cell with `w`, each once.
    pub fn query(&self, w: &CellWindow, out: &mut Vec<u32>) {
        if w.is_empty() || self.brows == 0 || self.bcols == 0 {
            return;
        }
        let b = self.bucket;
        let (r0, r1, c0, c1) = self.span(w);
        let (qr0, qc0, qr1, qc1) = (narrow(w.row0), narrow(w.col0), narrow(w.row_end()), narrow(w.col_end()));
        for br in r0..=r1 {
            for bc in c0..=c1 {
                for e in &self.buckets[br * self.bcols + bc] {
                    // The intersection's top-left cell, if the two share a cell.
                    let (ir0, ic0) = (e.row0.max(qr0), e.col0.max(qc0));
                    if ir0 < e.row_end.min(qr1)
                        && ic0 < e.col_end.min(qc1)
                        && (ir0 as usize / b).min(self.brows - 1) == br
                        && (ic0 as usize / b).min(self.bcols - 1) == bc
                    {
                        out.push(e.id);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn win(r: usize, c: usize, h: usize, w: usize) -> CellWindow {
        CellWindow { row0: r, col0: c, rows: h, cols: w }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn query_equals_brute_force(
            bucket in 1usize..12,
            blocks in proptest::collection::vec((0usize..40, 0usize..30, 1usize..15, 1usize..15), 0..40),
            q in (0usize..40, 0usize..30, 1usize..20, 1usize..20),
            removed in proptest::collection::vec(any::<bool>(), 40),
        ) {
            let g = GridGeometry::new(40, 30, 1.0, 0.0, 0.0).expect("valid");
            let mut idx = BucketIndex::new(&g, bucket);
            let clip = |(r, c, h, w): (usize, usize, usize, usize)| win(r, c, h.min(40 - r), w.min(30 - c));
            let blocks: Vec<CellWindow> = blocks.into_iter().map(clip).collect();
            for (i, b) in blocks.iter().enumerate() {
                idx.insert(i as u32, *b);
            }
            for (i, b) in blocks.iter().enumerate() {
                if removed[i] {
                    idx.remove(i as u32, *b);
                }
            }
            let qw = clip(q);
            let mut got = Vec::new();
            idx.query(&qw, &mut got);
            got.sort_unstable();
            let want: Vec<u32> = blocks
                .iter()
                .enumerate()
                .filter(|(i, b)| !removed[*i] && b.overlaps(&qw))
                .map(|(i, _)| i as u32)
                .collect();
            prop_assert_eq!(got, want);
            prop_assert_eq!(idx.len(), blocks.iter().enumerate().filter(|(i, _)| !removed[*i]).count());
        }
    }
}
