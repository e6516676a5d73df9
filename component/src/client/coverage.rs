//! The host's view of the coverage matrices E and P, kept current from the full grids and the
//! changed windows the rankings carry, and the read-only views of it.

use std::time::{Duration, Instant};

use covrank_ipc_types as wire;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::{Client, ClientError};
use crate::transport::ipc_err;

/// The host's copy of one coverage matrix.
///
/// A changed window taken from a ranking moves the view's header (version, score, last
/// sequence) at once; its values stay in the ranking's sample, which the client keeps
/// ([`KeptRanking`]), and are written into `values` straight from shared memory before anyone
/// reads them ([`Client::coverage_view`] and the calls that hand out views) or in the host's next
/// wait ([`Client::wait_step`]), while the service works on the host's next message. A window
/// that waited for its base ([`HeldWindow`]) was copied out already: it is taken into `taken`
/// (values one after the other) and written the same way; those of `taken` are older than the
/// kept sample's (the kept windows are written before a held one is taken).
#[derive(Debug, Default)]
pub(super) struct MatrixView {
    /// the state of the view (window fields = the whole grid), `None` before the first full grid
    pub(super) header: Option<wire::CoverageHeader>,
    pub(super) values: Vec<f32>,
    /// windows taken and not yet written into `values`, oldest first
    taken: Vec<wire::CoverageWindow>,
    /// their values, one after the other
    taken_values: Vec<f32>,
}

/// Values of taken windows a view holds at most before it writes them into its grid.
const MAX_TAKEN_VALUES: usize = 1 << 20;

impl MatrixView {
    pub(super) fn version(&self, epoch: u64) -> Option<u64> {
        self.header.filter(|h| h.epoch == epoch).map(|h| h.version)
    }

    /// Takes a full grid: a newer one (or the first) replaces the view; one at the view's version
    /// only moves its header on (its score and last sequence: the values are the view's already,
    /// written or waiting in a kept sample or `taken`), so that a host whose view kept up never
    /// copies a whole grid; an older one is left.
    fn take_full(&mut self, epoch: u64, header: wire::CoverageHeader, values: &[f32]) -> bool {
        if self.is_behind(epoch, header.version) {
            self.replace(header, values);
            return true;
        }
        if let Some(h) = self.header.as_mut()
            && h.version == header.version
            && header.last_sequence >= h.last_sequence
        {
            *h = header;
        }
        false
    }

    /// Is the view older than `version` of `epoch` (or of another epoch, or empty)? A full grid
    /// at such a version replaces it; one at or behind its version moves at most its header.
    fn is_behind(&self, epoch: u64, version: u64) -> bool {
        self.version(epoch).is_none_or(|v| v < version)
    }

    /// Replaces the view by a full grid (newer than every window taken).
    fn replace(&mut self, header: wire::CoverageHeader, values: &[f32]) {
        self.taken.clear();
        self.taken_values.clear();
        self.values.clear();
        self.values.extend_from_slice(values);
        self.header = Some(header);
    }

    /// Moves the view to a changed window that applies to its version (the caller writes the
    /// values into the grid later): false when the window does not fit the grid or `values`.
    fn accept(&mut self, w: &wire::CoverageWindow, last_sequence: u64, values: usize) -> bool {
        let Some(state) = self.header.as_mut() else { return false };
        let (rows, cols) = (state.rows as usize, state.cols as usize);
        let (r0, c0, wr, wc) = (w.row0 as usize, w.col0 as usize, w.rows as usize, w.cols as usize);
        if self.values.len() != rows * cols || r0 + wr > rows || c0 + wc > cols || values != wr * wc {
            return false;
        }
        state.version = w.version;
        state.score = w.score;
        state.last_sequence = last_sequence;
        true
    }

    /// Takes a changed window that applies to the view's version: the view moves to the
    /// window's version now, its values (copied into `taken`) are written into the grid later
    /// ([`Self::write_taken`]).
    fn take(&mut self, w: &wire::CoverageWindow, last_sequence: u64, values: &[f32]) {
        if !self.accept(w, last_sequence, values.len()) {
            return;
        }
        if self.taken_values.len() + values.len() > MAX_TAKEN_VALUES {
            self.write_taken();
        }
        self.taken.push(*w);
        self.taken_values.extend_from_slice(values);
    }

    /// Writes a window's values (row-major, `w.rows` x `w.cols`) into the grid.
    fn write_window(&mut self, w: &wire::CoverageWindow, values: &[f32]) {
        let cols = self.header.map_or(0, |h| h.cols as usize);
        write_rows(&mut self.values, cols, w, values);
    }

    /// Writes the windows taken into the grid, oldest first.
    pub(super) fn write_taken(&mut self) {
        let cols = self.header.map_or(0, |h| h.cols as usize);
        let mut offset = 0;
        for w in &self.taken {
            let n = w.rows as usize * w.cols as usize;
            let Some(window) = self.taken_values.get(offset..offset + n) else { break };
            offset += n;
            write_rows(&mut self.values, cols, w, window);
        }
        self.taken.clear();
        self.taken_values.clear();
    }

    /// Has the view windows taken that are not in its grid yet?
    pub(super) fn has_taken(&self) -> bool {
        !self.taken.is_empty()
    }
}

/// Writes a window's row-major values into a grid of `cols` columns (rows outside it are left).
fn write_rows(grid: &mut [f32], cols: usize, w: &wire::CoverageWindow, values: &[f32]) {
    let (r0, c0, wc) = (w.row0 as usize, w.col0 as usize, w.cols as usize);
    if wc == 0 {
        return;
    }
    for (r, src) in values.chunks_exact(wc).enumerate() {
        let start = (r0 + r) * cols + c0;
        if let Some(dst) = grid.get_mut(start..start + wc) {
            dst.copy_from_slice(src);
        }
    }
}

/// Windows held while the view waits for the one before them (or a full grid).
pub(super) const MAX_HELD_WINDOWS: usize = 64;

/// A full grid as it arrives on `coverage/executed` or `coverage/pending`.
pub(super) type FullSample = Sample<ipc::Service, [f32], wire::CoverageHeader>;

/// A ranking as it arrives on `rankings`.
pub(super) type RankingSample = Sample<ipc::Service, [wire::RankEntry], wire::RankingHeader>;

/// The latest ranking's sample, kept (a borrowed sample, [`wire::RANKING_BORROWED_SAMPLES`])
/// while the views' grids wait for the values of the windows it carries.
pub(super) struct KeptRanking {
    sample: RankingSample,
    /// per view (E, P): the window the view was moved to, whose values are in the sample
    windows: [Option<wire::CoverageWindow>; 2],
}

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
    /// them). One at or below a view's version moves at most its header
    /// ([`MatrixView::take_full`]); a newer one is held ([`Client::settle_full`] takes it after
    /// the pump's rankings), so that a view the rankings' windows bring to the same version never
    /// copies a whole grid because the grid arrived first.
    pub(super) fn pump_keyframes(&mut self) -> Result<(), ClientError> {
        for i in 0..2 {
            // (one borrowed sample per subscriber: a held grid is taken before the next)
            while self.arrived_full[i].is_none() {
                let sample = match self.ports.keyframes[i].receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => return Err(ipc_err("coverage receive")(e).into()),
                };
                let h = *sample.user_header();
                self.note_epoch(h.epoch);
                if h.epoch != self.epoch || !h.is_full() || h.window().cells() != sample.payload().len() {
                    continue;
                }
                if self.views[i].is_behind(self.epoch, h.version) {
                    self.arrived_full[i] = Some(sample);
                } else {
                    self.views[i].take_full(self.epoch, h, sample.payload());
                }
            }
        }
        Ok(())
    }

    /// Takes the full grids [`Client::pump_keyframes`] held: one a view reached meanwhile moves
    /// only its header, a newer one replaces the view with everything taken into it.
    pub(super) fn settle_full(&mut self) {
        for i in 0..2 {
            let Some(sample) = self.arrived_full[i].take() else { continue };
            let h = *sample.user_header();
            if h.epoch == self.epoch
                && self.views[i].take_full(self.epoch, h, sample.payload())
                && let Some(kept) = self.kept.as_mut()
            {
                kept.windows[i] = None;
            }
        }
    }

    /// Applies the changed windows a ranking carries (of the current epoch; the ranking's epoch
    /// was noted): the views move to them now and the sample is kept for their values; those
    /// whose base a view has not reached (after a look at the full grids, when this pump has not
    /// looked yet: `keyframes_pumped`) are copied and held.
    pub(super) fn take_windows(
        &mut self,
        sample: RankingSample,
        keyframes_pumped: &mut bool,
    ) -> Result<(), ClientError> {
        let ranking = *sample.user_header();
        if ranking.epoch != self.epoch
            || ranking.flags & (wire::RANKING_FLAG_WINDOW_EXECUTED | wire::RANKING_FLAG_WINDOW_PENDING) == 0
        {
            return Ok(());
        }
        // the windows kept before are older: into the grids before the sample goes
        self.write_taken_windows();
        let slice = sample.payload();
        let mut kept = [None, None];
        for (i, matrix) in wire::Matrix::ALL.iter().copied().enumerate() {
            let (Some(&window), Some(values)) = (ranking.window(matrix), wire::window_values(&ranking, slice, matrix))
            else {
                continue;
            };
            let last_sequence = ranking.last_sequence;
            if !*keyframes_pumped && self.views[i].version(self.epoch) != Some(window.base_version) {
                *keyframes_pumped = true;
                self.pump_keyframes()?;
                // (the view is behind this window: a newer full grid is wanted now)
                self.settle_full();
            }
            match self.views[i].version(self.epoch) {
                Some(v) if v == window.base_version => {
                    if self.views[i].accept(&window, last_sequence, values.len()) {
                        kept[i] = Some(window);
                    }
                }
                Some(v) if v >= window.version => {}
                _ => {
                    if self.held.len() == MAX_HELD_WINDOWS {
                        self.held.remove(0);
                    }
                    self.held.push(HeldWindow { matrix: i, window, last_sequence, values: values.to_vec() });
                }
            }
        }
        if kept.iter().any(Option::is_some) {
            self.kept = Some(KeptRanking { sample, windows: kept });
        }
        Ok(())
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
            // (after the kept sample's windows, which are older)
            self.write_kept();
            self.views[h.matrix].take(&h.window, h.last_sequence, &h.values);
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
    pub fn coverage_view(&mut self, matrix: wire::Matrix) -> Option<CoverageView<'_>> {
        self.view_of(usize::from(matrix == wire::Matrix::Pending))
    }

    /// Writes the changed windows taken into the views' grids, each view's in their order (a
    /// waiting host does it while the service works on its message): the copied ones, then the
    /// kept sample's (and lets the sample go).
    pub(super) fn write_taken_windows(&mut self) {
        for view in &mut self.views {
            if view.has_taken() {
                view.write_taken();
            }
        }
        self.write_kept();
    }

    /// Writes the kept sample's windows into the views' grids and lets the sample go (the
    /// views' copied windows are older, or written already).
    fn write_kept(&mut self) {
        let Some(kept) = self.kept.take() else { return };
        let header = kept.sample.user_header();
        for (i, matrix) in wire::Matrix::ALL.iter().copied().enumerate() {
            if let Some(w) = &kept.windows[i]
                && let Some(values) = wire::window_values(header, kept.sample.payload(), matrix)
            {
                if self.views[i].has_taken() {
                    self.views[i].write_taken();
                }
                self.views[i].write_window(w, values);
            }
        }
    }

    fn view_of(&mut self, i: usize) -> Option<CoverageView<'_>> {
        self.write_taken_windows();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn view(rows: u32, cols: u32) -> MatrixView {
        let header =
            wire::CoverageHeader { rows, cols, win_rows: rows, win_cols: cols, version: 1, ..Default::default() };
        let mut v = MatrixView::default();
        v.replace(header, &vec![0.0; (rows * cols) as usize]);
        v
    }

    fn window(base: u64, row0: u32, col0: u32, rows: u32, cols: u32) -> wire::CoverageWindow {
        wire::CoverageWindow {
            base_version: base,
            version: base + 1,
            score: base as f64,
            row0,
            col0,
            rows,
            cols,
            ..Default::default()
        }
    }

    #[test]
    fn taken_windows_move_the_version_at_once_and_reach_the_grid_in_their_order() {
        let mut v = view(4, 5);
        v.take(&window(1, 0, 0, 2, 3), 7, &[1.0; 6]);
        // the second overlaps the first: written after it
        v.take(&window(2, 1, 1, 2, 2), 8, &[2.0; 4]);
        let h = v.header.expect("a view");
        assert_eq!((h.version, h.score, h.last_sequence), (3, 2.0, 8));
        assert!(v.has_taken());
        v.write_taken();
        assert!(!v.has_taken());
        #[rustfmt::skip]
        let expected = [
            1.0, 1.0, 1.0, 0.0, 0.0,
            1.0, 2.0, 2.0, 0.0, 0.0,
            0.0, 2.0, 2.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        assert_eq!(v.values, expected);
    }

    #[test]
    fn a_window_outside_the_grid_is_not_taken_and_a_full_grid_drops_what_was_taken() {
        let mut v = view(4, 5);
        v.take(&window(1, 3, 3, 2, 2), 7, &[1.0; 4]);
        assert_eq!(v.header.expect("a view").version, 1, "not taken");
        v.take(&window(1, 0, 0, 1, 1), 7, &[1.0]);
        let full = wire::CoverageHeader { rows: 4, cols: 5, version: 9, ..Default::default() };
        v.replace(full, &[3.0; 20]);
        assert!(!v.has_taken());
        v.write_taken();
        assert_eq!(v.values, [3.0; 20]);
    }

    #[test]
    fn a_full_grid_at_the_views_version_moves_only_its_header() {
        let mut v = view(4, 5);
        v.take(&window(1, 0, 0, 1, 2), 7, &[1.0; 2]);
        let full = |version, last_sequence, value: f32| {
            (
                wire::CoverageHeader { rows: 4, cols: 5, version, last_sequence, score: 5.0, ..Default::default() },
                [value; 20],
            )
        };
        // at the view's version (2): the values are the view's (the taken window stays), the header moves on
        let (h, values) = full(2, 9, 4.0);
        assert!(!v.take_full(0, h, &values));
        assert!(v.has_taken());
        assert_eq!(v.header.map(|h| (h.version, h.last_sequence, h.score)), Some((2, 9, 5.0)));
        // ... but never back to an older last sequence; an older grid is left
        let (h, values) = full(2, 8, 4.0);
        assert!(!v.take_full(0, h, &values));
        let (h, values) = full(1, 10, 4.0);
        assert!(!v.take_full(0, h, &values));
        assert_eq!(v.header.map(|h| (h.version, h.last_sequence)), Some((2, 9)));
        v.write_taken();
        assert_eq!(&v.values[..3], &[1.0, 1.0, 0.0]);
        // a newer one replaces the view; so does any one of another epoch
        let (h, values) = full(3, 11, 4.0);
        assert!(v.take_full(0, h, &values));
        assert_eq!(v.values, [4.0; 20]);
        let (h, values) = full(1, 1, 6.0);
        assert!(v.take_full(1, wire::CoverageHeader { epoch: 1, ..h }, &values));
        assert_eq!(v.values, [6.0; 20]);
    }
}
