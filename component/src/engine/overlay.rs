//! Observation overlays (paper section IV-B): a dense block over the bounding box of the cells
//! whose centres lie within r2 of the observer (clipped to the grid), holding
//! quality(d) x fov x visible (the unweighted `quality`) and that times the priority (`value`).
//!
//! Keeping the unweighted quality lets a priority patch re-weight an overlay without any
//! visibility work. Values are f32 like the matrices; `value = quality * priority` is one f32
//! product, so re-weighting gives bit-identical results to a fresh computation.

use super::grid::{CellWindow, Grid};
use super::instrument::Instrument;
use super::math::{Point2, Real};
use super::visibility::{SightOrigin, Viewshed, ViewshedRequest, Visibility};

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
    /// The block of an observer at `p` with range `r2` metres on grid geometry `g` (empty if no
    /// cell centre is within range).
    pub fn block(g: &super::grid::GridGeometry, p: &Point2, r2: Real) -> CellWindow {
        g.window_within(p, r2).unwrap_or_default()
    }

    /// The cells whose terrain can change this overlay: every post a sight line inside the
    /// block can interpolate from, and the observer's own ground cell (r2 plus two cells).
    pub fn terrain_dependency(g: &super::grid::GridGeometry, p: &Point2, r2: Real) -> CellWindow {
        g.window_within(p, r2 + 2.0 * g.cell_size).unwrap_or_default()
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
        let r2 = instrument.max_range();
        let window = Overlay::block(&g, position, r2);
        let n = window.len();
        let mut ov = Overlay { window, quality: vec![0.0; n], value: vec![0.0; n] };
        if n == 0 {
            return ov;
        }
        let origin = match SightOrigin::standing_at(terrain, position, instrument.mast_height) {
            Ok(o) => o,
            Err(e) => {
                tracing::debug!(error = %e, "observer has no usable ground; overlay is empty");
                return ov;
            }
        };
        let req = ViewshedRequest {
            origin,
            target_height: instrument.target_height,
            max_distance_cells: r2 / g.cell_size,
            window,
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
                    (tz - origin.z).atan2(d).to_degrees()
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
