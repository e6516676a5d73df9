//! Observation overlays (paper section IV-B): a dense block holding quality(d) x fov x visible
//! (the unweighted `quality`) and that times the priority (`value`).
//!
//! The block is the bounding window of the cells that can be non-zero: those whose centres lie in
//! the field-of-view sector (apex at the observer, half-angle fov/2 around the azimuth) between
//! the profile's zero region (d <= r0) and r2, intersected with the r2 disc's window and clipped
//! to the grid ([`Overlay::sector_block`]). Only that block goes to the viewshed, so a narrow
//! instrument does visibility work in proportion to its sector's box, not its disc's.
//!
//! # Blocks
//!
//! The sector's bounding window is spanned by its four corners and the points at r2 on the
//! compass axes inside the field of view, grown by 1e-6 cells against rounding; a 360-degree
//! instrument keeps the disc's window. Cells of the block outside the sector are still given to
//! the viewshed (it works on boxes) and come out 0. The cropped block *is* the overlay's block
//! everywhere in the engine (spatial index, rebuilds of E and P, delta re-scores, contributions,
//! terrain dependency) rather than the disc's block with a sub-window filled: every cell outside
//! it has quality 0, so nothing changes but the work, and a narrow overlay overlaps, and
//! re-scores, fewer others. Exactness: a property test here checks that every coverable cell
//! lies in the block, and the engine's property tests compare each overlay cell by cell with
//! the oracle's, which runs the viewshed over the whole disc. Both sides of that comparison use
//! R3 (`EngineViewshed::Reference`), since the production viewshed's answer for a rare cell can
//! depend on the box it is asked for.
//!
//! Edges: blocks are clipped to the grid; an observer whose field of view holds no cell centre
//! in range has an empty block, contributes 0 and is not indexed.
//!
//! # Values
//!
//! Keeping the unweighted quality lets a priority patch re-weight an overlay without any
//! visibility work. Values are f32 like the matrices; `value = quality * priority` is one f32
//! product, so re-weighting gives bit-identical results to a fresh computation. E and P are
//! per-cell f32 maxima (exact); scores and contributions accumulate in f64.

use super::grid::{CellWindow, Grid, GridGeometry};
use super::instrument::Instrument;
#[cfg(test)]
use super::instrument::QualityProfile;
use super::math::{Point2, Real, bearing_difference_deg, modulo_360};
use super::visibility::{Viewshed, Visibility};

/// The overlay of one observation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Overlay {
    /// the block (empty when no cell centre lies within r2)
    pub window: CellWindow,
    /// quality x fov x visible, row-major over `window`
    pub quality: Vec<f32>,
    /// quality x priority, row-major over `window`
    pub value: Vec<f32>,
}

impl Overlay {
    /// The window of the cells whose centres lie within `r2` metres of an observer at `p` on grid
    /// geometry `g` (empty if none): the r2 disc's window, an outer bound of every block.
    pub fn block(g: &GridGeometry, p: &Point2, r2: Real) -> CellWindow {
        g.window_within(p, r2).unwrap_or_default()
    }

    /// The block of an observation by `instrument` at `p` looking at `azimuth_deg`: the disc's
    /// window ([`Overlay::block`]) intersected with the bounding window of the annular sector
    /// {r0 <= d <= r2, bearing within fov/2 of the azimuth}, grown by 1e-6 cells against rounding
    /// (empty when they do not meet). Every cell outside it has quality 0 (d <= r0, d > r2 or
    /// outside the field of view), so the overlay is exact over it.
    ///
    /// The sector's box is spanned by its four corners (at r0 and r2 on both edge rays) and the
    /// points at r2 on each compass axis inside the field of view: along a fixed bearing a
    /// coordinate is linear in the distance, and along an arc it is extreme only at the ends or
    /// on an axis. A 360-degree field of view gives the disc's window.
    pub fn sector_block(g: &GridGeometry, instrument: &Instrument, p: &Point2, azimuth_deg: Real) -> CellWindow {
        let r2 = instrument.max_range();
        let Some(disc) = g.window_within(p, r2) else { return CellWindow::default() };
        let half = instrument.fov.width_deg / 2.0;
        if half >= 180.0 {
            return disc;
        }
        // the edge bearings below are computed from the azimuth: from one in [0, 360]
        let azimuth_deg = modulo_360(azimuth_deg);
        let r0 = instrument.profile.min_range().min(r2);
        let mut pts: Vec<(Real, Real)> = Vec::with_capacity(8);
        for b in [azimuth_deg - half, azimuth_deg + half] {
            pts.push((r0, b));
            pts.push((r2, b));
        }
        for axis in [0.0, 90.0, 180.0, 270.0] {
            if bearing_difference_deg(axis, azimuth_deg) <= half {
                pts.push((r2, axis));
            }
        }
        // Grid offsets (rows grow southwards, columns eastwards) of the spanning points.
        let (mut dr_lo, mut dr_hi, mut dc_lo, mut dc_hi) = (Real::MAX, Real::MIN, Real::MAX, Real::MIN);
        for (d, b) in pts {
            let (s, c) = b.to_radians().sin_cos();
            let (dr, dc) = (-d * c / g.cell_size, d * s / g.cell_size);
            dr_lo = dr_lo.min(dr);
            dr_hi = dr_hi.max(dr);
            dc_lo = dc_lo.min(dc);
            dc_hi = dc_hi.max(dc);
        }
        const PAD: Real = 1e-6;
        let (rf, cf) = g.grid_coords(p);
        let r_lo = (rf + dr_lo - PAD).ceil().max(0.0);
        let r_hi = (rf + dr_hi + PAD).floor().min(g.rows as Real - 1.0);
        let c_lo = (cf + dc_lo - PAD).ceil().max(0.0);
        let c_hi = (cf + dc_hi + PAD).floor().min(g.cols as Real - 1.0);
        if !(r_lo <= r_hi && c_lo <= c_hi) {
            return CellWindow::default();
        }
        let sector = CellWindow {
            row0: r_lo as usize,
            col0: c_lo as usize,
            rows: (r_hi - r_lo) as usize + 1,
            cols: (c_hi - c_lo) as usize + 1,
        };
        disc.intersection(&sector).unwrap_or_default()
    }

    /// The cells whose terrain can change an overlay with block `block` of an observer at `p`:
    /// the bounding window of the block and the observer's own ground cell, grown by two cells
    /// (every post a sight line into the block can interpolate from, including the nearest-post
    /// clamp of the outer half cell) and clipped to the grid. Empty for an empty block (such an
    /// overlay is zero whatever the terrain).
    pub fn terrain_dependency(g: &GridGeometry, p: &Point2, block: &CellWindow) -> CellWindow {
        if block.is_empty() {
            return CellWindow::default();
        }
        let (mut r0, mut r1, mut c0, mut c1) = (block.row0, block.row_end(), block.col0, block.col_end());
        if let Some((r, c)) = g.cell_of(p) {
            r0 = r0.min(r);
            r1 = r1.max(r + 1);
            c0 = c0.min(c);
            c1 = c1.max(c + 1);
        }
        let (r0, c0) = (r0.saturating_sub(2), c0.saturating_sub(2));
        let (r1, c1) = ((r1 + 2).min(g.rows), (c1 + 2).min(g.cols));
        CellWindow { row0: r0, col0: c0, rows: r1 - r0, cols: c1 - c0 }
    }

    /// Sum of the weighted values (the overlay's score on an empty matrix), f64.
    pub fn total(&self) -> f64 {
        self.value.iter().map(|&v| v as f64).sum()
    }

    /// Re-weights `value` over the cells of `w` (a window of the grid) from `priority`.
    pub fn reweight(&mut self, priority: &Grid<f32>, w: &CellWindow) {
        let Some(i) = self.window.intersection(w) else { return };
        let ow = self.window;
        for r in i.row0..i.row_end() {
            let prow = priority.row(r);
            let base = (r - ow.row0) * ow.cols;
            let k = base + i.col0 - ow.col0;
            let (q, v) = (&self.quality[k..k + i.cols], &mut self.value[k..k + i.cols]);
            for ((vv, &qq), &pp) in v.iter_mut().zip(q).zip(&prow[i.col0..i.col_end()]) {
                *vv = qq * pp;
            }
        }
    }
}

/// Reusable scratch for overlay computation: the viewshed algorithm and its output buffer.
#[derive(Debug, Default)]
pub struct OverlayBuilder<V: Viewshed> {
    viewshed: V,
    vis: Vec<u8>,
}

impl<V: Viewshed> OverlayBuilder<V> {
    /// A builder around a viewshed algorithm.
    pub fn new(viewshed: V) -> Self {
        Self { viewshed, vis: Vec::new() }
    }

    /// The viewshed algorithm.
    pub fn viewshed(&self) -> &V {
        &self.viewshed
    }

    /// The overlay of an observation by `instrument` at `position` looking at `azimuth_deg`.
    ///
    /// The position must lie in the grid (checked by the engine). If the ground under the
    /// observer is unknown (NaN, possible after a terrain patch) the overlay is all zeros: with
    /// no eye height nothing can be predicted.
    pub fn compute(
        &mut self,
        terrain: &Grid<f32>,
        priority: &Grid<f32>,
        instrument: &Instrument,
        position: &Point2,
        azimuth_deg: Real,
    ) -> Overlay {
        let g = *terrain.geometry();
        let window = Overlay::sector_block(&g, instrument, position, azimuth_deg);
        let n = window.len();
        let mut ov = Overlay { window, quality: vec![0.0; n], value: vec![0.0; n] };
        if n == 0 {
            return ov;
        }
        let req = match instrument.viewshed_request(terrain, position, window) {
            Ok(req) => req,
            Err(e) => {
                tracing::debug!(error = %e, "observer has no usable ground; overlay is empty");
                return ov;
            }
        };
        self.vis.clear();
        self.vis.resize(n, 0);
        if let Err(e) = self.viewshed.compute(terrain, &req, &mut self.vis) {
            // Cannot happen for a validated observation; an empty overlay is the safe answer.
            tracing::error!(error = %e, "viewshed refused a validated request; overlay is empty");
            return ov;
        }
        let visible = Visibility::Visible.code();
        let elev = instrument.fov.has_elevation_limits();
        for (i, r) in (window.row0..window.row_end()).enumerate() {
            for (j, c) in (window.col0..window.col_end()).enumerate() {
                let k = i * window.cols + j;
                if self.vis[k] != visible {
                    continue;
                }
                let centre = g.cell_center(r, c);
                let d = (centre - position).norm();
                let q = instrument.profile.quality(d);
                if q <= 0.0 {
                    continue;
                }
                let elevation_deg = if elev {
                    let tz = terrain.at(r, c) as Real + instrument.target_height;
                    (tz - req.origin.z).atan2(d).to_degrees()
                } else {
                    0.0
                };
                if !instrument.fov.contains(position, &centre, azimuth_deg, elevation_deg) {
                    continue;
                }
                let qf = q as f32;
                ov.quality[k] = qf;
                ov.value[k] = qf * priority.at(r, c);
            }
        }
        ov
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::instrument::InstrumentSpec;
    use proptest::prelude::*;

    fn instrument(fov: Real, r0: Real, r2: Real) -> Instrument {
        InstrumentSpec {
            name: "t".into(),
            mast_height: 1.5,
            target_height: 0.0,
            fov_deg: fov,
            min_elevation_deg: None,
            max_elevation_deg: None,
            r0: Some(r0),
            r1: Some(r0 + 0.5 * (r2 - r0)),
            q1: Some(0.5),
            r2: Some(r2),
            q_spread: Some(0.2),
            knots: None,
        }
        .build()
        .expect("valid")
    }

    /// Every cell whose centre has non-zero quality inside the field of view (the geometric part
    /// of an overlay, the same tests as [`OverlayBuilder::compute`]) lies in the sector block.
    fn check_covers(g: &GridGeometry, ins: &Instrument, p: &Point2, az: Real) -> Result<CellWindow, String> {
        let block = Overlay::sector_block(g, ins, p, az);
        let disc = Overlay::block(g, p, ins.max_range());
        if !block.is_empty() && disc.intersection(&block) != Some(block) {
            return Err(format!("block {block:?} is not inside the disc's window {disc:?}"));
        }
        for r in 0..g.rows {
            for c in 0..g.cols {
                let centre = g.cell_center(r, c);
                let d = (centre - p).norm();
                if ins.profile.quality(d) > 0.0 && ins.fov.contains(p, &centre, az, 0.0) && !block.contains(r, c) {
                    return Err(format!("cell ({r}, {c}) at d = {d} can be covered but lies outside {block:?}"));
                }
            }
        }
        Ok(block)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn sector_block_holds_every_coverable_cell(
            fov in prop_oneof![Just(360.0), Just(16.0), Just(1.0), Just(180.0), 0.5..360.0f64],
            r0 in prop_oneof![Just(0.0), 0.0..4.0f64],
            extra in 0.0..12.0f64,
            fx in prop_oneof![0.0..1.0f64, 0.0..0.03f64, 0.97..1.0f64],
            fy in prop_oneof![0.0..1.0f64, 0.0..0.03f64, 0.97..1.0f64],
            az in prop_oneof![0.0..360.0f64, -3.0..3.0f64, 357.0..363.0f64, Just(90.0), Just(225.0)],
            cell in prop_oneof![Just(0.5), Just(0.25), Just(1.0)],
        ) {
            let g = GridGeometry::new(40, 33, cell, 10.0, 50.0).expect("valid");
            let ins = instrument(fov, r0, r0 + extra);
            let p = Point2::new(10.0 + fx * 33.0 * cell, 50.0 - fy * 40.0 * cell);
            if let Err(e) = check_covers(&g, &ins, &p, az) {
                return Err(TestCaseError::fail(e));
            }
        }
    }

    #[test]
    fn narrow_blocks_are_a_fraction_of_the_disc() {
        let g = GridGeometry::new(600, 600, 0.1, 0.0, 60.0).expect("valid");
        let p = Point2::new(30.03, 29.98);
        let pancam = Instrument::pancam();
        let disc = Overlay::block(&g, &p, pancam.max_range()).len();
        for (az, at_most) in [(0.0, 0.08), (90.0, 0.08), (45.0, 0.17), (359.0, 0.08), (-1.0, 0.08)] {
            let b = check_covers(&g, &pancam, &p, az).expect("covers");
            let share = b.len() as f64 / disc as f64;
            assert!(share > 0.0 && share <= at_most, "azimuth {az}: block {b:?} is {share} of the disc");
        }
        // Looking north from the north edge's first row, the sector is mostly outside the grid.
        let edge = Point2::new(30.0, 59.95);
        let b = check_covers(&g, &pancam, &edge, 0.0).expect("covers");
        assert!(b.rows <= 1, "only the observer's own row can hold a centre north of it: {b:?}");
        // A panorama's block is its disc's window; the rover-body zero region shrinks a narrow
        // sector's box on the near side.
        let navcam = Instrument::navcam();
        assert_eq!(Overlay::sector_block(&g, &navcam, &p, 10.0), Overlay::block(&g, &p, navcam.max_range()));
        let mut no_body = pancam.clone();
        no_body.profile = QualityProfile::paper(0.0, 15.0, 0.5, 25.0, 0.2).expect("valid");
        let (with, without) =
            (Overlay::sector_block(&g, &pancam, &p, 0.0), Overlay::sector_block(&g, &no_body, &p, 0.0));
        assert_eq!(with.row0, without.row0, "north edge at r2");
        assert!(with.row_end() + 5 < without.row_end(), "near edge moved out by ~r0: {with:?} vs {without:?}");
    }

    #[test]
    fn terrain_dependency_holds_the_block_and_the_observer() {
        let g = GridGeometry::new(600, 600, 0.1, 0.0, 60.0).expect("valid");
        let p = Point2::new(30.03, 29.98);
        let block = Overlay::sector_block(&g, &Instrument::pancam(), &p, 0.0);
        let dep = Overlay::terrain_dependency(&g, &p, &block);
        let (r, c) = g.cell_of(&p).expect("inside");
        assert!(dep.contains(r, c) && dep.intersection(&block) == Some(block));
        assert_eq!(dep.row_end(), r + 3, "two cells beyond the observer's own (near) side");
        assert_eq!(dep.row0, block.row0 - 2);
        assert!(Overlay::terrain_dependency(&g, &p, &CellWindow::default()).is_empty());
    }
}
