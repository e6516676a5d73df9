//! The host's view of the coverage matrices E and P, kept current from the full grids and the
//! changed windows the rankings carry, and the read-only views of it.

use std::time::{Duration, Instant};

use covrank_ipc_types as wire;

use super::{Client, ClientError};
use crate::transport::ipc_err;

/// The host's copy of one coverage matrix.
#[derive(Debug, Default)]
pub(super) struct MatrixView {
    /// the state of the view (window fields = the whole grid), `None` before the first full grid
    pub(super) header: Option<wire::CoverageHeader>,
    pub(super) values: Vec<f32>,
}

impl MatrixView {
    pub(super) fn version(&self, epoch: u64) -> Option<u64> {
        self.header.filter(|h| h.epoch == epoch).map(|h| h.version)
    }
}

/// Windows held while the view waits for the one before them (or a full grid).
pub(super) const MAX_HELD_WINDOWS: usize = 64;

/// A changed window a ranking carried, held until the view reaches its base version.
#[derive(Debug)]
pub(super) struct HeldWindow {
    /// 0: E, 1: P (the index of the view)
    pub(super) matrix: usize,
    pub(super) window: wire::CoverageWindow,
    /// the carrying ranking's `last_sequence`
    pub(super) last_sequence: u64,
    pub(super) values: Vec<f32>,
}

impl Client {
    /// Takes the full grids that arrived (before the rankings: a ranking's windows may build on
    /// them).
    pub(super) fn pump_keyframes(&mut self) -> Result<(), ClientError> {
        for i in 0..2 {
            loop {
                let sample = match self.ports.keyframes[i].receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => return Err(ipc_err("coverage receive")(e).into()),
                };
                let h = *sample.user_header();
                self.note_epoch(h.epoch);
                let view = &mut self.views[i];
                if h.epoch == self.epoch
                    && h.is_full()
                    && h.window().cells() == sample.payload().len()
                    && view.version(self.epoch).is_none_or(|v| h.version >= v)
                {
                    view.values.clear();
                    view.values.extend_from_slice(sample.payload());
                    view.header = Some(h);
                }
            }
        }
        Ok(())
    }

    /// Applies the changed windows a ranking carries (of the current epoch; the ranking's epoch
    /// was noted), or holds those whose base the view has not reached.
    pub(super) fn take_windows(&mut self, ranking: &wire::RankingHeader, slice: &[wire::RankEntry]) {
        if ranking.epoch != self.epoch {
            return;
        }
        for (i, matrix) in [wire::Matrix::Executed, wire::Matrix::Pending].into_iter().enumerate() {
            let (Some(&window), Some(values)) = (ranking.window(matrix), wire::window_values(ranking, slice, matrix))
            else {
                continue;
            };
            let (rows, cols) = (self.descriptor.rows, self.descriptor.cols);
            if u64::from(window.row0) + u64::from(window.rows) > u64::from(rows)
                || u64::from(window.col0) + u64::from(window.cols) > u64::from(cols)
            {
                continue;
            }
            let last_sequence = ranking.last_sequence;
            match self.views[i].version(self.epoch) {
                Some(v) if v == window.base_version => apply_window(&mut self.views[i], &window, last_sequence, values),
                Some(v) if v >= window.version => {}
                _ => {
                    if self.held.len() == MAX_HELD_WINDOWS {
                        self.held.remove(0);
                    }
                    self.held.push(HeldWindow { matrix: i, window, last_sequence, values: values.to_vec() });
                }
            }
        }
    }

    /// Applies the held windows whose base the views reached (after the full grids and rankings
    /// of a pump); asks for full grids while some still wait.
    pub(super) fn apply_held_windows(&mut self) {
        if self.held.is_empty() {
            return;
        }
        loop {
            let epoch = self.epoch;
            let views = &self.views;
            let Some(k) = self.held.iter().position(|h| views[h.matrix].version(epoch) == Some(h.window.base_version))
            else {
                break;
            };
            let h = self.held.swap_remove(k);
            apply_window(&mut self.views[h.matrix], &h.window, h.last_sequence, &h.values);
        }
        let views = &self.views;
        let epoch = self.epoch;
        self.held.retain(|h| views[h.matrix].version(epoch).is_none_or(|v| v < h.window.version));
        if !self.held.is_empty() {
            self.ask_resend();
        }
    }

    /// The host's view of the executed coverage E (read-only, kept current by [`Client`]'s waits
    /// and by this call).
    pub fn executed_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(0)
    }

    /// The host's view of the pending coverage P.
    pub fn pending_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(1)
    }

    pub(super) fn coverage(&mut self, i: usize) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.pump()?;
        Ok(self.view_of(i))
    }

    /// The host's current view of `matrix` (E or P) without receiving anything first (`None`
    /// before the first full grid of this epoch); [`Client::executed_coverage`] and
    /// [`Client::pending_coverage`] receive first.
    pub fn coverage_view(&self, matrix: wire::Matrix) -> Option<CoverageView<'_>> {
        self.view_of(usize::from(matrix == wire::Matrix::Pending))
    }

    fn view_of(&self, i: usize) -> Option<CoverageView<'_>> {
        let view = &self.views[i];
        view.header
            .as_ref()
            .filter(|h| h.epoch == self.epoch)
            .map(|header| CoverageView { header, values: &view.values })
    }

    /// Waits until the host's views of E and P belong to the ranking `header` or a later one: E
    /// at least at its `executed_version` and P at least at its `pending_version`, both of its
    /// epoch.
    pub fn wait_coverage(&mut self, header: &wire::RankingHeader, timeout: Duration) -> Result<(), ClientError> {
        // the service sends a message's coverage before its answer: after `call` it is usually
        // here already, so look before receiving (or reading the clock)
        let at = |c: &Self| {
            let e = c.views[0].version(header.epoch);
            let p = c.views[1].version(header.epoch);
            (e.is_some_and(|v| v >= header.executed_version) && p.is_some_and(|v| v >= header.pending_version), e, p)
        };
        if at(self).0 {
            return Ok(());
        }
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            let (done, e, p) = at(self);
            if done {
                return Ok(());
            }
            if e.is_none() || p.is_none() {
                self.ask_resend();
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "coverage grids"));
            }
        }
    }
}

/// Writes a changed window into a view and moves it to the window's version (the ranking that
/// carried it reflects messages up to `last_sequence`).
fn apply_window(view: &mut MatrixView, w: &wire::CoverageWindow, last_sequence: u64, values: &[f32]) {
    let Some(state) = view.header.as_mut() else { return };
    let (rows, cols) = (state.rows as usize, state.cols as usize);
    let (r0, c0, wr, wc) = (w.row0 as usize, w.col0 as usize, w.rows as usize, w.cols as usize);
    if view.values.len() != rows * cols || r0 + wr > rows || c0 + wc > cols || values.len() != wr * wc {
        return;
    }
    if wc > 0 {
        for (r, src) in values.chunks_exact(wc).enumerate() {
            let start = (r0 + r) * cols + c0;
            view.values[start..start + wc].copy_from_slice(src);
        }
    }
    state.version = w.version;
    state.score = w.score;
    state.last_sequence = last_sequence;
}

/// A read-only view of the host's copy of a coverage matrix.
#[derive(Debug, Clone, Copy)]
pub struct CoverageView<'a> {
    header: &'a wire::CoverageHeader,
    values: &'a [f32],
}

impl CoverageView<'_> {
    /// Version, geometry, score, epoch and last sequence of the view (its window is the grid).
    pub fn header(&self) -> &wire::CoverageHeader {
        self.header
    }
    /// Row-major values of the working grid.
    pub fn values(&self) -> &[f32] {
        self.values
    }
}
