//! The path of each event: validation first (a refused event changes nothing), then the
//! matrices, the re-scores and the rankings, as the table in the module docs says.
//!
//! # Validation
//!
//! Every event is validated completely before anything is mutated, so a refused event changes
//! nothing (tests compare full snapshots). An `Add` is checked in this order, the first failure
//! named: duplicate id, unknown instrument, non-finite x / y / azimuth / cost (`NonFinite`, the
//! field named), cost <= 0 (`BadCost`), outside the grid (`OutsideGrid`, field "x" or "y"),
//! unknown ground (`UnknownGround`: an observation cannot stand on a NaN cell). Terrain patches
//! refuse infinities (NaN is allowed and means unknown); priority patches refuse anything
//! outside [0, 1], NaN included.
//!
//! # Terrain patches
//!
//! A patch queries the index over itself grown by the largest distance any terrain dependency
//! window has reached beyond its block (r0 can put an observer well away from a narrow block),
//! and recomputes exactly the overlays whose dependency window meets the patch. When a patch
//! makes an observation's own ground unknown the patch is still accepted; that overlay is all
//! zeros until the ground is known again (no eye height, nothing predictable).

use std::sync::Arc;

use super::super::coverage::{contribution_of, max_into_of};
use super::super::event::{ObsId, ObservationSpec};
use super::super::grid::{CellWindow, GridError, GridGeometry, GridPatch};
use super::super::lifecycle::{ObsState, Transition};
use super::super::math::Real;
use super::super::overlay::Overlay;
use super::super::priority::first_bad_weight;
use super::super::ranking::ShedMode;
use super::rescore::{Matrix, Near};
use super::slots::{Neighbour, ranges_apart};
use super::{CoverageEngine, EventError};

/// The error of a patch the grid refused, naming the field at fault.
fn patch_error(e: GridError, g: &GridGeometry) -> EventError {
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
            EventError::PatchOutside { field, window, rows, cols }
        }
        GridError::LengthMismatch { rows, cols, expected, actual } => {
            EventError::PatchLength { rows, cols, expected, actual }
        }
        other => EventError::BadWindow { reason: other.to_string() },
    }
}

impl CoverageEngine {
    fn check_spec(&self, spec: &ObservationSpec) -> Result<(), EventError> {
        if self.store.contains(spec.id) {
            return Err(EventError::DuplicateId { id: spec.id });
        }
        if spec.instrument as usize >= self.instruments.len() {
            return Err(EventError::UnknownInstrument { instrument: spec.instrument, count: self.instruments.len() });
        }
        let p = spec.position;
        for (field, value) in [("x", p.x), ("y", p.y), ("azimuth_deg", spec.azimuth_deg), ("cost", spec.cost)] {
            if !value.is_finite() {
                return Err(EventError::NonFinite { field, value });
            }
        }
        if spec.cost <= 0.0 {
            return Err(EventError::BadCost { cost: spec.cost });
        }
        let g = self.terrain.geometry();
        let Some((r, c)) = g.cell_of(&p) else {
            let x_out = p.x < g.origin_x || p.x >= g.origin_x + g.cols as Real * g.cell_size;
            return Err(EventError::OutsideGrid { field: if x_out { "x" } else { "y" }, x: p.x, y: p.y });
        };
        if self.terrain.at(r, c).is_nan() {
            return Err(EventError::UnknownGround { x: p.x, y: p.y });
        }
        if self.store.is_full() {
            return Err(EventError::TooManyObservations { limit: Neighbour::SLOT_LIMIT - 1 });
        }
        Ok(())
    }

    /// Can the overlay of `spec` be computed (a known instrument, a finite position inside the
    /// grid)? What [`Self::check_spec`] checks beyond this depends on the other observations.
    pub(super) fn computable(&self, spec: &ObservationSpec) -> bool {
        let p = spec.position;
        (spec.instrument as usize) < self.instruments.len()
            && p.x.is_finite()
            && p.y.is_finite()
            && spec.azimuth_deg.is_finite()
            && self.terrain.geometry().cell_of(&p).is_some()
    }

    pub(super) fn add(&mut self, spec: &ObservationSpec) -> Result<(), EventError> {
        self.add_computed(spec, None)
    }

    /// Adds `spec`, its overlay given when computed already (over the terrain and priority the
    /// engine has now, by [`Self::apply_batch`]), else computed here.
    pub(super) fn add_computed(&mut self, spec: &ObservationSpec, overlay: Option<Overlay>) -> Result<(), EventError> {
        self.check_spec(spec)?;
        let ins = &self.instruments[spec.instrument as usize];
        let overlay = match overlay {
            Some(o) => o,
            None => self.builder.compute(&self.terrain, &self.priority, ins, &spec.position, spec.azimuth_deg),
        };
        let block = overlay.window;
        let dep = Overlay::terrain_dependency(self.terrain.geometry(), &spec.position, &block);
        if !block.is_empty() {
            let reach = (block.row0 - dep.row0)
                .max(dep.row_end() - block.row_end())
                .max(block.col0 - dep.col0)
                .max(dep.col_end() - block.col_end());
            self.dep_reach = self.dep_reach.max(reach);
        }
        let mut found = std::mem::take(&mut self.scratch.slots);
        found.clear();
        self.index.query(&block, &mut found);
        let r2 = self.instruments[spec.instrument as usize].max_range();
        let instruments = &self.instruments;
        let s = self.store.insert(spec, overlay, dep, &found, |c| {
            ranges_apart(&spec.position, r2, &c.spec.position, instruments[c.spec.instrument as usize].max_range())
        });
        found.clear();
        self.scratch.slots = found;
        self.index.insert(s as u32, block);
        self.counts.enter(ObsState::Requested);
        self.rank(s);
        if self.config.shed_mode == ShedMode::Contribution {
            let c = contribution_of(&block, self.store.values(s), &self.executed);
            self.store.kept[s].set_executed(c);
            self.work.cells += block.len() as u64;
        }
        tracing::trace!(id = spec.id, "observation added");
        self.last_block = Some(block);
        Ok(())
    }

    pub(super) fn transition(&mut self, id: ObsId, t: Transition) -> Result<(), EventError> {
        let s = self.store.slot(id).ok_or(EventError::UnknownId { id })?;
        let from = self.store.hot[s].state;
        let to = t.apply(from).map_err(|()| EventError::InvalidTransition { id, state: from, event: t.name() })?;
        let block = self.store.hot[s].window();
        self.last_block = Some(block);
        let removal = self.config.shed_mode == ShedMode::RemovalLoss;
        let ahead = std::mem::size_of_val(self.store.arena()) >= self.prefetch_above;
        if ahead && (from, to) == (ObsState::Requested, Some(ObsState::Pending)) {
            self.prefetch_schedule(s);
        }
        self.unrank(s);
        self.counts.leave(from);
        match to {
            None => {
                self.index.remove(s as u32, block);
                self.store.detach(s);
            }
            Some(st) => {
                self.counts.enter(st);
                self.store.hot[s].state = st;
            }
        }
        match (from, to) {
            (ObsState::Requested, Some(ObsState::Pending)) => {
                self.save_old(&block, Matrix::Pending);
                let d = max_into_of(&mut self.pending, &block, self.store.values(s));
                // a cell that rose adds a positive amount: d is 0 exactly when none did
                self.pending_version += u64::from(d != 0.0);
                self.pending_score += d;
                self.delta_rescore(&block, s, Matrix::Pending, ahead);
                if removal {
                    self.rescore_pending_over(&block);
                }
            }
            (ObsState::Pending, Some(ObsState::Committed)) => {}
            (ObsState::Committed, Some(ObsState::Executed)) => {
                // E changes over the block: every overlapping c(o, E) may move. The delta
                // re-score below moves the kept ones (only the contribution mode keeps any);
                // its own is no longer needed.
                self.store.kept[s].forget_executed();
                self.save_old(&block, Matrix::Executed);
                let d = max_into_of(&mut self.executed, &block, self.store.values(s));
                self.executed_version += u64::from(d != 0.0);
                self.executed_score += d;
                if removal {
                    self.rescore_pending_over(&block);
                } else {
                    self.delta_rescore(&block, s, Matrix::Executed, ahead);
                }
            }
            (ObsState::Requested, None) => {}
            // Leaving the plan: pending/committed -> requested or gone.
            _ => {
                // P can fall only where it held P's value (elsewhere P is another planned
                // overlay's or E's value, which stays): P is rebuilt over the box of those cells.
                let held = if self.rebuild_whole_block { Some(block) } else { self.held_window(s, &block) };
                if ahead && let Some(h) = &held {
                    self.prefetch_rebuild(s, h);
                }
                self.save_old(&block, Matrix::Pending);
                if let Some(h) = held {
                    // The planned overlays there are its neighbours' (it left the plan).
                    self.rebuild(&h, Near::BlockNeighbours(s));
                }
                self.delta_rescore(&block, s, Matrix::Pending, ahead);
                if removal {
                    self.rescore_pending_over(&block);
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
            self.store.free(s);
            self.store.compact_if_due();
        }
        tracing::trace!(id, event = t.name(), "transition applied");
        Ok(())
    }

    pub(super) fn terrain_patch(&mut self, patch: &GridPatch<f32>) -> Result<(), EventError> {
        let g = *self.terrain.geometry();
        patch.check_against(&g).map_err(|e| patch_error(e, &g))?;
        if let Some(v) = patch.values.iter().find(|v| v.is_infinite()) {
            return Err(EventError::NonFinite { field: "values", value: *v as Real });
        }
        Arc::make_mut(&mut self.terrain).write_patch(patch).map_err(|e| patch_error(e, &g))?;
        let pw = patch.window;
        // Every dependency window lies within `dep_reach` cells of its (indexed) block.
        let m = self.dep_reach;
        let query = CellWindow {
            row0: pw.row0.saturating_sub(m),
            col0: pw.col0.saturating_sub(m),
            rows: (pw.row_end() + m).min(g.rows) - pw.row0.saturating_sub(m),
            cols: (pw.col_end() + m).min(g.cols) - pw.col0.saturating_sub(m),
        };
        let mut slots = std::mem::take(&mut self.scratch.slots);
        slots.clear();
        self.index.query(&query, &mut slots);
        slots.retain(|&s| self.store.cold(s as usize).is_some_and(|c| c.terrain_dependency.overlaps(&pw)));
        // By id, as the observations are recomputed in that order.
        slots.sort_unstable_by_key(|&s| self.store.hot[s as usize].id);
        let mut computed = self.recompute_overlays(&slots).into_iter();
        let mut blocks = Vec::with_capacity(slots.len());
        for &s in &slots {
            let s = s as usize;
            let Some(ov) = computed.next().flatten() else { continue };
            // The block depends on the geometry and the spec only, so the index entry holds.
            debug_assert_eq!(ov.window, self.store.hot[s].window(), "a terrain patch moved a block");
            let window = ov.window;
            self.store.replace_overlay(s, ov);
            self.store.kept[s].forget_executed();
            blocks.push((window, self.store.hot[s].state));
        }
        for (b, state) in &blocks {
            if *state != ObsState::Requested {
                self.rebuild(b, Near::OverlappingWindow(*b));
            }
        }
        let mut touched = slots.clone();
        for (b, _) in &blocks {
            self.index.query(b, &mut touched);
        }
        touched.sort_unstable_by_key(|&s| self.store.hot[s as usize].id);
        touched.dedup();
        self.rescore_all(&touched);
        self.scratch.slots = slots;
        self.store.compact_if_due();
        tracing::debug!(window = ?pw, recomputed = blocks.len(), rescored = touched.len(), "terrain patch applied");
        Ok(())
    }

    pub(super) fn priority_patch(&mut self, patch: &GridPatch<f32>) -> Result<(), EventError> {
        let g = *self.priority.geometry();
        patch.check_against(&g).map_err(|e| patch_error(e, &g))?;
        if let Some((index, value)) = first_bad_weight(&patch.values) {
            return Err(EventError::PriorityOutOfRange { index, value });
        }
        Arc::make_mut(&mut self.priority).write_patch(patch).map_err(|e| patch_error(e, &g))?;
        let pw = patch.window;
        let mut slots = std::mem::take(&mut self.scratch.slots);
        slots.clear();
        self.index.query(&pw, &mut slots);
        for &s in &slots {
            let s = s as usize;
            if self.store.reweight(s, &self.priority, &pw) {
                self.store.kept[s].forget_executed();
            }
        }
        self.rebuild(&pw, Near::OverlappingWindow(pw));
        self.rescore_all(&slots);
        tracing::debug!(window = ?pw, reweighted = slots.len(), "priority patch applied");
        self.scratch.slots = slots;
        Ok(())
    }
}
