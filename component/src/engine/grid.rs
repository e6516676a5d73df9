//! Row-major grids with map-frame geometry.
//!
//! Row 0 is the northernmost row, column 0 the westernmost (the raster / GeoTIFF convention).
//! `origin` is the top-left corner (x0, y0) of cell (0, 0); the centre of cell (r, c) is at
//! (x0 + (c + 0.5) s, y0 - (r + 0.5) s). Cells are square with side `cell_size` metres.

use super::math::{Point2, Real};

/// Errors of grid construction and patching.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GridError {
    /// rows or cols is zero, or rows * cols overflows.
    #[error("grid size {rows} x {cols} is not usable (both must be at least 1 and the product must fit in memory)")]
    BadSize {
        /// rows asked for
        rows: usize,
        /// cols asked for
        cols: usize,
    },
    /// The cell size is not a positive finite number.
    #[error("cell size {0} is not a positive finite number")]
    BadCellSize(Real),
    /// The origin is not finite.
    #[error("grid origin ({0}, {1}) is not finite")]
    BadOrigin(Real, Real),
    /// The data length does not match rows x cols.
    #[error("grid data holds {actual} values but {rows} x {cols} = {expected} are needed")]
    LengthMismatch {
        /// rows
        rows: usize,
        /// cols
        cols: usize,
        /// rows * cols
        expected: usize,
        /// what was given
        actual: usize,
    },
    /// A patch does not lie inside the grid.
    #[error("patch rows {row0}..{row_end}, cols {col0}..{col_end} is outside the {rows} x {cols} grid")]
    PatchOutside {
        /// first row of the patch
        row0: usize,
        /// one past the last row
        row_end: usize,
        /// first col
        col0: usize,
        /// one past the last col
        col_end: usize,
        /// grid rows
        rows: usize,
        /// grid cols
        cols: usize,
    },
}

/// Largest number of cells a grid may have (2^31: a 46 000 x 46 000 grid of f32 is 8 GiB).
pub const MAX_CELLS: usize = 1 << 31;

/// The geometry of a grid: size, cell size and top-left corner in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridGeometry {
    /// number of rows (north to south)
    pub rows: usize,
    /// number of columns (west to east)
    pub cols: usize,
    /// side of a square cell, metres
    pub cell_size: Real,
    /// x of the top-left corner (west edge), metres
    pub origin_x: Real,
    /// y of the top-left corner (north edge), metres
    pub origin_y: Real,
}

impl GridGeometry {
    /// Checked constructor.
    pub fn new(rows: usize, cols: usize, cell_size: Real, origin_x: Real, origin_y: Real) -> Result<Self, GridError> {
        if rows == 0 || cols == 0 || rows.checked_mul(cols).is_none_or(|n| n > MAX_CELLS) {
            return Err(GridError::BadSize { rows, cols });
        }
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(GridError::BadCellSize(cell_size));
        }
        if !(origin_x.is_finite() && origin_y.is_finite()) {
            return Err(GridError::BadOrigin(origin_x, origin_y));
        }
        Ok(Self { rows, cols, cell_size, origin_x, origin_y })
    }

    /// rows * cols
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Never true for a checked geometry; here for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of (row, col). The caller guarantees the cell is inside.
    #[inline]
    pub fn index(&self, row: usize, col: usize) -> usize {
        debug_assert!(row < self.rows && col < self.cols);
        row * self.cols + col
    }

    /// Map-frame centre of cell (row, col).
    pub fn cell_center(&self, row: usize, col: usize) -> Point2 {
        Point2::new(
            self.origin_x + (col as Real + 0.5) * self.cell_size,
            self.origin_y - (row as Real + 0.5) * self.cell_size,
        )
    }

    /// Continuous grid coordinates (row, col) of a map point: cell centres are at integers.
    pub fn grid_coords(&self, p: &Point2) -> (Real, Real) {
        ((self.origin_y - p.y) / self.cell_size - 0.5, (p.x - self.origin_x) / self.cell_size - 0.5)
    }

    /// The cell that contains a map point, or `None` outside the grid (or for a NaN point).
    /// A point on a shared edge belongs to the cell to its south-east.
    pub fn cell_of(&self, p: &Point2) -> Option<(usize, usize)> {
        let fr = (self.origin_y - p.y) / self.cell_size;
        let fc = (p.x - self.origin_x) / self.cell_size;
        if !(fr.is_finite() && fc.is_finite()) || fr < 0.0 || fc < 0.0 {
            return None;
        }
        let (r, c) = (fr.floor() as usize, fc.floor() as usize);
        (r < self.rows && c < self.cols).then_some((r, c))
    }

    /// The whole grid as a window.
    pub fn full_window(&self) -> CellWindow {
        CellWindow { row0: 0, col0: 0, rows: self.rows, cols: self.cols }
    }

    /// The bounding window of all cells whose centres lie within `radius` metres of `p`,
    /// clipped to the grid. `None` when no cell centre is that close.
    pub fn window_within(&self, p: &Point2, radius: Real) -> Option<CellWindow> {
        if !(radius.is_finite() && radius >= 0.0) {
            return None;
        }
        let (rf, cf) = self.grid_coords(p);
        let rad = radius / self.cell_size;
        let r_lo = (rf - rad).ceil().max(0.0);
        let r_hi = (rf + rad).floor().min(self.rows as Real - 1.0);
        let c_lo = (cf - rad).ceil().max(0.0);
        let c_hi = (cf + rad).floor().min(self.cols as Real - 1.0);
        if !(r_lo <= r_hi && c_lo <= c_hi) {
            return None;
        }
        Some(CellWindow {
            row0: r_lo as usize,
            col0: c_lo as usize,
            rows: (r_hi - r_lo) as usize + 1,
            cols: (c_hi - c_lo) as usize + 1,
        })
    }

    /// Checks that a window lies inside the grid.
    pub fn check_window(&self, w: &CellWindow) -> Result<(), GridError> {
        let row_end = w.row0.saturating_add(w.rows);
        let col_end = w.col0.saturating_add(w.cols);
        if w.rows == 0 || w.cols == 0 || row_end > self.rows || col_end > self.cols {
            return Err(GridError::PatchOutside {
                row0: w.row0,
                row_end,
                col0: w.col0,
                col_end,
                rows: self.rows,
                cols: self.cols,
            });
        }
        Ok(())
    }
}

/// A rectangle of cells: rows `row0 .. row0 + rows`, cols `col0 .. col0 + cols`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct CellWindow {
    /// first row
    pub row0: usize,
    /// first column
    pub col0: usize,
    /// number of rows
    pub rows: usize,
    /// number of columns
    pub cols: usize,
}

impl CellWindow {
    /// rows * cols
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }
    /// True when the window has no cell.
    pub fn is_empty(&self) -> bool {
        self.rows == 0 || self.cols == 0
    }
    /// One past the last row.
    pub fn row_end(&self) -> usize {
        self.row0 + self.rows
    }
    /// One past the last column.
    pub fn col_end(&self) -> usize {
        self.col0 + self.cols
    }
    /// Does (row, col) lie inside?
    pub fn contains(&self, row: usize, col: usize) -> bool {
        row >= self.row0 && row < self.row_end() && col >= self.col0 && col < self.col_end()
    }
    /// The common part of two windows, if any.
    pub fn intersection(&self, other: &CellWindow) -> Option<CellWindow> {
        let r0 = self.row0.max(other.row0);
        let c0 = self.col0.max(other.col0);
        let r1 = self.row_end().min(other.row_end());
        let c1 = self.col_end().min(other.col_end());
        (r0 < r1 && c0 < c1).then(|| CellWindow { row0: r0, col0: c0, rows: r1 - r0, cols: c1 - c0 })
    }
    /// Do the windows share a cell?
    pub fn overlaps(&self, other: &CellWindow) -> bool {
        self.intersection(other).is_some()
    }
}

/// A dense row-major grid of values with its geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    geometry: GridGeometry,
    data: Vec<T>,
}

impl<T: Copy> Grid<T> {
    /// A grid with every cell set to `value`.
    pub fn filled(geometry: GridGeometry, value: T) -> Self {
        Self { data: vec![value; geometry.len()], geometry }
    }

    /// A grid over existing row-major data; the length must be rows * cols.
    pub fn from_vec(geometry: GridGeometry, data: Vec<T>) -> Result<Self, GridError> {
        if data.len() != geometry.len() {
            return Err(GridError::LengthMismatch {
                rows: geometry.rows,
                cols: geometry.cols,
                expected: geometry.len(),
                actual: data.len(),
            });
        }
        Ok(Self { geometry, data })
    }

    /// The geometry.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }
    /// rows
    pub fn rows(&self) -> usize {
        self.geometry.rows
    }
    /// cols
    pub fn cols(&self) -> usize {
        self.geometry.cols
    }
    /// Row-major values.
    pub fn data(&self) -> &[T] {
        &self.data
    }
    /// Row-major values, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }
    /// The values, consuming the grid.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }
    /// Value at (row, col); panics outside (engine-internal indices only).
    #[inline]
    pub fn at(&self, row: usize, col: usize) -> T {
        self.data[self.geometry.index(row, col)]
    }
    /// Value at (row, col), or `None` outside.
    pub fn get(&self, row: usize, col: usize) -> Option<T> {
        (row < self.geometry.rows && col < self.geometry.cols).then(|| self.at(row, col))
    }
    /// Sets (row, col); panics outside (engine-internal indices only).
    #[inline]
    pub fn set(&mut self, row: usize, col: usize, value: T) {
        let i = self.geometry.index(row, col);
        self.data[i] = value;
    }
    /// One row as a slice.
    pub fn row(&self, row: usize) -> &[T] {
        let c = self.geometry.cols;
        &self.data[row * c..(row + 1) * c]
    }
    /// The rows of window `w`, north to south, each as the slice of the window's columns;
    /// panics when `w` does not lie in the grid (engine-internal windows only).
    #[inline]
    pub fn window_rows<'a>(&'a self, w: &CellWindow) -> impl ExactSizeIterator<Item = &'a [T]> + 'a {
        let (c0, c1, cols) = (w.col0, w.col_end(), self.geometry.cols);
        (w.row0..w.row_end()).map(move |r| &self.data[r * cols + c0..r * cols + c1])
    }
    /// [`Grid::window_rows`], mutable.
    #[inline]
    pub fn window_rows_mut<'a>(&'a mut self, w: &CellWindow) -> impl ExactSizeIterator<Item = &'a mut [T]> + 'a {
        let (c0, c1, cols) = (w.col0, w.col_end(), self.geometry.cols);
        self.data[w.row0 * cols..w.row_end() * cols].chunks_exact_mut(cols).map(move |r| &mut r[c0..c1])
    }
    /// Copies a window out as a new row-major vector.
    pub fn window_values(&self, w: &CellWindow) -> Result<Vec<T>, GridError> {
        self.geometry.check_window(w)?;
        let mut out = Vec::with_capacity(w.len());
        for row in self.window_rows(w) {
            out.extend_from_slice(row);
        }
        Ok(out)
    }
    /// Writes a patch into the grid after checking that it fits. Nothing changes on error.
    pub fn write_patch(&mut self, patch: &GridPatch<T>) -> Result<(), GridError> {
        patch.check_against(&self.geometry)?;
        let w = patch.window;
        for (i, row) in self.window_rows_mut(&w).enumerate() {
            row.copy_from_slice(&patch.values[i * w.cols..(i + 1) * w.cols]);
        }
        Ok(())
    }
}

/// New values for a rectangle of a grid (terrain or priority patch), in working-grid cells.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPatch<T> {
    /// where the patch goes
    pub window: CellWindow,
    /// row-major values, `window.rows * window.cols` of them
    pub values: Vec<T>,
}

impl<T> GridPatch<T> {
    /// Checks the patch's size and that it lies inside a grid of geometry `g`.
    pub fn check_against(&self, g: &GridGeometry) -> Result<(), GridError> {
        g.check_window(&self.window)?;
        if self.values.len() != self.window.len() {
            return Err(GridError::LengthMismatch {
                rows: self.window.rows,
                cols: self.window.cols,
                expected: self.window.len(),
                actual: self.values.len(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g() -> GridGeometry {
        GridGeometry::new(4, 5, 2.0, 10.0, 100.0).expect("valid geometry")
    }

    #[test]
    fn centres_and_cells_round_trip() {
        let g = g();
        for r in 0..g.rows {
            for c in 0..g.cols {
                let p = g.cell_center(r, c);
                assert_eq!(g.cell_of(&p), Some((r, c)));
                let (rf, cf) = g.grid_coords(&p);
                assert!((rf - r as f64).abs() < 1e-12 && (cf - c as f64).abs() < 1e-12);
            }
        }
        assert_eq!(g.cell_of(&Point2::new(9.99, 99.0)), None);
        assert_eq!(g.cell_of(&Point2::new(10.0, 100.0)), Some((0, 0)));
        assert_eq!(g.cell_of(&Point2::new(20.0, 99.0)), None);
        assert_eq!(g.cell_of(&Point2::new(f64::NAN, 99.0)), None);
    }

    #[test]
    fn bad_geometry_is_refused() {
        assert!(GridGeometry::new(0, 5, 1.0, 0.0, 0.0).is_err());
        assert!(GridGeometry::new(5, 5, 0.0, 0.0, 0.0).is_err());
        assert!(GridGeometry::new(5, 5, f64::NAN, 0.0, 0.0).is_err());
        assert!(GridGeometry::new(5, 5, 1.0, f64::INFINITY, 0.0).is_err());
        assert!(GridGeometry::new(usize::MAX, 2, 1.0, 0.0, 0.0).is_err());
    }

    #[test]
    fn window_within_clips_and_contains_the_disc() {
        let g = g();
        let p = g.cell_center(1, 1);
        let w = g.window_within(&p, 2.0).expect("cells in range");
        assert_eq!(w, CellWindow { row0: 0, col0: 0, rows: 3, cols: 3 });
        let w = g.window_within(&p, 100.0).expect("cells in range");
        assert_eq!(w, g.full_window());
        assert_eq!(g.window_within(&Point2::new(-100.0, 0.0), 1.0), None);
    }

    #[test]
    fn patches_are_checked_and_written() {
        let mut grid = Grid::filled(g(), 0.0f32);
        let patch =
            GridPatch { window: CellWindow { row0: 1, col0: 2, rows: 2, cols: 2 }, values: vec![1.0, 2.0, 3.0, 4.0] };
        grid.write_patch(&patch).expect("fits");
        assert_eq!(grid.at(1, 2), 1.0);
        assert_eq!(grid.at(2, 3), 4.0);
        let before = grid.clone();
        let outside = GridPatch { window: CellWindow { row0: 3, col0: 4, rows: 2, cols: 1 }, values: vec![1.0, 2.0] };
        assert!(matches!(grid.write_patch(&outside), Err(GridError::PatchOutside { .. })));
        let short = GridPatch { window: CellWindow { row0: 0, col0: 0, rows: 2, cols: 2 }, values: vec![1.0] };
        assert!(matches!(grid.write_patch(&short), Err(GridError::LengthMismatch { .. })));
        assert_eq!(grid, before);
    }
}
