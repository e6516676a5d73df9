//! The definition of visibility: the grid-line intersection test (R3), O(n) per target cell.
//!
//! This is the oracle every faster algorithm is compared with: each target walks every grid line
//! between it and the observer ([`super::grid_lines`], whose tests keep R3 as first written).

use super::grid_lines::crossings;
use super::{SightOrigin, Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::Grid;
use crate::engine::math::Real;

/// R3: is the point (`row`, `col`, `target_z`) visible from `o`? Exact per the module definition
/// in [`super`]: no grid-line crossing of the segment lies strictly above it (an unknown height,
/// NaN, compares false: it never blocks). `row` and `col` must be inside the grid.
#[inline]
pub fn visible_r3(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize, target_z: Real) -> bool {
    let dz = target_z - o.z;
    !crossings(terrain, o, row, col).any(|c| c.h > o.z + c.t * dz)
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
