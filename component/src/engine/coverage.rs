//! Coverage matrices and contributions (paper section IV-C, IV-D).
//!
//! E (executed) and P (pending) are per-cell maxima of overlays; score(M) = sum of M (in f64);
//! the contribution of an overlay o to a matrix M is
//! c(o, M) = sum over o's block of max(0, o - M) = score(max(M, o)) - score(M).

use super::grid::{CellWindow, Grid};
use super::overlay::Overlay;

/// c(o, M): what adding `ov` to `m` would add to its score. Never negative.
pub fn contribution(ov: &Overlay, m: &Grid<f32>) -> f64 {
    let w = ov.window;
    let mut sum = 0.0f64;
    for i in 0..w.rows {
        let mrow = &m.row(w.row0 + i)[w.col0..w.col_end()];
        let orow = &ov.value[i * w.cols..(i + 1) * w.cols];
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
    let w = ov.window;
    let cols = m.cols();
    let data = m.data_mut();
    let mut delta = 0.0f64;
    for i in 0..w.rows {
        let base = (w.row0 + i) * cols + w.col0;
        let mrow = &mut data[base..base + w.cols];
        let orow = &ov.value[i * w.cols..(i + 1) * w.cols];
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
    let Some(i) = w.intersection(&ov.window) else { return };
    let ow = ov.window;
    for r in i.row0..i.row_end() {
        let b = (r - w.row0) * w.cols + (i.col0 - w.col0);
        let o = (r - ow.row0) * ow.cols + (i.col0 - ow.col0);
        for (bv, &ovv) in buf[b..b + i.cols].iter_mut().zip(&ov.value[o..o + i.cols]) {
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
