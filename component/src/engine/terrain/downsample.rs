//! Downsampling by an integer factor: the paper's resolution knob.
//!
//! Partial edge blocks are kept (the result is ceil(rows / k) x ceil(cols / k) cells), each the
//! mean of the fine cells it covers, so no data is dropped; unknown fine cells are left out of
//! the means (see [`downsample`]).

use super::TerrainError;
use crate::engine::grid::{Grid, GridGeometry};

/// Downsamples `fine` by the integer factor `k`: working cell (R, C) is the mean of the known
/// (non-NaN) fine cells of the block rows `k R .. k R + k`, cols `k C .. k C + k`; NaN when the
/// block has no known cell. The mean is accumulated in f64.
///
/// Geometry: the same top-left origin, cell size `k s`, and `ceil(rows / k)` x `ceil(cols / k)`
/// cells. When rows or cols is not a multiple of `k`, the last block row / column is partial and
/// holds the mean of the fine cells it does cover, so no data is dropped; its cell extends past
/// the fine grid's south / east edge by less than one working cell.
///
/// `k = 1` returns an identical copy; `k = 0` is refused.
pub fn downsample(fine: &Grid<f32>, k: usize) -> Result<Grid<f32>, TerrainError> {
    if k == 0 {
        return Err(TerrainError::Parameter("downsampling factor k = 0; it must be at least 1".into()));
    }
    if k == 1 {
        return Ok(fine.clone());
    }
    let g = fine.geometry();
    let cell_size = g.cell_size * k as f64;
    let geometry = GridGeometry::new(g.rows.div_ceil(k), g.cols.div_ceil(k), cell_size, g.origin_x, g.origin_y)
        .map_err(|e| TerrainError::Parameter(format!("downsampling by {k} gives an unusable grid: {e}")))?;
    let (rows, cols) = (geometry.rows, geometry.cols);
    let mut sum = vec![0.0f64; cols];
    let mut count = vec![0u32; cols];
    let mut out = Vec::with_capacity(geometry.len());
    for br in 0..rows {
        sum.fill(0.0);
        count.fill(0);
        for r in br * k..((br + 1) * k).min(g.rows) {
            for (c, &v) in fine.row(r).iter().enumerate() {
                if !v.is_nan() {
                    sum[c / k] += f64::from(v);
                    count[c / k] += 1;
                }
            }
        }
        out.extend(sum.iter().zip(&count).map(|(&s, &n)| if n == 0 { f32::NAN } else { (s / f64::from(n)) as f32 }));
    }
    Grid::from_vec(geometry, out).map_err(|e| TerrainError::Parameter(format!("downsampling by {k}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: usize, cols: usize, values: Vec<f32>) -> Grid<f32> {
        let geo = GridGeometry::new(rows, cols, 0.5, 10.0, 20.0).expect("geometry");
        Grid::from_vec(geo, values).expect("grid")
    }

    fn same(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn k_zero_is_refused_and_k_one_is_identity() {
        let g = grid(2, 3, vec![1.0, 2.0, f32::NAN, 4.0, 5.0, 6.0]);
        assert!(matches!(downsample(&g, 0), Err(TerrainError::Parameter(_))));
        let d = downsample(&g, 1).expect("k = 1");
        assert_eq!(d.geometry(), g.geometry());
        assert!(same(d.data(), g.data()));
    }

    #[test]
    fn exact_block_means_with_nan_and_partial_blocks() {
        // 5 x 5, k = 2: blocks of rows {0,1},{2,3},{4} and the same for columns
        #[rustfmt::skip]
        let v = vec![
            1.0, 3.0,   f32::NAN, f32::NAN,   7.0,
            5.0, 7.0,   f32::NAN, f32::NAN,   9.0,
            0.0, f32::NAN, 2.0, 4.0,          f32::NAN,
            f32::NAN, f32::NAN, 6.0, 8.0,     f32::NAN,
            1.0, 2.0,   3.0, f32::NAN,        10.0,
        ];
        let d = downsample(&grid(5, 5, v), 2).expect("k = 2");
        let geo = d.geometry();
        assert_eq!((geo.rows, geo.cols, geo.cell_size, geo.origin_x, geo.origin_y), (3, 3, 1.0, 10.0, 20.0));
        #[rustfmt::skip]
        let expected = [
            4.0, f32::NAN, 8.0,
            0.0, 5.0, f32::NAN,
            1.5, 3.0, 10.0,
        ];
        assert!(same(d.data(), &expected), "{:?}", d.data());
    }

    #[test]
    fn a_factor_larger_than_the_grid_gives_one_cell() {
        let d = downsample(&grid(2, 3, vec![1.0, 2.0, 3.0, 4.0, 5.0, f32::NAN]), 7).expect("k = 7");
        assert_eq!((d.rows(), d.cols(), d.geometry().cell_size), (1, 1, 3.5));
        assert_eq!(d.data(), &[3.0]);
        let all_nan = downsample(&grid(1, 2, vec![f32::NAN, f32::NAN]), 2).expect("k = 2");
        assert!(all_nan.at(0, 0).is_nan());
    }

    #[test]
    fn block_means_preserve_the_total_of_full_blocks() {
        // 6 x 9, k = 3, no NaN: every working cell is the mean of 9 cells, so sum(coarse) * 9 = sum(fine)
        let v: Vec<f32> = (0..54).map(|i| ((i * 37) % 11) as f32 * 0.25).collect();
        let total: f64 = v.iter().map(|&x| f64::from(x)).sum();
        let d = downsample(&grid(6, 9, v), 3).expect("k = 3");
        assert_eq!((d.rows(), d.cols()), (2, 3));
        let coarse: f64 = d.data().iter().map(|&x| f64::from(x)).sum();
        assert!((coarse * 9.0 - total).abs() < 1e-4, "{coarse} * 9 vs {total}");
    }

    /// The definition, cell by cell: the known fine cells whose centres fall inside the coarse
    /// cell's square.
    fn oracle(fine: &Grid<f32>, k: usize) -> Vec<f32> {
        let g = fine.geometry();
        let s = g.cell_size * k as f64;
        let (rows, cols) = (g.rows.div_ceil(k), g.cols.div_ceil(k));
        let mut out = Vec::new();
        for br in 0..rows {
            for bc in 0..cols {
                let (x0, y1) = (g.origin_x + bc as f64 * s, g.origin_y - br as f64 * s);
                let (mut sum, mut n) = (0.0f64, 0u32);
                for r in 0..g.rows {
                    for c in 0..g.cols {
                        let p = g.cell_center(r, c);
                        let v = fine.at(r, c);
                        if p.x > x0 && p.x < x0 + s && p.y < y1 && p.y > y1 - s && !v.is_nan() {
                            sum += f64::from(v);
                            n += 1;
                        }
                    }
                }
                out.push(if n == 0 { f32::NAN } else { (sum / f64::from(n)) as f32 });
            }
        }
        out
    }

    proptest::proptest! {
        #[test]
        fn matches_the_cell_by_cell_definition(
            rows in 1usize..14,
            cols in 1usize..14,
            k in 1usize..6,
            seed in proptest::collection::vec(proptest::option::weighted(0.8, -100.0f32..100.0), 196),
        ) {
            let values: Vec<f32> = seed[..rows * cols].iter().map(|v| v.unwrap_or(f32::NAN)).collect();
            let fine = grid(rows, cols, values);
            let d = downsample(&fine, k).expect("k >= 1");
            proptest::prop_assert_eq!(d.geometry().cell_size, 0.5 * k as f64);
            proptest::prop_assert_eq!((d.geometry().origin_x, d.geometry().origin_y), (10.0, 20.0));
            let expected = oracle(&fine, k);
            proptest::prop_assert!(same(d.data(), &expected), "{:?} vs {:?}", d.data(), expected);
        }
    }
}
