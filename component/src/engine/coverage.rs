//! Coverage matrices and contributions (paper section IV-C, IV-D).
//!
//! E (executed) and P (pending) are per-cell maxima of overlays; score(M) = sum of M (in f64);
//! the contribution of an overlay o to a matrix M is
//! c(o, M) = sum over o's block of max(0, o - M) = score(max(M, o)) - score(M).
//!
//! A change of M moves c(o, M) by the sum of the per-cell changes where M changed, so an event
//! can re-score its neighbours over the changed cells alone ([`delta_run`], checked bit for bit
//! against the definition by a property test); the engine's `rescore` module uses it.

use super::grid::{CellWindow, Grid};
use super::overlay::Overlay;

/// c(o, M): what adding `ov` to `m` would add to its score. Never negative.
pub fn contribution(ov: &Overlay, m: &Grid<f32>) -> f64 {
    contribution_of(&ov.window, &ov.value, m)
}

/// [`contribution`] of the overlay values `value` (row-major over block `w`).
pub fn contribution_of(w: &CellWindow, value: &[f32], m: &Grid<f32>) -> f64 {
    let mut sum = 0.0f64;
    for (i, mrow) in m.window_rows(w).enumerate() {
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
    let mut delta = 0.0f64;
    for (i, mrow) in m.window_rows_mut(w).enumerate() {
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

/// Writes `buf` (row-major over `w`) into `m`; returns the change of score(M) and whether any
/// cell of `m` changed (its bits).
pub fn write_window_changed(m: &mut Grid<f32>, w: &CellWindow, buf: &[f32]) -> (f64, bool) {
    let mut delta = 0.0f64;
    let mut changed = false;
    for (i, mrow) in m.window_rows_mut(w).enumerate() {
        for (mv, &b) in mrow.iter_mut().zip(&buf[i * w.cols..(i + 1) * w.cols]) {
            changed |= b.to_bits() != mv.to_bits();
            delta += b as f64 - *mv as f64;
            *mv = b;
        }
    }
    (delta, changed)
}

/// `d` plus the change of c(o, M) over one run of cells where M went from `olds` to `news`
/// (`vals` = o there, all three of one length, every value >= 0): the sum, in order, of
/// max(0, v - new) - max(0, v - old) over the cells whose M changed.
///
/// Branch-free: an unchanged cell adds after - before = +0.0, which leaves the sum's bits as they
/// are (the sum never is -0.0: it starts at +0.0 and no term is -0.0), and max(x, 0) is the
/// `if x > 0` of the definition; so the result is, to the bit, that of the sum over the changed
/// cells alone (tested), without a data-dependent branch per cell.
pub fn delta_run(mut d: f64, vals: &[f32], olds: &[f32], news: &[f32]) -> f64 {
    for ((&v, &mo), &mn) in vals.iter().zip(olds).zip(news) {
        let v = v as f64;
        let before = (v - mo as f64).max(0.0);
        let after = (v - mn as f64).max(0.0);
        d += after - before;
    }
    d
}

/// score(M) = sum of M, in f64.
pub fn score(m: &Grid<f32>) -> f64 {
    m.data().iter().map(|&v| v as f64).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The definition: only changed cells, `if v > m` for each term.
    fn delta_reference(mut d: f64, vals: &[f32], olds: &[f32], news: &[f32]) -> f64 {
        for ((&v, &mo), &mn) in vals.iter().zip(olds).zip(news) {
            if mo != mn {
                let before = if v > mo { v as f64 - mo as f64 } else { 0.0 };
                let after = if v > mn { v as f64 - mn as f64 } else { 0.0 };
                d += after - before;
            }
        }
        d
    }

    fn value() -> impl Strategy<Value = f32> {
        prop_oneof![Just(0.0f32), Just(0.5f32), Just(1.0f32), 0.0f32..1.0, 1e-30f32..1e-20]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        #[test]
        fn branch_free_delta_is_the_definition_to_the_bit(
            cells in proptest::collection::vec((value(), value(), value(), any::<bool>()), 0..40),
            runs in 1usize..4,
        ) {
            let vals: Vec<f32> = cells.iter().map(|c| c.0).collect();
            let olds: Vec<f32> = cells.iter().map(|c| c.1).collect();
            // About half the cells keep their old value, as most cells of a block do.
            let news: Vec<f32> = cells.iter().map(|c| if c.3 { c.1 } else { c.2 }).collect();
            let (mut fast, mut slow) = (0.0f64, 0.0f64);
            let n = vals.len();
            for k in 0..runs {
                let (a, b) = (k * n / runs, (k + 1) * n / runs);
                fast = delta_run(fast, &vals[a..b], &olds[a..b], &news[a..b]);
                slow = delta_reference(slow, &vals[a..b], &olds[a..b], &news[a..b]);
            }
            prop_assert_eq!(fast.to_bits(), slow.to_bits(), "{} vs {}", fast, slow);
        }
    }
}
