//! The priority matrix: scientists' weights in [0, 1] on the working grid (paper section IV-A).
//! Values outside [0, 1] (and NaN) are refused, never clamped.

use serde::{Deserialize, Serialize};

use super::grid::{Grid, GridGeometry};
use super::math::{Point2, Real};

/// Errors of priority construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PriorityError {
    /// A weight lies outside [0, 1] or is NaN.
    #[error("priority weight {value} at index {index} is outside [0, 1]")]
    OutOfRange {
        /// row-major index of the value in the grid or patch
        index: usize,
        /// the value
        value: f32,
    },
    /// The priority grid's geometry differs from the terrain's working grid.
    #[error(
        "priority grid is {got_rows} x {got_cols} (cell {got_cell}) but the working grid is {rows} x {cols} (cell {cell})"
    )]
    GeometryMismatch {
        /// working grid rows
        rows: usize,
        /// working grid cols
        cols: usize,
        /// working grid cell size
        cell: Real,
        /// given rows
        got_rows: usize,
        /// given cols
        got_cols: usize,
        /// given cell size
        got_cell: Real,
    },
    /// A region's bounds are not finite or inverted.
    #[error("priority region {index}: bounds x {x_min}..{x_max}, y {y_min}..{y_max} are not a finite rectangle")]
    BadRegion {
        /// position of the region in the list
        index: usize,
        /// west edge
        x_min: Real,
        /// south edge
        y_min: Real,
        /// east edge
        x_max: Real,
        /// north edge
        y_max: Real,
    },
}

/// A rectangle of the map with one weight (the scenario's `[priority] regions`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorityRegion {
    /// west edge, metres
    pub x_min: Real,
    /// south edge, metres
    pub y_min: Real,
    /// east edge, metres
    pub x_max: Real,
    /// north edge, metres
    pub y_max: Real,
    /// weight in [0, 1]
    pub weight: f32,
}

/// The first weight outside [0, 1] (or NaN), as (index, value).
pub fn first_bad_weight(values: &[f32]) -> Option<(usize, f32)> {
    values.iter().position(|v| !(0.0..=1.0).contains(v)).map(|i| (i, values[i]))
}

fn check(values: &[f32]) -> Result<(), PriorityError> {
    match first_bad_weight(values) {
        Some((index, value)) => Err(PriorityError::OutOfRange { index, value }),
        None => Ok(()),
    }
}

/// A uniform priority grid.
pub fn uniform(geometry: GridGeometry, weight: f32) -> Result<Grid<f32>, PriorityError> {
    check(&[weight])?;
    Ok(Grid::filled(geometry, weight))
}

/// Validates a priority grid read from a file against the working grid: same rows, cols and cell
/// size (the origin is taken from the working grid), every weight in [0, 1].
pub fn from_grid(grid: Grid<f32>, working: &GridGeometry) -> Result<Grid<f32>, PriorityError> {
    let g = grid.geometry();
    if g.rows != working.rows
        || g.cols != working.cols
        || (g.cell_size - working.cell_size).abs() > 1e-9 * working.cell_size
    {
        return Err(PriorityError::GeometryMismatch {
            rows: working.rows,
            cols: working.cols,
            cell: working.cell_size,
            got_rows: g.rows,
            got_cols: g.cols,
            got_cell: g.cell_size,
        });
    }
    check(grid.data())?;
    Ok(Grid::from_vec(*working, grid.into_vec()).unwrap_or_else(|_| unreachable!("sizes were compared")))
}

/// A grid of `default` with rectangular regions painted over it in order (a later region wins
/// where regions overlap). A cell belongs to a region when its centre lies inside the closed
/// rectangle.
pub fn from_regions(
    geometry: GridGeometry,
    default: f32,
    regions: &[PriorityRegion],
) -> Result<Grid<f32>, PriorityError> {
    let mut grid = uniform(geometry, default)?;
    for (index, r) in regions.iter().enumerate() {
        let finite = [r.x_min, r.y_min, r.x_max, r.y_max].iter().all(|v| v.is_finite());
        if !finite || r.x_min > r.x_max || r.y_min > r.y_max {
            return Err(PriorityError::BadRegion {
                index,
                x_min: r.x_min,
                y_min: r.y_min,
                x_max: r.x_max,
                y_max: r.y_max,
            });
        }
        if !(0.0..=1.0).contains(&r.weight) {
            return Err(PriorityError::OutOfRange { index, value: r.weight });
        }
    }
    for r in regions {
        // The cells whose centres lie in the rectangle.
        for row in 0..geometry.rows {
            let y = geometry.cell_center(row, 0).y;
            if y < r.y_min || y > r.y_max {
                continue;
            }
            for col in 0..geometry.cols {
                let p: Point2 = geometry.cell_center(row, col);
                if p.x >= r.x_min && p.x <= r.x_max {
                    grid.set(row, col, r.weight);
                }
            }
        }
    }
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g() -> GridGeometry {
        GridGeometry::new(4, 4, 1.0, 0.0, 4.0).expect("valid")
    }

    #[test]
    fn regions_paint_cell_centres_in_order() {
        let regions = [
            PriorityRegion { x_min: 0.0, y_min: 2.0, x_max: 2.0, y_max: 4.0, weight: 0.2 },
            PriorityRegion { x_min: 1.0, y_min: 3.0, x_max: 1.9, y_max: 3.9, weight: 0.7 },
        ];
        let p = from_regions(g(), 1.0, &regions).expect("valid");
        assert_eq!(p.at(0, 0), 0.2);
        assert_eq!(p.at(0, 1), 0.7, "the later region wins");
        assert_eq!(p.at(1, 1), 0.2);
        assert_eq!(p.at(2, 0), 1.0, "centre y = 1.5 is outside");
        assert_eq!(p.at(0, 2), 1.0, "centre x = 2.5 is outside");
    }

    #[test]
    fn weights_outside_the_unit_interval_are_refused() {
        assert_eq!(uniform(g(), 1.5), Err(PriorityError::OutOfRange { index: 0, value: 1.5 }));
        assert!(matches!(uniform(g(), f32::NAN), Err(PriorityError::OutOfRange { .. })));
        let bad = [PriorityRegion { x_min: 0.0, y_min: 0.0, x_max: 1.0, y_max: 1.0, weight: -0.1 }];
        assert!(matches!(from_regions(g(), 1.0, &bad), Err(PriorityError::OutOfRange { .. })));
        let inverted = [PriorityRegion { x_min: 2.0, y_min: 0.0, x_max: 1.0, y_max: 1.0, weight: 0.5 }];
        assert!(matches!(from_regions(g(), 1.0, &inverted), Err(PriorityError::BadRegion { index: 0, .. })));
        let mut data = vec![0.5; 16];
        data[5] = 2.0;
        let grid = Grid::from_vec(g(), data).expect("sized");
        assert_eq!(from_grid(grid, &g()), Err(PriorityError::OutOfRange { index: 5, value: 2.0 }));
        let small = Grid::filled(GridGeometry::new(3, 4, 1.0, 0.0, 4.0).expect("valid"), 0.5);
        assert!(matches!(from_grid(small, &g()), Err(PriorityError::GeometryMismatch { .. })));
    }
}
