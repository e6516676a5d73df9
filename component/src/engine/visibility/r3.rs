//! The definition of visibility: the grid-line intersection test (R3), O(n) per target cell.
//!
//! This is the oracle every faster algorithm is compared with. It is written for clarity and
//! exactness, not speed: each target walks every grid line between it and the observer.

use super::{SightOrigin, Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::Grid;
use crate::engine::math::Real;

/// Terrain height on the vertical grid line `col` (integer) at continuous row `y`, interpolated
/// between the posts above and below; `None` if either post is unknown.
#[inline]
fn height_on_column_line(terrain: &Grid<f32>, col: usize, y: Real) -> Option<Real> {
    let last = (terrain.rows() - 1) as Real;
    let y = y.clamp(0.0, last);
    let r0 = y.floor() as usize;
    let f = y - r0 as Real;
    let a = terrain.at(r0, col) as Real;
    if f == 0.0 {
        return (!a.is_nan()).then_some(a);
    }
    let b = terrain.at(r0 + 1, col) as Real;
    (!(a.is_nan() || b.is_nan())).then_some(a + f * (b - a))
}

/// Terrain height on the horizontal grid line `row` (integer) at continuous column `x`.
#[inline]
fn height_on_row_line(terrain: &Grid<f32>, row: usize, x: Real) -> Option<Real> {
    let last = (terrain.cols() - 1) as Real;
    let x = x.clamp(0.0, last);
    let c0 = x.floor() as usize;
    let f = x - c0 as Real;
    let a = terrain.at(row, c0) as Real;
    if f == 0.0 {
        return (!a.is_nan()).then_some(a);
    }
    let b = terrain.at(row, c0 + 1) as Real;
    (!(a.is_nan() || b.is_nan())).then_some(a + f * (b - a))
}

/// Integers strictly between `a` and `b` (as an inclusive range, possibly empty).
#[inline]
fn integers_strictly_between(a: Real, b: Real) -> (i64, i64) {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo.floor() as i64) + 1, (hi.ceil() as i64) - 1)
}

/// R3: is the point (`row`, `col`, `target_z`) visible from `o`? Exact per the module definition
/// in [`super`]. `row` and `col` must be inside the grid.
pub fn visible_r3(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize, target_z: Real) -> bool {
    let (tr, tc) = (row as Real, col as Real);
    let (dr, dc, dz) = (tr - o.row, tc - o.col, target_z - o.z);
    // Vertical grid lines (constant column).
    let (k_lo, k_hi) = integers_strictly_between(o.col, tc);
    for k in k_lo..=k_hi {
        let t = (k as Real - o.col) / dc;
        if t <= 0.0 || t >= 1.0 {
            continue;
        }
        if let Some(h) = height_on_column_line(terrain, k as usize, o.row + t * dr)
            && h > o.z + t * dz
        {
            return false;
        }
    }
    // Horizontal grid lines (constant row).
    let (j_lo, j_hi) = integers_strictly_between(o.row, tr);
    for j in j_lo..=j_hi {
        let t = (j as Real - o.row) / dr;
        if t <= 0.0 || t >= 1.0 {
            continue;
        }
        if let Some(h) = height_on_row_line(terrain, j as usize, o.col + t * dc)
            && h > o.z + t * dz
        {
            return false;
        }
    }
    true
}

/// The reference viewshed: R3 for every cell of the window. O(n) per cell, O(n^3) per window.
#[derive(Debug, Default, Clone)]
pub struct ReferenceR3;

impl ReferenceR3 {
    /// A reference viewshed (it holds no scratch).
    pub fn new() -> Self {
        Self
    }
}

impl Viewshed for ReferenceR3 {
    fn name(&self) -> &'static str {
        "r3"
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        req.check(terrain, out.len())?;
        let w = req.window;
        for (i, r) in (w.row0..w.row_end()).enumerate() {
            for (j, c) in (w.col0..w.col_end()).enumerate() {
                let v = if req.is_beyond(r, c) {
                    Visibility::Beyond
                } else {
                    let ground = terrain.at(r, c);
                    if ground.is_nan() {
                        Visibility::Hidden
                    } else if visible_r3(terrain, &req.origin, r, c, ground as Real + req.target_height) {
                        Visibility::Visible
                    } else {
                        Visibility::Hidden
                    }
                };
                out[i * w.cols + j] = v.code();
            }
        }
        Ok(())
    }
}
