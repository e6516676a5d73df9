//! Coverage matrices and contributions (paper section IV-C, IV-D).
//!
//! E (executed) and P (pending) are per-cell maxima of overlays; score(M) = sum of M (in f64);
//! the contribution of an overlay o to a matrix M is
//! c(o, M) = sum over o's block of max(0, o - M) = score(max(M, o)) - score(M).

use super::grid::{CellWindow, Grid};
use super::overlay::Overlay;

/// c(o, M): what adding `ov` to `m` would add to its score. Never negative.
pub fn contribution(ov: &Overlay, m: &Grid<f32>) -> f64 {
    contribution_of(&ov.window, &ov.value, m)
}

/// [`contribution`] of the overlay values `value` (row-major over block `w`).
pub fn contribution_of(w: &CellWindow, value: &[f32], m: &Grid<f32>) -> f64 {
    let mut sum = 0.0f64;
    for i in 0..w.rows {
        let mrow = &m.row(w.row0 + i)[w.col0..w.col_end()];
        let orow = &value[i * w.cols..(i + 1) * w.cols];
        for (&o, &mv) in orow.iter().zip(mrow) {
            if o > mv {
                sum += o as f64 - mv as f64;
            }
        }
    }
    sum
}

/// M = max(M, ov) over the overlay's block; returns the change of score(M).
pub fn max_into(m: &mut Grid<f32>, ov: &Overlay) -> f64 {
    max_into_of(m, &ov.window, &ov.value)
}

/// [`max_into`] of the overlay values `value` (row-major over block `w`).
pub fn max_into_of(m: &mut Grid<f32>, w: &CellWindow, value: &[f32]) -> f64 {
    let cols = m.cols();
    let data = m.data_mut();
    let mut delta = 0.0f64;
    for i in 0..w.rows {
        let base = (w.row0 + i) * cols + w.col0;
        let mrow = &mut data[base..base + w.cols];
        let orow = &value[i * w.cols..(i + 1) * w.cols];
        for (mv, &o) in mrow.iter_mut().zip(orow) {
            if o > *mv {
                delta += o as f64 - *mv as f64;
                *mv = o;
            }
        }
    }
    delta
}

/// `buf` (row-major over `w`) = max(buf, ov) on the cells the two share.
pub fn max_into_window(buf: &mut [f32], w: &CellWindow, ov: &Overlay) {
    max_into_window_of(buf, w, &ov.window, &ov.value);
}

/// [`max_into_window`] of the overlay values `value` (row-major over block `ow`).
pub fn max_into_window_of(buf: &mut [f32], w: &CellWindow, ow: &CellWindow, value: &[f32]) {
    let Some(i) = w.intersection(ow) else { return };
    for r in i.row0..i.row_end() {
        let b = (r - w.row0) * w.cols + (i.col0 - w.col0);
        let o = (r - ow.row0) * ow.cols + (i.col0 - ow.col0);
        for (bv, &ovv) in buf[b..b + i.cols].iter_mut().zip(&value[o..o + i.cols]) {
            if ovv > *bv {
                *bv = ovv;
            }
        }
    }
}

/// Writes `buf` (row-major over `w`) into `m`; returns the change of score(M).
pub fn write_window(m: &mut Grid<f32>, w: &CellWindow, buf: &[f32]) -> f64 {
    let cols = m.cols();
    let data = m.data_mut();
    let mut delta = 0.0f64;
    for i in 0..w.rows {
        let base = (w.row0 + i) * cols + w.col0;
        for (mv, &b) in data[base..base + w.cols].iter_mut().zip(&buf[i * w.cols..(i + 1) * w.cols]) {
            delta += b as f64 - *mv as f64;
            *mv = b;
        }
    }
    delta
}

/// score(M) = sum of M, in f64.
pub fn score(m: &Grid<f32>) -> f64 {
    m.data().iter().map(|&v| v as f64).sum()
}
