//! Publishing the coverage matrices: the changed window of each matrix after a batch (carried by
//! the batch's last ranking), or the full grid (a keyframe) when it is due; what changed is
//! tracked as a [`Dirty`] per matrix.
//!
//! A full grid on demand (start, claim, resync, resend, a change too large for a window) goes out
//! at once. The keyframe of the interval is written into its sample a step of
//! [`ServiceConfig::keyframe_step_cells`](super::ServiceConfig::keyframe_step_cells) at a time in
//! the loop's idle rounds ([`KeyframeCopy`]), so that a message never waits for a whole grid's
//! copy (16 MiB at 2048^2, milliseconds): what changes meanwhile is written again over the cells
//! already copied before the next step, and the keyframe goes out at the version its cells hold.
//!
//! Published versions are the engine's versions plus an offset that keeps them increasing when
//! the engine is replaced by one rebuilt from a snapshot (see `snapshot`).

use std::mem::MaybeUninit;
use std::time::Instant;

use covrank_ipc_types as wire;
use iceoryx2::prelude::ipc;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use super::adapter::RankingEngine;
use super::{Core, c32};
use crate::engine::grid::{CellWindow, Grid};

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

    /// Adds what changed in `other`.
    fn merge(&mut self, other: Dirty) {
        match other {
            Dirty::Clean => {}
            Dirty::Window(w) => self.add(Some(w)),
            Dirty::Anywhere => self.add(None),
        }
    }
}

/// An interval keyframe being written into its loaned sample between messages.
///
/// Invariant (at the end of every [`Core::keyframe_step`]): cells `0..written` of the sample
/// (row-major) equal the matrix at the published version `version`; `stale` covers every cell
/// that changed since.
pub(super) struct KeyframeCopy {
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<f32>], wire::CoverageHeader>,
    version: u64,
    written: usize,
    stale: Dirty,
}

/// Writes `src` into `dst` (equal lengths).
fn write_cells(dst: &mut [MaybeUninit<f32>], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        d.write(*s);
    }
}

/// A changed window to go out in the next ranking: from the published `base` to `version`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DueWindow {
    pub(super) base: u64,
    pub(super) version: u64,
    pub(super) window: CellWindow,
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

/// The matrices in the order of the service's per-matrix state (`dirty`, `published`,
/// `due_windows`, the keyframe publishers): E, then P.
const MATRICES: [wire::Matrix; 2] = [wire::Matrix::Executed, wire::Matrix::Pending];

/// The ranking flag that says a ranking carries a changed window of `matrix`.
fn window_flag(matrix: wire::Matrix) -> u32 {
    match matrix {
        wire::Matrix::Executed => wire::RANKING_FLAG_WINDOW_EXECUTED,
        wire::Matrix::Pending => wire::RANKING_FLAG_WINDOW_PENDING,
    }
}

impl<E: RankingEngine> Core<E> {
    /// Matrix `i` of [`MATRICES`]: which it is, the engine's grid of it and its score.
    fn matrix(&self, i: usize) -> (wire::Matrix, &Grid<f32>, f64) {
        match MATRICES[i] {
            m @ wire::Matrix::Executed => (m, self.engine.executed_matrix(), self.engine.executed_score()),
            m @ wire::Matrix::Pending => (m, self.engine.pending_matrix(), self.engine.pending_score()),
        }
    }

    /// The published versions of E and P (the engine's plus the offset).
    pub(super) fn versions(&self) -> [u64; 2] {
        [
            self.engine.executed_version().wrapping_add(self.version_offset[0]),
            self.engine.pending_version().wrapping_add(self.version_offset[1]),
        ]
    }

    /// Starts a keyframe of each matrix that changed since its last full grid, at the keyframe
    /// interval (written by [`Core::keyframe_step`]).
    pub(super) fn keyframe_tick(&mut self) {
        let interval = self.config.keyframe_interval;
        if !interval.is_zero() && self.last_keyframe.elapsed() >= interval {
            self.last_keyframe = Instant::now();
            let versions = self.versions();
            for (i, version) in versions.into_iter().enumerate() {
                if self.keyframe_version[i] != Some(version)
                    && self.published[i] == Some(version)
                    && self.keyframe_copies[i].is_none()
                {
                    let cells = self.matrix(i).1.data().len();
                    match self.ports.keyframes[i].loan_slice_uninit(cells) {
                        Ok(sample) => {
                            self.keyframe_copies[i] =
                                Some(KeyframeCopy { sample, version, written: 0, stale: Dirty::Clean })
                        }
                        Err(e) => tracing::warn!(error = ?e, matrix = MATRICES[i].code(), "keyframe not published"),
                    }
                }
            }
        }
    }

    /// Is a keyframe being written? (The loop then does not sleep between its steps.)
    pub(super) fn keyframe_copying(&self) -> bool {
        self.keyframe_copies.iter().any(Option::is_some)
    }

    /// One step of a keyframe being written: the cells that changed since its version are
    /// written again, then up to `keyframe_step_cells` more; once every cell is written it is
    /// sent when the published view is at its version (its window went out), and dropped
    /// otherwise. A matrix whose last change was not yet handed to [`Core::publish_coverage`]
    /// waits.
    pub(super) fn keyframe_step(&mut self) {
        let Some(i) = (0..2).find(|&i| self.keyframe_copies[i].is_some() && self.dirty[i] == Dirty::Clean) else {
            return;
        };
        let Some(mut copy) = self.keyframe_copies[i].take() else { return };
        let version = self.versions()[i];
        let step = self.config.keyframe_step_cells.max(1);
        let (_, grid, _) = self.matrix(i);
        let (src, cols) = (grid.data(), grid.cols());
        let dst = copy.sample.payload_mut();
        if dst.len() != src.len() {
            // (the grid's geometry is the service's for its life: not reached)
            return;
        }
        match core::mem::replace(&mut copy.stale, Dirty::Clean) {
            Dirty::Clean => {}
            Dirty::Window(w) => {
                for r in w.row0..w.row0 + w.rows {
                    let a = r * cols + w.col0;
                    if a >= copy.written {
                        break;
                    }
                    let b = (a + w.cols).min(copy.written);
                    write_cells(&mut dst[a..b], &src[a..b]);
                }
            }
            Dirty::Anywhere => copy.written = 0,
        }
        copy.version = version;
        let end = (copy.written + step).min(src.len());
        write_cells(&mut dst[copy.written..end], &src[copy.written..end]);
        copy.written = end;
        if copy.written < src.len() {
            self.keyframe_copies[i] = Some(copy);
            return;
        }
        if self.published[i] != Some(version) {
            // the view went out of step (a ranking not sent): a full grid goes out with the next
            // publication, and the next interval starts a keyframe again
            return;
        }
        let mut sample = copy.sample;
        *sample.user_header_mut() = self.coverage_header(i, version);
        // SAFETY: every element of the payload is initialised: the cells 0..written were written
        // in steps (`write_cells`, each step from where the last one ended, from 0 again after a
        // change anywhere), and written == src.len() == the payload's length (checked above).
        let sample = unsafe { sample.assume_init() };
        match sample.send() {
            Ok(_) => {
                self.keyframe_version[i] = Some(version);
                self.notify();
            }
            Err(e) => tracing::warn!(error = ?e, matrix = MATRICES[i].code(), "keyframe not sent"),
        }
    }

    fn coverage_header(&self, i: usize, version: u64) -> wire::CoverageHeader {
        let g = *self.engine.geometry();
        let (matrix, _, score) = self.matrix(i);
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
            matrix: matrix.code(),
            flags: wire::COVERAGE_FLAG_FULL,
            _pad: 0,
        }
    }

    /// Publishes what changed in E and P since their last publication: the full grid when it is
    /// due (start, claim, resync, resend, interval), when the change may lie anywhere (a patch) or
    /// when the window is larger than `window_cells`; otherwise the changed window is noted in
    /// `due_windows` for the next ranking to carry (see [`Core::attach_windows`]).
    pub(super) fn publish_coverage(&mut self) {
        for i in 0..2 {
            let version = self.versions()[i];
            let dirty = core::mem::replace(&mut self.dirty[i], Dirty::Clean);
            if let Some(copy) = self.keyframe_copies[i].as_mut() {
                copy.stale.merge(dirty);
            }
            let Some(base) = self.published[i] else {
                self.publish_full(i, version);
                continue;
            };
            if base == version {
                continue;
            }
            match dirty {
                Dirty::Window(w) if !w.is_empty() && w.len() <= self.config.window_cells => {
                    self.due_windows[i] = Some(DueWindow { base, version, window: w });
                }
                _ => self.publish_full(i, version),
            }
        }
    }

    /// Is a changed window waiting for a ranking to carry it?
    pub(super) fn windows_due(&self) -> bool {
        self.due_windows.iter().any(Option::is_some)
    }

    /// Slice elements the due windows' values take after the ranked entries.
    pub(super) fn due_window_entries(&self) -> usize {
        wire::window_entries(self.due_windows.iter().flatten().map(|d| d.window.len()).sum())
    }

    /// Describes the due windows in `header` (flags, [`wire::CoverageWindow`]s) and writes their
    /// values into `slice` after the ranked entries; the windows count as published from here
    /// (a ranking that is then not sent undoes that: [`Core::ranking_not_sent`]).
    pub(super) fn attach_windows(&mut self, header: &mut wire::RankingHeader, slice: &mut [wire::RankEntry]) {
        let mut offset = 0;
        for i in 0..2 {
            let Some(due) = self.due_windows[i].take() else { continue };
            let w = due.window;
            let (matrix, grid, score) = self.matrix(i);
            let flag = window_flag(matrix);
            header.flags |= flag;
            header.windows[i] = wire::CoverageWindow {
                base_version: due.base,
                version: due.version,
                score,
                row0: c32(w.row0),
                col0: c32(w.col0),
                rows: c32(w.rows),
                cols: c32(w.cols),
                value_offset: c32(offset),
                _pad: 0,
            };
            offset += w.len();
            let written = wire::window_values_mut(header, slice, matrix).map(|dst| {
                for (dst, row) in dst.chunks_exact_mut(w.cols.max(1)).zip(grid.window_rows(&w)) {
                    dst.copy_from_slice(row);
                }
            });
            if written.is_some() {
                self.published[i] = Some(due.version);
            } else {
                // (the slice was loaned for these windows: not reached)
                header.flags &= !flag;
                self.published[i] = None;
            }
        }
    }

    /// A ranking carrying windows was not sent: those matrices go out in full next.
    pub(super) fn ranking_not_sent(&mut self, flags: u32) {
        for (i, matrix) in MATRICES.into_iter().enumerate() {
            if flags & window_flag(matrix) != 0 {
                self.published[i] = None;
            }
        }
    }

    fn publish_full(&mut self, i: usize, version: u64) {
        self.due_windows[i] = None;
        // (a keyframe being written is not needed any more)
        self.keyframe_copies[i] = None;
        let header = self.coverage_header(i, version);
        let (_, grid, _) = self.matrix(i);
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
}
