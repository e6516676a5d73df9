//! Line of sight over a terrain grid: the definition (R3, [`r3`]), the production algorithm
//! ([`horizon`], [`ProductionViewshed`]) and the ray sweep it uses for small boxes ([`rays`]),
//! all behind the [`Viewshed`] trait so one test body checks them all; [`numeric`] holds their
//! tolerances and fast-math helpers.
//!
//! # Terrain model (the definition)
//!
//! Elevations are posts at cell centres; grid lines join neighbouring posts and the terrain is
//! linear along them. In grid coordinates (the centre of cell (r, c) is at (r, c)) the observer
//! stands at a continuous position with eye elevation `z`; a target is the post of a cell at its
//! elevation plus the target height. The target is visible iff no crossing of the
//! observer-target segment with a grid line strictly between them (parameter t in (0, 1)) has
//! terrain strictly above the sight line (Franklin & Ray's R3).
//!
//! * An unknown post (NaN) never blocks: a crossing that interpolates from a NaN post is skipped.
//! * An unknown target (NaN elevation) is reported [`Visibility::Hidden`]: with no height there is
//!   no point to see, and coverage credit for it could not be predicted.
//! * Between the observer and the first line of posts (the outer half cell of the grid) the
//!   terrain is the nearest post's height.
//! * A crossing blocks only when the terrain is *strictly* above the sight line, so flat terrain
//!   is fully visible even with a zero eye height.
//! * The observer must stand over the grid (continuous coordinates in [-0.5, n - 0.5)); a request
//!   whose eye is elsewhere is refused ([`VisibilityError::ObserverOutsideGrid`]) rather than
//!   answered from off the map.
//!
//! Every fast algorithm is compared with [`r3`] by the tests of `conformance.rs`; where an
//! answer must not depend on the window it was asked for (the engine's oracle comparison, whose
//! overlays run over the whole range disc), callers choose R3 itself.

use super::grid::{CellWindow, Grid};
use super::math::{Point2, Real};

pub mod grid_lines;
pub mod horizon;
pub mod numeric;
pub mod r3;
pub mod rays;

pub use horizon::ProductionViewshed;
pub use r3::ReferenceR3;
pub use rays::RayViewshed;

/// Errors of visibility queries; each names the value at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VisibilityError {
    /// The observer position is NaN or infinite.
    #[error("observer position ({0}, {1}) is not a finite map point")]
    NonFiniteObserver(Real, Real),
    /// The observer stands outside the grid.
    #[error("observer position ({x}, {y}) is outside the terrain grid")]
    ObserverOutsideGrid {
        /// x, metres
        x: Real,
        /// y, metres
        y: Real,
    },
    /// The ground under the observer is unknown (NaN), so its eye elevation is undefined.
    #[error("the terrain under the observer at ({x}, {y}) is unknown (NaN)")]
    UnknownGround {
        /// x, metres
        x: Real,
        /// y, metres
        y: Real,
    },
    /// A height (observer or target) is negative or not finite.
    #[error("{what} height {value} must be a finite number >= 0")]
    BadHeight {
        /// which height
        what: &'static str,
        /// the value given
        value: Real,
    },
    /// The maximum distance is negative or NaN.
    #[error("maximum distance {0} must be >= 0 (or infinite)")]
    BadMaxDistance(Real),
    /// The window does not lie in the grid.
    #[error("window {0:?} is not inside the terrain grid")]
    WindowOutside(CellWindow),
    /// The output buffer has the wrong length.
    #[error("output buffer holds {actual} cells but the window has {expected}")]
    OutputLength {
        /// window.len()
        expected: usize,
        /// given
        actual: usize,
    },
}

/// Result of a visibility test for one cell, as written into viewshed buffers and files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Visibility {
    /// Within range and occluded (or of unknown elevation).
    Hidden = 0,
    /// Within range and visible.
    Visible = 1,
    /// Farther than the maximum distance.
    Beyond = 2,
}

impl Visibility {
    /// The byte value (0, 1, 2).
    pub const fn code(self) -> u8 {
        self as u8
    }
}

/// Where a sight line starts: continuous grid coordinates and eye elevation (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SightOrigin {
    /// continuous row (cell centres at integers)
    pub row: Real,
    /// continuous column
    pub col: Real,
    /// eye elevation, metres
    pub z: Real,
}

impl SightOrigin {
    /// The observer standing at map point `p` on the elevation of the cell containing it, with
    /// its eye `height` metres above that.
    pub fn standing_at(terrain: &Grid<f32>, p: &Point2, height: Real) -> Result<Self, VisibilityError> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(VisibilityError::NonFiniteObserver(p.x, p.y));
        }
        if !(height.is_finite() && height >= 0.0) {
            return Err(VisibilityError::BadHeight { what: "observer", value: height });
        }
        let g = terrain.geometry();
        let (r, c) = g.cell_of(p).ok_or(VisibilityError::ObserverOutsideGrid { x: p.x, y: p.y })?;
        let ground = terrain.at(r, c);
        if ground.is_nan() {
            return Err(VisibilityError::UnknownGround { x: p.x, y: p.y });
        }
        let (row, col) = g.grid_coords(p);
        Ok(Self { row, col, z: ground as Real + height })
    }
}

/// One viewshed question: from `origin`, which cells of `window` are visible?
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewshedRequest {
    /// the eye
    pub origin: SightOrigin,
    /// metres above each target cell's elevation (>= 0)
    pub target_height: Real,
    /// horizontal range in grid cells (distance / cell size); cells farther are
    /// [`Visibility::Beyond`]; `f64::INFINITY` for no limit
    pub max_distance_cells: Real,
    /// the cells to answer for
    pub window: CellWindow,
}

impl ViewshedRequest {
    /// Validates the request against a terrain grid and an output buffer length.
    pub fn check(&self, terrain: &Grid<f32>, out_len: usize) -> Result<(), VisibilityError> {
        if !(self.target_height.is_finite() && self.target_height >= 0.0) {
            return Err(VisibilityError::BadHeight { what: "target", value: self.target_height });
        }
        if self.max_distance_cells.is_nan() || self.max_distance_cells < 0.0 {
            return Err(VisibilityError::BadMaxDistance(self.max_distance_cells));
        }
        let o = &self.origin;
        if !(o.row.is_finite() && o.col.is_finite() && o.z.is_finite()) {
            return Err(VisibilityError::NonFiniteObserver(o.col, o.row));
        }
        // The eye must stand over the grid: continuous coordinates in [-0.5, n - 0.5), the
        // extent of the cells (as `GridGeometry::cell_of`).
        let g = terrain.geometry();
        let inside = |v: Real, n: usize| v >= -0.5 && v < n as Real - 0.5;
        if !(inside(o.row, g.rows) && inside(o.col, g.cols)) {
            return Err(VisibilityError::ObserverOutsideGrid {
                x: g.origin_x + (o.col + 0.5) * g.cell_size,
                y: g.origin_y - (o.row + 0.5) * g.cell_size,
            });
        }
        terrain.geometry().check_window(&self.window).map_err(|_| VisibilityError::WindowOutside(self.window))?;
        if out_len != self.window.len() {
            return Err(VisibilityError::OutputLength { expected: self.window.len(), actual: out_len });
        }
        Ok(())
    }

    /// [`ViewshedRequest::check`], then [`ViewshedRequest::in_range_window`]; when no cell of the
    /// window is within range, `out` is answered (all [`Visibility::Beyond`]) and `None` returned.
    pub fn checked_in_range(&self, terrain: &Grid<f32>, out: &mut [u8]) -> Result<Option<CellWindow>, VisibilityError> {
        self.check(terrain, out.len())?;
        let in_range = self.in_range_window();
        if in_range.is_none() {
            out.fill(Visibility::Beyond.code());
        }
        Ok(in_range)
    }

    /// The bounding box of the window's cells whose centres can be within range (the whole
    /// window for an infinite range); `None` when every cell of the window is beyond range.
    pub fn in_range_window(&self) -> Option<CellWindow> {
        let (w, o) = (self.window, self.origin);
        if !self.max_distance_cells.is_finite() {
            return Some(w);
        }
        let rad = self.max_distance_cells;
        let r_lo = (o.row - rad).ceil().max(w.row0 as Real);
        let r_hi = (o.row + rad).floor().min((w.row_end() - 1) as Real);
        let c_lo = (o.col - rad).ceil().max(w.col0 as Real);
        let c_hi = (o.col + rad).floor().min((w.col_end() - 1) as Real);
        (r_lo <= r_hi && c_lo <= c_hi).then(|| CellWindow {
            row0: r_lo as usize,
            col0: c_lo as usize,
            rows: (r_hi - r_lo) as usize + 1,
            cols: (c_hi - c_lo) as usize + 1,
        })
    }

    /// The cell under the eye (the request must have passed [`ViewshedRequest::check`] for this
    /// terrain, so the eye stands over the grid).
    #[inline]
    pub fn eye_cell(&self, terrain: &Grid<f32>) -> (usize, usize) {
        let o = &self.origin;
        (
            ((o.row + 0.5).floor() as usize).min(terrain.rows() - 1),
            ((o.col + 0.5).floor() as usize).min(terrain.cols() - 1),
        )
    }

    /// Is the centre of cell (row, col) beyond the maximum distance?
    #[inline]
    pub fn is_beyond(&self, row: usize, col: usize) -> bool {
        let dr = row as Real - self.origin.row;
        let dc = col as Real - self.origin.col;
        dr * dr + dc * dc > self.max_distance_cells * self.max_distance_cells
    }
}

/// A viewshed algorithm. `&mut self` is the caller-owned scratch: implementations keep their
/// buffers between calls, so repeated queries do not allocate once warmed up.
pub trait Viewshed {
    /// A short name for reports ("r3", "sweep").
    fn name(&self) -> &'static str;

    /// Writes the [`Visibility`] code of every cell of `req.window` into `out` (row-major over
    /// the window). Validates the request first; on error `out` is untouched.
    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError>;
}

#[cfg(test)]
mod conformance;
