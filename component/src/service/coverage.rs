//! Publishing the coverage matrices: the changed window of each matrix after a batch, or the
//! full grid (a keyframe) when it is due; what changed is tracked as a [`Dirty`] per matrix.
//!
//! Published versions are the engine's versions plus an offset that keeps them increasing when
//! the engine is replaced by one rebuilt from a snapshot (see `snapshot`).

use std::time::Instant;

use covrank_ipc_types as wire;

use super::adapter::RankingEngine;
use super::{Core, c32};
use crate::engine::grid::CellWindow;

/// What changed in a matrix since it was last published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Dirty {
    Clean,
    Window(CellWindow),
    Anywhere,
}

impl Dirty {
    pub(super) fn add(&mut self, window: Option<CellWindow>) {
        *self = match (*self, window) {
            (Dirty::Anywhere, _) | (_, None) => Dirty::Anywhere,
            (Dirty::Clean, Some(w)) => Dirty::Window(w),
            (Dirty::Window(a), Some(b)) => Dirty::Window(union(&a, &b)),
        };
    }
}

/// The bounding window of two windows (an empty one adds nothing).
fn union(a: &CellWindow, b: &CellWindow) -> CellWindow {
    if a.is_empty() {
        return *b;
    }
    if b.is_empty() {
        return *a;
    }
    let (r0, c0) = (a.row0.min(b.row0), a.col0.min(b.col0));
    let (r1, c1) = ((a.row0 + a.rows).max(b.row0 + b.rows), (a.col0 + a.cols).max(b.col0 + b.cols));
    CellWindow { row0: r0, col0: c0, rows: r1 - r0, cols: c1 - c0 }
}

impl<E: RankingEngine> Core<E> {
    /// The published versions of E and P (the engine's plus the offset).
    pub(super) fn versions(&self) -> [u64; 2] {
        [
            self.engine.executed_version().wrapping_add(self.version_offset[0]),
            self.engine.pending_version().wrapping_add(self.version_offset[1]),
        ]
    }

    /// Full grids of a changed matrix at the keyframe interval.
    pub(super) fn keyframe_tick(&mut self) {
        let interval = self.config.keyframe_interval;
        if !interval.is_zero() && self.last_keyframe.elapsed() >= interval {
            self.last_keyframe = Instant::now();
            let versions = self.versions();
            let mut sent = false;
            for (i, version) in versions.into_iter().enumerate() {
                if self.keyframe_version[i] != Some(version) && self.published[i] == Some(version) {
                    self.publish_full(i, version);
                    sent = true;
                }
            }
            if sent {
                self.notify();
            }
        }
    }

    fn coverage_header(&self, i: usize, version: u64) -> wire::CoverageHeader {
        let g = *self.engine.geometry();
        let (matrix, score) = if i == 0 {
            (wire::MATRIX_EXECUTED, self.engine.executed_score())
        } else {
            (wire::MATRIX_PENDING, self.engine.pending_score())
        };
        wire::CoverageHeader {
            epoch: self.epoch,
            version,
            base_version: 0,
            last_sequence: self.last_sequence,
            score,
            cell_size: g.cell_size,
            origin_x: g.origin_x,
            origin_y: g.origin_y,
            rows: c32(g.rows),
            cols: c32(g.cols),
            row0: 0,
            col0: 0,
            win_rows: c32(g.rows),
            win_cols: c32(g.cols),
            matrix,
            flags: wire::COVERAGE_FLAG_FULL,
            _pad: 0,
        }
    }

    /// Publishes what changed in E and P since their last publication: the changed window, or
    /// the full grid when it is due (start, claim, resync, resend, interval), when the change may
    /// lie anywhere (a patch) or when the window is larger than `window_cells`.
    pub(super) fn publish_coverage(&mut self) {
        for i in 0..2 {
            let version = self.versions()[i];
            let dirty = core::mem::replace(&mut self.dirty[i], Dirty::Clean);
            let Some(base) = self.published[i] else {
                self.publish_full(i, version);
                continue;
            };
            if base == version {
                continue;
            }
            match dirty {
                Dirty::Window(w) if !w.is_empty() && w.len() <= self.config.window_cells => {
                    self.publish_window(i, base, version, w)
                }
                _ => self.publish_full(i, version),
            }
        }
    }

    fn publish_full(&mut self, i: usize, version: u64) {
        let header = self.coverage_header(i, version);
        let grid = if i == 0 { self.engine.executed_matrix() } else { self.engine.pending_matrix() };
        let sample = match self.ports.keyframes[i].loan_slice_uninit(grid.data().len()) {
            Ok(mut s) => {
                *s.user_header_mut() = header;
                s
            }
            Err(e) => {
                tracing::warn!(error = ?e, matrix = header.matrix, "coverage not published");
                self.published[i] = None;
                return;
            }
        };
        match sample.write_from_slice(grid.data()).send() {
            Ok(_) => {
                self.published[i] = Some(version);
                self.keyframe_version[i] = Some(version);
            }
            Err(e) => {
                tracing::warn!(error = ?e, matrix = header.matrix, "coverage not sent");
                self.published[i] = None;
            }
        }
    }

    fn publish_window(&mut self, i: usize, base: u64, version: u64, w: CellWindow) {
        let mut header = self.coverage_header(i, version);
        header.base_version = base;
        header.flags = 0;
        (header.row0, header.col0, header.win_rows, header.win_cols) =
            (c32(w.row0), c32(w.col0), c32(w.rows), c32(w.cols));
        let grid = if i == 0 { self.engine.executed_matrix() } else { self.engine.pending_matrix() };
        let mut sample = if let Some(mut s) = self.spares.window(w.len()) {
            // a sample loaned ahead: the rows go straight in
            for (dst, row) in s.payload_mut().chunks_exact_mut(w.cols.max(1)).zip(grid.window_rows(&w)) {
                dst.copy_from_slice(row);
            }
            s
        } else {
            // the window's rows gathered by memcpy, then one copy into the loan (a per-cell
            // `write_from_fn` is several times slower)
            self.window_values.clear();
            for row in grid.window_rows(&w) {
                self.window_values.extend_from_slice(row);
            }
            match self.ports.windows.loan_slice_uninit(w.len()) {
                Ok(s) => s.write_from_slice(&self.window_values),
                Err(e) => {
                    tracing::warn!(error = ?e, "coverage window not published");
                    self.published[i] = None;
                    return;
                }
            }
        };
        *sample.user_header_mut() = header;
        match sample.send() {
            Ok(_) => self.published[i] = Some(version),
            Err(e) => {
                tracing::warn!(error = ?e, "coverage window not sent");
                self.published[i] = None;
            }
        }
    }
}
